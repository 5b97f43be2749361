"""Node parameters: the table, validation, config/registrar.yaml, the launch file, and refusal of
invalid values at start-up (the node process exits with a clear message)."""
import py_compile
import subprocess
from pathlib import Path

import pytest
import yaml

from regtr_ros.live import node_command, ros_env
from regtr_ros.parameters import DEFAULTS, PARAMETERS, SPECS, ParameterValueError, pipeline_config, validate

ROOT = Path(__file__).resolve().parents[1]
ISSUE_PARAMETERS = {"checkpoint", "config", "device", "num_threads", "mode", "sync_slop", "sync_queue_size",
                    "max_points", "voxel_size", "min_confidence", "min_inlier_keypoints", "odom_frame",
                    "base_frame", "publish_tf", "qos_reliability", "marker_min_overlap",
                    "keyframe_min_translation", "keyframe_min_rotation_deg"}


def test_table_covers_the_interface():
    assert ISSUE_PARAMETERS <= set(SPECS)
    assert SPECS["mode"].default == "pair" and SPECS["qos_reliability"].default == "auto"
    assert SPECS["odom_frame"].default == "odom" and SPECS["base_frame"].default == ""
    assert set(SPECS["device"].choices) == {"cpu", "cuda", "auto"}
    pipeline_config(DEFAULTS)  # defaults form a valid pipeline configuration


def test_yaml_lists_every_parameter_with_defaults():
    data = yaml.safe_load((ROOT / "regtr_ros" / "config" / "registrar.yaml").read_text())
    params = data["registrar"]["ros__parameters"]
    assert params == DEFAULTS
    assert all(type(params[p.name]) is type(p.default) for p in PARAMETERS)


def test_yaml_and_node_md_table_are_generated_from_the_table():
    """config/registrar.yaml and the parameter table of docs/NODE.md equal what the parameter table generates
    (regenerate with ``python -m regtr_ros.parameter_files``)."""
    from regtr_ros.parameter_files import NODE_MD, YAML_PATH, markdown_table, node_md_with_table, yaml_text

    assert YAML_PATH.read_text() == yaml_text()
    node_md = NODE_MD.read_text()
    assert node_md_with_table(node_md) == node_md and markdown_table() in node_md
    assert all(f"| `{p.name}` |" in markdown_table() for p in PARAMETERS)


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(ROOT / "regtr_ros" / "launch" / "registrar.launch.py"),
                       cfile=str(tmp_path / "launch.pyc"), doraise=True)


@pytest.mark.parametrize("name,value", [("mode", "bogus"), ("device", "tpu"), ("min_confidence", 1.5),
                                        ("sync_queue_size", 0), ("max_points", -1), ("publish_tf", "yes"),
                                        ("sync_slop", "0.1"), ("nope", 1), ("odometry_fallback", "guess"),
                                        ("max_free_space_violation", 1.5),
                                        ("min_translation_conditioning", -2.0), ("agreed_min_fitness", 1.5),
                                        ("agreed_min_translation_conditioning", -2.0), ("sensor_frames", "no")])
def test_validate_refuses(name, value):
    with pytest.raises(ParameterValueError, match=name):
        validate(name, value)


def test_validate_accepts():
    assert validate("sync_slop", 1) == 1.0 and isinstance(validate("sync_slop", 1), float)
    assert validate("mode", "odometry") == "odometry"
    assert validate("min_confidence", 1.0) == 1.0


@pytest.mark.parametrize("override,needle", [("mode:=bogus", "mode"), ("sync_slop:=-1.0", "sync_slop"),
                                             ("min_confidence:=2.0", "min_confidence"),
                                             ("device:=tpu", "device"), ("sync_queue_size:=abc", "sync_queue_size"),
                                             ("profile:=kinect", "profile")])
def test_node_refuses_invalid_start_values(override, needle):
    pytest.importorskip("rclpy")
    name, _, raw = override.partition(":=")
    cmd = node_command({}) + ["-p", override]
    proc = subprocess.run(cmd, env=ros_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert needle in proc.stderr and "registrar:" in proc.stderr


@pytest.mark.parametrize("value", [[1.0, 2.0], [0.0] * 7, [0, 0, 0, 0, 0, 0, float("nan")], "x,y", None])
def test_base_to_sensor_refuses_bad_poses(value):
    with pytest.raises(ParameterValueError, match="base_to_sensor"):
        validate("base_to_sensor", value)


def test_base_to_sensor_normalises_a_nearly_unit_quaternion():
    pose = validate("base_to_sensor", [1, 2, 3, 0.0, 0.0, 0.0, 1.0004])
    assert pose[:3] == [1.0, 2.0, 3.0] and pose[6] == pytest.approx(1.0)
