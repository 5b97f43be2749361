"""The ``registrar`` node's parameters: one table (:data:`PARAMETERS`: name, default, range / choices,
description, the pipeline option it sets) from which the node declares them with descriptors and validates new
values, and :mod:`regtr_ros.parameter_files` writes ``config/registrar.yaml`` and the table of docs/NODE.md.
ROS-free except :func:`declare`, which takes an rclpy node.

Names: what a newcomer sets is at the top level (``checkpoint``, ``profile``, ``config``, ``device``,
``num_threads``, ``mode``, ``refine``); the rest is grouped: ``input.*`` (pairing, QoS, subsampling),
``acceptance.*`` (the pair-mode rule, docs/ACCEPTANCE.md), ``fallback.*`` (pair mode's classical fallback),
``output.*``, ``frames.*``, ``odometry.*``, ``relocalize.*``. One
convention for every parameter: -1 = the model's calibrated value, 0 = off / never (for a size: automatic). The
flat names of the previous release (:data:`DEPRECATED`) are still accepted, with a deprecation warning logged once.

"Static" parameters are read once at start (read-only afterwards); the others can be changed at run
time with ``ros2 param set`` and take effect for the next pair / scan.
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional

from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.profiles import AUTO, PROFILE_CHOICES, PROFILES


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``default`` fixes the type; ``low``/``high`` bound numbers (inclusive);
    ``choices`` restrict strings; ``static`` = read-only after start; ``field``: the
    :class:`~regtr_core.inference.pipeline_config.PipelineConfig` field it sets ("" = none); ``off``: the pipeline's value
    for 0 (= off) where that is not 0 itself (a maximum: the bound every fraction passes); ``deprecated``: the flat
    name of the previous release, still accepted with a warning."""

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    choices: tuple = ()
    static: bool = False
    field: str = ""
    off: Optional[float] = None
    deprecated: str = ""


def _pipeline(name: str, description: str, static: bool = False, off: Optional[float] = None,
              field: str = "", flat_name: bool = True) -> ParamSpec:
    """A parameter of the pipeline: its default and range or choices are the :class:`PipelineConfig` field's
    (``field``, else the last part of ``name``); its deprecated flat name is that field's name (``flat_name``
    False: a parameter new since the dotted names, with none)."""
    field = field or name.rpartition(".")[2]
    spec = _CONFIG_FIELDS[field]
    meta = spec.metadata
    return ParamSpec(name, spec.default, description, meta.get("low"), meta.get("high"), meta.get("choices", ()),
                     static, field, off, field if flat_name and field != name else "")


_CONFIG_FIELDS = {f.name: f for f in dataclasses.fields(PipelineConfig)}
#: the conventions of every parameter: -1 = the model's calibrated value, 0 = off / never (a size: automatic)
MODEL_VALUE, OFF = -1.0, 0.0
#: a previous release's flat max_inlier_rms / max_free_space_violation of 0 (refuse anything above 0) as a dotted value
_STRICTEST = 1e-9


