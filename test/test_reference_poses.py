"""Issue #26's before/after check: the default pipeline's poses on real inputs (3DMatch test-scene pairs, the
pair bags, the KITTI pairs, KITTI-360 odometry with both methods) equal the ones recorded in
``test/data/reference_poses.json`` by ``benchmarks/record_reference_poses.py`` before the redesign: the same
status, pose source and reverse confirmation, and poses within TRANSLATION_TOL metres and ROTATION_TOL_DEG
degrees (forced baseline CPU kernels give the same decisions and differ by < 1e-5 deg)."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TRANSLATION_TOL = 1e-4
ROTATION_TOL_DEG = 1e-3


def rotation_difference_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (degrees) between the rotations of (4, 4) ``a`` and ``b``, from the chord ``|a^T b - I|_F / sqrt 2``
    (exact to first order and, unlike arccos of the trace, resolved below 1e-6 degrees)."""
    chord = np.linalg.norm(a[:3, :3].T @ b[:3, :3] - np.eye(3)) / np.sqrt(2.0)
    return float(np.degrees(2.0 * np.arcsin(min(chord / 2.0, 1.0))))


@pytest.fixture(scope="module")
def recorded_and_now(shared_dir):
    for part in ("data/3dmatch_real", "data/kitti00_sample", "data/kitti360_sweeps"):
        if not (shared_dir / part).is_dir():
            pytest.skip(f"../shared/{part} is not available")
    spec = importlib.util.spec_from_file_location("record_reference_poses",
                                                  REPO / "benchmarks" / "record_reference_poses.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    recorded = json.loads(script.OUT.read_text())
    return recorded, script.reference_poses(shared_dir)


@pytest.mark.parametrize("part", ["pairs", "odometry"])
def test_poses_equal_the_recorded_ones(recorded_and_now, part):
    recorded, now = (r[part] for r in recorded_and_now)
    assert [e["name"] for e in now] == [e["name"] for e in recorded]
    for old, new in zip(recorded, now):
        assert {k: new[k] for k in ("status", "pose_source", "reverse_confirmed")} == {
            k: old[k] for k in ("status", "pose_source", "reverse_confirmed")}, old["name"]
        assert (new["pose"] is None) == (old["pose"] is None), old["name"]
        if old["pose"] is None:
            continue
        a, b = np.asarray(old["pose"]), np.asarray(new["pose"])
        assert np.linalg.norm(a[:3, 3] - b[:3, 3]) <= TRANSLATION_TOL, old["name"]
        assert rotation_difference_deg(a, b) <= ROTATION_TOL_DEG, old["name"]
