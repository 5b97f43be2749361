"""Model profiles (regtr_core.inference.profiles): the auto rule on real RGB-D fragments and LiDAR sweeps, the
bundled models per profile, ``result.profile``, and the override through ``Registrar.default``, the node's
``profile`` parameter and the CLIs' ``--profile``."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from msg_tools.bags import read_messages
from msg_tools.pointcloud2 import read_xyz
from regtr_core import Registrar, RegistrationInputError
from regtr_core.inference.profiles import PROFILE_CHOICES, PROFILES, bundled_weights, check_profile, choose_profile
from regtr_core.inference.registrar import ProfileRegistrar
from regtr_ros import parameters
from regtr_core.inference.subsample import subsample

# (scene, fragment ids): the smallest (0.82 m, 2051 points) and the largest sparse (2.96 m, 3343 points)
# fragment of all 7 scenes, the one densest before and sparsest after the node's subsampling (49k points)
RGBD_PAIRS = [("sun3d-home_md-home_md_scan9_2012_sep_30", 21, 29), ("sun3d-mit_76_studyroom-76-1studyroom2", 26, 49),
              ("sun3d-hotel_umd-maryland_hotel3", 3, 26)]
# quick-shack (Livox in a shed): the densest keyframe (3.6 m, 7.9 points per cell) and the largest one (12.4 m)
QUICK_SHACK_SCANS = (132, 197)


def node_input(xyz: np.ndarray) -> np.ndarray:
    """What the node's pipeline gives the registrar: at most max_points (20 000) random rows."""
    return subsample(xyz, parameters.DEFAULTS["input.max_points"], "random", np.random.default_rng(0))


