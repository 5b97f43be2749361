"""Streams of real sweeps with a jump, for the odometry's jump recovery (numpy only, no torch): a block of sweeps
removed while the stamps go on as if nothing happened (the sensor moved while the node was down), optionally
every later sweep turned about the sensor's z axis (a kidnap-like change of heading), or a scan of an unrelated
place inserted (recovery must refuse it). Used by ``benchmarks/eval_jump_recovery.py`` and
``test/test_jump_recovery.py``; docs/ODOMETRY.md, "Jump recovery".

Frames: sweeps (N, 3) are in their sensor frame; poses (4, 4) ``T_odom_sensor`` are those of the odometry of the
full stream (the *reference*, there is no ground truth). A sweep turned by ``yaw_pose(deg)`` (points
``p' = R p``) has the sensor pose ``T_odom_sensor @ R^-1`` in the reference's odom frame (:func:`expected_pose`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from regtr_core.evaluation.metrics import yaw_pose

#: an accepted pose after the jump farther than this from the reference (m) is a wrong relocalisation
WRONG_RELOCALISATION_M = 0.5


@dataclass(frozen=True)
class JumpCase:
    """The sweeps ``0 .. last``, then (``foreign``, if any: one scan of an unrelated place, (M, 3) in its sensor
    frame), then the sweeps ``resume .. resume + after - 1``, every one of those turned by ``yaw_deg`` about the
    sensor z axis; ``name`` for tables."""

    name: str
    last: int
    resume: int
    after: int
    yaw_deg: float = 0.0
    foreign: Optional[np.ndarray] = None


@dataclass(frozen=True)
class StreamItem:
    """One scan of a jump stream: ``index`` of the reference sweep (None for the foreign scan), ``xyz`` (N, 3)
    float32 in its sensor frame, ``after_jump``: it comes after the removed block."""

    index: Optional[int]
    xyz: np.ndarray
    after_jump: bool


@dataclass(frozen=True)
class JumpScore:
    """How the odometry came through one :class:`JumpCase`.

    jump_m / jump_deg: the sensor's motion from sweep ``last`` to sweep ``resume`` (reference, with the turn);
    recovered_after: the position after the jump (1 = its first sweep) of the first accepted sweep, None when
    none was; max_error_m / max_error_deg: worst pose error vs :func:`expected_pose` over the accepted and
    predicted poses from that sweep on (nan when not recovered); wrong: accepted scans after the jump (the
    foreign one included) farther than WRONG_RELOCALISATION_M from where they belong (the foreign scan belongs
    nowhere: accepting it is wrong), counted until the local map's restart (``relocalize_after``: after it the
    odometry knowingly carries the offset of the lost stretch); restarted_after: the position of that restart
    (None without one); flagged: scans after the jump that were not accepted (predicted and flagged);
    recovery_ms: total time of the recovering step (nan when not recovered); sources: the ``pose_source`` of each
    scan after the jump ("-" when refused)."""

    jump_m: float
    jump_deg: float
    recovered_after: Optional[int]
    max_error_m: float
    max_error_deg: float
    wrong: int
    restarted_after: Optional[int]
    flagged: int
    recovery_ms: float
    sources: tuple[str, ...]


def resume_for_jump(positions: np.ndarray, last: int, metres: float) -> int:
    """The sweep to resume at for a jump of at most ``metres`` from sweep ``last``: the latest one whose
    reference position (``positions`` (F, 3)) is within ``metres`` of sweep ``last``'s (at least ``last + 1``)."""
    distance = np.linalg.norm(positions[last + 1:] - positions[last], axis=1)
    within = np.flatnonzero(distance <= metres)
    return last + 1 + (int(within[-1]) if within.size else 0)


