"""What the pair registration and the odometry take and give: :class:`Cloud` in, :class:`RegistrationRecord` out.

Stamps are integer nanoseconds (``sec * 10**9 + nanosec``); ``received_ns`` are ``time.monotonic_ns()`` arrival
times used for latency.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from regtr_core.inference.confidence import Confidence
from regtr_core.inference.odometry import OdometryState

ACCEPTED, REJECTED, INVALID, INITIAL = "accepted", "rejected", "invalid", "initial"


@dataclass(frozen=True)
class Cloud:
    """One input cloud: ``xyz`` (N, 3) float32 in ``frame_id``, header stamp ``stamp_ns``,
    arrival time ``received_ns`` (``time.monotonic_ns()``; None = unknown)."""

    xyz: np.ndarray
    stamp_ns: int
    frame_id: str
    received_ns: Optional[int] = None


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
    "confidence", "total", "search" / "reverse" / "fallback" when those ran; local-map odometry: "prepare", "track", "network" / "global" when they ran, "integrate",
    "total"; pair mode also "rescale" / "turn" when the network registered the pair again at another input scale /
    with the source turned) plus the
    registrar's own stages prefixed "registrar/"; odometry: the
    :class:`OdometryState` after this scan (odometry mode only); pose_source: where the pose came from
    ("network", "initial_guess" — the odometry prior won the registrar's polish —, "local_map" or
    "network+local_map" — the network's pose, tracked on the local map —, "network+search" — pair mode's search of
    an outdoor-size pair around the network's poses at several headings —, "network+rescale" — pair mode's network
    registration at another input scale of a pair whose first pose was refused —, "network+turn" — the same with the
    source turned about its camera's vertical axis, confirmed by a second registration —, "global+local_map" — the odometry's
    jump recovery: the pair pipeline's pose against the reference scan without a prior, tracked on the local map
    (timings_ms then has "global") —, "fpfh_sc2" / "fpfh_ransac" — pair mode's classical
    fallback, :mod:`regtr_core.inference.classical_fallback`, the network's pose having been refused —,
    "fpfh_ransac+exhaustive" — pair mode's last, opt-in step: FPFH + RANSAC at the baseline's budget; "" without
    a pose);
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

    def finish(self, timings_ms: dict, *clouds: Cloud) -> None:
        """Set ``timings_ms`` (with "total") and ``latency_ms``: newest arrival of ``clouds`` -> now, or the
        total processing time when no arrival is known."""
        self.timings_ms = timings_ms
        arrivals = [c.received_ns for c in clouds if c.received_ns is not None]
        self.latency_ms = (time.monotonic_ns() - max(arrivals)) * 1e-6 if arrivals else timings_ms["total"]


def registrar_timings(result: Any) -> dict:
    """The registrar's own stage timings of ``result`` (ms), keys prefixed "registrar/"."""
    raw = getattr(result, "timings_ms", None) or {}
    return {f"registrar/{k}": float(v) for k, v in dict(raw).items()}