def _rule(key: str, description: str, off: Optional[float] = None) -> ParamSpec:
    return _pipeline(f"acceptance.{key}", f"{description}; -1 = the model's calibrated value, 0 = off "
                     "(docs/ACCEPTANCE.md)", off=off)


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("checkpoint", "", "checkpoint file (.pth, ours or official layout); empty = the bundled weights "
              "of 'profile'", static=True),
    ParamSpec("profile", AUTO, "bundled model when 'checkpoint' is empty: lidar (regtr_core/weights/lidar.pth), "
              "rgbd (regtr_core/weights/rgbd.pth) or auto (picked per pair from the clouds' extent and density, "
              "docs/DESIGN.md; lidar in odometry mode)", choices=PROFILE_CHOICES, static=True),
    ParamSpec("config", "", "model config: preset name ('3dmatch', 'modelnet') or an authors' yaml path; empty = "
              "the checkpoint's own", static=True),
    ParamSpec("device", "auto", "torch device", choices=("auto", "cpu", "cuda"), static=True),
    ParamSpec("num_threads", 0, "torch CPU threads (0 = torch default)", 0, 256, static=True),
    ParamSpec("mode", "pair", "pair: register source/points -> target/points; odometry: chain scans of points",
              choices=("pair", "odometry"), static=True),
    _pipeline("refine", "ICP refinement of the network's pose: auto (as the checkpoint says; on for the bundled "
              "model), on or off"),
    ParamSpec("input.sync_slop", 0.05, "pair mode: max stamp difference (s) of a source/target pair", 0.0, 3600.0,
              static=True, deprecated="sync_slop"),
    ParamSpec("input.sync_queue_size", 10, "pair mode: unmatched messages kept per input", 1, 10000, static=True,
              deprecated="sync_queue_size"),
    ParamSpec("input.qos_reliability", "auto", "input QoS: auto (reliable while every publisher of the topic is "
              "reliable, else best effort, as ros2 bag record adapts; docs/NODE.md, Large clouds over DDS), "
              "best_effort (SensorDataQoS) or reliable (depth 10)", choices=("auto", "best_effort", "reliable"),
              static=True, deprecated="qos_reliability"),
    ParamSpec("input.silence_warning", 5.0, "warn (log and /diagnostics) when an input topic has publishers but no "
              "message arrived for this many seconds (0 = never)", 0.0, 3600.0, static=True,
              deprecated="input_silence_warning"),
    _pipeline("input.max_points", "subsample clouds with more points to this many (0 = never)"),
    _pipeline("input.subsample", "subsampling above input.max_points"),
    _pipeline("input.voxel_size", "input voxel size given to the registrar (0 = automatic: its own choice)"),
    _pipeline("input.sensor_frames", "each cloud is in its sensor's frame, sensor at the origin, so the ICP polish "
              "may use the free space each sensor saw (false for clouds in a map frame; then also set "
              "acceptance.max_free_space_violation to 0 = off)"),
    _pipeline("input.min_points", "clouds with fewer finite points are rejected as invalid"),
    _rule("min_fitness", "reject results whose ICP polish lands a smaller fraction of the source within its last "
          "gate of the target"),
    _rule("max_inlier_rms", "reject results whose ICP inliers' RMS distance exceeds this fraction of the gate",
          off=1.0),
    _rule("max_free_space_violation", "reject results that put a larger fraction of either cloud into the other "
          "sensor's observed free space (clouds in their sensor frames; off for clouds that are not, with "
          "input.sensor_frames false)", off=1.0),
    _rule("min_translation_conditioning", "reject results whose matched surfaces leave a direction the clouds can "
          "slide along (smallest / largest eigenvalue of the inliers' normal scatter below this)"),
    _rule("agreed_min_fitness", "acceptance.min_fitness for results the ICP polish converged to from both of its "
          "per-direction seeds (the smaller of the two applies)"),
    _rule("agreed_min_translation_conditioning", "acceptance.min_translation_conditioning for results the ICP "
          "polish converged to from both of its per-direction seeds (the smaller of the two applies)"),
    _rule("confirmed_max_inlier_rms", "pair mode: a result refused for its fitness or conditioning alone, whose ICP "
          "inliers' RMS is at most this fraction of the gate, is registered the other way round too and published "
          "when that registration confirms the pose"),
    _pipeline("acceptance.min_rival_margin", "pair mode, searched poses (search.*): reject results whose search "
              "score (the fit of the source's points off the ground less the free-space term) is less than this "
              "above that of the best pose the search ended at elsewhere (a repeating street); -1 = the model's "
              "calibrated value, 0 = off (docs/ACCEPTANCE.md)", flat_name=False),
    _pipeline("acceptance.min_confidence", "reject results with a lower network confidence (docs/COVARIANCE.md; "
              "0 = off)"),
    _pipeline("acceptance.min_inlier_keypoints", "reject results with fewer confident keypoints (0 = off)"),
    _pipeline("fallback.method", "pair mode and the odometry's global recovery: a pose the acceptance rule refuses "
              "is replaced by this classical registration's when the rule accepts that one, from FPFH matches guided by "
              "the network's overlap: fpfh_sc2 (second-order spatial compatibility; ~1.5 s per refused pair on 2 "
              "cores), fpfh_ransac (RANSAC; ~1 s) or none (docs/ACCEPTANCE.md)",
              field="pair_fallback", flat_name=False),
    _pipeline("fallback.max_iterations", "pair mode and the odometry's global recovery: RANSAC hypotheses of the "
              "fpfh_ransac fallback at most", field="fallback_max_iterations", flat_name=False),
    _pipeline("fallback.min_overlap", "pair mode and the odometry's global recovery: the fallback matches only "
              "points whose nearest network keypoint has at least this predicted overlap (0 = off: every point)",
              field="fallback_min_overlap", flat_name=False),
    _pipeline("fallback.max_extent", "pair mode: the fallback runs only for pairs whose target cloud is at most this "
              "wide (robust extent, m; 0 = any size); the default keeps it to indoor / RGB-D clouds, where it was "
              "validated (on LiDAR sweeps FPFH + RANSAC settles near identity); the odometry's global recovery "
              "ignores it, its local map checks the pose again", field="fallback_max_extent", flat_name=False),
    _pipeline("fallback.rescale_factor", "pair mode, RGB-D pairs (the profile rule): a pose the acceptance rule "
              "refuses is first registered again by the network with its input voxel times this (0.8: a finer input "
              "scale), before the classical fallback, and replaced when the rule accepts that pose (~0.3 s per "
              "refused pair; 0 = off; docs/ACCEPTANCE.md)", field="rescale_factor", flat_name=False),
    _pipeline("fallback.turn_deg", "pair mode, RGB-D pairs (the profile rule) in their sensors' frames "
              "(input.sensor_frames) still refused after the classical fallback: the network registers the source "
              "turned about its camera's vertical axis (y in an optical frame, else z) by +-this and +-2x this, and a "
              "pose the rule accepts replaces the refused one when a second registration confirms it (~0.8 s per "
              "refused pair; 0 = off; docs/ACCEPTANCE.md)",
              field="turn_deg", flat_name=False),
    _pipeline("fallback.exhaustive_iterations", "pair mode, RGB-D pairs (the profile rule) still refused after the "
              "turned registrations: FPFH + RANSAC with this many hypotheses (4000000: the fpfh_ransac baseline's "
              "budget), every point matched, decided like the fallback's pose (pose_source fpfh_ransac+exhaustive; "
              "1-30 s per refused pair on 2 cores; 0 = off; docs/ACCEPTANCE.md)", field="exhaustive_iterations",
              flat_name=False),
    _pipeline("search.headings", "pair mode, outdoor-size pairs (target wider than search.min_extent): the network "
              "registers the source turned to this many headings about its z axis, and the polish searches around "
              "each pose along the target's x and y axes and diagonals; the best-scoring pose wins (LiDAR sweeps far "
              "apart and at any yaw; ~1.5 s per pair on 2 cores; 1 = off; docs/ACCEPTANCE.md)", field="search_headings",
              flat_name=False),
    _pipeline("search.min_extent", "pair mode: the search runs for pairs whose target cloud is wider than this "
              "(robust extent, m)", field="search_min_extent", flat_name=False),
    ParamSpec("output.marker_min_overlap", 0.5, "draw correspondence lines of keypoints with a higher overlap", 0.0,
              1.0, deprecated="marker_min_overlap"),
    ParamSpec("frames.odom", "odom", "odometry mode: fixed frame of ~/odometry, ~/path and tf", static=True,
              deprecated="odom_frame"),
    ParamSpec("frames.base", "", "odometry mode: child frame of ~/odometry and tf, the robot base (REP 105: "
              "base_link); empty = the sensor frame", static=True, deprecated="base_frame"),
    ParamSpec("frames.sensor", "", "odometry mode: frame of the clouds (empty = the first cloud's header frame); "
              "with frames.base set, frames.base -> frames.sensor (frames.base_to_sensor) is broadcast on "
              "/tf_static", static=True, deprecated="sensor_frame"),
    ParamSpec("frames.base_to_sensor", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], "odometry mode: static pose of the "
              "sensor in frames.base as [x, y, z, qx, qy, qz, qw] (T_base_sensor); the odometry published is of the "
              "base", static=True, deprecated="base_to_sensor"),
    ParamSpec("frames.publish_tf", True, "odometry mode: broadcast odom -> base on /tf (needs tf2_ros)", static=True,
              deprecated="publish_tf"),
    _pipeline("odometry.keyframe_min_translation", "odometry: new keyframe after this translation (0 with the "
              "rotation threshold 0 = every scan)", static=True),
    _pipeline("odometry.keyframe_min_rotation_deg", "odometry: new keyframe after this rotation (degrees)",
              static=True),
    _pipeline("odometry.fallback", "odometry: pose reported for a rejected scan: constant_velocity (the motion "
              "model's prediction) or hold (last pose); either way with an inflated covariance",
              static=True, field="odometry_fallback"),
    _pipeline("odometry.prior", "odometry: also refine the constant-velocity prediction of each scan's motion and "
              "keep the better-fitting pose (none = the network's pose only)", static=True,
              field="odometry_prior"),
    _pipeline("odometry.method", "odometry: local_map (each scan tracked on a local map, the network where "
              "tracking fails) or scan_to_scan (the network on every scan)", static=True,
              field="odometry_method"),
    _pipeline("odometry.tracking_voxel_size", "odometry local_map: registration voxel (0 = automatic: the first "
              "scan's 99th-percentile range / 50)", static=True),
    _pipeline("odometry.min_tracking_fitness", "odometry local_map: accept a step only when at least this fraction "
              "of the scan's registration points lies within one voxel of the map (docs/ODOMETRY.md)"),
    _pipeline("odometry.tracking_fitness_ratio", "odometry local_map: ... and at least this fraction of the median "
              "fitness of the last 20 accepted steps"),
    _pipeline("odometry.relocalize_after", "odometry local_map: after this many rejected scans in a row the local "
              "map restarts at the predicted pose (0 = never)"),
    _pipeline("odometry.global_recovery", "odometry local_map: a scan neither tracking nor the network's rescue can "
              "place (a jump: sweeps missing, a kidnap) is registered against the reference scan without a prior "
              "(the pair pipeline: network, acceptance rule, fallback.*) and relocalises the odometry when the local "
              "map's fitness gate accepts that pose too; seconds per such scan (docs/ODOMETRY.md, Jump recovery)",
              field="odometry_global_recovery", flat_name=False),
    ParamSpec("relocalize.service_timeout", 30.0, "~/relocalize service: answer 'timed out' when the registration has "
              "not ended after this many seconds (an accepted pose is still published on ~/relocalize/pose)", 0.01,
              3600.0),
)
SPECS = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}
#: every acceptance test off (0), e.g. to see the poses of untrained weights
ACCEPTANCE_OFF = {p.name: type(p.default)(OFF) for p in PARAMETERS if p.name.startswith("acceptance.")}
#: previous release's flat name -> dotted name (accepted for one release, with a deprecation warning)
DEPRECATED = {p.deprecated: p.name for p in PARAMETERS if p.deprecated}
_warned: set[str] = set()


