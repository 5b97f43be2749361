"""Run a method over evaluation inputs: REGTR through :class:`regtr_core.inference.pipeline.Pipeline` (the node's
processing), or a baseline of :mod:`regtr_core.evaluation.baselines` on the same prepared clouds.

Every method sees exactly the same clouds: a baseline runner prepares them with a PairRegistration of the
same :class:`PipelineConfig` (finite rows, seeded subsampling to ``max_points``) in the same call
order as the REGTR pipeline (pair: source then target; odometry: each scan once).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional

import numpy as np

from regtr_core.evaluation import metrics
from regtr_core.inference.arrays import finite_row_mask
from regtr_core.evaluation.baselines import OdometryMethod, PairMethod
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.pair_registration import PairRegistration
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, INITIAL, INVALID, Cloud

# overlap radius = OVERLAP_FACTOR x first_subsampling_dl (3DMatch: 1.5 x 0.025 = 0.0375 m, spec §11)
OVERLAP_FACTOR = 1.5


@dataclass
class PairOutcome:
    """One registered pair. pose (4, 4) source -> target (None when invalid); confidence nan when the
    method has none; corr_errors: predicted-correspondence errors of keypoints inside the GT overlap
    (both directions; empty without GT or keypoints); pose_source: the method that produced the pose
    (``RegistrationRecord.pose_source``; "" for baselines)."""

    source_stamp_ns: int
    target_stamp_ns: int
    status: str
    pose: Optional[np.ndarray]
    confidence: float
    accepted: bool
    latency_ms: float
    time_ms: float
    reason: str = ""
    corr_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pose_source: str = ""


@dataclass
class ScanOutcome:
    """One odometry scan: pose (4, 4) sensor -> odom (None when invalid)."""

    stamp_ns: int
    frame_id: str
    status: str
    pose: Optional[np.ndarray]
    confidence: float
    accepted: bool
    latency_ms: float
    time_ms: float
    reason: str = ""


def finite_rows(xyz: np.ndarray) -> np.ndarray:
    """Rows of an (N, 3) array without NaN / inf."""
    xyz = np.asarray(xyz)
    return xyz[finite_row_mask(xyz)]


def gt_correspondence_errors(result: Any, src_xyz: np.ndarray, tgt_xyz: np.ndarray, pose_gt: np.ndarray,
                             radius: float) -> np.ndarray:
    """Errors of predicted correspondences (src keypoints -> target frame and tgt keypoints -> source
    frame) for keypoints inside the GT overlap (a point of the other, full cloud within ``radius``)."""
    inv = metrics.invert_poses(pose_gt)
    parts = []
    for kp, corr, other, pose in ((result.src_keypoints, result.src_corr, tgt_xyz, pose_gt),
                                  (result.tgt_keypoints, result.tgt_corr, src_xyz, inv)):
        kp = np.asarray(kp, dtype=np.float64)
        if len(kp) == 0:
            continue
        mask = metrics.overlap_mask(kp, other, pose, radius)
        parts.append(metrics.correspondence_errors(kp[mask], np.asarray(corr)[mask], pose))
    return np.concatenate(parts) if parts else np.zeros(0)


class RegtrRunner:
    """REGTR via the node's pipeline. ``overlap_radius`` None = OVERLAP_FACTOR x the model's first
    subsampling size in input units."""

    def __init__(self, registrar: Any, config: PipelineConfig, overlap_radius: Optional[float] = None) -> None:
        self.name = "regtr"
        self.pipeline = Pipeline(registrar, config)
        self.overlap_radius = overlap_radius

    def reset(self) -> None:
        """Start a new sequence (odometry state, subsampling seed)."""
        self.pipeline.reset()

    def pair(self, source: Cloud, target: Cloud, pose_gt: Optional[np.ndarray]) -> PairOutcome:
        """Register one pair; with ``pose_gt`` also the GT-overlap correspondence errors."""
        record = self.pipeline.register_pair(source, target)
        corr = np.zeros(0)
        if record.result is not None and pose_gt is not None:
            radius = self.overlap_radius or (OVERLAP_FACTOR * self.pipeline.registrar.config.first_subsampling_dl
                                             / float(getattr(record.result, "scale", 1.0)))
            corr = gt_correspondence_errors(record.result, finite_rows(source.xyz), finite_rows(target.xyz),
                                            pose_gt, radius)
        return PairOutcome(source.stamp_ns, target.stamp_ns, record.status, record.pose,
                           float(record.confidence) if record.result is not None else float("nan"),
                           record.accepted, record.latency_ms, record.timings_ms.get("total", 0.0),
                           record.reason, corr, record.pose_source)

    def scan(self, cloud: Cloud) -> ScanOutcome:
        """One odometry step (scan against the reference scan, chained)."""
        record = self.pipeline.odometry_step(cloud)
        pose = None if record.odometry is None else record.odometry.pose
        return ScanOutcome(cloud.stamp_ns, cloud.frame_id, record.status, pose,
                           float(record.confidence) if record.result is not None else float("nan"),
                           record.status in (ACCEPTED, INITIAL), record.latency_ms,
                           record.timings_ms.get("total", 0.0), record.reason)


class BaselineRunner:
    """A baseline on the clouds the REGTR pipeline would see (same preparation, same order).

    Pair mode uses the pair method; odometry uses ``odometry`` (a native odometry method such as
    KISS-ICP, or a pair method chained by :class:`regtr_core.evaluation.baselines.PairwiseOdometry`). Baselines
    have no confidence: every valid result counts as accepted.
    """

    def __init__(self, name: str, config: PipelineConfig, pair: Optional[PairMethod] = None,
                 odometry: Optional[OdometryMethod] = None) -> None:
        self.name = name
        self.config = config
        self.pair_method, self.odometry_method = pair, odometry
        self._prep = PairRegistration(None, config)

    def reset(self) -> None:
        """Start a new sequence."""
        self._prep.reset()
        if self.odometry_method is not None:
            self.odometry_method.reset()

    def pair(self, source: Cloud, target: Cloud, pose_gt: Optional[np.ndarray]) -> PairOutcome:
        """Register one pair with the pair method (``pose_gt`` unused: no keypoints)."""
        if self.pair_method is None:
            raise ValueError(f"method {self.name!r} has no pair mode")
        t0 = time.perf_counter()
        try:
            src, tgt = self._prep.prepare(source), self._prep.prepare(target)
            pose, ms = self.pair_method.register(src, tgt)
        except RegistrationInputError as exc:
            elapsed = (time.perf_counter() - t0) * 1e3
            return PairOutcome(source.stamp_ns, target.stamp_ns, INVALID, None, float("nan"), False, elapsed, elapsed,
                               f"invalid input: {exc}")
        elapsed = (time.perf_counter() - t0) * 1e3
        return PairOutcome(source.stamp_ns, target.stamp_ns, ACCEPTED, pose, float("nan"), True, elapsed, ms)

    def scan(self, cloud: Cloud) -> ScanOutcome:
        """Feed one scan (all its finite points, as REGTR's local-map tracking gets) to the odometry method."""
        if self.odometry_method is None:
            raise ValueError(f"method {self.name!r} has no odometry mode")
        t0 = time.perf_counter()
        try:
            pose, ms = self.odometry_method.step(self._prep.finite_points(cloud), cloud.stamp_ns * 1e-9)
        except RegistrationInputError as exc:
            elapsed = (time.perf_counter() - t0) * 1e3
            return ScanOutcome(cloud.stamp_ns, cloud.frame_id, INVALID, None, float("nan"), False, elapsed, elapsed,
                               f"invalid input: {exc}")
        elapsed = (time.perf_counter() - t0) * 1e3
        return ScanOutcome(cloud.stamp_ns, cloud.frame_id, ACCEPTED, pose, float("nan"), True, elapsed, ms)


def run_pairs(runner: Any, pairs: list[tuple[Cloud, Cloud]], gt_poses: Optional[np.ndarray],
              show_progress: bool = True) -> list[PairOutcome]:
    """``runner.pair`` over all pairs (tqdm bar named after the runner)."""
    from tqdm import tqdm

    runner.reset()
    gts = [None] * len(pairs) if gt_poses is None else list(gt_poses)
    bar = tqdm(zip(pairs, gts), total=len(pairs), desc=f"{runner.name} pairs", unit="pair", disable=not show_progress)
    return [runner.pair(src, tgt, gt) for (src, tgt), gt in bar]


def run_scans(runner: Any, scans: Iterable[Cloud], total: int, show_progress: bool = True) -> list[ScanOutcome]:
    """``runner.scan`` over the scans in order (tqdm bar)."""
    from tqdm import tqdm

    runner.reset()
    return [runner.scan(cloud) for cloud in
            tqdm(scans, total=total, desc=f"{runner.name} scans", unit="scan", disable=not show_progress)]
