"""Registration pairs and LiDAR sequences ray-cast from procedural scenes, deterministic per seed.

* indoor pairs: two depth-camera *fragments* (``FRAGMENT_FRAMES`` frames of a short pan fused into
  the frame of the middle camera, ~20k points) from viewpoints in one room;
* outdoor pairs: two 360 deg LiDAR sweeps from positions along a drive down a street.

The overlap of a pair is the fraction of source points with a target point within ``radius``
after GT alignment (the masks equal :func:`regtr_core.training.datasets.transforms.overlap_masks`). It is
controlled by rejection sampling: the target viewpoint is moved further from (closer to) the source
by bisection on a motion magnitude until the overlap falls in the requested range; a rejected
proposal costs one target scan and one KD-tree query.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any, Callable

import numpy as np
from scipy.spatial import cKDTree

from regtr_core.training.datasets.transforms import apply_pose, invert_pose
from regtr_core.training.synthetic.scenes import Scene, make_scene
from regtr_core.training.synthetic.sensors import DepthCamera, SpinningLidar, fuse_frames
from regtr_core.training.synthetic.trajectories import (StreetDrive, fragment_poses, in_free_space, perturb_viewpoint,
                                              room_viewpoint)

__all__ = ["SyntheticGenerationError", "OVERLAP_RADIUS", "FRAGMENT_FRAMES", "PairGenerator", "make_pair",
           "make_sequence", "KINDS"]

KINDS = ("indoor", "outdoor")
#: default overlap radius per kind, metres (~2x the typical point spacing of the default sensors)
OVERLAP_RADIUS = {"indoor": 0.075, "outdoor": 0.6}
FRAGMENT_FRAMES = 3
_KIND_ID = {"indoor": 1, "outdoor": 2}
_MAX_SCENES = 4
_PROBE_POINTS = 1000  # source subsample for the overlap estimate of a proposal
_SLACK = 0.05
_DIRECTION_TRIES = 10  # estimate tolerance before the full-cloud check
_MAX_PROPOSALS = 14


class SyntheticGenerationError(ValueError):
    """The requested pair cannot be generated (unknown kind, bad range, overlap never reached)."""


def _rng(seed: int, kind: str, stream: int = 0) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), _KIND_ID[kind], stream]))


def _within(reference: np.ndarray, query: np.ndarray, radius: float) -> np.ndarray:
    """(Q,) bool: which ``query`` points (Q, 3) have a ``reference`` point (R, 3) within ``radius``."""
    tree = cKDTree(reference, balanced_tree=False, compact_nodes=False)
    return _fraction_within(tree, query, radius, mask=True)


def _fraction_within(tree: cKDTree, query: np.ndarray, radius: float, mask: bool = False) -> Any:
    """Fraction of ``query`` points (Q, 3) with a tree point within ``radius`` (or the (Q,) bool mask)."""
    hit = np.isfinite(tree.query(query, k=1, distance_upper_bound=radius)[0])
    return hit if mask else float(hit.mean())


def _check_range(overlap_range: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in overlap_range)
    if not 0.0 <= lo < hi <= 1.0:
        raise SyntheticGenerationError(f"overlap_range must satisfy 0 <= lo < hi <= 1, got {overlap_range}")
    return lo, hi


@dataclass(frozen=True)
class PairGenerator:
    """Sensors and sampling settings behind :func:`make_pair` / :func:`make_sequence`.

    ``camera``: per-frame depth camera of an indoor fragment; ``lidar``: outdoor sweeps;
    ``radius``: overlap radius per kind (metres), defaults :data:`OVERLAP_RADIUS`.
    """

    camera: DepthCamera = DepthCamera()
    lidar: SpinningLidar = SpinningLidar()
    radius: tuple[tuple[str, float], ...] = tuple(OVERLAP_RADIUS.items())
    fragment_spread_deg: float = 40.0
    fragment_baseline: float = 0.3

    def overlap_radius(self, kind: str) -> float:
        """Overlap radius (metres) used for ``kind``."""
        return dict(self.radius)[kind]

    # ---------------------------------------------------------------- per-kind viewpoint models
    def fragment(self, scene: Scene, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Indoor fragment centred on camera ``pose``: (N, 3) float32 in that camera's optical frame."""
        frames = fragment_poses(pose, FRAGMENT_FRAMES, self.fragment_spread_deg, self.fragment_baseline)
        return fuse_frames(self.camera, scene, frames, pose, rng)

    def _indoor_proposal(self, scene: Scene, src: np.ndarray, m: float, rng: np.random.Generator) -> np.ndarray | None:
        """Target pose at motion magnitude ``m`` in [0, 1] (0.05-2 m, 3-120 deg) in free space, None
        if ``_DIRECTION_TRIES`` random directions all leave it."""
        for _ in range(_DIRECTION_TRIES):
            pose = perturb_viewpoint(src, rng, translation=0.05 + 1.95 * m, rotation_deg=3.0 + 117.0 * m)
            if in_free_space(scene.meta, pose[:3, 3]):
                return pose
        return None

    def _outdoor_proposal(self, drive: StreetDrive, x_src: float, m: float, rng: np.random.Generator) -> np.ndarray:
        """Pose ``m`` x (reachable length) (+-5 %) away on the drive, towards the longer free side."""
        lo, hi = drive.x_limits
        reach, sign = (hi - x_src, 1.0) if hi - x_src >= x_src - lo else (x_src - lo, -1.0)
        x = x_src + sign * min(reach, m * reach * rng.uniform(0.95, 1.05))
        return drive.poses(np.array([x]))[0]

    # ------------------------------------------------------------------------------- pairs
    def pair(self, seed: int, kind: str = "indoor", overlap_range: tuple[float, float] = (0.3, 1.0),
             consecutive: bool = False, return_scene: bool = False) -> dict[str, Any] | tuple[dict[str, Any], Scene]:
        """See :func:`make_pair`."""
        if kind not in _KIND_ID:
            raise SyntheticGenerationError(f"unknown kind {kind!r}; expected one of {KINDS}")
        lo, hi = (0.0, 1.0) if consecutive else _check_range(overlap_range)
        radius = self.overlap_radius(kind)
        rng = _rng(seed, kind)
        for _ in range(_MAX_SCENES):
            scene = make_scene(kind, rng)
            found = self._pair_in_scene(scene, kind, lo, hi, radius, consecutive, rng)
            if found is not None:
                found.update(seed=int(seed), kind=kind, name=f"synthetic/{kind}/{int(seed)}")
                return (found, scene) if return_scene else found
        raise SyntheticGenerationError(
            f"no {kind} pair with overlap in [{lo}, {hi}] found for seed {seed} "
            f"({_MAX_SCENES} scenes x {_MAX_PROPOSALS} proposals)")

    def _pair_in_scene(self, scene: Scene, kind: str, lo: float, hi: float, radius: float, consecutive: bool,
                       rng: np.random.Generator) -> dict[str, Any] | None:
        scan: Callable[[np.ndarray], np.ndarray]
        propose: Callable[[float], np.ndarray | None]
        if kind == "indoor":
            src_pose = room_viewpoint(scene.meta, rng)
            scan = partial(self.fragment, scene, rng=rng)
            propose = partial(self._indoor_proposal, scene, src_pose, rng=rng)
            consecutive_m = 0.02
        else:
            drive = StreetDrive.sample(scene.meta, rng)
            lo_x, hi_x = drive.x_limits
            u = rng.random()
            if hi < 0.5:  # low overlap needs long baselines: start in the first or last quarter
                u = u / 4 + (0.75 if rng.random() < 0.5 else 0.0)
            x_src = float(lo_x + u * (hi_x - lo_x))
            src_pose = drive.poses(np.array([x_src]))[0]
            scan = partial(self.lidar.scan, scene, rng=rng)
            propose = partial(self._outdoor_proposal, drive, x_src, rng=rng)
            consecutive_m = rng.uniform(0.5, 1.5) / max(hi_x - x_src, x_src - lo_x)  # 5-15 m/s at 10 Hz
        src = scan(src_pose).astype(np.float32)
        src64 = src.astype(np.float64)
        probe = rng.choice(src.shape[0], size=min(_PROBE_POINTS, src.shape[0]), replace=False)
        m_lo, m_hi = 0.0, 1.0
        m = consecutive_m if consecutive else float(rng.uniform(0.05, 0.95))
        for _ in range(_MAX_PROPOSALS):
            tgt_pose = propose(m)
            tgt = None if tgt_pose is None else scan(tgt_pose)
            if tgt is None or tgt.shape[0] < 100:  # left the free space / sees nothing: move less
                m_hi = m
                m = m * 0.5 if consecutive else (m_lo + m_hi) / 2
                continue
            pose = invert_pose(tgt_pose) @ src_pose
            warped = apply_pose(pose, src64)
            tree = cKDTree(tgt, balanced_tree=False, compact_nodes=False)
            overlap = _fraction_within(tree, warped[probe], radius)
            if lo - _SLACK <= overlap <= hi + _SLACK:  # cheap estimate passed: check all points
                src_mask = _fraction_within(tree, warped, radius, mask=True)
                overlap = float(src_mask.mean())
                if lo <= overlap <= hi:
                    return {"src_xyz": src, "tgt_xyz": tgt, "pose": pose, "overlap": overlap,
                            "src_overlap": src_mask, "tgt_overlap": _within(warped, tgt, radius),
                            "overlap_radius": radius, "src_sensor_pose": src_pose, "tgt_sensor_pose": tgt_pose}
            if overlap > hi:
                m_lo = m
            else:
                m_hi = m
            m = (m_lo + m_hi) / 2 * float(rng.uniform(0.9, 1.1))
        return None

    # ---------------------------------------------------------------------------- sequences
    def sequence(self, seed: int, n_scans: int, rate_hz: float = 10.0,
                 speed_range: tuple[float, float] = (4.0, 12.0)) -> dict[str, Any]:
        """See :func:`make_sequence`."""
        if n_scans < 1:
            raise SyntheticGenerationError(f"n_scans must be >= 1, got {n_scans}")
        rng = _rng(seed, "outdoor", stream=1)
        scene = make_scene("outdoor", rng)
        drive = StreetDrive.sample(scene.meta, rng)
        speed = rng.uniform(*speed_range) * (1.0 + 0.1 * np.sin(np.linspace(0, rng.uniform(1, 4), n_scans)))
        steps = np.concatenate([[0.0], np.cumsum(speed[:-1] / rate_hz)])
        lo, hi = drive.x_limits
        if steps[-1] > hi - lo:
            raise SyntheticGenerationError(
                f"{n_scans} scans at {speed_range} m/s do not fit on a {scene.meta['length']:.0f} m street")
        x = lo + rng.uniform(0.0, hi - lo - steps[-1]) + steps
        poses = drive.poses(x)
        scans, rings = zip(*(self.lidar.scan_with_rings(scene, p, rng) for p in poses))
        return {"scans": list(scans), "rings": list(rings), "poses": poses,
                "stamps": np.arange(n_scans, dtype=np.float64) / rate_hz, "seed": int(seed)}


