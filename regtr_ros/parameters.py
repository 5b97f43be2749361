"""The ``registrar`` node's parameters: one table (name, default, range / choices, description) used to
declare them with descriptors, to validate new values, and by the tests against
``config/registrar.yaml``. ROS-free except :func:`declare`, which takes an rclpy node.

"Static" parameters are read once at start (read-only afterwards); the others can be changed at run
time with ``ros2 param set`` and take effect for the next pair / scan.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

from regtr_core.refine import REFINE_MODES
from regtr_ros.pipeline import PipelineConfig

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
              "(regtr_core/weights/default.pth)", static=True),
    ParamSpec("config", "", "model config: preset name ('3dmatch', 'modelnet') or an authors' yaml path; empty = "
              "the checkpoint's own", static=True),
    ParamSpec("device", "auto", "torch device", choices=("auto", "cpu", "cuda"), static=True),
    ParamSpec("num_threads", 0, "torch CPU threads (0 = torch default)", 0, 256, static=True),
    ParamSpec("mode", "pair", "pair: register source/points -> target/points; odometry: chain scans of points",
              choices=("pair", "odometry"), static=True),
    ParamSpec("sync_slop", 0.05, "pair mode: max stamp difference (s) of a source/target pair", 0.0, 3600.0,
              static=True),
    ParamSpec("sync_queue_size", 10, "pair mode: unmatched messages kept per input", 1, 10000, static=True),
    ParamSpec("qos_reliability", "best_effort", "input QoS: best_effort (SensorDataQoS) or reliable (depth 10)",
              choices=("best_effort", "reliable"), static=True),
    ParamSpec("max_points", 20000, "subsample clouds with more points to this many (0 = never)", 0, INT_MAX),
    ParamSpec("subsample", "random", "subsampling above max_points", choices=("random", "voxel")),
    ParamSpec("voxel_size", 0.0, "input voxel size given to the registrar (0 = its own choice)", 0.0, 1e6),
    ParamSpec("refine", "auto", "ICP refinement of the network's pose: auto (as the checkpoint says; on for the "
              "bundled model), on or off", choices=REFINE_MODES),
    ParamSpec("min_points", 16, "clouds with fewer finite points are rejected as invalid", 1, INT_MAX),
    ParamSpec("min_confidence", 0.3, "reject results with a lower confidence (docs/COVARIANCE.md)", 0.0, 1.0),
    ParamSpec("min_inlier_keypoints", 5, "reject results with fewer confident keypoints", 0, INT_MAX),
    ParamSpec("marker_min_overlap", 0.5, "draw correspondence lines of keypoints with a higher overlap", 0.0, 1.0),
    ParamSpec("odom_frame", "odom", "odometry mode: fixed frame of ~/odometry, ~/path and tf", static=True),
    ParamSpec("base_frame", "", "odometry mode: child frame; empty = the first cloud's frame", static=True),
    ParamSpec("publish_tf", True, "odometry mode: broadcast odom -> base on /tf (needs tf2_ros)", static=True),
    ParamSpec("keyframe_min_translation", 0.0, "odometry: new keyframe after this translation (0 with the "
              "rotation threshold 0 = every scan)", 0.0, 1e6, static=True),
    ParamSpec("keyframe_min_rotation_deg", 0.0, "odometry: new keyframe after this rotation (degrees)", 0.0, 180.0,
              static=True),
    ParamSpec("odometry_fallback", "hold", "odometry: pose reported for a rejected scan: hold (last pose) or "
              "constant_velocity (prediction)", choices=("hold", "constant_velocity"), static=True),
    ParamSpec("odometry_prior", "constant_velocity", "odometry: also refine the constant-velocity prediction of "
              "each scan's motion and keep the better-fitting pose (none = the network's pose only)",
              choices=("constant_velocity", "none"), static=True),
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
    if type(value) is not kind:
        raise ParameterValueError(f"parameter {name!r} must be a {kind.__name__}, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ParameterValueError(f"parameter {name!r} must be one of {list(spec.choices)}, got {value!r}")
    if spec.low is not None and not (spec.low <= value <= spec.high):
        raise ParameterValueError(f"parameter {name!r} must be in [{spec.low}, {spec.high}], got {value!r}")
    return value


def pipeline_config(values: Mapping[str, Any]) -> PipelineConfig:
    """The :class:`PipelineConfig` of a full parameter mapping."""
    keys = ("max_points", "subsample", "voxel_size", "refine", "min_points", "min_confidence", "min_inlier_keypoints",
            "keyframe_min_translation", "keyframe_min_rotation_deg", "odometry_fallback", "odometry_prior")
    return PipelineConfig(**{k: values[k] for k in keys})


def load_registrar(values: dict[str, Any]) -> tuple[Any, str]:
    """The ``regtr_core.Registrar`` named by ``checkpoint`` / ``config`` / ``device`` / ``num_threads``
    and the path of the weights used (empty checkpoint = the bundled weights)."""
    import torch

    from regtr_core.registrar import DEFAULT_WEIGHTS, Registrar

    if values["num_threads"] > 0:
        torch.set_num_threads(values["num_threads"])
    if not values["checkpoint"] and not DEFAULT_WEIGHTS.is_file():
        raise FileNotFoundError(f"bundled weights {DEFAULT_WEIGHTS} are not installed; set the 'checkpoint' "
                                f"parameter (and 'config' for an official-layout checkpoint)")
    path = values["checkpoint"] or str(DEFAULT_WEIGHTS)
    return Registrar.from_checkpoint(path, config=values["config"] or None, device=values["device"]), path


def _descriptor(spec: ParamSpec) -> Any:
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    text = spec.description + (f" (one of {', '.join(spec.choices)})" if spec.choices else "")
    desc = ParameterDescriptor(name=spec.name, description=text, read_only=spec.static)
    if isinstance(spec.default, float):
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
