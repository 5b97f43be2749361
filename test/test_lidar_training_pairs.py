"""The real-LiDAR training pairs (regtr_core.training.datasets.lidar_keyframes): the held-out Ouster sequence never
enters, items are the ICP-verified labels (refused labels are None and the cache skips them), and the source's yaw
is composed into the label."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from regtr_core.evaluation import metrics
from regtr_core.evaluation.lidar_pairs import check_label
from regtr_core.training.datasets import build_dataset
from regtr_core.training.datasets.cache import CachedPairs, build_cache
from regtr_core.training.datasets.lidar_keyframes import TEST_SEQUENCES, VAL_SEQUENCES, resolve_sequences


@pytest.fixture(scope="module")
def keyframes(shared_dir: Path) -> Path:
    root = shared_dir / "data" / "lidar_keyframes"
    if not root.is_dir():
        pytest.skip("lidar_keyframes is not in ../shared")
    return root


def test_splits_hold_the_ouster_sequence_out(keyframes: Path) -> None:
    train = resolve_sequences(keyframes, "train", VAL_SEQUENCES)
    val = resolve_sequences(keyframes, "val", VAL_SEQUENCES)
    assert val == list(VAL_SEQUENCES)
    assert not set(train) & set(val) and not set(train + val) & set(TEST_SEQUENCES)
    assert len(train) == 3
    with pytest.raises(ValueError, match="held out"):
        resolve_sequences(keyframes, "train", VAL_SEQUENCES, sequences=list(TEST_SEQUENCES))
    with pytest.raises(ValueError, match="no sequence"):
        resolve_sequences(keyframes, "train", VAL_SEQUENCES, sequences=["not_a_sequence"])
    with pytest.raises(ValueError, match="split"):
        resolve_sequences(keyframes, "test", VAL_SEQUENCES)


def test_items_are_verified_yawed_labels_and_refusals_are_none(keyframes: Path) -> None:
    ds = build_dataset("lidar_keyframes", root=keyframes, sequences=["HKU_2_bag"], min_distance=2.0,
                       max_distance=20.0, pairs_per_sequence=12, random_yaw=True, seed=3)
    assert len(ds) == 12
    items = [ds[i] for i in range(len(ds))]
    kept = [item for item in items if item is not None]
    assert kept and len(kept) < len(items)  # some labels of 2-20 m pairs fail the ICP check, some pass
    seq = ds.sequences[0]
    for item in kept:
        tgt, src = (int(v) for v in item["name"].split("/")[1].split("-"))
        assert 2.0 <= item["distance_m"] <= 20.0
        # the label maps the turned source onto the target: ICP from it barely moves (same check as the data)
        verdict = check_label(item["src_xyz"], item["tgt_xyz"], item["pose"])
        assert verdict.verified and verdict.correction_m < 0.05
        # the source really was turned: its points are not the raw scan's
        assert item["src_xyz"].shape == seq.scans[src].shape
        assert not np.allclose(item["src_xyz"], seq.scans[src], atol=0.5)
        raw_label = metrics.invert_poses(seq.poses[tgt]) @ seq.poses[src]
        assert metrics.relative_translation_error(item["pose"], raw_label) < 0.2  # yaw about the sensor origin


def test_cache_skips_refused_labels(keyframes: Path, tmp_path: Path) -> None:
    source = {"name": "lidar_keyframes", "root": str(keyframes), "sequences": ["HKU_2_bag"], "min_distance": 2.0,
              "max_distance": 20.0, "pairs_per_sequence": 12, "random_yaw": False, "seed": 3}
    path = build_cache(source, tmp_path / "pairs.npz", 2, scaling={"coarse_voxel": 0.2, "target_coarse_points": 256},
                       voxel=0.07, overlap_radius=0.1, min_overlap_points=5, progress=False)
    pairs = CachedPairs(path)
    assert len(pairs) == 2
    for i in range(2):
        sample = pairs[i]
        assert sample["src_overlap"].sum() >= 5 and sample["tgt_overlap"].sum() >= 5
        assert np.isfinite(sample["pose"]).all()
