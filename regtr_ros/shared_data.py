"""Where the repository and the shared data folder are (``REGTR_SHARED``, default ``../shared``) and the untrained
conformance weights made from it (cached), for the demo, the tests' helpers and the benchmarks."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("REGTR_SHARED", REPO.parent / "shared"))
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "regtr_ros"


def conformance_weights(shared: Path, config: str = "3dmatch", seed: int = 1234) -> Path:
    """Generate (once, cached) the untrained conformance weights of ``config``."""
    out = CACHE / f"conformance_{config}_{seed}.pth"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, str(shared / "conformance" / "make_weights.py"),
                        str(shared / "spec" / f"state_dict_{config}.tsv"), str(seed), str(out)],
                       check=True, capture_output=True)
    return out
