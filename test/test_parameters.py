"""Node parameters: the table, validation, config/registrar.yaml, the launch file, and refusal of
invalid values at start-up (the node process exits with a clear message)."""
import py_compile
import subprocess
from pathlib import Path

import pytest
import yaml

from regtr_ros.live import node_command, ros_env
from regtr_ros.parameters import (ACCEPTANCE_OFF, DEFAULTS, DEPRECATED, PARAMETERS, SPECS, ParameterValueError,
                                  from_deprecated, pipeline_config, validate)

ROOT = Path(__file__).resolve().parents[1]
ISSUE_PARAMETERS = {"checkpoint", "config", "device", "num_threads", "mode", "input.sync_slop", "input.sync_queue_size",
                    "input.max_points", "input.voxel_size", "acceptance.min_confidence",
                    "acceptance.min_inlier_keypoints", "frames.odom", "frames.base", "frames.publish_tf",
                    "input.qos_reliability", "output.marker_min_overlap", "odometry.keyframe_min_translation",
                    "odometry.keyframe_min_rotation_deg"}


def test_table_covers_the_interface():
    assert ISSUE_PARAMETERS <= set(SPECS)
    assert SPECS["mode"].default == "pair" and SPECS["input.qos_reliability"].default == "auto"
    assert SPECS["frames.odom"].default == "odom" and SPECS["frames.base"].default == ""
    assert SPECS["input.silence_warning"].default == 5.0
    assert set(SPECS["device"].choices) == {"cpu", "cuda", "auto"}
    pipeline_config(DEFAULTS)  # defaults form a valid pipeline configuration


def test_yaml_lists_every_parameter_with_defaults():
    data = yaml.safe_load((ROOT / "regtr_ros" / "config" / "registrar.yaml").read_text())
    params = {}  # nested groups -> dotted names, as ROS 2 reads a params file
    for key, value in data["registrar"]["ros__parameters"].items():
        params.update({f"{key}.{k}": v for k, v in value.items()} if isinstance(value, dict) else {key: value})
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


@pytest.mark.parametrize("name,value", [("mode", "bogus"), ("device", "tpu"), ("acceptance.min_confidence", 1.5),
                                        ("input.sync_queue_size", 0), ("input.max_points", -1),
                                        ("frames.publish_tf", "yes"), ("input.sync_slop", "0.1"), ("nope", 1),
                                        ("odometry.fallback", "guess"), ("acceptance.max_free_space_violation", 1.5),
                                        ("acceptance.min_translation_conditioning", -2.0),
                                        ("acceptance.agreed_min_fitness", 1.5),
                                        ("acceptance.agreed_min_translation_conditioning", -2.0),
                                        ("input.sensor_frames", "no"), ("sync_slop", 0.1)])
def test_validate_refuses(name, value):
    with pytest.raises(ParameterValueError, match=name):
        validate(name, value)


def test_validate_accepts():
    assert validate("input.sync_slop", 1) == 1.0 and isinstance(validate("input.sync_slop", 1), float)
    assert validate("mode", "odometry") == "odometry"
    assert validate("acceptance.min_confidence", 1.0) == 1.0


@pytest.mark.parametrize("override,needle", [("mode:=bogus", "mode"), ("input.sync_slop:=-1.0", "input.sync_slop"),
                                             ("acceptance.min_confidence:=2.0", "acceptance.min_confidence"),
                                             ("device:=tpu", "device"),
                                             ("input.sync_queue_size:=abc", "input.sync_queue_size"),
                                             ("profile:=kinect", "profile"),
                                             ("sync_slop:=-1.0", "input.sync_slop")])  # deprecated: mapped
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
        validate("frames.base_to_sensor", value)


def test_base_to_sensor_normalises_a_nearly_unit_quaternion():
    pose = validate("frames.base_to_sensor", [1, 2, 3, 0.0, 0.0, 0.0, 1.0004])
    assert pose[:3] == [1.0, 2.0, 3.0] and pose[6] == pytest.approx(1.0)


