"""Real 3DMatch fragments in the ``3dmatch_real`` layout (``../shared/data/3dmatch_real``).

Layout under ``root``:

* ``<scene>.npz`` (``allow_pickle=False``): ``points`` (P, 3) float32, every fragment of the scene
  concatenated, metres, each in its own camera frame; ``offsets`` (F + 1,) int64 (fragment k is
  ``points[offsets[k]:offsets[k + 1]]``); ``fragment_ids`` (F,) int64, the 3DMatch fragment number
  (``cloud_bin_<id>``) of fragment k; ``poses`` (F, 4, 4) float64 fragment -> scene (world) frame;
* ``benchmarks/<3DMatch|3DLoMatch>/<scene>/gt.log, gt.info, gt_overlap.log`` (benchmark pair lists,
  read by :mod:`regtr_core.evaluation.metrics` and ``regtr-benchmark 3dmatch``);
* ``manifest.json`` (optional here): ``{"scenes": {<scene>: {"split": "train" | "test", ...}}}``.

A scene file is read by :class:`~regtr_core.training.datasets.scene_fragments.SceneFragments` (numpy only, so
``msg_tools`` can use it without torch; re-exported here).

**Split.** The two test scenes (:data:`TEST_SCENES`, plus any scene the manifest marks ``test``) are for
reporting only. This dataset never holds them: ``scenes`` naming one raises ``ValueError``, and the
default scene lists are train scenes only. Validation comes from the train scenes: by default
:data:`VAL_SCENES` is held back (``split="train"`` = train scenes minus ``val_scenes``,
``split="val"`` = ``val_scenes``). The conformance pair home_at 38 -> 41 is never a training pair.

**Pairs.** Every fragment pair ``(i, j)``, ``i < j`` (fragment ids), of a scene whose ground-truth
overlap is above ``min_overlap`` (0.1). Overlap of ``(i, j)`` = fraction of fragment i's points with a
point of fragment j within ``overlap_radius`` (3.75 cm) once both are in the scene frame, the
convention of ``gt_overlap.log`` (:func:`fragment_overlaps`). A pair sample has source = fragment j,
target = fragment i and ``pose = inv(poses[i]) @ poses[j]`` (maps j into i's frame, as ``gt.log``), plus
``overlap_ratio``. Training augmentation (``augment``) is the paper's
(:func:`regtr_core.training.datasets.transforms.paper_augment`: perturbation, jitter 0.005, shuffle + 30 000
points, random swap), randomness a function of ``(seed, epoch, index)``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree

from regtr_core.training.datasets import register_dataset
from regtr_core.training.datasets.scene_fragments import SceneFragments
from regtr_core.training.datasets.threedmatch import OVERLAP_RADIUS
from regtr_core.training.datasets.transforms import paper_augment, with_overlap

__all__ = ["ThreeDMatchRealPairs", "SceneFragments", "TRAIN_SCENES", "TEST_SCENES", "VAL_SCENES",
           "MIN_OVERLAP", "fragment_overlaps", "scene_splits", "reporting_scenes", "check_trainable",
           "resolve_scenes"]

TRAIN_SCENES = (
    "sun3d-home_at-home_at_scan1_2013_jan_1",
    "sun3d-home_md-home_md_scan9_2012_sep_30",
    "sun3d-hotel_uc-scan3",
    "sun3d-hotel_umd-maryland_hotel1",
    "sun3d-mit_76_studyroom-76-1studyroom2",
)
TEST_SCENES = (
    "sun3d-hotel_umd-maryland_hotel3",
    "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika",
)
VAL_SCENES = ("sun3d-hotel_umd-maryland_hotel1",)
MIN_OVERLAP = 0.1
# conformance inputs (../shared/conformance), never training pairs: (scene, i, j) with pose j -> i
CONFORMANCE_PAIRS = (("sun3d-home_at-home_at_scan1_2013_jan_1", 38, 41),)


def fragment_overlaps(scene: SceneFragments, radius: float = OVERLAP_RADIUS,
                      pairs: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth overlap of fragment pairs of ``scene``.

    ``pairs`` (K, 2) fragment ids (i, j) (default: every i < j). Returns (``pairs`` (K, 2) int64,
    ``overlap`` (K,) float64) with ``overlap[k]`` = fraction of fragment i's points having a point of
    fragment j within ``radius`` in the scene frame (``gt_overlap.log``'s convention). Pairs whose
    bounding boxes (grown by ``radius``) do not meet are 0 without a search, and only the points of i
    inside j's grown box are searched (one KD-tree per fragment j, built once).
    """
    ids = scene.fragment_ids
    if pairs is None:
        a, b = np.triu_indices(len(ids), 1)
        pairs = np.stack([ids[a], ids[b]], axis=1)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    world = {int(f): scene.world(int(f)) for f in np.unique(pairs)}
    lo = {f: w.min(axis=0) - radius for f, w in world.items()}
    hi = {f: w.max(axis=0) + radius for f, w in world.items()}
    trees: dict[int, cKDTree] = {}
    overlap = np.zeros(len(pairs))
    for k, (i, j) in enumerate(pairs.tolist()):
        if np.any(lo[i] > hi[j]) or np.any(lo[j] > hi[i]):
            continue
        inside = world[i][np.all((world[i] >= lo[j]) & (world[i] <= hi[j]), axis=1)]
        if len(inside):
            if j not in trees:
                trees[j] = cKDTree(world[j])
            dist, _ = trees[j].query(inside, k=1, distance_upper_bound=radius, workers=-1)
            overlap[k] = np.count_nonzero(np.isfinite(dist)) / len(world[i])
    return pairs, overlap


