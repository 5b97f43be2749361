"""regtr-benchmark on the shared demo fragments / ModelNet shapes and on a hand-made 3DMatch layout."""
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from regtr_core.evaluation import metrics as m
from regtr_core.cli import benchmark as bench
from regtr_core.evaluation import protocols


def test_3dmatch_demo_fragments_fpfh(shared_dir: Path, tmp_path: Path):
    out = tmp_path / "out"
    rc = bench.main(["3dmatch", "--root", str(shared_dir / "conformance/data"), "--benchmark", "3DMatch",
                     "--skip-missing", "--method", "fpfh_ransac", "--out", str(out), "--no-progress"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] and summary["pairs_evaluated"] == 2
    assert set(summary["per_scene"]) == {"7-scenes-redkitchen", "sun3d-hotel_umd-maryland_hotel3"}
    est = m.read_gt_log(out / "7-scenes-redkitchen" / "est.log")
    np.testing.assert_array_equal(est.pairs, [[0, 5]])  # header: tgt_idx src_idx
    assert est.num_fragments == 60
    assert "| **mean** |" in (out / "summary.md").read_text()
    assert len((out / "pairs.csv").read_text().splitlines()) == 3


def test_3dmatch_missing_fragments_is_a_clear_error(shared_dir: Path, tmp_path: Path, capsys):
    rc = bench.main(["3dmatch", "--root", str(shared_dir / "conformance/data"), "--benchmark", "3DLoMatch",
                     "--method", "icp", "--out", str(tmp_path), "--no-progress"])
    assert rc == 2
    assert "--skip-missing" in capsys.readouterr().err
    rc = bench.main(["3dmatch", "--root", str(tmp_path / "nope"), "--out", str(tmp_path), "--method", "icp"])
    assert rc == 2


class Oracle:
    """Returns a fixed pose per source-cloud size (the test layout gives every fragment its own size)."""

    name = "oracle"

    def __init__(self, poses: dict[int, np.ndarray]) -> None:
        self.poses = poses

    def register(self, src, tgt, init=None):
        return self.poses[len(src)], 1.0


def _pose(tx: float) -> np.ndarray:
    out = np.eye(4)
    out[0, 3] = tx
    return out


def make_layout(root: Path) -> dict[int, np.ndarray]:
    """One scene with fragments 0..4 (fragment k has 20 + k points); gt.log pairs (0,2) (first: ignored),
    (0,3), (1,4), (2,3) (consecutive: ignored); info pkl lists src = j, tgt = i for all four."""
    import torch

    scene = root / "indoor" / "test" / "scene_a"
    scene.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for k in range(5):
        torch.save(rng.normal(size=(20 + k, 3)), scene / f"cloud_bin_{k}.pth")
    pairs = [(0, 2), (0, 3), (1, 4), (2, 3)]
    gts = [_pose(0.1 * (n + 1)) for n in range(len(pairs))]
    bench_dir = root / "3dmatch_benchmarks" / "3DMatch" / "scene_a"
    bench_dir.mkdir(parents=True)
    m.write_est_log(bench_dir / "gt.log", np.array(pairs), np.stack(gts), 5)
    eye6 = "\n".join(" ".join("1" if r == c else "0" for c in range(6)) for r in range(6))
    (bench_dir / "gt.info").write_text("".join(f"{i} {j} 5\n{eye6}\n" for i, j in pairs))
    info = {"src": [f"test/scene_a/cloud_bin_{j}.pth" for _, j in pairs],
            "tgt": [f"test/scene_a/cloud_bin_{i}.pth" for i, _ in pairs],
            "rot": [g[:3, :3] for g in gts], "trans": [g[:3, 3:4] for g in gts], "overlap": [0.5] * 4}
    (root / "3dmatch_info").mkdir()
    with open(root / "3dmatch_info" / "test_3DMatch_info.pkl", "wb") as f:
        pickle.dump(info, f)
    # estimates per source fragment j: (0,2) wrong but ignored; (0,3) exact; (1,4) 0.3 m off -> fail
    return {22: _pose(5.0), 23: gts[1], 24: gts[2] @ _pose(0.3)}


def test_3dmatch_protocol_on_hand_made_layout(tmp_path: Path):
    estimates = make_layout(tmp_path)
    layout = protocols.locate_3dmatch(tmp_path, "3DMatch")
    out = tmp_path / "out"
    summary = protocols.run_3dmatch(Oracle(estimates), layout, out, "3DMatch", show_progress=False)
    scene = summary["per_scene"]["scene_a"]
    # evaluated GT pairs: (0,3) and (1,4); (2,3)'s estimate is the (0,3) one for size 23 -> wrong pair anyway
    assert scene["pairs"] == 2 and scene["successes"] == 1
    assert summary["registration_recall"] == pytest.approx(0.5)
    assert summary["rte_m"] == pytest.approx(0.0, abs=1e-9)
    assert not summary["partial"]


class Logged(Oracle):
    """An Oracle that logs its name at every call, into a list shared with other methods."""

    def __init__(self, name: str, poses: dict[int, np.ndarray], calls: list[str]) -> None:
        super().__init__(poses)
        self.name, self.calls = name, calls

    def register(self, src, tgt, init=None):
        self.calls.append(self.name)
        return super().register(src, tgt, init)


def test_several_methods_run_interleaved_pair_by_pair(tmp_path: Path):
    """Each pair goes to every method in turn, the first method alternating from pair to pair (so both are timed
    under the same conditions), and each method's results are those it gets alone, in its own folder."""
    estimates = make_layout(tmp_path)
    layout = protocols.locate_3dmatch(tmp_path, "3DMatch")
    calls: list[str] = []
    wrong = {size: _pose(3.0) for size in estimates}
    a, b = Logged("a", estimates, calls), Logged("b", wrong, calls)
    together = protocols.run_3dmatch_interleaved([a, b], layout, [tmp_path / "a", tmp_path / "b"], "3DMatch",
                                             show_progress=False)
    assert calls == ["a", "b", "b", "a", "a", "b", "b", "a"]  # four pairs, the order rotating
    alone = protocols.run_3dmatch(Oracle(estimates), layout, tmp_path / "alone", "3DMatch", show_progress=False)
    assert together[0]["per_scene"] == alone["per_scene"] and together[1]["registration_recall"] == 0.0
    assert [s["method"] for s in together] == ["a", "b"]
    assert (tmp_path / "a" / "pairs.csv").is_file() and (tmp_path / "b" / "scene_a" / "est.log").is_file()


def test_cli_takes_a_comma_separated_method_list_for_3dmatch_only(tmp_path: Path, capsys):
    make_layout(tmp_path)
    common = ["--root", str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress"]
    assert bench.main(["3dmatch", *common, "--method", "icp,gicp", "--voxel-size", "0.5"]) == 0
    for name in ("icp", "gicp"):
        assert (tmp_path / "out" / name / "summary.json").is_file()
    assert bench.main(["3dmatch", *common, "--method", "icp,nope"]) == 2
    assert "unknown method" in capsys.readouterr().err
    assert bench.main(["3dmatch", *common, "--method", "icp,icp"]) == 2
    assert "twice" in capsys.readouterr().err
    assert bench.main(["modelnet", "--data", str(tmp_path), "--out", str(tmp_path / "m"), "--method", "icp,gicp"]) == 2
    assert "one method for modelnet" in capsys.readouterr().err


def test_info_pkl_refuses_code(tmp_path: Path):
    make_layout(tmp_path)

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    with open(tmp_path / "3dmatch_info" / "test_3DMatch_info.pkl", "wb") as f:
        pickle.dump({"src": [Evil()]}, f)
    with pytest.raises(protocols.BenchmarkDataError, match="not allowed"):
        protocols.load_info_pairs(protocols.locate_3dmatch(tmp_path, "3DMatch"))


def test_modelnet_regtr_plumbing(shared_dir: Path, conformance_weights, tmp_path: Path):
    pytest.importorskip("regtr_core.inference.registrar")
    data = shared_dir / "data" / "modelnet_airplane_2048.npz"
    if not data.is_file():
        pytest.skip("shared/data/modelnet_airplane_2048.npz not present")
    out = tmp_path / "mn"
    rc = bench.main(["modelnet", "--data", str(data), "--partial", "0.5", "--categories", "all", "--limit", "2",
                     "--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet",
                     "--out", str(out), "--no-progress"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pairs_evaluated"] == 2
    for key in ("rre_deg_mean", "rte_rmse", "chamfer_mean", "dcp_r_rmse_deg", "recall"):
        assert summary[key] is not None
    assert "ModelNet partial 0.5" in (out / "summary.md").read_text()


def test_modelnet_default_categories_exclude_airplane(shared_dir: Path, tmp_path: Path, capsys):
    data = shared_dir / "data" / "modelnet_airplane_2048.npz"
    if not data.is_file():
        pytest.skip("shared/data/modelnet_airplane_2048.npz not present")
    rc = bench.main(["modelnet", "--data", str(data), "--method", "icp", "--out", str(tmp_path), "--no-progress"])
    assert rc == 2
    assert "--categories all" in capsys.readouterr().err