def test_names_are_grouped_with_one_convention_for_off_and_the_models_value():
    """Newcomers' parameters at the top level, the rest in input.* / acceptance.* / fallback.* / output.* /
    frames.* / odometry.* / relocalize.*; every acceptance threshold: -1 = the model's value, 0 = off (a maximum's 0
    reaches the pipeline as the bound every fraction passes, so 0 everywhere turns the rule off exactly)."""
    top = {p.name for p in PARAMETERS if "." not in p.name}
    assert top == {"checkpoint", "profile", "config", "device", "num_threads", "mode", "refine"}
    assert {p.name.partition(".")[0] for p in PARAMETERS if "." in p.name} == {
        "input", "acceptance", "fallback", "search", "output", "frames", "odometry", "relocalize"}
    rule = [p for p in PARAMETERS if p.name.startswith("acceptance.") and p.default == -1.0]
    assert len(rule) == 8 and all(p.low == -1.0 and "-1 = the model's calibrated value, 0 = off" in p.description
                                  for p in rule)
    from regtr_core.inference.acceptance import RULE_OFF
    from regtr_core.inference.pipeline_config import PipelineConfig

    off = pipeline_config({**DEFAULTS, **ACCEPTANCE_OFF})
    assert off == PipelineConfig(**RULE_OFF, min_confidence=0.0, min_inlier_keypoints=0)
    assert pipeline_config(DEFAULTS) == PipelineConfig()  # the node's defaults are the pipeline's


def test_deprecated_flat_names_map_to_the_dotted_ones_with_one_warning():
    assert len(DEPRECATED) == 33 and all(DEPRECATED[p.deprecated] == p.name for p in PARAMETERS if p.deprecated)
    assert DEPRECATED["qos_reliability"] == "input.qos_reliability"
    assert DEPRECATED["input_silence_warning"] == "input.silence_warning"
    assert DEPRECATED["min_fitness"] == "acceptance.min_fitness" and DEPRECATED["odom_frame"] == "frames.odom"
    messages = []
    assert from_deprecated("sync_queue_size", 4, messages.append) == ("input.sync_queue_size", 4)
    assert from_deprecated("sync_queue_size", 5, messages.append) == ("input.sync_queue_size", 5)
    assert len(messages) == 1 and "'sync_queue_size' is deprecated" in messages[0]
    assert "'input.sync_queue_size'" in messages[0]
    # a flat maximum's 1 was off: it becomes 0 (off); its 0 (refuse anything above 0) the strictest positive bound
    name, value = from_deprecated("max_free_space_violation", 1.0, messages.append)
    assert (name, value) == ("acceptance.max_free_space_violation", 0.0)
    assert 0.0 < from_deprecated("max_inlier_rms", 0.0, messages.append)[1] < 1e-6
    assert from_deprecated("max_inlier_rms", 0.45, messages.append)[1] == 0.45
    assert from_deprecated("max_inlier_rms", -1.0, messages.append)[1] == -1.0


def test_cli_param_accepts_a_deprecated_name(capsys):
    from regtr_ros.parameters import parse_param

    assert parse_param("input.max_points=500") == ("input.max_points", 500)
    assert parse_param("tracking_fitness_ratio=0.7") == ("odometry.tracking_fitness_ratio", 0.7)
    assert parse_param("tracking_fitness_ratio=0.6") == ("odometry.tracking_fitness_ratio", 0.6)
    assert capsys.readouterr().err.count("'tracking_fitness_ratio' is deprecated") == 1
    with pytest.raises(ParameterValueError, match="odometry.tracking_fitness_ratio"):
        parse_param("tracking_fitness_ratio=2.0")


def test_node_starts_with_a_deprecated_flat_name_and_uses_it(tmp_path):
    """A real node start with flat names of the previous release: one deprecation warning per name in the log,
    and the dotted parameters hold the values (read back over the parameter service)."""
    pytest.importorskip("rclpy")
    from rcl_interfaces.srv import GetParameters
    from regtr_ros.live import ClientSession, NodeProcess

    proc = NodeProcess({"device": "cpu", "num_threads": 1, "sync_slop": 0.2, "max_free_space_violation": 1.0},
                       node_name="registrar_deprecated", log_path=tmp_path / "node.log")
    with proc, ClientSession("test_deprecated_client") as session:
        session.wait_for_node(proc)
        names = ["input.sync_slop", "acceptance.max_free_space_violation"]
        reply = session.call(GetParameters, "/registrar_deprecated/get_parameters", GetParameters.Request(names=names))
        assert [v.double_value for v in reply.values] == [0.2, 0.0]
        log = proc.log()
    assert log.count("'sync_slop' is deprecated") == 1 and "use 'input.sync_slop'" in log, log[-2000:]
    assert log.count("'max_free_space_violation' is deprecated") == 1, log[-2000:]