def scene_splits(root: str | Path) -> dict[str, str]:
    """``{scene: "train" | "test"}`` of the built-in split, updated by ``root/manifest.json`` when present."""
    splits = {s: "train" for s in TRAIN_SCENES} | {s: "test" for s in TEST_SCENES}
    manifest = Path(root) / "manifest.json"
    if manifest.is_file():
        scenes = json.loads(manifest.read_text()).get("scenes", {})
        splits |= {name: str(info.get("split", "train")) for name, info in scenes.items()}
    return splits


def reporting_scenes(root: str | Path) -> list[str]:
    """Scenes that must never reach training or model selection: :data:`TEST_SCENES` and the manifest's."""
    return sorted(set(TEST_SCENES) | {s for s, split in scene_splits(root).items() if split == "test"})


def check_trainable(root: str | Path, scenes: Iterable[str]) -> list[str]:
    """``scenes`` as a list; raises ``ValueError`` if any is a test scene (reporting only)."""
    scenes = list(scenes)
    banned = sorted(set(scenes) & set(reporting_scenes(root)))
    if banned:
        raise ValueError(f"scenes {banned} are 3dmatch_real test scenes: they are for reporting only and never "
                         "enter a training or validation set")
    return scenes


def resolve_scenes(root: str | Path, split: str, scenes: Optional[Sequence[str]] = None,
                   val_scenes: Sequence[str] = VAL_SCENES) -> list[str]:
    """Scenes of ``split`` (``train``: the train scenes with a file under ``root``, minus ``val_scenes``;
    ``val``: ``val_scenes``), or the explicit ``scenes``; never a test scene (``ValueError``)."""
    if scenes is not None:
        return check_trainable(root, scenes)
    check_trainable(root, val_scenes)
    if split == "train":
        present = {p.stem for p in Path(root).glob("*.npz")}
        return [s for s, kind in sorted(scene_splits(root).items())
                if kind == "train" and s in present and s not in set(val_scenes)]
    if split == "val":
        return list(val_scenes)
    raise ValueError(f"split must be 'train' or 'val', got {split!r}")


@register_dataset("3dmatch_real")
class ThreeDMatchRealPairs(torch.utils.data.Dataset):
    """Training / validation pairs of the ``3dmatch_real`` layout (see module docstring).

    ``root``: the layout folder; ``split`` / ``scenes`` / ``val_scenes``: which scenes
    (:func:`resolve_scenes`; test scenes are refused); ``min_overlap``: keep pairs above it;
    ``max_fragments``: use only the first fragments of each scene (small slices, tests);
    ``max_pairs``: keep this many pairs spread evenly over the sorted list (validation subsets);
    ``augment``: False, True (paper augmentation with ``max_points``) or keyword arguments of
    :func:`~regtr_core.training.datasets.transforms.paper_augment`.
    """

    def __init__(self, root: str | Path, *, split: str = "train", scenes: Optional[Sequence[str]] = None,
                 val_scenes: Sequence[str] = VAL_SCENES, min_overlap: float = MIN_OVERLAP,
                 overlap_radius: float = OVERLAP_RADIUS, max_fragments: Optional[int] = None,
                 max_pairs: Optional[int] = None, augment: bool | Mapping[str, Any] = False,
                 max_points: Optional[int] = 30000, seed: int = 0) -> None:
        self.root = Path(root)
        self.scene_names = resolve_scenes(self.root, split, scenes, val_scenes)
        if not self.scene_names:
            raise ValueError(f"no {split} scenes left under {self.root}")
        self.scenes = [self._load_scene(s, max_fragments) for s in self.scene_names]
        self.overlap_radius = float(overlap_radius)
        self.pairs = self._select_pairs(min_overlap, max_pairs)
        if not self.pairs:
            raise ValueError(f"no fragment pair of {self.scene_names} has overlap > {min_overlap}")
        self.augment = augment if isinstance(augment, Mapping) else ({"max_points": max_points} if augment else None)
        self.seed, self.epoch = int(seed), 0

    def _load_scene(self, scene: str, max_fragments: Optional[int]) -> SceneFragments:
        full = SceneFragments.load(self.root, scene)
        if max_fragments is None or max_fragments >= len(full):
            return full
        n = int(max_fragments)
        return SceneFragments(scene, full.points[:full.offsets[n]], full.offsets[:n + 1], full.fragment_ids[:n],
                              full.poses[:n])

    def _select_pairs(self, min_overlap: float, max_pairs: Optional[int]) -> list[tuple[int, int, int, float]]:
        """(scene row, i, j, overlap) of every kept pair, in scene then gt order."""
        excluded = {(s, i, j) for s, i, j in CONFORMANCE_PAIRS}
        out = []
        for row, scene in enumerate(self.scenes):
            pairs, overlap = fragment_overlaps(scene, self.overlap_radius)
            out += [(row, int(i), int(j), float(o)) for (i, j), o in zip(pairs.tolist(), overlap)
                    if o > min_overlap and (scene.name, i, j) not in excluded]
        if max_pairs is not None and len(out) > max_pairs:
            out = [out[k] for k in np.unique(np.linspace(0, len(out) - 1, int(max_pairs)).round().astype(int))]
        return out

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation stream of training epoch ``epoch``."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict[str, Any]:
        row, i, j, overlap = self.pairs[index]
        scene = self.scenes[row]
        sample = with_overlap({"src_xyz": scene.fragment(j).copy(), "tgt_xyz": scene.fragment(i).copy(),
                               "pose": scene.relative_pose(i, j), "name": f"{scene.name}:{j}->{i}",
                               "overlap_ratio": overlap}, self.overlap_radius)
        if self.augment is None:
            return sample
        return paper_augment(sample, np.random.default_rng([self.seed, self.epoch, index]), **self.augment)