class ParameterValueError(ValueError):
    """A parameter value has the wrong type or lies outside its range / choices."""


def from_deprecated(old: str, value: Any, warn: Callable[[str], None]) -> tuple[str, Any]:
    """(dotted name, value in its convention) of a deprecated flat parameter ``old``; ``warn`` is called with the
    deprecation message the first time ``old`` is seen in this process. A flat maximum's 1 (off) becomes 0 (off),
    its 0 the strictest positive bound."""
    name = DEPRECATED[old]
    if old not in _warned:
        _warned.add(old)
        warn(f"parameter {old!r} is deprecated and will be removed in the next release: use {name!r}"
             + (" (0 = off, where the old name's 1 was off)" if SPECS[name].off is not None else ""))
    off = SPECS[name].off
    if off is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
        value = OFF if value == off else (_STRICTEST if value == 0 else value)
    return name, value


def validate(name: str, value: Any) -> Any:
    """``value`` checked against the spec of ``name`` (ints are accepted for float parameters).
    Raises ParameterValueError with a message naming the parameter, the value and what is allowed."""
    spec = SPECS.get(name)
    if spec is None:
        hint = f" (deprecated: use {DEPRECATED[name]!r})" if name in DEPRECATED else ""
        raise ParameterValueError(f"unknown parameter {name!r}{hint}")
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


