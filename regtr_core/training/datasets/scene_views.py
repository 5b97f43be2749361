"""New RGB-D training pairs cut from a scene's reconstruction: dataset ``3dmatch_views`` (issue #24, item 2).

A ``3dmatch_real`` scene has a few hundred fragment pairs, so a model trained on them sees each many times and
over-fits. Its fragments, moved into the scene frame and merged, are a reconstruction of the whole room, and any
camera placed in that room sees a new fragment of it. This dataset places two virtual depth cameras near the
cameras of two real fragments of a scene, cuts what each sees from the reconstruction and returns them as a pair:
new viewpoints, new relative poses and new overlaps, from real surfaces.

**A view** (:func:`cut_view`): the camera of a real fragment (its frame, an optical frame: +z forward, +y down,
as the fragments are), turned about its y axis by U[-``yaw_deg``, ``yaw_deg``], about its x axis by
U[-``pitch_deg``, ``pitch_deg``] and moved by N(0, ``shift``²) per axis. It keeps the reconstruction's points
in its field of view (``fov_deg``, horizontal and vertical, the fragments' spread) at ranges within ``ranges``,
and only the nearest surface along each ray: points are binned into ``pixels`` and a point is kept when its
depth is within ``surface_gap`` (+ 2 % of the depth) of its bin's nearest point.

**A pair** (item ``index``, randomness a function of ``(seed, index)``): a scene drawn uniformly, a real
fragment k and a second one within ``max_gap`` fragments of it, one view near each. The pair is kept when its
overlap (the share of the source view's points with a target point within ``overlap_radius``, the
``gt_overlap.log`` convention, and the same the other way round) is at least ``min_overlap`` both ways; up to
``tries`` draws, else the item is None (``build_cache`` skips it). Source = the view near the second fragment,
target = the view near k, each in its own camera frame, ``pose`` source -> target.

The reconstruction of a scene is its fragments' points in the scene frame, grid-subsampled to ``voxel``
(metres). Test scenes are refused (:func:`~regtr_core.training.datasets.threedmatch_real.resolve_scenes`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch

from regtr_core.inference.preprocess import grid_subsample
from regtr_core.training.datasets import register_dataset
from regtr_core.training.datasets.scene_fragments import SceneFragments
from regtr_core.training.datasets.threedmatch import OVERLAP_RADIUS
from regtr_core.training.datasets.threedmatch_real import MIN_OVERLAP, VAL_SCENES, resolve_scenes
from regtr_core.training.datasets.transforms import apply_pose, invert_pose, make_pose, overlap_masks
from regtr_core.evaluation.metrics import axis_rotation_pose

__all__ = ["SceneViews", "cut_view", "reconstruction"]


def reconstruction(scene: SceneFragments, voxel: float) -> np.ndarray:
    """(P, 3) float32 points of every fragment of ``scene`` in the scene frame, grid-subsampled to ``voxel``."""
    world = np.concatenate([scene.world(int(f)) for f in scene.fragment_ids]).astype(np.float32)
    return grid_subsample(world, voxel).numpy()


def cut_view(world: np.ndarray, camera: np.ndarray, *, fov_deg: tuple[float, float] = (60.0, 46.0),
             ranges: tuple[float, float] = (0.4, 4.0), pixels: tuple[int, int] = (80, 60),
             surface_gap: float = 0.05) -> np.ndarray:
    """What a depth camera at ``camera`` sees of the reconstruction ``world`` (module docstring).

    ``world`` (P, 3) float32, scene frame; ``camera`` (4, 4) camera -> scene (optical frame). Returns the
    visible points, (K, 3) float32, camera frame.
    """
    local = apply_pose(invert_pose(camera), world.astype(np.float64))
    depth = local[:, 2]
    half = np.tan(np.radians(np.asarray(fov_deg) / 2.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = local[:, 0] / depth, local[:, 1] / depth
    seen = (depth > ranges[0]) & (np.linalg.norm(local, axis=1) < ranges[1]) & (np.abs(u) < half[0]) \
        & (np.abs(v) < half[1])
    local, depth, u, v = local[seen], depth[seen], u[seen], v[seen]
    col = np.minimum(((u / half[0] + 1) / 2 * pixels[0]).astype(np.int64), pixels[0] - 1)
    row = np.minimum(((v / half[1] + 1) / 2 * pixels[1]).astype(np.int64), pixels[1] - 1)
    bins = row * pixels[0] + col
    nearest = np.full(pixels[0] * pixels[1], np.inf)
    np.minimum.at(nearest, bins, depth)
    front = depth <= nearest[bins] + surface_gap + 0.02 * depth
    return local[front].astype(np.float32)


@register_dataset("3dmatch_views")
class SceneViews(torch.utils.data.Dataset):
    """Pairs of virtual views cut from ``3dmatch_real`` reconstructions (module docstring).

    ``root``, ``split``, ``scenes``, ``val_scenes``: as the ``3dmatch_real`` dataset (test scenes refused);
    ``n_pairs``: the dataset's length; the other keywords are the strengths of the module docstring.
    """

    def __init__(self, root: str | Path, *, split: str = "train", scenes: Optional[Sequence[str]] = None,
                 val_scenes: Sequence[str] = VAL_SCENES, n_pairs: int = 1000, seed: int = 0,
                 voxel: float = 0.025, yaw_deg: float = 30.0, pitch_deg: float = 10.0, shift: float = 0.25,
                 max_gap: int = 8, min_overlap: float = MIN_OVERLAP, overlap_radius: float = OVERLAP_RADIUS,
                 tries: int = 20, view: Optional[dict[str, Any]] = None) -> None:
        self.root = Path(root)
        self.scene_names = resolve_scenes(self.root, split, scenes, val_scenes)
        if not self.scene_names:
            raise ValueError(f"no 3dmatch_real scenes for split {split!r} under {self.root}")
        if n_pairs < 1 or voxel <= 0 or max_gap < 1 or tries < 1:
            raise ValueError("n_pairs, voxel, max_gap and tries must be positive")
        self.n_pairs, self.seed, self.voxel = int(n_pairs), int(seed), float(voxel)
        self.yaw_deg, self.pitch_deg, self.shift = float(yaw_deg), float(pitch_deg), float(shift)
        self.max_gap, self.min_overlap, self.overlap_radius = int(max_gap), float(min_overlap), float(overlap_radius)
        self.tries, self.view = int(tries), dict(view or {})
        self._scenes: dict[str, tuple[SceneFragments, np.ndarray]] = {}

    def __len__(self) -> int:
        return self.n_pairs

    def _scene(self, name: str) -> tuple[SceneFragments, np.ndarray]:
        if name not in self._scenes:
            scene = SceneFragments.load(self.root, name)
            self._scenes[name] = (scene, reconstruction(scene, self.voxel))
        return self._scenes[name]

    def _camera(self, scene: SceneFragments, row: int, rng: np.random.Generator) -> np.ndarray:
        """(4, 4) camera -> scene: fragment ``row``'s camera, turned and moved (module docstring)."""
        turn = axis_rotation_pose(1, rng.uniform(-self.yaw_deg, self.yaw_deg)) \
            @ axis_rotation_pose(0, rng.uniform(-self.pitch_deg, self.pitch_deg))
        return scene.poses[row] @ make_pose(np.eye(3), rng.normal(size=3) * self.shift) @ turn

    def __getitem__(self, index: int) -> Optional[dict[str, Any]]:
        if not 0 <= index < self.n_pairs:
            raise IndexError(index)
        rng = np.random.default_rng([self.seed, index])
        name = self.scene_names[rng.integers(len(self.scene_names))]
        scene, world = self._scene(name)
        for _ in range(self.tries):
            k = int(rng.integers(len(scene)))
            j = int(np.clip(k + rng.integers(-self.max_gap, self.max_gap + 1), 0, len(scene) - 1))
            tgt_cam, src_cam = self._camera(scene, k, rng), self._camera(scene, j, rng)
            tgt, src = cut_view(world, tgt_cam, **self.view), cut_view(world, src_cam, **self.view)
            if min(len(src), len(tgt)) < 100:
                continue
            pose = invert_pose(tgt_cam) @ src_cam
            src_o, tgt_o = overlap_masks(src, tgt, pose, self.overlap_radius)
            if min(src_o.mean(), tgt_o.mean()) >= self.min_overlap:
                return {"src_xyz": src, "tgt_xyz": tgt, "pose": pose, "src_overlap": src_o, "tgt_overlap": tgt_o,
                        "name": f"{name}:view{index}", "overlap_ratio": float(src_o.mean())}
        return None
