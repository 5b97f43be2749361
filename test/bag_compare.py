"""Compare a regenerated bag with a committed one by decoded content, never by raw bytes.

The bytes of a bag whose payload comes from floating-point math depend on the CPU: numpy, scipy, torch,
OpenBLAS and open3d's ray caster pick SIMD kernels at run time (SSE / AVX2 / AVX-512), and those kernels
round differently in the last bits. What must hold on every CPU, and is compared here:

* exactly: ``metadata.yaml`` (parsed), topics in record order, message types, record stamps, every
  non-float field (header stamps, frame ids, PointCloud2 height / width / fields / point_step / row_step /
  is_dense / is_bigendian, i.e. the field layout, and so the point count), integer point fields;
* within :data:`FLOAT64_TOL`: float64 fields (poses: quaternion components, translations in metres);
* within :data:`FLOAT32_ULPS` float32 ulps of the cloud's extent: float32 point fields (x, y, z).

Tolerances, and why float arithmetic justifies them:

* float64 — the poses are a handful of float64 operations (a 4x4 inverse in LAPACK, nearest-rotation SVD,
  quaternion extraction, the trajectory's sin / cos); kernels differ by a few ulp (~1e-16 relative, e.g.
  ``-0.12043589320015642`` vs ``-0.12043589320015637``). 1e-12 (absolute, and relative to the value) leaves
  four orders of magnitude for error growth and is still nine orders below a micrometre / microradian.
* float32 — synthetic points are ray-cast in float32 (open3d / Embree) along float32 directions, moved by
  float64 sensor poses and stored as float32. The rounding error of a coordinate is therefore relative to
  the point's range, not to the coordinate: a coordinate near 0 of a point 1 m away may move by a few
  float32 ulps of 1 m. Observed between AVX-512 and AVX2 / SSE kernels: up to 1.6 ulps of the extent;
  16 ulps of the cloud's extent (max |coordinate|; 9.5 um for a 5 m room, 0.2 mm for a 100 m street)
  keeps a wide margin yet stays far below the millimetre-level sensor noise of the fixtures.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from msg_tools.bags import read_messages
from msg_tools.pointcloud2 import read_points

FLOAT64_TOL = 1e-12
FLOAT32_ULPS = 16
FLOAT32_EPS = float(np.finfo(np.float32).eps)
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"


def flatten(msg: Any, prefix: str = "") -> dict[str, Any]:
    """Leaves of a rosbags message keyed by dotted path (list items as ``name[i]``); the ``data`` of a
    PointCloud2 becomes its decoded structured point array."""
    out: dict[str, Any] = {}
    if dataclasses.is_dataclass(msg):
        for field in dataclasses.fields(msg):
            value = getattr(msg, field.name)
            path = f"{prefix}{field.name}"
            if field.name == "data" and getattr(msg, "__msgtype__", None) == POINTCLOUD2:
                out[path] = np.array(read_points(msg))
            else:
                out.update(flatten(value, path + "."))
    elif isinstance(msg, (list, tuple)):
        out[prefix + "len"] = len(msg)
        for k, item in enumerate(msg):
            out.update(flatten(item, f"{prefix[:-1]}[{k}]."))
    else:
        out[prefix[:-1]] = msg
    return out


def bag_content(path: Path) -> tuple[dict, list[tuple[str, int, str, dict]]]:
    """(parsed metadata.yaml, [(topic, record stamp ns, msgtype, flattened message)] in record order)."""
    metadata = yaml.safe_load((Path(path) / "metadata.yaml").read_text())
    records = [(topic, stamp, msg.__msgtype__, flatten(msg)) for topic, stamp, msg in read_messages(path)]
    return metadata, records


def assert_float64_close(actual: Any, expected: Any, where: str) -> None:
    np.testing.assert_allclose(np.asarray(actual, dtype=np.float64), np.asarray(expected, dtype=np.float64),
                               rtol=FLOAT64_TOL, atol=FLOAT64_TOL, err_msg=where)


def assert_points_close(actual: np.ndarray, expected: np.ndarray, where: str) -> None:
    """float32 point coordinates (any shape, e.g. (N, 3)): same shape, within FLOAT32_ULPS of the extent."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, f"{where}: shape {actual.shape} != {expected.shape}"
    finite = expected[np.isfinite(expected)]
    extent = float(np.abs(finite).max()) if finite.size else 0.0
    np.testing.assert_allclose(actual, expected, rtol=0, atol=FLOAT32_ULPS * FLOAT32_EPS * max(extent, 1e-30),
                               err_msg=where)


