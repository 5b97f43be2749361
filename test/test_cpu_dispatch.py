"""The CPU-dispatch overrides of the reduced-capability CI run (.ci/run) really take effect.

numpy, OpenBLAS (numpy.linalg, scipy) and torch pick SIMD kernels by CPU at load time;
``NPY_DISABLE_CPU_FEATURES="X86_V3,X86_V4"`` (numpy's AVX2 and AVX-512 groups),
``OPENBLAS_CORETYPE=Nehalem`` (SSE4.2 kernels) and ``ATEN_CPU_CAPABILITY=default|avx2|avx512`` force them
down, so one machine exercises the rounding of other CPUs. Without the variables these checks skip."""
import ctypes
import os
from pathlib import Path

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


@pytest.mark.skipif("OPENBLAS_CORETYPE" not in os.environ, reason="OPENBLAS_CORETYPE not set")
def test_numpy_openblas_runs_the_requested_core():
    libs = sorted((Path(np.__file__).parent.parent / "numpy.libs").glob("libscipy_openblas*.so*"))
    if not libs:
        pytest.skip("numpy does not bundle OpenBLAS (scipy-openblas)")
    lib = ctypes.CDLL(str(libs[0]))
    corename = next((getattr(lib, name) for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename")
                     if hasattr(lib, name)), None)
    assert corename is not None, f"{libs[0].name} exports no scipy_openblas_get_corename"
    corename.restype = ctypes.c_char_p
    assert corename().decode().lower() == os.environ["OPENBLAS_CORETYPE"].lower()
    a = np.random.default_rng(0).standard_normal((20, 20)) + 20 * np.eye(20)
    np.testing.assert_allclose(np.linalg.inv(a) @ a, np.eye(20), atol=1e-12)
