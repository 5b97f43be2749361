"""ROS-free processing behind the ``registrar`` node, ``regtr-replay --offline`` and ``regtr-eval``.

One :class:`Pipeline` owns a :class:`regtr_core.Registrar` and turns input clouds into
:class:`RegistrationRecord` objects:

* :meth:`Pipeline.register_pair` (``pair`` mode): source cloud -> target cloud.
* :meth:`Pipeline.odometry_step` (``odometry`` mode), chained by :class:`regtr_core.odometry.ScanOdometry`:
  ``odometry_method: local_map`` (default) tracks each full scan against a local map
  (:class:`regtr_core.tracking.LocalMapTracker`) from the constant-velocity prediction and calls the
  network only where tracking cannot be trusted (a first motion tracked from identity with a fitness below
  FIRST_MOTION_FITNESS, a fitness the acceptance rule refuses: sudden large motions, lost track); ``scan_to_scan`` registers every scan
  against the previous scan / keyframe with the network (docs/ODOMETRY.md).

Every call returns a record, never raises for bad data: a cloud that cannot be registered (empty,
all non-finite, too few points, registrar input error) gives ``status == "invalid"``, a result the
acceptance rule refuses ``status == "rejected"`` (both with a ``reason``). The acceptance rule
(docs/ACCEPTANCE.md): when the registrar's ICP polish ran, the geometric rule of
:func:`regtr_core.acceptance.geometric_rejection` (``fitness >= min_fitness``, ``inlier_rms_ratio <=
max_inlier_rms``, ``free_space_violation <= max_free_space_violation`` and ``translation_conditioning >=
min_translation_conditioning``, the first and last relaxed to ``agreed_min_fitness`` /
``agreed_min_translation_conditioning`` when the polish's per-direction seeds converged to the pose); then, without a motion prior,
the network's own confidence ``confidence >= min_confidence  and  inlier_keypoints >= min_inlier_keypoints`` (regtr_core.confidence,
docs/COVARIANCE.md; off by default: both 0). In pair mode a pose the geometric rule refuses for its fitness or
conditioning alone, whose inlier RMS is at most ``confirmed_max_inlier_rms`` (the rgbd model's calibration sets it; 0 =
off), is registered the other way round too, and accepted when that registration confirms it
(:func:`regtr_core.acceptance.reverse_agreement`); only such refused pairs pay for the second registration.

Stamps are integer nanoseconds (``sec * 10**9 + nanosec``); ``received_ns`` are
``time.monotonic_ns()`` arrival times used for latency. Not thread-safe: use one worker thread.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from regtr_core.acceptance import RULE_KEYS, geometric_rejection, reverse_agreement, rule_thresholds
from regtr_core.arrays import column_max, column_min, finite_row_mask
from regtr_core.confidence import Confidence, compute_confidence, stack_correspondences
from regtr_core.errors import RegistrationInputError
from regtr_core.odometry import FALLBACKS, OdometryState, ScanOdometry
from regtr_core.refine import REFINE_MODES, refine_flag
from regtr_core.scale import occupied_voxels, solve_for_count, voxel_keys
from regtr_core.tracking import FitnessGate, LocalMapTracker, ScanPoints, TrackResult

ACCEPTED, REJECTED, INVALID, INITIAL = "accepted", "rejected", "invalid", "initial"
SUBSAMPLE_METHODS = ("random", "voxel")
ODOMETRY_PRIORS = ("constant_velocity", "none")
ODOMETRY_METHODS = ("local_map", "scan_to_scan")
# local map: the first motion (no velocity yet, tracked from identity) needs the network unless its fitness is
# at least this (98.8 % of wrong alignments refused on the calibration pairs, docs/ODOMETRY.md)
FIRST_MOTION_FITNESS = 0.8
MODES = ("pair", "odometry")


@dataclass(frozen=True)
class Cloud:
    """One input cloud: ``xyz`` (N, 3) float32 in ``frame_id``, header stamp ``stamp_ns``,
    arrival time ``received_ns`` (``time.monotonic_ns()``; None = unknown)."""

    xyz: np.ndarray
    stamp_ns: int
    frame_id: str
    received_ns: Optional[int] = None


@dataclass(frozen=True)
class PipelineConfig:
    """Processing options (the node's parameters of the same names).

    max_points: clouds with more points are subsampled to at most this many (0 = never);
    subsample: "random" (uniform, seeded) or "voxel" (one point per cell of the smallest cubic grid
    with at most ``max_points`` occupied cells); voxel_size: passed to ``Registrar.register`` (0 = the
    registrar's own choice); refine: "auto" (as the checkpoint says), "on" or "off" — the
    registrar's ICP refinement of its Kabsch pose; sensor_frames: each cloud is in its sensor's frame, sensor at
    the origin (False for clouds in a map frame: ``Registrar.register(..., sensor_frames=False)``, the polish then
    chooses its pose without the free-space test; set ``max_free_space_violation`` 1.0 as well);
    min_points: fewer finite points than this -> invalid;
    min_fitness, max_inlier_rms, max_free_space_violation, min_translation_conditioning, agreed_min_fitness,
    agreed_min_translation_conditioning, confirmed_max_inlier_rms, min_confidence, min_inlier_keypoints: acceptance
    rule (module docstring; negative for the first seven = the model's calibrated value,
    ``RegistrationResult.acceptance``);
    keyframe_* and odometry_fallback:
    see regtr_core.odometry; odometry_prior: "constant_velocity" gives the registrar the
    constant-velocity prediction of each scan's motion as ``initial_guess`` (refined next to the
    network's pose, the better-fitting one wins) or "none"; odometry_method: "local_map" (scan-to-map
    tracking, the network where tracking fails) or "scan_to_scan" (the network on every scan);
    tracking_voxel_size: local-map registration voxel (0 = automatic, regtr_core.tracking);
    min_tracking_fitness, tracking_fitness_ratio: local_map acceptance, ``fitness >= max(min_tracking_fitness,
    tracking_fitness_ratio x median fitness of the last 20 accepted steps)`` with fitness = the fraction of
    the scan's registration points within one voxel of the map (regtr_core.tracking.FitnessGate,
    docs/ODOMETRY.md); relocalize_after: after this many rejected scans in a row (0 = never) the local map
    restarts at the predicted pose of the next rejected scan ("relocalized", covariance kept inflated); seed: random subsampling seed (results are reproducible).
    """

    max_points: int = 20000
    subsample: str = "random"
    voxel_size: float = 0.0
    refine: str = "auto"
    sensor_frames: bool = True
    min_points: int = 16
    min_confidence: float = 0.0
    min_inlier_keypoints: int = 0
    min_fitness: float = -1.0
    max_inlier_rms: float = -1.0
    max_free_space_violation: float = -1.0
    min_translation_conditioning: float = -1.0
    agreed_min_fitness: float = -1.0
    agreed_min_translation_conditioning: float = -1.0
    confirmed_max_inlier_rms: float = -1.0
    keyframe_min_translation: float = 0.0
    keyframe_min_rotation_deg: float = 0.0
    odometry_fallback: str = "constant_velocity"
    odometry_prior: str = "constant_velocity"
    odometry_method: str = "local_map"
    tracking_voxel_size: float = 0.0
    min_tracking_fitness: float = 0.5
    tracking_fitness_ratio: float = 0.85
    relocalize_after: int = 5
    seed: int = 0

    def __post_init__(self) -> None:
        checks = [
            (self.max_points >= 0, "max_points must be >= 0"),
            (self.subsample in SUBSAMPLE_METHODS, f"subsample must be one of {SUBSAMPLE_METHODS}"),
            (self.voxel_size >= 0.0, "voxel_size must be >= 0"),
            (self.refine in REFINE_MODES, f"refine must be one of {REFINE_MODES}"),
            (self.min_points >= 1, "min_points must be >= 1"),
            (0.0 <= self.min_confidence <= 1.0, "min_confidence must be in [0, 1]"),
            (self.min_inlier_keypoints >= 0, "min_inlier_keypoints must be >= 0"),
            *((-1.0 <= getattr(self, key) <= 1.0, f"{key} must be in [-1, 1] (negative: the model's value)")
              for key in RULE_KEYS),
            (self.keyframe_min_translation >= 0.0, "keyframe_min_translation must be >= 0"),
            (self.keyframe_min_rotation_deg >= 0.0, "keyframe_min_rotation_deg must be >= 0"),
            (self.odometry_fallback in FALLBACKS, f"odometry_fallback must be one of {FALLBACKS}"),
            (self.odometry_prior in ODOMETRY_PRIORS, f"odometry_prior must be one of {ODOMETRY_PRIORS}"),
            (self.odometry_method in ODOMETRY_METHODS, f"odometry_method must be one of {ODOMETRY_METHODS}"),
            (self.tracking_voxel_size >= 0.0, "tracking_voxel_size must be >= 0"),
            (0.0 <= self.min_tracking_fitness <= 1.0, "min_tracking_fitness must be in [0, 1]"),
            (0.0 <= self.tracking_fitness_ratio <= 1.0, "tracking_fitness_ratio must be in [0, 1]"),
            (self.relocalize_after >= 0, "relocalize_after must be >= 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)


@dataclass
class RegistrationRecord:
    """Outcome of one pair / scan.

    status: "accepted" | "rejected" | "invalid" | "initial" (first odometry scan); reason: why not
    accepted ("" otherwise). source_* / target_*: header stamps (ns) and frames of the two clouds
    (odometry: source = new scan, target = reference scan). pose: (4,4) float64 source -> target
    (None when invalid / initial); covariance: (6,6) float64 target frame (x y z rx ry rz);
    confidence, inlier_keypoints: the acceptance quantities; result: the ``RegistrationResult``
    (None when invalid / initial); detail: the :class:`Confidence`; num_source_points /
    num_target_points: points given to the registrar; latency_ms: newest input arrival -> done (or
    processing time when arrival is unknown); timings_ms: per stage ("prepare", "register",
    "confidence", "total"; local-map odometry: "prepare", "track", "network" when it ran, "integrate",
    "total") plus the registrar's own stages prefixed "registrar/"; odometry: the
    :class:`OdometryState` after this scan (odometry mode only); pose_source: where the pose came from
    ("network", "initial_guess" — the odometry prior won the registrar's polish —, "local_map" or
    "network+local_map" — the network's pose, tracked on the local map; "" without a pose);
    reverse_confirmed: pair mode accepted the pose because the registration the other way round confirmed it
    (timings_ms then has "reverse").
    """

    status: str
    reason: str
    source_stamp_ns: int
    source_frame: str
    target_stamp_ns: Optional[int] = None
    target_frame: str = ""
    pose: Optional[np.ndarray] = None
    covariance: Optional[np.ndarray] = None
    confidence: float = 0.0
    inlier_keypoints: int = 0
    result: Any = None
    detail: Optional[Confidence] = None
    num_source_points: int = 0
    num_target_points: int = 0
    latency_ms: float = 0.0
    timings_ms: dict = field(default_factory=dict)
    odometry: Optional[OdometryState] = None
    pose_source: str = ""
    reverse_confirmed: bool = False

    @property
    def accepted(self) -> bool:
        """True when a transform is published for this record."""
        return self.status == ACCEPTED


def voxel_indices(xyz: np.ndarray, cell: float) -> np.ndarray:
    """Sorted row indices of the first point of every occupied ``cell``-sized voxel of (N, 3) ``xyz``
    (the voxel rule of ``regtr_core.scale``)."""
    _, first = np.unique(voxel_keys(xyz, cell), return_index=True)
    return np.sort(first)


# Voxel subsampling aims at this fraction of max_points (the count solver lands within 1 % of it).
_VOXEL_AIM = 0.97


def voxel_subsample(xyz: np.ndarray, max_points: int) -> np.ndarray:
    """Rows of (N, 3) ``xyz`` (order kept): the first point of every voxel of a cubic grid with at
    most ``max_points`` occupied cells and, where the data allow, about 96-98 % of that
    (N > max_points >= 1).  The cell comes from ``regtr_core.scale.solve_for_count`` (the bundled
    model's input-scale search) on ``occupied_voxels``, so thin structures (a LiDAR sweep is mostly
    surfaces) keep close to ``max_points``; clouds with fewer distinct points keep all of them.
    """
    extent = float(np.max(column_max(xyz) - column_min(xyz)))
    if extent <= 0.0:
        return xyz[:1]
    try:  # scale s = 1 / cell
        cell = 1.0 / solve_for_count(lambda s: float(occupied_voxels(xyz, 1.0 / s)), _VOXEL_AIM * max_points,
                                     max_points ** (1.0 / 3.0) / extent, extent)
    except RegistrationInputError:  # fewer distinct points than that: keep every distinct point
        return xyz[np.sort(np.unique(xyz, axis=0, return_index=True)[1])]
    kept = voxel_indices(xyz, cell)
    while kept.shape[0] > max_points:  # only if the solver stopped on a bracket narrower than a count step
        cell *= 1.01
        kept = voxel_indices(xyz, cell)
    return xyz[kept]


def subsample(xyz: np.ndarray, max_points: int, method: str, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) -> (min(N, max_points), 3) rows of ``xyz`` (order kept); ``max_points`` 0 = unchanged.

    "random": a seeded uniform draw; "voxel": :func:`voxel_subsample` (at most ``max_points``).
    """
    if max_points <= 0 or xyz.shape[0] <= max_points:
        return xyz
    if method == "voxel":
        return voxel_subsample(xyz, max_points)
    keep = np.sort(rng.choice(xyz.shape[0], size=max_points, replace=False))
    return xyz[keep]


def _timings(result: Any) -> dict:
    raw = getattr(result, "timings_ms", None) or {}
    return {f"registrar/{k}": float(v) for k, v in dict(raw).items()}


def cloud_from_msg(msg: Any, min_points: int = 1, received_ns: Optional[int] = None) -> Cloud:
    """A PointCloud2 (rclpy or rosbags message) -> :class:`Cloud` of its finite points.

    Raises ValueError (``msg_tools.errors.PointCloudFormatError`` for malformed messages,
    RegistrationInputError for fewer than ``min_points`` finite points or a missing header)."""
    from msg_tools.pointcloud2 import read_xyz

    xyz = read_xyz(msg, skip_nans=True)
    if xyz.shape[0] < min_points:
        raise RegistrationInputError(f"{xyz.shape[0]} finite points (< min_points {min_points})")
    try:
        stamp = msg.header.stamp
        return Cloud(xyz, int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec), str(msg.header.frame_id),
                     received_ns)
    except AttributeError as err:
        raise RegistrationInputError(f"message has no header stamp / frame: {err}") from err