def _assert_cloud_close(actual: np.ndarray, expected: np.ndarray, where: str) -> None:
    assert actual.dtype == expected.dtype, f"{where}: point layout {actual.dtype} != {expected.dtype}"
    assert actual.shape == expected.shape, f"{where}: {actual.shape} points != {expected.shape}"
    names = expected.dtype.names
    float32 = [n for n in names if expected.dtype[n] == np.float32]
    for name in names:
        if name in float32:
            continue
        if expected.dtype[name].kind == "f":
            assert_float64_close(actual[name], expected[name], f"{where}.{name}")
        else:
            np.testing.assert_array_equal(actual[name], expected[name], err_msg=f"{where}.{name}")
    if float32:  # one extent for the cloud's float32 fields (x, y, z)
        assert_points_close(np.stack([actual[n] for n in float32], axis=-1),
                            np.stack([expected[n] for n in float32], axis=-1), f"{where} {float32}")


def assert_value_close(actual: Any, expected: Any, where: str) -> None:
    """One flattened leaf: structured point arrays, float arrays / scalars within tolerance, the rest exactly."""
    if isinstance(expected, np.ndarray) and expected.dtype.names:
        assert isinstance(actual, np.ndarray), f"{where}: {type(actual).__name__} is not a point array"
        _assert_cloud_close(actual, expected, where)
    elif isinstance(expected, np.ndarray) and expected.dtype.kind == "f":
        assert isinstance(actual, np.ndarray) and actual.dtype == expected.dtype, \
            f"{where}: {getattr(actual, 'dtype', type(actual))} != {expected.dtype}"
        if expected.dtype == np.float32:
            assert_points_close(actual, expected, where)
        else:
            assert actual.shape == expected.shape, f"{where}: shape {actual.shape} != {expected.shape}"
            assert_float64_close(actual, expected, where)
    elif isinstance(expected, np.ndarray):
        assert isinstance(actual, np.ndarray) and actual.dtype == expected.dtype, f"{where}: dtype differs"
        np.testing.assert_array_equal(actual, expected, err_msg=where)
    elif isinstance(expected, float):
        assert isinstance(actual, float), f"{where}: {actual!r} is not a float"
        assert_float64_close(actual, expected, where)
    else:
        assert type(actual) is type(expected) and actual == expected, f"{where}: {actual!r} != {expected!r}"


def assert_records_match(actual: list, expected: list, where: str = "") -> None:
    """Records of :func:`bag_content`: topics, stamps, types and fields exactly, float payloads within tolerance."""
    assert [r[:3] for r in actual] == [r[:3] for r in expected], f"{where}: topics / stamps / types differ"
    for k, ((topic, stamp, _, got), (_, _, _, want)) in enumerate(zip(actual, expected)):
        assert sorted(got) == sorted(want), f"{where} message {k} on {topic}: fields differ"
        for key, value in want.items():
            assert_value_close(got[key], value, f"{where} message {k} on {topic} at {stamp}: {key}")


def assert_bags_match(actual: Path, expected: Path) -> None:
    """``actual`` (regenerated) has the content of ``expected`` (committed), up to float rounding."""
    assert sorted(f.name for f in Path(actual).iterdir()) == sorted(f.name for f in Path(expected).iterdir())
    got_meta, got = bag_content(actual)
    want_meta, want = bag_content(expected)
    assert got_meta == want_meta, f"{actual.name}: metadata.yaml differs"
    assert_records_match(got, want, Path(expected).name)
