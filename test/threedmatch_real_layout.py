"""A small hand-made ``3dmatch_real`` layout (see regtr_core/training/datasets/threedmatch_real.py) for tests.

Each scene holds F fragments cut from one planar grid of spacing ``SPACING`` in the scene frame: fragment
k covers the grid columns ``x = SPACING * c`` for c in ``[STEP * k, STEP * k + WIDTH + k)`` (so every
fragment has its own point count) and all ``ROWS`` rows, and is stored in its own frame (a random rigid
pose). The overlap of (i, j), i < j, at radius 0.0375 is then exactly the fraction of i's columns at
``c >= STEP * j - 1`` (neighbours one column apart are 0.025 away, two columns 0.05).
Points of the test scenes are shifted by ``TEST_OFFSET`` in their own frames, so any of them in a batch is
obvious.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from regtr_core.evaluation import metrics
from regtr_core.training.datasets.threedmatch_real import TEST_SCENES, TRAIN_SCENES

SPACING, ROWS, STEP, WIDTH = 0.025, 6, 8, 16
TEST_OFFSET = 5000.0


def fragment_columns(k: int) -> np.ndarray:
    """Grid columns of fragment k."""
    return np.arange(STEP * k, STEP * k + WIDTH + k)


def expected_overlap(i: int, j: int) -> float:
    """Exact overlap of (i, j) at radius 0.0375 (fraction of i's points)."""
    cols_i, cols_j = fragment_columns(i), fragment_columns(j)
    return float(np.mean((cols_i >= cols_j[0] - 1) & (cols_i <= cols_j[-1] + 1)))


def _scene(rng: np.random.Generator, fragments: int, offset: float) -> dict[str, np.ndarray]:
    poses, clouds = [], []
    for k in range(fragments):
        cols, rows = np.meshgrid(fragment_columns(k), np.arange(ROWS), indexing="ij")
        world = np.stack([cols.ravel() * SPACING, rows.ravel() * SPACING, np.zeros(cols.size)], axis=1)
        pose = np.eye(4)
        pose[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        pose[:3, 3] = rng.normal(size=3)
        local = (world - pose[:3, 3]) @ pose[:3, :3]
        clouds.append((local + offset).astype(np.float32))
        pose[:3, 3] -= pose[:3, :3] @ np.full(3, offset)   # the stored points carry the offset
        poses.append(pose)
    return {"points": np.concatenate(clouds), "offsets": np.cumsum([0] + [len(c) for c in clouds]).astype(np.int64),
            "fragment_ids": np.arange(fragments, dtype=np.int64), "poses": np.stack(poses)}


def write_benchmark(root: Path, benchmark: str, scene: str, pairs: Sequence[tuple[int, int]],
                    poses: np.ndarray) -> None:
    """gt.log (pose j -> i from ``poses`` (F, 4, 4) fragment -> world), identity gt.info, gt_overlap.log."""
    folder = root / "benchmarks" / benchmark / scene
    folder.mkdir(parents=True, exist_ok=True)
    rel = np.stack([metrics.invert_poses(poses[i]) @ poses[j] for i, j in pairs])
    metrics.write_est_log(folder / "gt.log", np.array(pairs), rel, len(poses))
    eye6 = "\n".join(" ".join("1" if r == c else "0" for c in range(6)) for r in range(6))
    (folder / "gt.info").write_text("".join(f"{i} {j} {len(poses)}\n{eye6}\n" for i, j in pairs))
    (folder / "gt_overlap.log").write_text("".join(f"{i},{j},{expected_overlap(i, j):.4f}\n" for i, j in pairs))


def make_layout(root: Path, fragments: int = 5, train_scenes: Sequence[str] = TRAIN_SCENES[:2],
                extra_test: Sequence[str] = ()) -> dict[str, dict[str, np.ndarray]]:
    """Write scenes (``train_scenes``, the two TEST_SCENES, manifest-only test scenes ``extra_test``),
    a manifest and 3DMatch pair lists (every pair (i, j), i < j, with overlap > 0.1; the first is (0, 1))."""
    rng = np.random.default_rng(7)
    root.mkdir(parents=True, exist_ok=True)
    splits = {**{s: "train" for s in train_scenes}, **{s: "test" for s in (*TEST_SCENES, *extra_test)}}
    scenes = {}
    for name, split in splits.items():
        scenes[name] = _scene(rng, fragments, TEST_OFFSET if split == "test" else 0.0)
        np.savez(root / f"{name}.npz", **scenes[name])
        pairs = [(i, j) for i in range(fragments) for j in range(i + 1, fragments) if expected_overlap(i, j) > 0.1]
        write_benchmark(root, "3DMatch", name, pairs, scenes[name]["poses"])
    (root / "manifest.json").write_text(json.dumps({"scenes": {s: {"split": v} for s, v in splits.items()}}))
    return scenes