def jump_stream(sweeps: Sequence[np.ndarray], case: JumpCase) -> list[StreamItem]:
    """The scans of ``case`` in stream order (the caller stamps them at a regular period, as if none were
    missing). :func:`full_stream` is the stream without a jump."""
    turn = yaw_pose(case.yaw_deg)[:3, :3].astype(np.float32)
    items = [StreamItem(k, sweeps[k], False) for k in range(case.last + 1)]
    if case.foreign is not None:
        items.append(StreamItem(None, np.asarray(case.foreign, dtype=np.float32), True))
    end = min(len(sweeps), case.resume + case.after)
    items += [StreamItem(k, sweeps[k] @ turn.T if case.yaw_deg else sweeps[k], True)
              for k in range(case.resume, end)]
    return items


def full_stream(sweeps: Sequence[np.ndarray]) -> list[StreamItem]:
    """Every sweep in order, no jump (the reference run)."""
    return [StreamItem(k, xyz, False) for k, xyz in enumerate(sweeps)]


def expected_pose(reference: Sequence[np.ndarray], index: int, case: JumpCase) -> np.ndarray:
    """(4, 4) where sweep ``index`` of ``case`` belongs in the reference's odom frame (turned sweeps: the
    reference pose composed with the inverse turn)."""
    if index >= case.resume and case.yaw_deg:
        return reference[index] @ np.linalg.inv(yaw_pose(case.yaw_deg))
    return reference[index]


def pose_error(pose: np.ndarray, expected: np.ndarray) -> tuple[float, float]:
    """(position error, rotation error in degrees) of ``pose`` against ``expected``, both (4, 4)."""
    delta = np.linalg.inv(expected) @ pose
    cos = np.clip((np.trace(delta[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.linalg.norm(pose[:3, 3] - expected[:3, 3])), float(np.degrees(np.arccos(cos)))


def score(items: Sequence[StreamItem], records: Sequence, reference: Sequence[np.ndarray],
          case: JumpCase) -> JumpScore:
    """Score the odometry ``records`` (one ``RegistrationRecord`` per item of ``items``, each with its
    ``odometry`` state) of ``case`` against ``reference``."""
    jump_m, jump_deg = pose_error(expected_pose(reference, case.resume, case), reference[case.last])
    recovered, restarted, errors, wrong, flagged, recovery_ms, sources = None, None, [], 0, 0, float("nan"), []
    position = 0
    for item, record in zip(items, records):
        if not item.after_jump:
            continue
        accepted = record.status == "accepted"
        sources.append(record.pose_source if accepted else "-")
        flagged += not accepted
        if item.index is None:
            wrong += accepted
            continue
        position += 1
        if not accepted and record.odometry.status == "relocalized" and restarted is None:
            restarted = position  # the local map restarted at the predicted pose: the offset is known and kept
        error = pose_error(record.odometry.pose, expected_pose(reference, item.index, case))
        wrong += accepted and restarted is None and error[0] > WRONG_RELOCALISATION_M
        if recovered is None and restarted is None and accepted:
            recovered, recovery_ms = position, float(record.timings_ms.get("total", float("nan")))
        if recovered is not None:
            errors.append(error)
    worst = np.max(errors, axis=0) if errors else (float("nan"), float("nan"))
    return JumpScore(jump_m, jump_deg, recovered, float(worst[0]), float(worst[1]), wrong, restarted, flagged,
                     recovery_ms, tuple(sources))


def run_stream(step: Callable, items: Sequence[StreamItem], frame_id: str = "lidar", start_ns: int = 10 ** 9,
               period_ns: int = 10 ** 8, progress: Optional[Callable] = None) -> list:
    """``step(Cloud)`` (e.g. ``Pipeline.odometry_step`` of a fresh pipeline) on every item; the sweeps stamped at
    ``start_ns + i period_ns`` (i counting the sweeps only: the removed block costs no time), the foreign scan
    half a period after the sweep before it (an extra scan, not a missing sweep). Returns the records.
    ``progress``: called with the item count after each item."""
    from regtr_core.inference.records import Cloud  # numpy only

    records, sweeps = [], 0
    for item in items:
        stamp = start_ns + (sweeps * period_ns if item.index is not None else (sweeps - 1) * period_ns + period_ns // 2)
        sweeps += item.index is not None
        records.append(step(Cloud(item.xyz, stamp, frame_id)))
        if progress is not None:
            progress(1)
    return records