def parse_param(text: str) -> tuple[str, Any]:
    """'name=value' -> (name, typed value) using the parameter table (bool: true/false)."""
    name, sep, raw = text.partition("=")
    deprecated = name in DEPRECATED
    if deprecated:
        name = DEPRECATED[name]
    if not sep or name not in SPECS:
        raise ParameterValueError(f"-p expects NAME=VALUE with NAME one of {sorted(SPECS)}, got {text!r}")
    kind = type(SPECS[name].default)
    try:
        if kind is list:  # x,y,z,qx,qy,qz,qw (brackets optional)
            value = [float(v) for v in raw.strip("[] ").split(",")]
        else:
            value = (raw.lower() in ("1", "true", "yes")) if kind is bool else kind(raw)
    except ValueError as err:
        raise ParameterValueError(f"parameter {name!r}: {err}") from err
    if deprecated:
        name, value = from_deprecated(text.partition("=")[0], value, lambda message: print(message, file=sys.stderr))
    return name, validate(name, value)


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
    """The :class:`PipelineConfig` of a full parameter mapping (dotted names; 0 = off mapped to the pipeline's
    bound where that differs)."""
    def config_value(spec: ParamSpec) -> Any:
        value = values[spec.name]
        return spec.off if spec.off is not None and value == OFF else value

    return PipelineConfig(**{spec.field: config_value(spec) for spec in PARAMETERS if spec.field})


