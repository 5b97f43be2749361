"""Ray-cast range sensors: a pinhole depth camera and a spinning multi-beam LiDAR.

A sensor pose is a (4, 4) float64 sensor->world transform. Returned points are (N, 3) float32 in
the SENSOR frame: the camera uses the optical convention (x right, y down, z forward), the LiDAR
the body convention (x forward, y left, z up). Both model range-dependent noise, random and
grazing-angle dropouts, and a limited range; all randomness comes from the caller's
``np.random.Generator`` so a seed fixes the output.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol, Sequence

import numpy as np

from regtr_core.training.synthetic.scenes import Scene

__all__ = ["DepthCamera", "SpinningLidar", "RangeSensor", "fuse_frames"]


class RangeSensor(Protocol):
    """What scene sampling needs from a sensor."""

    max_range: float

    def scan(self, scene: Scene, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray: ...


def _keep_mask(t: np.ndarray, cos_incidence: np.ndarray, min_range: float, max_range: float, dropout: float,
               grazing_cos: float, rng: np.random.Generator) -> np.ndarray:
    """Valid returns: hit within [min_range, max_range], not dropped.

    Drop probability: ``dropout`` + a grazing term rising to 0.8 as ``|cos(incidence)|`` -> 0 below
    ``grazing_cos`` + a far-range term ``0.5 (t / max_range)^4``.
    """
    grazing = 0.8 * np.clip((grazing_cos - np.abs(cos_incidence)) / grazing_cos, 0.0, 1.0)
    p_drop = dropout + grazing + 0.5 * (np.minimum(t, max_range) / max_range) ** 4
    return np.isfinite(t) & (t >= min_range) & (t <= max_range) & (rng.random(t.shape[0]) >= p_drop)


@dataclass(frozen=True)
class DepthCamera:
    """Pinhole depth camera, ``fov`` = horizontal field of view in degrees, square pixels.

    Depth noise sigma(z) = ``noise[0] + noise[1] (z - 0.4)^2`` metres (Kinect-like axial model),
    ``dropout`` random missing pixels, valid depth in [``min_range``, ``max_range``].
    """

    width: int = 96
    height: int = 72
    fov: float = 70.0
    max_range: float = 8.0
    min_range: float = 0.3
    noise: tuple[float, float] = (0.0012, 0.0019)
    dropout: float = 0.02
    grazing_cos: float = 0.1

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1 or not 0.0 < self.fov < 180.0 \
                or not 0.0 <= self.min_range < self.max_range:
            raise ValueError(f"invalid DepthCamera parameters: {self}")

    @cached_property
    def focal(self) -> float:
        """Focal length in pixels."""
        return self.width / 2.0 / np.tan(np.radians(self.fov) / 2.0)

    @cached_property
    def rays(self) -> np.ndarray:
        """(H*W, 3) float32 pixel-centre directions in the optical frame, scaled to z = 1."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        d = np.stack([(u - self.width / 2) / self.focal, (v - self.height / 2) / self.focal, np.ones_like(u)], -1)
        return d.reshape(-1, 3).astype(np.float32)

    @cached_property
    def unit_rays(self) -> np.ndarray:
        """:attr:`rays` normalised to unit length."""
        return self.rays / np.linalg.norm(self.rays, axis=1, keepdims=True)

    def scan(self, scene: Scene, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One depth frame from camera pose ``pose`` (optical->world) as (N, 3) float32, optical frame."""
        rot = pose[:3, :3].T.astype(np.float32)
        depth, normals = scene.cast(pose[:3, 3].astype(np.float32), self.rays @ rot)
        cos_incidence = np.einsum("ij,ij->i", normals, self.unit_rays @ rot)
        keep = _keep_mask(depth, cos_incidence, self.min_range, self.max_range, self.dropout, self.grazing_cos, rng)
        z = depth[keep]
        z = z + rng.normal(size=z.shape) * (self.noise[0] + self.noise[1] * (z - 0.4) ** 2)
        return (self.rays[keep] * z[:, None]).astype(np.float32)

@dataclass(frozen=True)
class SpinningLidar:
    """Spinning multi-beam LiDAR: ``beams`` rings evenly spread over ``vertical_fov`` (deg, low/high),
    one firing every ``horizontal_resolution`` degrees over 360 deg.

    Range noise N(0, ``noise``^2) metres along the beam, ``dropout`` random missing returns, range
    limit [``min_range``, ``max_range``] metres.
    """

    beams: int = 64
    vertical_fov: tuple[float, float] = (-24.8, 2.0)
    horizontal_resolution: float = 0.18
    max_range: float = 100.0
    min_range: float = 1.0
    noise: float = 0.02
    dropout: float = 0.03
    grazing_cos: float = 0.05

    def __post_init__(self) -> None:
        lo, hi = self.vertical_fov
        if self.beams < 1 or not -90.0 <= lo < hi <= 90.0 or not 0.0 < self.horizontal_resolution <= 90.0 \
                or not 0.0 <= self.min_range < self.max_range:
            raise ValueError(f"invalid SpinningLidar parameters: {self}")

    @cached_property
    def elevations(self) -> np.ndarray:
        """(beams,) float64 beam elevation angles in radians, lowest first (ring 0)."""
        return np.radians(np.linspace(self.vertical_fov[0], self.vertical_fov[1], self.beams))

    @cached_property
    def rays(self) -> np.ndarray:
        """(beams * columns, 3) float32 unit beam directions in the sensor frame, ring-major."""
        az = np.radians(np.arange(0.0, 360.0, self.horizontal_resolution))
        el, az = np.meshgrid(self.elevations, az, indexing="ij")
        dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
        return dirs.reshape(-1, 3).astype(np.float32)

    @cached_property
    def ring_of_ray(self) -> np.ndarray:
        """(beams * columns,) int16 ring index of every ray in :attr:`rays`."""
        return np.repeat(np.arange(self.beams, dtype=np.int16), self.rays.shape[0] // self.beams)

    def scan_with_rings(self, scene: Scene, pose: np.ndarray,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One sweep from ``pose`` (sensor->world): points (N, 3) float32 sensor frame, rings (N,) int16."""
        dirs_world = self.rays @ pose[:3, :3].T.astype(np.float32)
        t, normals = scene.cast(pose[:3, 3].astype(np.float32), dirs_world)
        keep = _keep_mask(t, np.einsum("ij,ij->i", normals, dirs_world), self.min_range, self.max_range,
                          self.dropout, self.grazing_cos, rng)
        r = t[keep] + rng.normal(scale=self.noise, size=int(keep.sum()))
        return (self.rays[keep] * r[:, None]).astype(np.float32), self.ring_of_ray[keep]

    def scan(self, scene: Scene, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One sweep from ``pose`` (sensor->world) as (N, 3) float32, sensor frame."""
        return self.scan_with_rings(scene, pose, rng)[0]

def fuse_frames(sensor: RangeSensor, scene: Scene, poses: Sequence[np.ndarray], reference: np.ndarray,
                rng: np.random.Generator) -> np.ndarray:
    """Scans from several sensor ``poses`` fused into the frame of ``reference`` (sensor->world).

    Emulates a 3DMatch-style fragment (several depth frames of a short camera motion). Returns
    (N, 3) float32 in the reference sensor frame.
    """
    world_to_ref = np.linalg.inv(reference)
    clouds = []
    for pose in poses:
        rel = world_to_ref @ pose
        pts = sensor.scan(scene, pose, rng)
        clouds.append(pts @ rel[:3, :3].T.astype(np.float32) + rel[:3, 3].astype(np.float32))
    return np.concatenate(clouds).astype(np.float32)
