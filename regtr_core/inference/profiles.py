"""Model profiles: the two bundled checkpoints and the rule that picks one for a pair of clouds.

``PROFILES`` names the bundled weights: ``"lidar"`` = ``weights/lidar.pth`` and ``"rgbd"`` = ``weights/rgbd.pth``,
both the base model ``weights/default.pth`` (trained on procedural depth fragments and LiDAR sweeps) fine-tuned on
real data: LiDAR keyframes (Livox sequences of ``lidar_keyframes``) and RGB-D fragments of 3DMatch
(docs/TRAINING.md). ``"auto"`` (``PROFILE_CHOICES``) lets :func:`choose_profile` pick per pair
(``regtr_core.inference.registrar.ProfileRegistrar``).

The rule, from the clouds alone (metres, each in its sensor frame; non-finite rows ignored):

    extent(P)  = largest per-axis 2nd..98th percentile range of P               [m]
    density(P) = points of P per occupied cell of a DENSITY_CELL_M (0.2 m) grid
    "rgbd"  <=>  max(extent(src), extent(tgt)) <= MAX_RGBD_EXTENT_M (12 m)
                 and min(density(src), density(tgt)) >= MIN_RGBD_DENSITY (16)
    "lidar" otherwise.

A depth camera sees a few metres and samples every surface it sees densely; a LiDAR sweep spans tens of
metres, and where it is small (a solid-state LiDAR in a shed, keyframes thinned by a SLAM front end) its
surfaces are sparse. Measured per cloud after the node's default random subsampling to 20 000 points
(``max_points``), min .. max (docs/DESIGN.md "Model profiles"):

    data                                          extent m       density       picked
    3dmatch_real, all 7 scenes (373 fragments)    0.82 .. 2.96   33.1 .. 87.2  rgbd (2373 gt.log pairs)
    bags/3dmatch_demo                             2.16 .. 2.80   41.1 .. 63.1  rgbd
    lidar_keyframes quick-shack (Livox, 241)      3.34 .. 12.4   2.05 .. 7.92  lidar
    lidar_keyframes HKU_1, HKU_2, HKU_MB (Livox)  8.79 .. 136    1.10 .. 3.28  lidar
    lidar_keyframes Riverside02 (Ouster, 281)     41.8 .. 103    1.08 .. 2.16  lidar
    kitti00_sample + kitti360_sweeps (HDL-64)     49.7 .. 57.2   1.75 .. 2.21  lidar
    bags/synthetic_pairs 3-5 + synthetic_sequence 36.9 .. 48.2   2.07 .. 2.44  lidar

The density threshold sits near the geometric mean of the closest values (7.92 LiDAR, 33.1 RGB-D): a factor
2 from each; unsubsampled clouds give the same picks (RGB-D density >= 38.0, LiDAR extents unchanged).
Density falls with the number of points a cloud keeps: 3 m RGB-D fragments thinned to 10 000 points still
give >= 17.2, thinned to 5 000 most fall below 16 and go to "lidar", the general model (the safe side:
a sparse cloud is never sent to the dense-RGB-D model). The procedural depth fragments of
bags/synthetic_pairs 0-2 (a 96 x 72 pixel camera in rooms up to 10 m; extent 2.81 .. 6.68, density
8.97 .. 38.3) give rgbd for pair 0 and lidar for pairs 1-2: the "lidar" model was trained on such fragments.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from regtr_core.inference.arrays import finite_row_mask
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.scale import occupied_voxels

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
LIDAR, RGBD = "lidar", "rgbd"
PROFILES: dict[str, Path] = {LIDAR: WEIGHTS_DIR / "lidar.pth", RGBD: WEIGHTS_DIR / "rgbd.pth"}
AUTO = "auto"
PROFILE_CHOICES = (AUTO, *PROFILES)
CUSTOM = "custom"  # the profile of a result from any other checkpoint
MAX_RGBD_EXTENT_M = 12.0
DENSITY_CELL_M = 0.2
MIN_RGBD_DENSITY = 16.0


def check_profile(profile: str) -> str:
    """``profile`` if it is one of ``PROFILE_CHOICES``; ValueError listing them otherwise."""
    if profile not in PROFILE_CHOICES:
        raise ValueError(f"unknown profile {profile!r}; choose one of {', '.join(PROFILE_CHOICES)}")
    return profile


def bundled_weights(profile: str) -> Path:
    """Path of the bundled checkpoint of ``profile`` ("lidar" / "rgbd"); FileNotFoundError when it is
    not installed, ValueError for other names."""
    if profile not in PROFILES:
        raise ValueError(f"unknown bundled profile {profile!r}; choose one of {', '.join(PROFILES)}")
    path = PROFILES[profile]
    if not path.is_file():
        raise FileNotFoundError(f"bundled weights {path} (profile {profile!r}) are not installed; use your own "
                                f"checkpoint instead")
    return path


def finite_cloud(points: Any, name: str) -> np.ndarray:
    """(N, 3) array-like -> its finite rows as float64; RegistrationInputError for another shape or
    no finite row."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise RegistrationInputError(f"{name} must have shape (N, 3) (x, y, z per row), got {arr.shape}")
    arr = arr[finite_row_mask(arr)]
    if arr.shape[0] == 0:
        raise RegistrationInputError(f"{name} has no finite point")
    return arr


def robust_extent(points: np.ndarray) -> float:
    """Largest per-axis 2nd..98th percentile range (input units) of finite (N, 3) ``points``."""
    low, high = np.percentile(points, (2.0, 98.0), axis=0)
    return float(np.max(high - low))


def cell_density(points: np.ndarray) -> float:
    """Points of finite (N, 3) ``points`` (metres) per occupied cell of a DENSITY_CELL_M grid."""
    return points.shape[0] / occupied_voxels(points, DENSITY_CELL_M)


def choose_profile(src_xyz: Any, tgt_xyz: Any) -> str:
    """"rgbd" for a pair of RGB-D / depth-camera clouds, "lidar" otherwise (the rule of the module
    docstring). src_xyz (N, 3), tgt_xyz (M, 3): array-likes in metres, each in its sensor frame; NaN /
    inf rows are ignored. RegistrationInputError when a cloud is not (N, 3) or has no finite point."""
    clouds = (finite_cloud(src_xyz, "src_xyz"), finite_cloud(tgt_xyz, "tgt_xyz"))
    small = max(robust_extent(c) for c in clouds) <= MAX_RGBD_EXTENT_M
    return RGBD if small and min(cell_density(c) for c in clouds) >= MIN_RGBD_DENSITY else LIDAR


def add_profile_argument(parser: argparse.ArgumentParser) -> None:
    """``--profile {auto,lidar,rgbd}`` (default auto) on a CLI that builds the bundled registrar."""
    parser.add_argument("--profile", choices=PROFILE_CHOICES, default=AUTO,
                        help="bundled model: lidar (weights/lidar.pth), rgbd (weights/rgbd.pth) or auto (picked "
                             "per pair from the clouds' extent and density, docs/DESIGN.md; the node's odometry "
                             "mode: lidar); an explicit checkpoint overrides it (default: auto)")
