"""``regtr-register`` CLI on the demo pairs with the synthetic conformance weights, and its error paths."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from regtr_core.cli.register import EXIT_BAD_INPUT, main

REPO = Path(__file__).resolve().parents[1]
ROT_TOL_DEG, TRANS_TOL = 5e-3, 5e-5  # conformance README §5 (end-to-end, canonical)


def rotation_angle_deg(r1: np.ndarray, r2: np.ndarray) -> float:
    frob = np.linalg.norm(np.asarray(r1, np.float64) - np.asarray(r2, np.float64))
    return float(np.degrees(2.0 * np.arcsin(min(1.0, frob / (2.0 * np.sqrt(2.0))))))


@pytest.fixture(scope="module")
def data(shared_dir) -> Path:
    return shared_dir / "conformance" / "data"


def assert_rigid(pose: np.ndarray) -> None:
    assert pose.shape == (4, 4)
    assert np.allclose(pose[3], [0, 0, 0, 1])
    assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-5)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0, abs=1e-5)


def test_modelnet_pair_as_a_program(tmp_path, data, shared_dir, conformance_weights):
    """Run as a separate program (python -m, like the console script); pose == canonical vector."""
    out = tmp_path / "r.json"
    demo = data / "modelnet_demo_data"
    proc = subprocess.run(
        [sys.executable, "-m", "regtr_core.cli.register", str(demo / "modelnet_test_2_0.ply"),
         str(demo / "modelnet_test_2_1.ply"), "--checkpoint", str(conformance_weights("modelnet")),
         "--config", "modelnet", "--json", str(out)],
        capture_output=True, text=True, cwd=REPO, timeout=300, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    printed = np.array([[float(v) for v in line.split()] for line in lines[1:5]])
    assert "timings [ms]" in proc.stdout and "preprocess" in proc.stdout
    report = json.loads(out.read_text())
    pose = np.array(report["pose"])
    assert np.allclose(printed, pose, atol=1e-6)
    expected = np.load(shared_dir / "conformance" / "expected" / "modelnet_pair0_seed1234_canonical.npz")["pose_4x4"]
    assert rotation_angle_deg(pose[:3, :3], expected[:3, :3]) <= ROT_TOL_DEG
    assert np.abs(pose[:3, 3] - expected[:3, 3]).max() <= TRANS_TOL
    assert report["num_keypoints"] == [601, 612] and report["num_points"] == [717, 717]
    assert report["scale"] == 1.0 and report["device"] == "cpu"
    # the node's pair mode: the verdict and the method behind the pose (no ICP polish here, so no geometric rule)
    assert (report["status"], report["reason"], report["pose_source"]) == ("accepted", "", "network")
    assert "from network, accepted:" in lines[0]
    assert {"read_files", "load_model", "preprocess", "total"} <= set(report["timings_ms"])


def test_3dmatch_conformance_pair(tmp_path, data, shared_dir, conformance_weights, capsys):
    frag = data / "indoor" / "test" / "7-scenes-redkitchen"
    out = tmp_path / "r.json"
    rc = main([str(frag / "cloud_bin_0.pth"), str(frag / "cloud_bin_5.pth"),
               "--checkpoint", str(conformance_weights("3dmatch")), "--config", "3dmatch", "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    pose = np.array(json.loads(out.read_text())["pose"])
    expected = np.load(shared_dir / "conformance" / "expected" / "3dmatch_pair0_seed1234_canonical.npz")["pose_4x4"]
    assert rotation_angle_deg(pose[:3, :3], expected[:3, :3]) <= ROT_TOL_DEG
    assert np.abs(pose[:3, 3] - expected[:3, 3]).max() <= TRANS_TOL


@pytest.mark.parametrize("config, src, tgt", [
    ("3dmatch", "indoor/test/sun3d-hotel_umd-maryland_hotel3/cloud_bin_8.pth",
     "indoor/test/sun3d-hotel_umd-maryland_hotel3/cloud_bin_15.pth"),
    ("3dmatch", "indoor/test/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_38.pth",
     "indoor/test/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_41.pth"),
    ("modelnet", "modelnet_demo_data/modelnet_test_630_0.ply", "modelnet_demo_data/modelnet_test_630_1.ply"),
])
def test_other_demo_pairs(tmp_path, data, conformance_weights, config, src, tgt, capsys):
    """The remaining demo pairs register (random weights: only a rigid pose can be checked)."""
    out = tmp_path / "r.json"
    rc = main([str(data / src), str(data / tgt), "--checkpoint", str(conformance_weights(config)),
               "--config", config, "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert_rigid(np.array(json.loads(out.read_text())["pose"]))


def test_voxel_size_at_model_scale_changes_nothing(tmp_path, data, conformance_weights, capsys):
    demo = data / "modelnet_demo_data"
    args = [str(demo / "modelnet_test_2_0.ply"), str(demo / "modelnet_test_2_1.ply"),
            "--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet"]
    assert main(args + ["--json", str(tmp_path / "a.json")]) == 0
    assert main(args + ["--voxel-size", "0.03", "--json", str(tmp_path / "b.json")]) == 0
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert np.allclose(a["pose"], b["pose"], atol=1e-6) and b["scale"] == pytest.approx(1.0)


def test_refine_flag_runs_or_skips_icp(tmp_path, data, conformance_weights):
    demo = data / "modelnet_demo_data"
    args = [str(demo / "modelnet_test_2_0.ply"), str(demo / "modelnet_test_2_1.ply"),
            "--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet"]
    assert main(args + ["--json", str(tmp_path / "auto.json")]) == 0  # official preset: no ICP
    assert main(args + ["--refine", "on", "--json", str(tmp_path / "on.json")]) == 0
    auto, on = (json.loads((tmp_path / n).read_text()) for n in ("auto.json", "on.json"))
    assert auto["pose"] == auto["coarse_pose"] and not auto["refined"] and "refine" not in auto["timings_ms"]
    assert "refine" in on["timings_ms"] and np.allclose(on["coarse_pose"], auto["pose"], atol=1e-6)
    assert_rigid(np.array(on["pose"]))


# --------------------------------------------------------------------------------------------
# error paths: message on stderr, exit code 2, no traceback


def run_error(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT
    assert err.startswith("regtr-register: error:") and "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def pair(data):
    demo = data / "modelnet_demo_data"
    return [str(demo / "modelnet_test_2_0.ply"), str(demo / "modelnet_test_2_1.ply")]


def test_missing_and_bad_point_files(tmp_path, pair, conformance_weights, capsys):
    ck = ["--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet"]
    assert "no such file" in run_error(capsys, [str(tmp_path / "nope.ply"), pair[1]] + ck)
    (tmp_path / "bad.pth").write_bytes(b"\x80\x02 garbage")
    assert "bad.pth" in run_error(capsys, [pair[0], str(tmp_path / "bad.pth")] + ck)
    (tmp_path / "c.txt").write_text("1 2 3\n")
    assert "unsupported" in run_error(capsys, [str(tmp_path / "c.txt"), pair[1]] + ck)
    np.save(tmp_path / "two.npy", np.zeros((3, 3), np.float32))
    run_error(capsys, [str(tmp_path / "two.npy"), pair[1]] + ck)  # too few points to register


def test_checkpoint_and_config_errors(tmp_path, pair, conformance_weights, capsys):
    weights = str(conformance_weights("modelnet"))
    assert "does not exist" in run_error(capsys, pair + ["--checkpoint", str(tmp_path / "none.pth")])
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    run_error(capsys, pair + ["--checkpoint", str(tmp_path / "junk.pth"), "--config", "modelnet"])
    run_error(capsys, pair + ["--checkpoint", weights, "--config", "no_such_preset"])
    run_error(capsys, pair + ["--checkpoint", weights, "--config", "3dmatch"])  # layout mismatch
    run_error(capsys, pair + ["--checkpoint", weights])  # official layout needs a config
    assert "--config" in run_error(capsys, pair + ["--config", "modelnet"])  # no checkpoint given
    run_error(capsys, pair + ["--checkpoint", weights, "--config", "modelnet", "--voxel-size", "-1"])


def test_usage_errors_exit_2(pair):
    with pytest.raises(SystemExit) as info:
        main(pair + ["--device", "tpu"])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main([pair[0]])
    assert info.value.code == 2


def test_bundled_model(pair, capsys):
    """Without --checkpoint the bundled weights are used (or a clear error when not installed)."""
    from regtr_core.inference.profiles import PROFILES

    if all(path.is_file() for path in PROFILES.values()):
        assert main(pair) == 0
        assert "pose (source -> target)" in capsys.readouterr().out
    else:
        assert "bundled weights" in run_error(capsys, pair)


def test_not_sensor_frames_flag(tmp_path, pair, conformance_weights):
    """--not-sensor-frames (clouds in a map or object frame) reaches the registrar and still gives a rigid pose."""
    from regtr_core.cli.register import build_parser

    assert build_parser().parse_args(pair).sensor_frames is True
    assert build_parser().parse_args(pair + ["--not-sensor-frames"]).sensor_frames is False
    args = pair + ["--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet", "--refine", "on",
                   "--not-sensor-frames", "--json", str(tmp_path / "out.json")]
    assert main(args) == 0
    assert_rigid(np.array(json.loads((tmp_path / "out.json").read_text())["pose"]))


def test_initial_guess_file(tmp_path, pair, conformance_weights, capsys):
    """--initial-guess: a 4x4 text file polished next to the network's pose; bad files exit 2."""
    args = pair + ["--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet", "--refine", "on"]
    assert main(args + ["--json", str(tmp_path / "plain.json")]) == 0
    plain = json.loads((tmp_path / "plain.json").read_text())
    guess = tmp_path / "guess.txt"
    guess.write_text("# source -> target\n" + "\n".join(" ".join(f"{v:.9f}" for v in row) for row in plain["pose"]))
    assert main(args + ["--initial-guess", str(guess), "--json", str(tmp_path / "g.json")]) == 0
    guided = json.loads((tmp_path / "g.json").read_text())
    assert guided["pose_source"] in ("network", "initial_guess") and plain["pose_source"] == "network"
    assert_rigid(np.array(guided["pose"]))
    (tmp_path / "short.txt").write_text("1 0 0\n0 1 0\n")
    assert "16 numbers" in run_error(capsys, args + ["--initial-guess", str(tmp_path / "short.txt")])
    (tmp_path / "words.txt").write_text("one two\n")
    assert "numbers" in run_error(capsys, args + ["--initial-guess", str(tmp_path / "words.txt")])
    (tmp_path / "scaled.txt").write_text(" ".join(str(v) for v in (2 * np.eye(4)).ravel()))
    assert "rigid" in run_error(capsys, args + ["--initial-guess", str(tmp_path / "scaled.txt")])
    assert "cannot read" in run_error(capsys, args + ["--initial-guess", str(tmp_path / "missing.txt")])