def registrar_profile(values: Mapping[str, Any]) -> str:
    """The bundled profile the node loads: ``profile``, except that "auto" is "lidar" in odometry mode
    (one sensor stream, the network only where scan tracking fails)."""
    return "lidar" if values["profile"] == AUTO and values["mode"] == "odometry" else values["profile"]


def load_registrar(values: dict[str, Any]) -> tuple[Any, str]:
    """The registrar named by ``checkpoint`` / ``config`` / ``profile`` / ``mode`` / ``device`` /
    ``num_threads`` (a ``regtr_core.Registrar``, or a ``ProfileRegistrar`` for the "auto" profile) and
    the weights used: the checkpoint path, else the bundled weights of the profile."""
    import torch

    from regtr_core.inference.registrar import Registrar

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


def _descriptor(spec: ParamSpec, deprecated: str = "") -> Any:
    """The descriptor of ``spec``, or of its ``deprecated`` flat name (read-only, pointing to the dotted name)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    text = spec.description + (f" (one of {', '.join(spec.choices)})" if spec.choices else "")
    if deprecated:
        text = f"deprecated: use {spec.name}"
    desc = ParameterDescriptor(name=deprecated or spec.name, description=text, read_only=spec.static or bool(deprecated))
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
    """Declare every parameter on ``node`` (rclpy) and return the validated values (dotted names). An override of a
    deprecated flat name (``-p min_fitness:=0.3``, a params file) is declared too, logged once as deprecated and
    is the value of its dotted parameter unless that one is overridden as well.

    Raises ParameterValueError for an invalid override (wrong type, out of range, unknown choice)."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    overrides = getattr(node, "_parameter_overrides", {})
    values = {}
    for spec in PARAMETERS:
        try:
            default = spec.default
            if spec.deprecated in overrides and spec.name not in overrides:  # the dotted one starts at its value
                old = node.declare_parameter(spec.deprecated, spec.default, _descriptor(spec, spec.deprecated))
                default = validate(*from_deprecated(spec.deprecated, old.value, node.get_logger().warning))
            param = node.declare_parameter(spec.name, default, _descriptor(spec))
            values[spec.name] = validate(spec.name, param.value)
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            raise ParameterValueError(f"parameter {spec.name!r}: {err}") from err
    return values