@pytest.fixture(scope="module")
def rgbd_pairs(shared_dir: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    from regtr_core.training.datasets.scene_fragments import SceneFragments

    root = shared_dir / "data" / "3dmatch_real"
    if not root.is_dir():
        pytest.skip(f"{root} is not available")
    scenes = {name: SceneFragments.load(root, name) for name, _, _ in RGBD_PAIRS}
    return [(scenes[name].fragment(i), scenes[name].fragment(j)) for name, i, j in RGBD_PAIRS]


@pytest.fixture(scope="module")
def lidar_pairs(shared_dir: Path, repo_root: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """Consecutive real sweeps (KITTI 00, KITTI-360, two Livox keyframe pairs) and the synthetic LiDAR
    pairs / sequence of bags/."""
    from msg_tools import real_sweeps

    if not (shared_dir / "data" / "kitti00_sample").is_dir():
        pytest.skip("../shared/data LiDAR sweeps are not available")
    pairs = [tuple(scans) for _, scans, _ in real_sweeps.kitti00_pairs(shared_dir)]
    pairs.append(tuple(real_sweeps.kitti360_sweeps(shared_dir, 2)))
    keyframes, _, _ = real_sweeps.lidar_keyframes(shared_dir, "2020-09-16-quick-shack_bag")
    pairs += [(keyframes[k + 1], keyframes[k]) for k in QUICK_SHACK_SCANS]
    clouds = [read_xyz(m, skip_nans=True) for _, _, m in
              read_messages(repo_root / "bags" / "synthetic_pairs", ["/source/points", "/target/points"])]
    pairs += [(clouds[k], clouds[k + 1]) for k in (6, 8, 10)]  # pairs 3-5: outdoor LiDAR
    sequence = [read_xyz(m, skip_nans=True) for _, _, m in read_messages(repo_root / "bags" / "synthetic_sequence",
                                                                            ["/points"])]
    return pairs + [(sequence[1], sequence[0])]


def test_rgbd_fragments_pick_rgbd(rgbd_pairs):
    for src, tgt in rgbd_pairs:
        assert choose_profile(src, tgt) == "rgbd"
        assert choose_profile(node_input(src), node_input(tgt)) == "rgbd"


def test_lidar_sweeps_pick_lidar(lidar_pairs):
    for src, tgt in lidar_pairs:
        assert choose_profile(src, tgt) == "lidar"
        assert choose_profile(node_input(src), node_input(tgt)) == "lidar"


def test_one_lidar_cloud_makes_the_pair_lidar(rgbd_pairs, lidar_pairs):
    rgbd, lidar = rgbd_pairs[0][0], lidar_pairs[0][0]
    assert choose_profile(rgbd, lidar) == choose_profile(lidar, rgbd) == "lidar"


def test_the_rule_ignores_non_finite_rows(rgbd_pairs):
    src, tgt = rgbd_pairs[0]
    holes = np.full((len(src) // 2, 3), np.nan, dtype=np.float32)
    holes[::2, 0] = np.inf
    organised = np.concatenate([holes, src, holes])  # a depth image's invalid pixels
    assert choose_profile(organised, tgt) == "rgbd"
    with pytest.raises(RegistrationInputError, match="no finite point"):
        choose_profile(holes, tgt)
    with pytest.raises(RegistrationInputError, match=r"\(N, 3\)"):
        choose_profile(src[:, :2], tgt)


def test_unknown_profiles_are_refused_with_the_choices():
    with pytest.raises(ValueError, match="auto, lidar, rgbd"):
        Registrar.default(profile="kinect")
    with pytest.raises(ValueError, match="kinect"):
        check_profile("kinect")
    with pytest.raises(ValueError, match="lidar, rgbd"):
        bundled_weights("auto")
    assert PROFILE_CHOICES == ("auto", "lidar", "rgbd")


def test_both_bundled_weights_are_installed_as_package_data(repo_root):
    import re

    assert all(path.is_file() and path.parent == repo_root / "regtr_core" / "weights" for path in PROFILES.values())
    assert re.search(r'"regtr_core": \[[^]]*"weights/\*\.pth"', (repo_root / "setup.py").read_text())


def test_explicit_profiles_load_their_bundled_model(rgbd_pairs):
    lidar, rgbd = Registrar.default(profile="lidar"), Registrar.default(profile="rgbd")
    assert (lidar.profile, rgbd.profile) == ("lidar", "rgbd")
    assert rgbd.metadata["profile"] == "rgbd" and lidar.metadata["profile"] == "lidar"
    src, tgt = rgbd_pairs[0]
    assert lidar.register(src, tgt).profile == "lidar"  # an override wins over the rule


def test_auto_picks_per_pair_and_loads_each_model_once(rgbd_pairs, lidar_pairs):
    auto = Registrar.default()
    assert isinstance(auto, ProfileRegistrar) and auto.last_profile is None
    first = auto.register(*rgbd_pairs[0])
    assert first.profile == auto.last_profile == "rgbd" and first.pose.shape == (4, 4)
    assert auto.registrar("rgbd") is auto.registrar("rgbd") and auto.config.first_subsampling_dl > 0
    src, tgt = lidar_pairs[3]  # quick-shack, the densest Livox keyframes
    assert auto.register(src, tgt, refine=False).profile == "lidar"
    with pytest.raises(RegistrationInputError, match="src_xyz"):
        auto.register(np.zeros((0, 3)), tgt)


def test_other_checkpoints_report_their_own_profile(conformance_weights):
    reg = Registrar.from_checkpoint(conformance_weights("modelnet"), config="modelnet")
    assert reg.profile == "custom"


@pytest.mark.parametrize("profile,mode,expected", [("auto", "pair", "auto"), ("auto", "odometry", "lidar"),
                                                   ("rgbd", "odometry", "rgbd"), ("lidar", "pair", "lidar")])
def test_node_parameter_profile(profile, mode, expected):
    values = dict(parameters.DEFAULTS, profile=parameters.validate("profile", profile), mode=mode)
    assert parameters.registrar_profile(values) == expected
    registrar, weights = parameters.load_registrar(values)
    assert registrar.profile == expected and f"bundled profile {expected}" in weights
    assert isinstance(registrar, ProfileRegistrar) == (expected == "auto")


def test_node_parameter_checkpoint_overrides_the_profile(conformance_weights):
    path = str(conformance_weights("modelnet"))
    values = dict(parameters.DEFAULTS, checkpoint=path, config="modelnet", profile="rgbd")
    registrar, weights = parameters.load_registrar(values)
    assert registrar.profile == "custom" and weights == path
    with pytest.raises(parameters.ParameterValueError, match="profile"):
        parameters.validate("profile", "kinect")


def test_cli_profile_flags(tmp_path):
    from regtr_core.cli import benchmark, register
    from regtr_ros.cli import compare, evaluate, replay
    from regtr_ros.evaluation import options

    assert register.build_parser().parse_args(["a.ply", "b.ply"]).profile == "auto"
    assert register.build_parser().parse_args(["a.ply", "b.ply", "--profile", "rgbd"]).profile == "rgbd"
    bench = benchmark.build_parser().parse_args(["3dmatch", "--root", "r", "--out", "o", "--profile", "lidar"])
    assert bench.profile == "lidar"
    assert benchmark.build_method("regtr", profile="rgbd").registrar.profile == "rgbd"
    args = replay.build_parser().parse_args(["bag", "--out", "o", "--profile", "rgbd"])
    assert replay.node_values(args)["profile"] == "rgbd"
    for parser in (evaluate.build_parser(), compare.build_parser()):
        args = parser.parse_args(["bag", "--out", "o", "--profile", "lidar"])
        assert options.node_values(args)["profile"] == "lidar"
        args = parser.parse_args(["bag", "--out", "o", "--profile", "lidar", "-p", "profile=rgbd"])
        assert options.node_values(args)["profile"] == "rgbd"  # -p comes last, as for every parameter
    with pytest.raises(SystemExit):
        register.build_parser().parse_args(["a.ply", "b.ply", "--profile", "kinect"])


def test_register_cli_reports_the_profile(rgbd_pairs, tmp_path, capsys):
    import json

    from regtr_core.cli import register

    src, tgt = rgbd_pairs[0]
    np.save(tmp_path / "src.npy", src)
    np.save(tmp_path / "tgt.npy", tgt)
    files = [str(tmp_path / "src.npy"), str(tmp_path / "tgt.npy")]
    assert register.main(files + ["--json", str(tmp_path / "auto.json")]) == 0
    assert "profile rgbd" in capsys.readouterr().out
    assert register.main(files + ["--profile", "lidar", "--refine", "off", "--json", str(tmp_path / "l.json")]) == 0
    assert json.loads((tmp_path / "auto.json").read_text())["profile"] == "rgbd"
    assert json.loads((tmp_path / "l.json").read_text())["profile"] == "lidar"


def test_demo_names_the_profile_weights(shared_dir):
    from regtr_ros.cli.demo import choose_weights

    assert choose_weights("", "", shared_dir, "rgbd") == ("", "", f"weights: bundled, profile rgbd ({PROFILES['rgbd']})")
    assert "lidar.pth" in choose_weights("", "", shared_dir)[2] and "rgbd.pth" in choose_weights("", "", shared_dir)[2]
