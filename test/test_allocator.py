"""regtr_core.allocator: after reuse_freed_memory, glibc serves blocks of a few MiB from the heap, not from fresh
kernel pages, and the tools call it at start."""
import json
import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                                reason="glibc malloc only")

# In a fresh interpreter: bytes that glibc maps from the kernel for one 24 MiB malloc (mallinfo2().hblkhd), before
# and after reuse_freed_memory.
PROBE = """
import ctypes, json
libc = ctypes.CDLL(None)
class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
                 "keepcost")]
libc.mallinfo2.restype = MallInfo2
libc.malloc.restype, libc.malloc.argtypes, libc.free.argtypes = ctypes.c_void_p, [ctypes.c_size_t], [ctypes.c_void_p]
def mapped_by(size):
    before = libc.mallinfo2().hblkhd
    block = libc.malloc(size)
    mapped = libc.mallinfo2().hblkhd - before
    libc.free(block)
    return mapped
default = mapped_by(24 << 20)
from regtr_core.allocator import reuse_freed_memory
applied = reuse_freed_memory()
print(json.dumps({"default": default, "applied": applied, "tuned": mapped_by(24 << 20),
                  "again": reuse_freed_memory()}))
"""


def test_reuse_freed_memory_serves_mib_blocks_from_the_heap():
    probe = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=60, check=True)
    seen = json.loads(probe.stdout)
    assert seen["default"] >= 24 << 20  # glibc's default: a block this large is mapped afresh
    assert seen["applied"] and seen["again"]
    assert seen["tuned"] == 0  # now it comes from the heap, whose freed memory stays for the next block


def test_the_tools_and_the_node_tune_the_allocator_at_start():
    """Every entry point that times or serves registrations calls it, so all methods they compare run under the
    same allocator."""
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    entry_points = ["regtr_core/cli/benchmark.py", "regtr_core/cli/register.py", "regtr_ros/registrar_node.py",
                    "regtr_ros/cli/evaluate.py", "regtr_ros/cli/compare.py", "regtr_ros/cli/replay.py",
                    "regtr_ros/cli/demo.py", "benchmarks/bench_real_stages.py"]
    missing = [path for path in entry_points if "reuse_freed_memory()" not in (repo / path).read_text()]
    assert not missing
