"""Sensor poses in procedural scenes: camera viewpoints inside rooms, a smooth drive along a street.

Every pose is a (4, 4) float64 sensor->world transform. Camera poses use the optical frame
(x right, y down, z forward); LiDAR poses the body frame (x forward, y left, z up).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from regtr_core.training.synthetic.scenes import ground_height

__all__ = ["OPTICAL_IN_BODY", "body_rotation", "camera_pose", "room_viewpoint", "in_free_space",
           "perturb_viewpoint", "fragment_poses", "StreetDrive"]

# columns: optical x, y, z axes expressed in the body frame (x fwd, y left, z up)
OPTICAL_IN_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def body_rotation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(..., 3, 3) body->world rotation, yaw about z, then pitch (positive = nose up), then roll."""
    angles = np.stack(np.broadcast_arrays(yaw, -np.asarray(pitch), roll), axis=-1)
    return Rotation.from_euler("ZYX", angles.reshape(-1, 3)).as_matrix().reshape(*angles.shape[:-1], 3, 3)


def camera_pose(position: np.ndarray, yaw: float, pitch: float, roll: float) -> np.ndarray:
    """(4, 4) optical->world pose of a camera at ``position`` looking along yaw/pitch (radians)."""
    pose = np.eye(4)
    pose[:3, :3] = body_rotation(np.float64(yaw), np.float64(pitch), np.float64(roll)) @ OPTICAL_IN_BODY
    pose[:3, 3] = position
    return pose


def in_free_space(meta: dict[str, Any], position: np.ndarray, margin: float = 0.3) -> bool:
    """Whether a camera at ``position`` (3,) is inside the room, away from walls and obstacles."""
    lx, ly, h = meta["size"]
    x, y, z = position
    if abs(x) > lx / 2 - margin or abs(y) > ly / 2 - margin or not 0.3 < z < h - 0.2:
        return False
    obs = meta["obstacles"]
    return not obs.size or bool(np.all(np.hypot(obs[:, 0] - x, obs[:, 1] - y) > obs[:, 2] + margin * 0.5))


def room_viewpoint(meta: dict[str, Any], rng: np.random.Generator, max_tries: int = 200) -> np.ndarray:
    """A random camera pose in free space (height 1-2 m) looking at a random room point >= 1.5 m
    away (z 0-1.2 m), pitch clipped to -50..+10 deg, roll N(0, 3 deg).

    Raises ``ValueError`` if no free position is found in ``max_tries`` samples (room too cluttered).
    """
    lx, ly, h = meta["size"]
    half = np.array([lx / 2, ly / 2])
    for _ in range(max_tries):
        pos = np.array([*rng.uniform(-half, half), rng.uniform(1.0, min(2.0, h - 0.3))])
        look = np.array([*rng.uniform(-half, half), rng.uniform(0.0, 1.2)]) - pos
        if in_free_space(meta, pos) and np.linalg.norm(look[:2]) >= 1.5:
            pitch = np.clip(np.arctan2(look[2], np.linalg.norm(look[:2])), np.radians(-50), np.radians(10))
            return camera_pose(pos, np.arctan2(look[1], look[0]), pitch, np.radians(rng.normal(0, 3)))
    raise ValueError("no free camera position found in the room")


def perturb_viewpoint(pose: np.ndarray, rng: np.random.Generator, translation: float,
                      rotation_deg: float) -> np.ndarray:
    """``pose`` moved by a step of length ``translation`` m in a random direction (vertical part
    halved) and turned by +-``rotation_deg`` deg about the world vertical (x U(0.8, 1.2)), with
    pitch/roll changes U(-r/4, r/4) deg (r = min(rotation_deg, 40)) in the camera frame."""
    step = rng.normal(size=3) * np.array([1.0, 1.0, 0.5])
    step *= translation / np.linalg.norm(step)
    yaw = np.radians(rotation_deg * rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 1.2))
    pitch, roll = np.radians(rng.uniform(-0.25, 0.25, size=2) * min(rotation_deg, 40.0))
    out = np.eye(4)
    # yaw about the world vertical through the camera centre, pitch/roll in the camera frame
    out[:3, :3] = body_rotation(yaw, 0.0, 0.0) @ pose[:3, :3] @ Rotation.from_euler("xz", [pitch, roll]).as_matrix()
    out[:3, 3] = pose[:3, 3] + step
    return out


def fragment_poses(pose: np.ndarray, n_frames: int, spread_deg: float, baseline: float) -> list[np.ndarray]:
    """``n_frames`` camera poses of a short pan centred on ``pose``: yaw over +-spread/2 deg about
    the world vertical, centres over +-baseline/2 m along the camera x axis."""
    out = []
    for a in np.linspace(-0.5, 0.5, n_frames) if n_frames > 1 else [0.0]:
        p = np.eye(4)
        p[:3, :3] = body_rotation(np.radians(a * spread_deg), 0.0, 0.0) @ pose[:3, :3]
        p[:3, 3] = pose[:3, 3] + pose[:3, 0] * a * baseline
        out.append(p)
    return out


@dataclass(frozen=True)
class StreetDrive:
    """A smooth drive along +x in the ego lane of a street, sensor ``height`` m above the ground.

    The lateral offset weaves as ``amplitude * sin(2 pi x / wavelength + phase)``; heading follows the
    path tangent, pitch/roll follow the local ground slope.
    """

    meta: dict[str, Any]
    amplitude: float
    wavelength: float
    phase: float
    height: float

    @classmethod
    def sample(cls, meta: dict[str, Any], rng: np.random.Generator) -> StreetDrive:
        """Random weave (amplitude <= 0.4 m, wavelength 30-120 m) and sensor height 1.7-2.1 m."""
        return cls(meta, rng.uniform(0.0, 0.4), rng.uniform(30.0, 120.0), rng.uniform(0, 2 * np.pi),
                   rng.uniform(1.7, 2.1))

    @property
    def x_limits(self) -> tuple[float, float]:
        """Drivable x range (10 m margin to the street ends)."""
        return -self.meta["length"] / 2 + 10.0, self.meta["length"] / 2 - 10.0

    def poses(self, x: np.ndarray, lateral: np.ndarray | float = 0.0) -> np.ndarray:
        """(K, 4, 4) LiDAR poses at path positions ``x`` (K,), shifted sideways by ``lateral`` m."""
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        k = 2 * np.pi / self.wavelength
        y = self.meta["lane_y"] + lateral + self.amplitude * np.sin(k * x + self.phase)
        yaw = np.arctan(self.amplitude * k * np.cos(k * x + self.phase))
        eps = 0.5
        gz = ground_height(self.meta, x, y)
        fwd = np.stack([np.cos(yaw), np.sin(yaw)], -1) * eps
        pitch = np.arctan2(ground_height(self.meta, x + fwd[:, 0], y + fwd[:, 1]) - gz, eps)
        roll = np.arctan2(ground_height(self.meta, x - fwd[:, 1], y + fwd[:, 0]) - gz, eps)
        out = np.tile(np.eye(4), (x.shape[0], 1, 1))
        out[:, :3, :3] = body_rotation(yaw, pitch, roll)
        out[:, :3, 3] = np.stack([x, y, gz + self.height], -1)
        return out
