"""Relocalisation: one sweep registered against a given reference cloud or the odometry's current keyframe, with the
pair registration and its acceptance rule (:meth:`regtr_core.inference.pipeline.Pipeline.register_pair`), so that
a stack can find the sensor in a known map (an initial pose) or check the odometry after a lost track.

* :func:`against_reference`: the sweep (source) in the frame of a reference cloud (target), e.g. a map crop.
* :func:`against_keyframe`: the sweep against the odometry's current keyframe scan; the record's ``odometry``
  is then the pose the sweep would have in the odometry frame (chained from the keyframe, not chained into the
  odometry: nothing of the odometry state changes).
* :func:`describe`: one line saying what a relocalisation record found (the node's service answer).

Both return a :class:`~regtr_core.inference.records.RegistrationRecord` and never raise for bad data. They use the
pipeline's own pair registration (same registrar, thresholds and random subsampling stream); like the pipeline they
are not thread-safe: call them on the thread that runs the pipeline.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

from regtr_core.inference.odometry import OdometryState, chain_covariance
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.records import ACCEPTED, INVALID, Cloud, RegistrationRecord

#: ``OdometryState.status`` of a keyframe relocalisation, as of the local map's restart (the pose was found anew)
RELOCALIZED_STATUS = "relocalized"


def against_reference(pipeline: Pipeline, sweep: Cloud, reference: Cloud) -> RegistrationRecord:
    """Register ``sweep`` (N, 3, its sensor frame) onto ``reference`` (M, 3, its own frame, e.g. a map crop).

    The record's pose (4, 4) maps sweep points into the reference frame (the sweep's sensor pose in that frame),
    its covariance (6, 6) is in the reference frame; accepted or not by the pair acceptance rule."""
    return pipeline.register_pair(sweep, reference)


def against_keyframe(pipeline: Pipeline, sweep: Cloud) -> RegistrationRecord:
    """Register ``sweep`` onto the odometry's current keyframe scan (odometry mode).

    The record's pose is sweep -> keyframe scan (4, 4), as a pair; when it is accepted, ``record.odometry`` is the
    :class:`OdometryState` of the sweep's sensor in the odometry frame, ``T_odom_kf @ pose``, with the keyframe's
    covariance chained (status :data:`RELOCALIZED_STATUS`, zero twist, not a keyframe). Invalid without a keyframe
    or when ``sweep`` is not newer than it (the keyframe itself: nothing to relocalise against)."""
    keyframe = pipeline.frames.chain.reference
    if keyframe is None:
        return RegistrationRecord(INVALID, "no odometry keyframe yet (no scan since start or reset)",
                                  sweep.stamp_ns, sweep.frame_id)
    scan = keyframe.payload[0]
    if sweep.stamp_ns <= keyframe.stamp_ns:
        return RegistrationRecord(INVALID, f"the newest sweep (stamp {sweep.stamp_ns}) is not newer than the "
                                  f"odometry's keyframe (stamp {keyframe.stamp_ns}): nothing to relocalise against",
                                  sweep.stamp_ns, sweep.frame_id, keyframe.stamp_ns, scan.frame_id)
    record = pipeline.register_pair(sweep, scan)
    if record.status == ACCEPTED:
        pose = keyframe.pose @ record.pose
        covariance = chain_covariance(keyframe.pose, keyframe.covariance, record.pose, record.covariance)
        record.odometry = OdometryState(sweep.stamp_ns, pose, np.zeros(6), RELOCALIZED_STATUS, False, covariance)
    return record


def describe(record: RegistrationRecord, frame_id: str, pose: Optional[np.ndarray], child: str) -> str:
    """One line on a relocalisation ``record``: "accepted: pose of <child> in <frame_id> at stamp <ns>: xyz [x, y,
    z] quaternion [qx, qy, qz, qw]" with ``pose`` (4, 4) the one published, else its status and reason."""
    if record.status != ACCEPTED:
        return f"{record.status}: {record.reason}"
    xyz = ", ".join(f"{v:.4f}" for v in pose[:3, 3])
    quat = ", ".join(f"{v:.5f}" for v in Rotation.from_matrix(pose[:3, :3]).as_quat())
    return (f"accepted: pose of {child} in {frame_id} at stamp {record.source_stamp_ns}: "
            f"xyz [{xyz}] quaternion [{quat}]")
