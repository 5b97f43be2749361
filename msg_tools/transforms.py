"""Rigid transforms in numpy: quaternions (x, y, z, w as in ROS) <-> matrices, slerp, message fields.

All functions are vectorised over leading dimensions. A 4x4 ``T_a_b`` maps points of frame b into
frame a (``p_a = T_a_b @ p_b``), the convention of TransformStamped (a = header.frame_id,
b = child_frame_id).
"""
from __future__ import annotations

from typing import Any

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w), normalised here -> (..., 3, 3) float64 rotations."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) (or 4x4) rotations -> (..., 4) unit quaternions (x, y, z, w) with w >= 0.

    Shepperd's method: the largest of 4w², 4x², 4y², 4z² is the numerically safe pivot.
    """
    m = np.asarray(r, dtype=np.float64)[..., :3, :3]
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    t = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22,
                  1 + m00 + m11 + m22], axis=-1)  # 4x², 4y², 4z², 4w²
    candidates = np.stack([
        np.stack([t[..., 0], m01 + m10, m02 + m20, m21 - m12], -1),
        np.stack([m01 + m10, t[..., 1], m12 + m21, m02 - m20], -1),
        np.stack([m02 + m20, m12 + m21, t[..., 2], m10 - m01], -1),
        np.stack([m21 - m12, m02 - m20, m10 - m01, t[..., 3]], -1),
    ], axis=-2)  # (..., pivot, 4)
    pivot = np.argmax(t, axis=-1)[..., None, None]
    q = np.take_along_axis(candidates, pivot, axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation and (..., 3) translation -> (..., 4, 4) float64 homogeneous transforms."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    out = np.zeros(np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1]) + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    t = np.asarray(t, dtype=np.float64)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    return make_transform(rt, -np.einsum("...ij,...j->...i", rt, t[..., :3, 3]))


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Spherical interpolation of (..., 4) quaternions at fractions (...,) in [0, 1] (shortest arc)."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    alpha = np.asarray(alpha, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-9
    safe = np.where(near, 1.0, sin)
    w0 = np.where(near, 1 - alpha, np.sin((1 - alpha) * theta) / safe)
    w1 = np.where(near, alpha, np.sin(alpha * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def interpolate(t0: np.ndarray, t1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """(..., 4, 4) transforms between ``t0`` and ``t1``: slerp rotation, linear translation."""
    q = slerp(matrix_to_quat(t0), matrix_to_quat(t1), alpha)
    a = np.asarray(alpha, dtype=np.float64)[..., None]
    trans = (1 - a) * t0[..., :3, 3] + a * t1[..., :3, 3]
    return make_transform(quat_to_matrix(q), trans)


def transform_from_msg(transform: Any) -> np.ndarray:
    """4x4 of a geometry_msgs Transform (translation + rotation) or Pose (position + orientation)."""
    is_transform = hasattr(transform, "translation")
    trans = transform.translation if is_transform else transform.position
    rot = transform.rotation if is_transform else transform.orientation
    return make_transform(quat_to_matrix(np.array([rot.x, rot.y, rot.z, rot.w])),
                          np.array([trans.x, trans.y, trans.z]))


def nearest_rotation(r: np.ndarray) -> np.ndarray:
    """Closest rotation (Frobenius norm, SVD) to (..., 3, 3) nearly orthonormal matrices."""
    u, _, vt = np.linalg.svd(np.asarray(r, dtype=np.float64)[..., :3, :3])
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def fill_transform_msg(transform: Any, t: np.ndarray) -> Any:
    """Write 4x4 ``t`` into a geometry_msgs Transform (in place); returns it.

    A rotation block that is not exactly orthonormal is replaced by its nearest rotation.
    """
    q = matrix_to_quat(nearest_rotation(t))
    transform.translation.x, transform.translation.y, transform.translation.z = (float(v) for v in t[:3, 3])
    rot = transform.rotation
    rot.x, rot.y, rot.z, rot.w = (float(v) for v in q)
    return transform