def make_pair(seed: int, kind: str = "indoor", overlap_range: tuple[float, float] = (0.3, 1.0),
              consecutive: bool = False, generator: PairGenerator | None = None,
              return_scene: bool = False) -> dict[str, Any] | tuple[dict[str, Any], Scene]:
    """One registration pair, deterministic for ``(seed, kind)`` (and the generator settings).

    Returns a dict: ``src_xyz`` (N, 3) float32 source-sensor frame, ``tgt_xyz`` (M, 3) float32
    target-sensor frame, ``pose`` (4, 4) float64 src->tgt, ``overlap`` float (fraction of source points
    with a target point within ``overlap_radius`` after alignment), ``src_overlap`` (N,) bool,
    ``tgt_overlap`` (M,) bool, ``src_sensor_pose`` / ``tgt_sensor_pose`` (4, 4) float64 sensor->world,
    ``seed``, ``kind``, ``name``. ``consecutive``: the target is the next frame of a continuous motion
    (indoor: a few cm / deg; outdoor: the next 10 Hz sweep) and ``overlap_range`` is ignored.
    ``return_scene`` also returns the :class:`Scene`. Raises :class:`SyntheticGenerationError`.
    """
    return (generator or PairGenerator()).pair(seed, kind, overlap_range, consecutive, return_scene)


def make_sequence(seed: int, n_scans: int, generator: PairGenerator | None = None, rate_hz: float = 10.0,
                  speed_range: tuple[float, float] = (4.0, 12.0)) -> dict[str, Any]:
    """A LiDAR drive down a street: ``n_scans`` sweeps at ``rate_hz`` with speed in ``speed_range`` m/s.

    Returns ``scans``: list of (N_i, 3) float32 sensor frame, ``rings``: list of (N_i,) int16,
    ``poses``: (n_scans, 4, 4) float64 sensor->world (world = street frame, first pose arbitrary),
    ``stamps``: (n_scans,) float64 seconds from the first scan, ``seed``.
    """
    return (generator or PairGenerator()).sequence(seed, n_scans, rate_hz, speed_range)
