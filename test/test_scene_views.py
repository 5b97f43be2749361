"""Virtual views cut from a real scene's reconstruction (dataset ``3dmatch_views``) and caches used together."""
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial import cKDTree

from regtr_core.training.datasets import build_dataset
from regtr_core.training.datasets.cache import _cache_specs, main as build_caches
from regtr_core.training.settings import load_run_config
from regtr_core.training.datasets.scene_views import cut_view, reconstruction
from regtr_core.training.datasets.transforms import apply_pose

SCENE = "sun3d-hotel_umd-maryland_hotel1"
REPO = Path(__file__).resolve().parents[1]


def _views(shared_dir, **kwargs):
    return build_dataset("3dmatch_views", root=str(shared_dir / "data" / "3dmatch_real"), scenes=[SCENE], **kwargs)


def test_a_fragments_own_camera_sees_that_fragment(real_scene):
    scene = real_scene(SCENE)
    world = reconstruction(scene, 0.025)
    for row in (3, 20, 40):
        fragment = scene.fragment(int(scene.fragment_ids[row]))
        view = cut_view(world, scene.poses[row])
        near_fragment = cKDTree(fragment).query(view)[0] < 0.05
        covered = cKDTree(view).query(fragment)[0] < 0.05
        assert near_fragment.mean() > 0.85 and covered.mean() > 0.5
        assert view[:, 2].min() > 0.4 and np.linalg.norm(view, axis=1).max() < 4.0
        assert np.abs(view[:, 0] / view[:, 2]).max() < np.tan(np.radians(30.0))


def test_the_nearest_surface_hides_what_lies_behind_it():
    grid = np.stack(np.meshgrid(np.linspace(-1.5, 1.5, 121), np.linspace(-1.0, 1.0, 81)), -1).reshape(-1, 2)
    back = np.column_stack([grid, np.full(len(grid), 3.0)])
    front = np.column_stack([grid[grid[:, 0] < 0] * 2 / 3, np.full(np.count_nonzero(grid[:, 0] < 0), 2.0)])
    view = cut_view(np.concatenate([back, front]).astype(np.float32), np.eye(4), pixels=(40, 30))
    kept_back = view[view[:, 2] > 2.5]
    assert len(view[view[:, 2] < 2.5]) == len(front)
    # the front wall covers the left half of the image: behind it (u < -0.05) the back wall is hidden
    assert (kept_back[:, 0] / kept_back[:, 2] < -0.05).sum() == 0 and len(kept_back) > 0.3 * len(back) / 2


def test_view_pairs_are_reproducible_and_labelled_by_their_pose(shared_dir):
    first, again = _views(shared_dir, n_pairs=4, seed=3), _views(shared_dir, n_pairs=4, seed=3)
    for i in range(len(first)):
        a, b = first[i], again[i]
        np.testing.assert_allclose(a["src_xyz"], b["src_xyz"])
        np.testing.assert_allclose(a["pose"], b["pose"])
        assert min(a["src_overlap"].mean(), a["tgt_overlap"].mean()) >= 0.1
        d, _ = cKDTree(a["tgt_xyz"]).query(apply_pose(a["pose"], a["src_xyz"].astype(np.float64))[a["src_overlap"]])
        assert d.max() <= 0.0375
    assert not np.allclose(first[0]["pose"], first[1]["pose"])


def test_test_scenes_and_bad_settings_are_refused(shared_dir):
    with pytest.raises(ValueError, match="test scenes"):
        build_dataset("3dmatch_views", root=str(shared_dir / "data" / "3dmatch_real"),
                      scenes=["sun3d-hotel_umd-maryland_hotel3"])
    with pytest.raises(ValueError, match="positive"):
        _views(shared_dir, n_pairs=0)


def test_a_run_file_builds_and_trains_from_two_caches_as_one(shared_dir, tmp_path):
    root = str(shared_dir / "data" / "3dmatch_real")
    build = {"n_pairs": 2, "voxel": 0.07, "overlap_radius": 0.1}
    paths = [str(tmp_path / "real.npz"), str(tmp_path / "views.npz")]
    section = {"name": "cached_pairs", "path": paths,
               "source": [{"name": "3dmatch_real", "root": root, "split": "val", "max_fragments": 8},
                          {"name": "3dmatch_views", "root": root, "split": "val", "n_pairs": 4}],
               "build": [build, build]}
    run = tmp_path / "run.yaml"
    run.write_text(yaml.safe_dump({"data": {"train": section}}))
    assert build_caches([str(run)]) == 0
    both = build_dataset("cached_pairs", path=paths)
    parts = [build_dataset("cached_pairs", path=p) for p in paths]
    assert len(both) == 4
    for i, (part, j) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        expected = parts[part][j]
        for key in ("src_xyz", "tgt_xyz", "pose"):
            np.testing.assert_allclose(both[i][key], expected[key])
        assert both[i]["name"] == expected["name"]
    section["build"] = [build]
    run.write_text(yaml.safe_dump({"data": {"train": section}}))
    with pytest.raises(ValueError, match="one source and one build per path"):
        build_caches([str(run), "--force"])


def test_the_committed_continued_recipe_names_its_three_caches():
    path = REPO / "configs" / "train_rgbd_continued.yaml"
    load_run_config(path)
    specs = _cache_specs(yaml.safe_load(path.read_text()))
    assert [(s["path"], s["source"]["name"], s["source"].get("split")) for s in specs] == [
        ("runs/rgbd/cache_train.npz", "3dmatch_real", "train"),
        ("runs/rgbd_continued/cache_views.npz", "3dmatch_views", "train"),
        ("runs/rgbd/cache_val.npz", "3dmatch_real", "val")]
