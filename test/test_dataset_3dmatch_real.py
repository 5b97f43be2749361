"""Dataset ``3dmatch_real``: pair building, ground-truth overlap, the train / val / test split rules.

Most tests run on a small hand-made layout (test/threedmatch_real_layout.py); the ``shared_dir`` ones check
the real ../shared/data/3dmatch_real files on a few fragments and skip when it is absent.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from regtr_core.evaluation import metrics
from regtr_core.training.datasets import available_datasets, build_dataset
from regtr_core.training.datasets import threedmatch_real as real
from regtr_core.training.datasets.transforms import apply_pose
from threedmatch_real_layout import ROWS, TEST_OFFSET, expected_overlap, make_layout

REPO = Path(__file__).resolve().parents[1]
TRAIN_A, TRAIN_B = real.TRAIN_SCENES[:2]


@pytest.fixture()
def layout(tmp_path: Path) -> Path:
    make_layout(tmp_path / "layout", extra_test=("scene-marked-test-in-manifest",))
    return tmp_path / "layout"


def test_registered():
    assert "3dmatch_real" in available_datasets()


def test_pairs_and_overlap_follow_the_poses(layout: Path):
    ds = build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A])
    expected = {(i, j): expected_overlap(i, j) for i in range(5) for j in range(i + 1, 5)}
    kept = {(i, j): o for _, i, j, o in ds.pairs}
    assert set(kept) == {p for p, o in expected.items() if o > 0.1}
    for pair, overlap in kept.items():
        assert overlap == pytest.approx(expected[pair], abs=1e-9)
    for index in range(len(ds)):
        item = ds[index]
        i, j = (int(v) for v in item["name"].split(":")[1].split("->")[::-1])
        assert item["name"].startswith(TRAIN_A) and item["src_xyz"].dtype == np.float32
        assert item["overlap_ratio"] == pytest.approx(expected[(i, j)], abs=1e-9)
        # pose maps the source (fragment j) onto the target (fragment i): shared grid points coincide,
        # the rest of the overlap is the next grid column (0.025 away)
        dist, _ = cKDTree(item["tgt_xyz"]).query(apply_pose(item["pose"], item["src_xyz"].astype(np.float64)))
        assert np.all(dist[item["src_overlap"]] < 0.0251) and np.count_nonzero(dist < 1e-4) >= ROWS
        assert item["tgt_overlap"].mean() == pytest.approx(expected[(i, j)], abs=1e-9)


def test_min_overlap_max_pairs_and_max_fragments(layout: Path):
    everything = build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A, TRAIN_B], min_overlap=0.0)
    assert len(everything) == 2 * 10 - 2 * 3       # 10 pairs per scene, 3 of them without overlap
    few = build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A, TRAIN_B], min_overlap=0.0, max_pairs=4)
    assert len(few) == 4 and few.pairs[0] == everything.pairs[0] and few.pairs[-1] == everything.pairs[-1]
    small = build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A], max_fragments=3)
    assert {(i, j) for _, i, j, _ in small.pairs} == {(0, 1), (1, 2)}


def test_augmentation_is_the_papers_and_reproducible(layout: Path):
    ds = build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A], augment=True, max_points=50, seed=3)
    a, b = ds[0], ds[0]
    np.testing.assert_allclose(a["src_xyz"], b["src_xyz"])
    assert len(a["src_xyz"]) == len(a["tgt_xyz"]) == 50
    ds.set_epoch(1)
    assert not np.allclose(ds[0]["pose"], a["pose"])
    # with every point kept, the augmented pose still aligns the overlap up to the jitter (sigma 0.005)
    full = build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A], augment={"max_points": None}, seed=3)[0]
    dist, _ = cKDTree(full["tgt_xyz"]).query(apply_pose(full["pose"], full["src_xyz"][full["src_overlap"]]))
    assert np.median(dist) < 0.02 and abs(np.linalg.det(full["pose"][:3, :3]) - 1) < 1e-9


def test_split_rules_never_admit_test_scenes(layout: Path):
    assert real.reporting_scenes(layout) == sorted({*real.TEST_SCENES, "scene-marked-test-in-manifest"})
    train = build_dataset("3dmatch_real", root=layout, split="train", val_scenes=[TRAIN_B])
    val = build_dataset("3dmatch_real", root=layout, split="val", val_scenes=[TRAIN_B])
    assert train.scene_names == [TRAIN_A] and val.scene_names == [TRAIN_B]
    assert build_dataset("3dmatch_real", root=layout, split="train", val_scenes=[]).scene_names == \
        sorted([TRAIN_A, TRAIN_B])
    for bad in (real.TEST_SCENES[0], real.TEST_SCENES[1], "scene-marked-test-in-manifest"):
        with pytest.raises(ValueError, match="reporting only"):
            build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A, bad])
        with pytest.raises(ValueError, match="reporting only"):
            build_dataset("3dmatch_real", root=layout, split="val", val_scenes=[bad])
    with pytest.raises(ValueError, match="split"):
        build_dataset("3dmatch_real", root=layout, split="test")


def test_the_conformance_pair_is_never_a_training_pair(layout: Path, monkeypatch):
    monkeypatch.setattr(real, "CONFORMANCE_PAIRS", ((TRAIN_A, 1, 2),))
    pairs = {(i, j) for _, i, j, _ in build_dataset("3dmatch_real", root=layout, scenes=[TRAIN_A]).pairs}
    assert (1, 2) not in pairs and (0, 1) in pairs


def test_no_test_scene_fragment_reaches_a_training_batch(layout: Path, tmp_path: Path, monkeypatch):
    """The run file's train data, through the real Trainer (dataset, epoch sampler, loader, collate)."""
    from regtr_core.training.settings import load_run_config
    from regtr_core.training.trainer import Trainer

    run = load_run_config(REPO / "configs" / "train_3dmatch_real.yaml")
    run.train_data = {**copy.deepcopy(run.train_data), "root": str(layout), "val_scenes": []}
    run.val_data = None
    run.model.first_feats_dim, run.model.d_embed, run.model.d_feedforward = 16, 32, 32
    run.model.nhead, run.model.num_encoder_layers = 2, 1
    run.train.out_dir, run.train.progress, run.train.num_workers = str(tmp_path / "run"), False, 0
    seen: list = []

    def record(self, batch):
        seen.append((batch.names, float(max(abs(p).max() for p in batch.pyramid.points))))
        return {"total": 1.0, "overlap": 1.0, "correspondence": 1.0, "feature": 1.0, "grad_norm": 1.0, "step_s": 1.0}

    monkeypatch.setattr(Trainer, "_train_step", record)
    trainer = Trainer(run)
    run.train.max_steps = 2 * (len(trainer.train_set) // run.train.batch_size)   # two epochs
    trainer.fit()
    assert len(seen) == run.train.max_steps
    names = [n for batch_names, _ in seen for n in batch_names]
    assert {n.split(":")[0] for n in names} == {TRAIN_A, TRAIN_B}
    assert max(extent for _, extent in seen) < TEST_OFFSET / 10      # test fragments sit at ~5000


# ------------------------------------------------------------------------------ real shared data
@pytest.fixture(scope="module")
def real_root(shared_dir: Path) -> Path:
    root = shared_dir / "data" / "3dmatch_real"
    if not (root / "manifest.json").is_file():
        pytest.skip("shared/data/3dmatch_real not present")
    return root


def test_real_split_defaults(real_root: Path):
    assert real.resolve_scenes(real_root, "train") == sorted(set(real.TRAIN_SCENES) - set(real.VAL_SCENES))
    assert real.resolve_scenes(real_root, "val") == list(real.VAL_SCENES)
    assert real.reporting_scenes(real_root) == sorted(real.TEST_SCENES)
    assert not set(real.scene_splits(real_root)) - set(real.TRAIN_SCENES) - set(real.TEST_SCENES)


def test_real_overlap_and_poses_match_the_benchmark_files(real_root: Path):
    scene_name = "sun3d-home_md-home_md_scan9_2012_sep_30"
    scene = real.SceneFragments.load(real_root, scene_name)
    folder = real_root / "benchmarks" / "3DMatch" / scene_name
    gt = metrics.read_gt_log(folder / "gt.log")
    listed = np.loadtxt(folder / "gt_overlap.log", delimiter=",", ndmin=2)
    few = listed[np.all(listed[:, :2] < 10, axis=1)]                  # pairs among fragments 0..9
    pairs, overlap = real.fragment_overlaps(scene, pairs=few[:, :2].astype(int))
    assert len(pairs) >= 5
    # gt_overlap.log was computed by other code (its radius / sampling differ slightly): close, not equal
    error = np.abs(overlap - few[:, 2])
    assert error.max() < 0.1 and np.median(error) < 0.02
    assert np.mean((overlap > 0.1) == (few[:, 2] > 0.1)) >= 0.9
    for (i, j), pose in zip(gt.pairs[:5], gt.matrices[:5]):
        np.testing.assert_allclose(scene.relative_pose(int(i), int(j)), pose, atol=1e-4)


def test_real_training_items(real_root: Path):
    ds = build_dataset("3dmatch_real", root=real_root, scenes=["sun3d-home_md-home_md_scan9_2012_sep_30"],
                       max_fragments=5, augment=True)
    assert len(ds) >= 3 and all(o > 0.1 for *_, o in ds.pairs)
    item = ds[0]
    assert item["src_xyz"].shape[1] == 3 and len(item["src_xyz"]) <= 30000
    assert 0.05 < item["src_overlap"].mean() <= 1 and 0.05 < item["tgt_overlap"].mean() <= 1
