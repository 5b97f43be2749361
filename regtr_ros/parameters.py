"""The ``registrar`` node's parameters: one table (name, default, range / choices, description) used to
declare them with descriptors, to validate new values, and by the tests against
``config/registrar.yaml``. ROS-free except :func:`declare`, which takes an rclpy node.

"Static" parameters are read once at start (read-only afterwards); the others can be changed at run
time with ``ros2 param set`` and take effect for the next pair / scan.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

from regtr_core.acceptance import RULE_KEYS
from regtr_core.profiles import AUTO, PROFILE_CHOICES, PROFILES
from regtr_core.refine import REFINE_MODES
from regtr_core.pipeline_config import PipelineConfig

INT_MAX = 2 ** 31 - 1


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``default`` fixes the type; ``low``/``high`` bound numbers (inclusive);
    ``choices`` restrict strings; ``static`` = read-only after start."""

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    choices: tuple = ()
    static: bool = False


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("checkpoint", "", "checkpoint file (.pth, ours or official layout); empty = the bundled weights "
              "of 'profile'", static=True),
    ParamSpec("profile", AUTO, "bundled model when 'checkpoint' is empty: lidar (regtr_core/weights/default.pth), "
              "rgbd (regtr_core/weights/rgbd.pth) or auto (picked per pair from the clouds' extent and density, "
              "docs/DESIGN.md; lidar in odometry mode)", choices=PROFILE_CHOICES, static=True),
    ParamSpec("config", "", "model config: preset name ('3dmatch', 'modelnet') or an authors' yaml path; empty = "
              "the checkpoint's own", static=True),
    ParamSpec("device", "auto", "torch device", choices=("auto", "cpu", "cuda"), static=True),
    ParamSpec("num_threads", 0, "torch CPU threads (0 = torch default)", 0, 256, static=True),
    ParamSpec("mode", "pair", "pair: register source/points -> target/points; odometry: chain scans of points",
              choices=("pair", "odometry"), static=True),
    ParamSpec("sync_slop", 0.05, "pair mode: max stamp difference (s) of a source/target pair", 0.0, 3600.0,
              static=True),
    ParamSpec("sync_queue_size", 10, "pair mode: unmatched messages kept per input", 1, 10000, static=True),
    ParamSpec("qos_reliability", "auto", "input QoS: auto (reliable while every publisher of the topic is reliable, "
              "else best effort, as ros2 bag record adapts; docs/NODE.md, Large clouds over DDS), best_effort "
              "(SensorDataQoS) or reliable (depth 10)", choices=("auto", "best_effort", "reliable"), static=True),
    ParamSpec("input_silence_warning", 5.0, "warn (log and /diagnostics) when an input topic has publishers but no "
              "message arrived for this many seconds (0 = never)", 0.0, 3600.0, static=True),
    ParamSpec("max_points", 20000, "subsample clouds with more points to this many (0 = never)", 0, INT_MAX),
    ParamSpec("subsample", "random", "subsampling above max_points", choices=("random", "voxel")),
    ParamSpec("voxel_size", 0.0, "input voxel size given to the registrar (0 = its own choice)", 0.0, 1e6),
    ParamSpec("refine", "auto", "ICP refinement of the network's pose: auto (as the checkpoint says; on for the "
              "bundled model), on or off", choices=REFINE_MODES),
    ParamSpec("sensor_frames", True, "each cloud is in its sensor's frame, sensor at the origin, so the ICP polish "
              "may use the free space each sensor saw (false for clouds in a map frame; then also set "
              "max_free_space_violation to 1)"),
    ParamSpec("min_points", 16, "clouds with fewer finite points are rejected as invalid", 1, INT_MAX),
    ParamSpec("min_fitness", -1.0, "reject results whose ICP polish lands a smaller fraction of the source "
              "within its last gate of the target; -1 = the model's calibrated value (docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("max_inlier_rms", -1.0, "reject results whose ICP inliers' RMS distance exceeds this fraction of "
              "the gate; -1 = the model's calibrated value (docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("max_free_space_violation", -1.0, "reject results that put a larger fraction of either cloud into "
              "the other sensor's observed free space (clouds in their sensor frames); -1 = the model's "
              "calibrated value, 1 = off (clouds not in their sensor frames; set sensor_frames false too; "
              "docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("min_translation_conditioning", -1.0, "reject results whose matched surfaces leave a direction the "
              "clouds can slide along (smallest / largest eigenvalue of the inliers' normal scatter below this); "
              "-1 = the model's calibrated value, 0 = off (docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("agreed_min_fitness", -1.0, "min_fitness for results the ICP polish converged to from both of its "
              "per-direction seeds (the smaller of the two applies); -1 = the model's calibrated value "
              "(docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("agreed_min_translation_conditioning", -1.0, "min_translation_conditioning for results the ICP "
              "polish converged to from both of its per-direction seeds (the smaller of the two applies); -1 = the "
              "model's calibrated value (docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("confirmed_max_inlier_rms", -1.0, "pair mode: a result refused for its fitness or conditioning alone, "
              "whose ICP inliers' RMS is at most this fraction of the gate, is registered the other way round too and "
              "published when that registration confirms the pose; -1 = the model's calibrated value, 0 = off "
              "(docs/ACCEPTANCE.md)", -1.0, 1.0),
    ParamSpec("min_confidence", 0.0, "reject results with a lower network confidence (docs/COVARIANCE.md; "
              "0 = off)", 0.0, 1.0),
    ParamSpec("min_inlier_keypoints", 0, "reject results with fewer confident keypoints (0 = off)", 0, INT_MAX),
    ParamSpec("marker_min_overlap", 0.5, "draw correspondence lines of keypoints with a higher overlap", 0.0, 1.0),
    ParamSpec("odom_frame", "odom", "odometry mode: fixed frame of ~/odometry, ~/path and tf", static=True),
    ParamSpec("base_frame", "", "odometry mode: child frame of ~/odometry and tf, the robot base (REP 105: "
              "base_link); empty = the sensor frame", static=True),
    ParamSpec("sensor_frame", "", "odometry mode: frame of the clouds (empty = the first cloud's header frame); with "
              "base_frame set, base_frame -> sensor_frame (base_to_sensor) is broadcast on /tf_static", static=True),
    ParamSpec("base_to_sensor", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], "odometry mode: static pose of the sensor in "
              "base_frame as [x, y, z, qx, qy, qz, qw] (T_base_sensor); the odometry published is of the base",
              static=True),
    ParamSpec("publish_tf", True, "odometry mode: broadcast odom -> base on /tf (needs tf2_ros)", static=True),
    ParamSpec("keyframe_min_translation", 0.0, "odometry: new keyframe after this translation (0 with the "
              "rotation threshold 0 = every scan)", 0.0, 1e6, static=True),
    ParamSpec("keyframe_min_rotation_deg", 0.0, "odometry: new keyframe after this rotation (degrees)", 0.0, 180.0,
              static=True),
    ParamSpec("odometry_fallback", "constant_velocity", "odometry: pose reported for a rejected scan: "
              "constant_velocity (the motion model's prediction) or hold (last pose); either way with an inflated "
              "covariance", choices=("hold", "constant_velocity"), static=True),
    ParamSpec("odometry_prior", "constant_velocity", "odometry: also refine the constant-velocity prediction of "
              "each scan's motion and keep the better-fitting pose (none = the network's pose only)",
              choices=("constant_velocity", "none"), static=True),
    ParamSpec("odometry_method", "local_map", "odometry: local_map (each scan tracked on a local map, the network "
              "where tracking fails) or scan_to_scan (the network on every scan)",
              choices=("local_map", "scan_to_scan"), static=True),
    ParamSpec("tracking_voxel_size", 0.0, "odometry local_map: registration voxel (0 = the first scan's "
              "99th-percentile range / 50)", 0.0, 1e6, static=True),
    ParamSpec("min_tracking_fitness", 0.5, "odometry local_map: accept a step only when at least this fraction of "
              "the scan's registration points lies within one voxel of the map (docs/ODOMETRY.md)", 0.0, 1.0),
    ParamSpec("tracking_fitness_ratio", 0.85, "odometry local_map: ... and at least this fraction of the median "
              "fitness of the last 20 accepted steps", 0.0, 1.0),
    ParamSpec("relocalize_after", 5, "odometry local_map: after this many rejected scans in a row the local map "
              "restarts at the predicted pose (0 = never)", 0, INT_MAX),
)
SPECS = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}


