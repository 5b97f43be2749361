"""The CPU-dispatch overrides of the reduced-capability CI run (.ci/run) really take effect.

numpy and torch pick SIMD kernels by CPU at import time; ``NPY_DISABLE_CPU_FEATURES="X86_V3,X86_V4"``
(numpy's AVX2 and AVX-512 groups) and ``ATEN_CPU_CAPABILITY=default|avx2|avx512`` force them down, so one
machine exercises the rounding of other CPUs. Without the variables these checks skip."""
import os

import numpy as np
import pytest
import torch
from numpy.lib.introspect import opt_func_info

TORCH_LEVELS = ("DEFAULT", "AVX2", "AVX512")  # ATen's x86 capabilities, lowest first


def _disabled_numpy_features() -> list[str]:
    return [f.strip() for f in os.environ.get("NPY_DISABLE_CPU_FEATURES", "").replace(",", " ").split() if f.strip()]


@pytest.mark.skipif(not _disabled_numpy_features(), reason="NPY_DISABLE_CPU_FEATURES not set")
def test_numpy_runs_without_the_disabled_kernels():
    from numpy._core._multiarray_umath import __cpu_features__

    disabled = _disabled_numpy_features()
    assert not any(__cpu_features__.get(f, False) for f in disabled), {f: __cpu_features__.get(f) for f in disabled}
    for func, signature in (("add", "float64"), ("multiply", "float32"), ("sin", "float32"), ("sqrt", "float64")):
        for loops in opt_func_info(func_name=func, signature=signature)[func].values():
            assert loops["current"] not in disabled, f"numpy.{func} ({signature}) still runs {loops['current']}"
    x = np.linspace(0.0, 1.0, 1001, dtype=np.float32)
    np.testing.assert_allclose(np.sin(x) ** 2 + np.cos(x) ** 2, 1.0, atol=4 * np.finfo(np.float32).eps)


@pytest.mark.skipif("ATEN_CPU_CAPABILITY" not in os.environ, reason="ATEN_CPU_CAPABILITY not set")
def test_torch_runs_at_most_the_requested_capability():
    requested = os.environ["ATEN_CPU_CAPABILITY"].upper()
    assert requested in TORCH_LEVELS, f"ATEN_CPU_CAPABILITY={requested} is not one of {TORCH_LEVELS}"
    active = torch.backends.cpu.get_cpu_capability()
    assert TORCH_LEVELS.index(active) <= TORCH_LEVELS.index(requested), f"torch runs {active}, asked for {requested}"
    x = torch.linspace(0.0, 1.0, 1001)
    torch.testing.assert_close(torch.sin(x) ** 2 + torch.cos(x) ** 2, torch.ones_like(x))
