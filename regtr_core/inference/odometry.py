"""Scan-to-scan (or scan-to-keyframe) odometry by chaining pairwise registrations. No ROS, no torch.

Frames: ``odom`` is the frame of the first scan; every pose here is ``T_odom_base`` (4x4 float64),
the pose of a scan's sensor frame in ``odom`` (maps scan-frame points into ``odom``). A
registration of a new scan (source) against the reference scan (target) gives
``T_ref_scan`` (source -> target), so ``T_odom_scan = T_odom_ref @ T_ref_scan``.

Rejected registrations are never chained; the reported pose is then either the last pose
(``fallback="hold"``, twist zero) or a constant-velocity prediction from the last two chained
scans (``fallback="constant_velocity"``). The reference is kept, so the next scan is registered
against the last good reference again. Either way the covariance of a reported-but-unmeasured pose
grows: :func:`prediction_noise` of the motion since the last chained scan is added to that scan's
covariance (docs/ODOMETRY.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

FALLBACKS = ("hold", "constant_velocity")
#: standard deviation of an unmeasured (predicted / held) motion: this fraction of its size, plus a floor
PREDICTION_NOISE_FRACTION = 0.5
PREDICTION_NOISE_FLOOR = (0.05, np.radians(1.0))  # (translation units, rad) per predicted scan


@dataclass(frozen=True)
class Keyframe:
    """The scan new scans are registered against: stamp (ns), pose ``T_odom_ref`` (4,4), payload
    (the cloud), covariance (6,6) of the pose in odom."""

    stamp_ns: int
    pose: np.ndarray
    payload: Any
    covariance: np.ndarray


@dataclass(frozen=True)
class OdometryState:
    """Odometry after one scan.

    pose: (4,4) float64 ``T_odom_base``; twist: (6,) float64 (vx, vy, vz, wx, wy, wz) in the base frame,
    units/s and rad/s; status: "initial" | "chained" | "held" | "predicted" | "relocalized"; keyframe: whether this
    scan became the new reference; covariance: (6,6) float64 of the pose, (x y z rx ry rz) in the
    odom frame, accumulated over the chain (zeros at the first scan).
    """

    stamp_ns: int
    pose: np.ndarray
    twist: np.ndarray
    status: str
    keyframe: bool
    covariance: np.ndarray


def skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) cross-product matrix of a (3,) vector: ``skew(v) @ w == np.cross(v, w)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def chain_covariance(ref_pose: np.ndarray, ref_cov: np.ndarray, relative: np.ndarray,
                     relative_cov: np.ndarray) -> np.ndarray:
    """First-order covariance (6,6, odom frame) of ``ref_pose @ relative``.

    Both covariances use the perturbation ``R' = exp([dtheta]x) R, t' = t + dt`` of their parent
    frame (odom for the reference, the reference frame for ``relative``).
    """
    rot = ref_pose[:3, :3]
    lever = rot @ relative[:3, 3]
    jac_ref = np.eye(6)
    jac_ref[:3, 3:] = -skew(lever)
    adj = np.kron(np.eye(2), rot)
    return jac_ref @ ref_cov @ jac_ref.T + adj @ relative_cov @ adj.T


def adjoint(transform: np.ndarray) -> np.ndarray:
    """(6, 6) adjoint of a rigid transform (4, 4) for (x y z rx ry rz) twists / perturbations."""
    rot = transform[:3, :3]
    out = np.kron(np.eye(2), rot)
    out[:3, 3:] = skew(transform[:3, 3]) @ rot
    return out


def in_base_frame(state: OdometryState, base_to_sensor: np.ndarray) -> OdometryState:
    """The sensor odometry ``state`` as odometry of the robot base (REP 105).

    base_to_sensor: (4, 4) ``T_base_sensor``, static. The sensor odometry's frame is the sensor at the first
    scan; the base odometry's (odom) frame is the base at the first scan, so
    ``T_odom_base = T_bs T_s0_s T_bs^-1``. The body twist and the (odom-frame) covariance move with the adjoint.
    """
    inv = np.linalg.inv(base_to_sensor)
    ad = adjoint(base_to_sensor)
    return OdometryState(state.stamp_ns, base_to_sensor @ state.pose @ inv, ad @ state.twist, state.status,
                         state.keyframe, ad @ state.covariance @ ad.T)


def prediction_noise(delta: np.ndarray, steps: int) -> np.ndarray:
    """(6, 6) diagonal covariance (x y z rx ry rz) of an unmeasured motion ``delta`` (4, 4) over ``steps``
    predicted scans: per axis (PREDICTION_NOISE_FRACTION x |motion| + steps x floor)^2."""
    trans, rot_deg = relative_motion(delta)
    sigma_t = PREDICTION_NOISE_FRACTION * trans + steps * PREDICTION_NOISE_FLOOR[0]
    sigma_r = PREDICTION_NOISE_FRACTION * np.radians(rot_deg) + steps * PREDICTION_NOISE_FLOOR[1]
    return np.diag([sigma_t ** 2] * 3 + [sigma_r ** 2] * 3)


def relative_motion(delta: np.ndarray) -> tuple[float, float]:
    """(translation norm, rotation angle in degrees) of a 4x4 rigid transform."""
    angle = np.degrees(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(delta[:3, 3])), float(angle)


def twist_between(pose_a: np.ndarray, pose_b: np.ndarray, dt_s: float) -> np.ndarray:
    """Body-frame (6,) twist moving ``pose_a`` to ``pose_b`` in ``dt_s`` seconds; zeros if dt_s <= 0."""
    if dt_s <= 0.0:
        return np.zeros(6)
    delta = np.linalg.inv(pose_a) @ pose_b
    rotvec = Rotation.from_matrix(delta[:3, :3]).as_rotvec()
    return np.concatenate([delta[:3, 3], rotvec]) / dt_s


def apply_twist(pose: np.ndarray, twist: np.ndarray, dt_s: float) -> np.ndarray:
    """``pose`` moved by body-frame ``twist`` (6,) for ``dt_s`` seconds (translation then rotation increment)."""
    delta = np.eye(4)
    delta[:3, :3] = Rotation.from_rotvec(twist[3:] * dt_s).as_matrix()
    delta[:3, 3] = twist[:3] * dt_s
    return pose @ delta


class ScanOdometry:
    """Chains relative poses; holds the reference keyframe (any payload, e.g. the cloud).

    keyframe_min_translation / keyframe_min_rotation_deg: when both are 0 every chained scan becomes
    the reference (scan-to-scan); otherwise a chained scan becomes the reference once its motion
    relative to the current reference reaches either threshold that is > 0.
    """

    def __init__(self, keyframe_min_translation: float = 0.0, keyframe_min_rotation_deg: float = 0.0,
                 fallback: str = "hold") -> None:
        if keyframe_min_translation < 0 or keyframe_min_rotation_deg < 0:
            raise ValueError("keyframe thresholds must be >= 0")
        if fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
        self.keyframe_min_translation = float(keyframe_min_translation)
        self.keyframe_min_rotation_deg = float(keyframe_min_rotation_deg)
        self.fallback = fallback
        self.reset()

    def reset(self) -> None:
        """Forget the reference, the pose and the velocity; the next scan starts at identity."""
        self._reference: Keyframe | None = None
        self._last: OdometryState | None = None
        self._last_chained: OdometryState | None = None
        self._velocity = np.zeros(6)
        self._velocity_measured = False
        self._unmeasured = 0  # scans reported without a measurement since the last chained one

    @property
    def reference(self) -> Keyframe | None:
        """Current reference keyframe, None before the first scan."""
        return self._reference

    @property
    def last(self) -> OdometryState | None:
        """The last reported state, None before the first scan."""
        return self._last

    def _is_keyframe(self, relative: np.ndarray) -> bool:
        if self.keyframe_min_translation == 0.0 and self.keyframe_min_rotation_deg == 0.0:
            return True
        trans, rot = relative_motion(relative)
        return ((self.keyframe_min_translation > 0.0 and trans >= self.keyframe_min_translation)
                or (self.keyframe_min_rotation_deg > 0.0 and rot >= self.keyframe_min_rotation_deg))

    def initialize(self, stamp_ns: int, payload: Any) -> OdometryState:
        """First scan (or first after reset): pose = identity, it becomes the reference."""
        self.reset()
        state = OdometryState(int(stamp_ns), np.eye(4), np.zeros(6), "initial", True, np.zeros((6, 6)))
        self._reference = Keyframe(int(stamp_ns), state.pose, payload, state.covariance)
        self._last = self._last_chained = state
        return state

    def update(self, stamp_ns: int, relative_pose: np.ndarray, payload: Any,
               relative_covariance: np.ndarray | None = None, jump: bool = False) -> OdometryState:
        """Chain an accepted registration ``relative_pose`` = ``T_ref_scan`` (4,4) of the scan at
        ``stamp_ns``; ``relative_covariance`` (6,6) in the reference frame (None = zeros).

        jump: the pose is a measured relocalisation, not a motion the stamps explain (the sensor jumped: a block
        of sweeps missing, a kidnap). It is chained, but no velocity is measured from it: the one from before the
        jump is kept (a jump displaces the sensor, it says nothing of how it moves), the scan becomes the
        reference and the status is "relocalized"."""
        if self._reference is None:
            raise RuntimeError("update() before initialize()")
        relative = np.asarray(relative_pose, dtype=np.float64)
        pose = self._reference.pose @ relative
        rel_cov = np.zeros((6, 6)) if relative_covariance is None else np.asarray(relative_covariance, float)
        cov = chain_covariance(self._reference.pose, self._reference.covariance, relative, rel_cov)
        prev = self._last_chained
        dt = (int(stamp_ns) - prev.stamp_ns) * 1e-9
        twist = self._velocity.copy() if jump else twist_between(prev.pose, pose, dt)
        if not jump and dt > 0.0:
            self._velocity = twist
            self._velocity_measured = True
        keyframe = jump or self._is_keyframe(relative)
        state = OdometryState(int(stamp_ns), pose, twist, "relocalized" if jump else "chained", keyframe, cov)
        if keyframe:
            self._reference = Keyframe(int(stamp_ns), pose, payload, cov)
        self._last = self._last_chained = state
        self._unmeasured = 0
        return state

    def predict(self, stamp_ns: int) -> np.ndarray | None:
        """Constant-velocity guess of ``T_ref_scan`` (4,4) for a scan at ``stamp_ns``: the last measured
        body-frame twist applied from the last chained pose, expressed in the reference frame.
        None until a velocity has been measured (the first chained registration) or for a stamp not
        after the last chained scan."""
        base = self._last_chained
        if self._reference is None or base is None or not self._velocity_measured:
            return None
        dt = (int(stamp_ns) - base.stamp_ns) * 1e-9
        if dt <= 0.0:
            return None
        return np.linalg.inv(self._reference.pose) @ apply_twist(base.pose, self._velocity, dt)

    def restart_at(self, stamp_ns: int, pose: np.ndarray, payload: Any, covariance: np.ndarray) -> OdometryState:
        """Make the scan at ``stamp_ns`` the reference at ``pose`` (4, 4) ``T_odom_scan`` with ``covariance``
        (6, 6) without a measurement of its motion (after the track was lost); the velocity is kept.
        Status "relocalized"."""
        if self._last_chained is None:
            raise RuntimeError("restart_at() before initialize()")
        state = OdometryState(int(stamp_ns), np.asarray(pose, dtype=np.float64), self._velocity.copy(), "relocalized",
                              True, np.asarray(covariance, dtype=np.float64))
        self._reference = Keyframe(int(stamp_ns), state.pose, payload, state.covariance)
        self._last = self._last_chained = state
        self._unmeasured = 0
        return state

    def reject(self, stamp_ns: int) -> OdometryState:
        """The scan at ``stamp_ns`` could not be registered: hold or predict, never chain. The covariance is
        the last chained scan's, moved along and inflated by :func:`prediction_noise` of the motion
        since then (predicted: the predicted motion; held: the motion the velocity would have made)."""
        if self._last_chained is None:
            raise RuntimeError("reject() before initialize()")
        base = self._last_chained
        dt = (int(stamp_ns) - base.stamp_ns) * 1e-9
        self._unmeasured += 1
        delta = apply_twist(np.eye(4), self._velocity, max(dt, 0.0))  # in the last chained scan's frame
        moved = base.pose @ delta
        if self.fallback == "constant_velocity" and dt > 0.0:
            cov = chain_covariance(base.pose, base.covariance, delta, prediction_noise(delta, self._unmeasured))
            state = OdometryState(int(stamp_ns), moved, self._velocity.copy(), "predicted", False, cov)
        else:
            cov = chain_covariance(base.pose, base.covariance, np.eye(4), prediction_noise(delta, self._unmeasured))
            state = OdometryState(int(stamp_ns), self._last.pose, np.zeros(6), "held", False, cov)
        self._last = state
        return state
