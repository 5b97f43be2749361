"""Process-wide malloc settings that keep per-pair latency steady (glibc; a no-op elsewhere).

Torch's CPU tensors come straight from ``malloc``. By default glibc serves a request above its mmap threshold
(128 KiB at start, raised as such blocks are freed) with fresh pages from the kernel. Those pages are zero-filled
on first touch, one page fault per 4 KiB. It also hands freed heap memory above 128 KiB back to the kernel. The
backbone allocates and frees feature tensors of a few MiB for every pair, so each pair pays thousands of page faults.
How many depends on the process's history, so the latency of the same code moves from run to run.

:func:`reuse_freed_memory` raises the mmap threshold to glibc's largest (32 MiB), and the trim threshold and top pad
to 1 GiB and 64 MiB. Freed buffers then stay in the heap and serve the next pair. Measured on validation pairs
(docs/PERFORMANCE.md): backbone median 42-47 -> 27-34 ms, minor page faults of a 40-pair run 490 k -> 148 k.
The cost is that the process keeps its peak heap (a few hundred MiB) instead of returning it.

The command-line tools and the node call it at start, so every method they time runs under the same allocator.
A program that uses :class:`regtr_core.Registrar` directly can call it once itself.
"""
from __future__ import annotations

import ctypes
import platform

#: glibc ``mallopt`` parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
#: (parameter, value): the largest mmap threshold glibc accepts on 64-bit, then keep up to 1 GiB of freed heap
SETTINGS = ((_M_MMAP_THRESHOLD, 32 << 20), (_M_TRIM_THRESHOLD, 1 << 30), (_M_TOP_PAD, 64 << 20))


def reuse_freed_memory() -> bool:
    """Apply :data:`SETTINGS` to this process's glibc malloc (module docstring). Returns whether all were accepted
    (False on other C libraries, where nothing changes). Safe to call more than once."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all(mallopt(parameter, value) == 1 for parameter, value in SETTINGS)