class ParameterValueError(ValueError):
    """A parameter value has the wrong type or lies outside its range / choices."""


def validate(name: str, value: Any) -> Any:
    """``value`` checked against the spec of ``name`` (ints are accepted for float parameters).
    Raises ParameterValueError with a message naming the parameter, the value and what is allowed."""
    spec = SPECS.get(name)
    if spec is None:
        raise ParameterValueError(f"unknown parameter {name!r}")
    kind = type(spec.default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if kind is list:
        return _validate_pose(name, value)
    if type(value) is not kind:
        raise ParameterValueError(f"parameter {name!r} must be a {kind.__name__}, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ParameterValueError(f"parameter {name!r} must be one of {list(spec.choices)}, got {value!r}")
    if spec.low is not None and not (spec.low <= value <= spec.high):
        raise ParameterValueError(f"parameter {name!r} must be in [{spec.low}, {spec.high}], got {value!r}")
    return value


def _validate_pose(name: str, value: Any) -> list[float]:
    """[x, y, z, qx, qy, qz, qw] with a unit quaternion (normalised when within 1e-3 of unit length)."""
    try:
        pose = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ParameterValueError(f"parameter {name!r} must be 7 numbers [x, y, z, qx, qy, qz, qw], got {value!r}")
    norm = sum(v * v for v in pose[3:]) ** 0.5 if len(pose) == 7 else 0.0
    if len(pose) != 7 or not all(abs(v) < float("inf") for v in pose) or abs(norm - 1.0) > 1e-3:
        raise ParameterValueError(f"parameter {name!r} must be 7 finite numbers [x, y, z, qx, qy, qz, qw] with a "
                                  f"unit quaternion, got {value!r}")
    return pose[:3] + [v / norm for v in pose[3:]]


def pose_matrix(pose: list[float]) -> Any:
    """[x, y, z, qx, qy, qz, qw] -> (4, 4) float64."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(pose[3:]).as_matrix()
    out[:3, 3] = pose[:3]
    return out


def pipeline_config(values: Mapping[str, Any]) -> PipelineConfig:
    """The :class:`PipelineConfig` of a full parameter mapping."""
    keys = ("max_points", "subsample", "voxel_size", "refine", "sensor_frames", "min_points", *RULE_KEYS,
            "min_confidence", "min_inlier_keypoints", "keyframe_min_translation", "keyframe_min_rotation_deg", "odometry_fallback", "odometry_prior",
            "odometry_method", "tracking_voxel_size", "min_tracking_fitness", "tracking_fitness_ratio", "relocalize_after")
    return PipelineConfig(**{k: values[k] for k in keys})


def registrar_profile(values: Mapping[str, Any]) -> str:
    """The bundled profile the node loads: ``profile``, except that "auto" is "lidar" in odometry mode
    (one sensor stream, the network only where scan tracking fails)."""
    return "lidar" if values["profile"] == AUTO and values["mode"] == "odometry" else values["profile"]


def load_registrar(values: dict[str, Any]) -> tuple[Any, str]:
    """The registrar named by ``checkpoint`` / ``config`` / ``profile`` / ``mode`` / ``device`` /
    ``num_threads`` (a ``regtr_core.Registrar``, or a ``ProfileRegistrar`` for the "auto" profile) and
    the weights used: the checkpoint path, else the bundled weights of the profile."""
    import torch

    from regtr_core.registrar import Registrar

    if values["num_threads"] > 0:
        torch.set_num_threads(values["num_threads"])
    if values["checkpoint"]:
        registrar = Registrar.from_checkpoint(values["checkpoint"], config=values["config"] or None,
                                              device=values["device"])
        return registrar, values["checkpoint"]
    profile = registrar_profile(values)
    try:
        registrar = Registrar.default(profile=profile, device=values["device"])
    except FileNotFoundError as err:
        raise FileNotFoundError(f"{err}: set the 'checkpoint' parameter (and 'config' for an official-layout "
                                f"checkpoint)") from err
    names = PROFILES if profile == AUTO else (profile,)
    return registrar, f"bundled profile {profile}: " + ", ".join(f"{n} {PROFILES[n]}" for n in names)


def _descriptor(spec: ParamSpec) -> Any:
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    text = spec.description + (f" (one of {', '.join(spec.choices)})" if spec.choices else "")
    desc = ParameterDescriptor(name=spec.name, description=text, read_only=spec.static)
    if isinstance(spec.default, list):
        pass  # 7 numbers; checked by validate()
    elif isinstance(spec.default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high))]
    elif isinstance(spec.default, int) and not isinstance(spec.default, bool) and spec.low is not None:
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    if spec.choices:
        desc.additional_constraints = f"one of: {', '.join(spec.choices)}"
    return desc


def declare(node: Any) -> dict[str, Any]:
    """Declare every parameter on ``node`` (rclpy) and return the validated values.

    Raises ParameterValueError for an invalid override (wrong type, out of range, unknown choice)."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    values = {}
    for spec in PARAMETERS:
        try:
            param = node.declare_parameter(spec.name, spec.default, _descriptor(spec))
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            raise ParameterValueError(f"parameter {spec.name!r}: {err}") from err
        values[spec.name] = validate(spec.name, param.value)
    return values