class Pipeline:
    """Registration with validation, subsampling, confidence and (optionally) odometry chaining.

    registrar: anything with ``register(src (N,3), tgt (M,3), voxel_size=None, refine=None)`` returning a
    ``regtr_core.RegistrationResult``; the odometry prior is used only when it also takes
    ``initial_guess`` (as ``regtr_core.Registrar`` does).
    """

    def __init__(self, registrar: Any, config: PipelineConfig = PipelineConfig()) -> None:
        self.registrar = registrar
        self.config = config
        register = getattr(registrar, "register", None)
        self._takes_guess = register is not None and "initial_guess" in inspect.signature(register).parameters
        self._rng = np.random.default_rng(config.seed)
        self.odometry = ScanOdometry(config.keyframe_min_translation, config.keyframe_min_rotation_deg,
                                     config.odometry_fallback)
        self.tracker = LocalMapTracker(config.tracking_voxel_size or None)
        self.gate = FitnessGate(config.min_tracking_fitness, config.tracking_fitness_ratio)
        self._rejected_in_row = 0

    def reset(self) -> None:
        """Forget the odometry state (reference scan, pose, velocity, local map) and reseed subsampling."""
        self.odometry.reset()
        self.tracker.reset()
        self.gate.reset()
        self._rejected_in_row = 0
        self._rng = np.random.default_rng(self.config.seed)

    def prepare(self, cloud: Cloud) -> np.ndarray:
        """Finite rows of ``cloud.xyz`` as (N, 3) float32, subsampled to ``max_points``.

        Raises RegistrationInputError (empty, wrong shape, too few finite points)."""
        return subsample(self.finite_points(cloud), self.config.max_points, self.config.subsample, self._rng)

    def finite_points(self, cloud: Cloud) -> np.ndarray:
        """Finite rows of ``cloud.xyz`` as (N, 3) float32 (no subsampling).

        Raises RegistrationInputError (empty, wrong shape, too few finite points)."""
        xyz = np.asarray(cloud.xyz)
        if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.dtype.kind != "f":
            raise RegistrationInputError(f"cloud must be (N, 3) floats, got {xyz.shape} {xyz.dtype}")
        xyz = xyz[finite_row_mask(xyz)].astype(np.float32, copy=False)
        if xyz.shape[0] < self.config.min_points:
            raise RegistrationInputError(
                f"cloud in frame {cloud.frame_id!r} has {xyz.shape[0]} finite points "
                f"(< min_points {self.config.min_points})")
        return xyz

    def _register(self, source: Cloud, target: Cloud, target_xyz: Optional[np.ndarray] = None,
                  initial_guess: Optional[np.ndarray] = None) -> tuple[RegistrationRecord, Optional[np.ndarray],
                                                                       Optional[np.ndarray]]:
        """Register ``source`` -> ``target``; ``target_xyz`` = already prepared target points;
        ``initial_guess`` (4,4) source -> target handed to the registrar (only when given).
        Returns the record and the prepared source and target points (None when invalid)."""
        t0 = time.perf_counter()
        record = RegistrationRecord(INVALID, "", source.stamp_ns, source.frame_id,
                                    target.stamp_ns, target.frame_id)
        src = tgt = None
        try:
            src = self.prepare(source)
            tgt = self.prepare(target) if target_xyz is None else target_xyz
            record.num_source_points, record.num_target_points = src.shape[0], tgt.shape[0]
            t1 = time.perf_counter()
            result = self._registrar_call(src, tgt, **({} if initial_guess is None else
                                                      {"initial_guess": initial_guess}))
            t2 = time.perf_counter()
            pose = np.asarray(result.pose, dtype=np.float64)
            detail = compute_confidence(
                stack_correspondences(*(np.asarray(getattr(result, k)) for k in (
                    "src_keypoints", "src_corr", "src_overlap", "tgt_keypoints", "tgt_corr", "tgt_overlap"))),
                pose)
        except ValueError as exc:  # RegistrationInputError and the registrar's other input errors
            record.reason = f"invalid input: {exc}"
            record.timings_ms = {"total": (time.perf_counter() - t0) * 1e3}
            record.latency_ms = self._latency(record.timings_ms["total"], source, target)
            return record, None, None
        t3 = time.perf_counter()
        record.pose, record.covariance, record.result, record.detail = pose, detail.covariance, result, detail
        record.confidence, record.inlier_keypoints = detail.score, detail.inlier_keypoints
        record.timings_ms = {"prepare": (t1 - t0) * 1e3, "register": (t2 - t1) * 1e3,
                             "confidence": (t3 - t2) * 1e3, "total": (t3 - t0) * 1e3, **_timings(result)}
        record.latency_ms = self._latency(record.timings_ms["total"], source, target)
        record.pose_source = str(getattr(result, "pose_source", "network"))
        self._decide(record, initial_guess is not None)
        return record, src, tgt

    def _registrar_call(self, src: np.ndarray, tgt: np.ndarray, **extra: Any) -> Any:
        """``registrar.register(src, tgt)`` with the configured voxel size, refinement and frames (``extra``: the
        odometry prior)."""
        cfg = self.config
        if not cfg.sensor_frames:
            extra["sensor_frames"] = False
        return self.registrar.register(src, tgt, voxel_size=cfg.voxel_size if cfg.voxel_size > 0 else None,
                                       refine=refine_flag(cfg.refine), **extra)

    def _geometric_rejection(self, result: Any, reverse_confirmed: bool = False) -> str:
        """:func:`regtr_core.acceptance.geometric_rejection` of ``result`` with the thresholds in force."""
        thresholds = rule_thresholds(getattr(result, "acceptance", {}),
                                     *(getattr(self.config, key) for key in RULE_KEYS))
        evidence = (float(getattr(result, key, float("nan")))
                    for key in ("fitness", "inlier_rms_ratio", "free_space_violation", "translation_conditioning"))
        return geometric_rejection(*evidence, bool(getattr(result, "seeds_agree", False)), *thresholds,
                                   reverse_confirmed=reverse_confirmed)

    def _decide(self, record: RegistrationRecord, with_prior: bool, reverse_confirmed: bool = False) -> None:
        """Set ``record.status`` / ``reason`` by the acceptance rule (module docstring) from its result and
        confidence; ``with_prior``: the registrar was given the odometry prior."""
        cfg, detail = self.config, record.detail
        fitness = float(getattr(record.result, "fitness", float("nan")))
        geometric = self._geometric_rejection(record.result, reverse_confirmed)
        # odometry with a motion prior: the pose is the better-fitting of the refined network pose and the
        # refined prediction, so its evidence is geometric only (the ICP inlier fraction)
        geometric_only = with_prior and np.isfinite(fitness)
        if geometric_only:
            record.confidence = fitness
        if geometric:
            record.status, record.reason = REJECTED, geometric
        elif geometric_only:
            record.status = ACCEPTED
        elif detail.score < cfg.min_confidence:
            record.status, record.reason = REJECTED, (
                f"confidence {detail.score:.3f} < min_confidence {cfg.min_confidence:.3f}")
        elif detail.inlier_keypoints < cfg.min_inlier_keypoints:
            record.status, record.reason = REJECTED, (
                f"{detail.inlier_keypoints} confident keypoints < min_inlier_keypoints {cfg.min_inlier_keypoints}")
        else:
            record.status, record.reason = ACCEPTED, ""

    def _confirm_by_reverse(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray,
                            source: Cloud, target: Cloud) -> None:
        """Pair mode: when a confirmation could make the refused ``record`` pass (the geometric rule refuses its
        pose, and would not if it were confirmed: its fitness or conditioning fails, its RMS is within
        ``confirmed_max_inlier_rms``), register the prepared ``tgt`` (M, 3) onto ``src`` (N, 3) and accept the pose
        when the inverse of that pose confirms it (``reverse_confirmed``); else add why not to the reason."""
        result = record.result
        if not self._geometric_rejection(result) or self._geometric_rejection(result, True):
            return  # refused by the confidence tests, or by a test a confirmation does not waive
        t0 = time.perf_counter()
        try:
            reverse = self._registrar_call(tgt, src)
        except ValueError as exc:
            record.reason += f"; the reverse registration failed: {exc}"
            return
        finally:
            record.timings_ms["reverse"] = (time.perf_counter() - t0) * 1e3
            record.timings_ms["total"] += record.timings_ms["reverse"]
            record.latency_ms = self._latency(record.timings_ms["total"], source, target)
        agrees, degrees, distance = reverse_agreement(record.pose, reverse.pose,
                                                       float(getattr(result, "polish_gate", float("nan"))))
        if not agrees:
            record.reason += (f"; the reverse registration does not confirm it ({degrees:.1f} deg, {distance:.3g} "
                              "apart)")
            return
        reason = record.reason
        self._decide(record, False, reverse_confirmed=True)
        record.reverse_confirmed = record.accepted
        if not record.accepted:
            record.reason = f"{reason}; confirmed by the reverse registration, but {record.reason}"

    @staticmethod
    def _latency(processing_ms: float, *clouds: Cloud) -> float:
        arrivals = [c.received_ns for c in clouds if c.received_ns is not None]
        if not arrivals:
            return processing_ms
        return (time.monotonic_ns() - max(arrivals)) * 1e-6

    def register_pair(self, source: Cloud, target: Cloud) -> RegistrationRecord:
        """Pair mode: register ``source`` -> ``target``; pose maps source-frame points into the target frame. A
        refused pose may be confirmed by the registration the other way round (``confirmed_max_inlier_rms``)."""
        record, src, tgt = self._register(source, target)
        if record.status == REJECTED and src is not None:
            self._confirm_by_reverse(record, src, tgt, source, target)
        return record

    def odometry_step(self, scan: Cloud) -> RegistrationRecord:
        """Odometry mode: register ``scan`` (``odometry_method``) and chain it, or hold / predict.

        The first scan (or the first after :meth:`reset`) gives status "initial" with the identity
        pose. A scan whose stamp is not after the previous one is invalid. ``record.odometry`` is set
        for every non-invalid record; invalid scans leave the odometry state untouched.
        """
        last = self.odometry.last
        if last is not None and scan.stamp_ns <= last.stamp_ns:
            ref_scan = self.odometry.reference.payload[0]
            return RegistrationRecord(INVALID, f"stamp {scan.stamp_ns} not after the previous scan "
                                      f"{last.stamp_ns}", scan.stamp_ns, scan.frame_id,
                                      ref_scan.stamp_ns, ref_scan.frame_id)
        if self.config.odometry_method == "local_map":
            return self._local_map_step(scan)
        return self._scan_to_scan_step(scan)

    def _initial_step(self, scan: Cloud, full: Optional[np.ndarray] = None) -> RegistrationRecord:
        """Start the odometry at ``scan`` (``full`` = its finite points: also starts the local map; the
        network's subsampled copy is then made only if the network runs, as for every local-map step)."""
        try:
            if full is None:
                xyz = self.prepare(scan)
                count = xyz.shape[0]
            else:
                self.tracker.integrate(self.tracker.downsample(full), np.eye(4))
                xyz, count = None, full.shape[0]
        except RegistrationInputError as exc:
            self.tracker.reset()
            return RegistrationRecord(INVALID, f"invalid input: {exc}", scan.stamp_ns, scan.frame_id)
        state = self.odometry.initialize(scan.stamp_ns, (scan, xyz))
        return RegistrationRecord(INITIAL, "", scan.stamp_ns, scan.frame_id, scan.stamp_ns, scan.frame_id,
                                  pose=np.eye(4), num_source_points=count, odometry=state)

    def _scan_to_scan_step(self, scan: Cloud) -> RegistrationRecord:
        """The network on ``scan`` against the reference scan (with the constant-velocity prior)."""
        ref = self.odometry.reference
        if ref is None:
            return self._initial_step(scan)
        ref_scan, ref_xyz = ref.payload
        use_prior = self._takes_guess and self.config.odometry_prior == "constant_velocity"
        guess = self.odometry.predict(scan.stamp_ns) if use_prior else None
        record, xyz, _ = self._register(scan, ref_scan, target_xyz=ref_xyz, initial_guess=guess)
        if record.status == ACCEPTED:
            record.odometry = self.odometry.update(scan.stamp_ns, record.pose, (scan, xyz), record.covariance)
        elif record.status == REJECTED:
            record.odometry = self.odometry.reject(scan.stamp_ns)
        return record

    def _local_map_step(self, scan: Cloud) -> RegistrationRecord:
        """Track ``scan`` on the local map from the motion prediction; the network where that fails."""
        t0 = time.perf_counter()
        try:
            full = self.finite_points(scan)
        except RegistrationInputError as exc:
            return RegistrationRecord(INVALID, f"invalid input: {exc}", scan.stamp_ns, scan.frame_id,
                                      timings_ms={"total": (time.perf_counter() - t0) * 1e3})
        ref = self.odometry.reference
        if ref is None:
            return self._initial_step(scan, full)
        ref_scan = ref.payload[0]
        cfg = self.config
        record = RegistrationRecord(INVALID, "", scan.stamp_ns, scan.frame_id, ref_scan.stamp_ns, ref_scan.frame_id,
                                    num_source_points=int(full.shape[0]))
        timings = {"prepare": (time.perf_counter() - t0) * 1e3}
        predicted = self.odometry.predict(scan.stamp_ns)
        try:
            t1 = time.perf_counter()
            points = self.tracker.downsample(full)
            track = self.tracker.align(points, ref.pose @ (np.eye(4) if predicted is None else predicted))
            timings["track"] = (time.perf_counter() - t1) * 1e3
            record.pose_source = "local_map"
            self.gate.floor, self.gate.ratio = cfg.min_tracking_fitness, cfg.tracking_fitness_ratio
            first_motion_unsure = predicted is None and track.fitness < FIRST_MOTION_FITNESS
            if first_motion_unsure or not self.gate.accepts(track.fitness):
                track = self._network_rescue(scan, points, track, predicted, record, timings)
        except RegistrationInputError as exc:
            record.reason = f"invalid input: {exc}"
            record.timings_ms = {**timings, "total": (time.perf_counter() - t0) * 1e3}
            record.latency_ms = self._latency(record.timings_ms["total"], scan)
            return record
        relative = np.linalg.inv(ref.pose) @ track.pose
        rot_ref = np.kron(np.eye(2), ref.pose[:3, :3].T)  # odom-frame covariance -> reference frame
        record.pose, record.covariance = relative, rot_ref @ track.covariance @ rot_ref.T
        record.confidence = track.fitness
        if self.gate.accepts(track.fitness):
            record.status = ACCEPTED
            self.gate.record(track.fitness)
            self._rejected_in_row = 0
            # the network's copy of the scan is subsampled only if the network ever needs it
            record.odometry = self.odometry.update(scan.stamp_ns, relative, (scan, None), record.covariance)
            t2 = time.perf_counter()
            self.tracker.integrate(points, track.pose)
            timings["integrate"] = (time.perf_counter() - t2) * 1e3
        elif cfg.relocalize_after and self._rejected_in_row >= cfg.relocalize_after:
            record.status, record.reason = REJECTED, (
                f"track lost for {self._rejected_in_row} scans (fitness {track.fitness:.3f}): local map restarted at "
                f"the predicted pose")
            predicted_state = self.odometry.reject(scan.stamp_ns)
            record.odometry = self.odometry.restart_at(scan.stamp_ns, predicted_state.pose, (scan, None),
                                                       predicted_state.covariance)
            self.tracker.restart(points, predicted_state.pose)
            self.gate.reset()
            self._rejected_in_row = 0
        else:
            self._rejected_in_row += 1
            record.status, record.reason = REJECTED, (
                f"local-map fitness {track.fitness:.3f} < threshold {self.gate.threshold:.3f} (min_tracking_fitness "
                f"{cfg.min_tracking_fitness:.2f}, tracking_fitness_ratio {cfg.tracking_fitness_ratio:.2f} x recent)")
            record.odometry = self.odometry.reject(scan.stamp_ns)
        record.timings_ms = {**timings, "total": (time.perf_counter() - t0) * 1e3, **_timings(record.result)}
        record.latency_ms = self._latency(record.timings_ms["total"], scan)
        return record

    def _network_rescue(self, scan: Cloud, points: ScanPoints, track: TrackResult, predicted: Optional[np.ndarray],
                        record: RegistrationRecord, timings: dict) -> TrackResult:
        """The network's pose of ``scan`` against the reference scan, the reference pose itself (no motion) and
        the motion prediction, each tracked on the local map with wide correspondences first; returns whichever
        of them and ``track`` fits the map best (and notes the network's result and the winner in ``record``)."""
        ref = self.odometry.reference
        ref_scan, ref_xyz = ref.payload
        t0 = time.perf_counter()
        if ref_xyz is None:
            ref_xyz = self.prepare(ref_scan)
        guess = predicted if self._takes_guess and self.config.odometry_prior == "constant_velocity" else None
        net, _, _ = self._register(scan, ref_scan, target_xyz=ref_xyz, initial_guess=guess)
        timings["network"] = (time.perf_counter() - t0) * 1e3
        if net.pose is None:
            return track
        record.result, record.detail = net.result, net.detail
        record.inlier_keypoints = net.inlier_keypoints
        # the network's pose, the refused prediction again and no motion since the reference, each with wide
        # correspondences first
        seeds = [("network+local_map", ref.pose @ net.pose), ("local_map", ref.pose)]
        if predicted is not None:
            seeds.append(("local_map", ref.pose @ predicted))
        for source, seed in seeds:
            rescued = self.tracker.align(points, seed, wide=True)
            if rescued.fitness > track.fitness:
                record.pose_source, track = source, rescued
        return track
