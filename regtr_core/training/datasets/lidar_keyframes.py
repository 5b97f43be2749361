"""Real LiDAR scan pairs from ``lidar_keyframes`` sequences (``../shared/data/lidar_keyframes``), labels checked by ICP.

Pairs are drawn as the KITTI-style protocol draws them (:mod:`regtr_core.evaluation.lidar_pairs`): every pair
of scans ``min_distance`` .. ``max_distance`` metres apart (0 .. 40 m by default) is a candidate, the first
``pairs_per_sequence`` of a seeded permutation are kept, and each label (the odometry's
``inv(poses[tgt]) @ poses[src]``) is checked by point-to-plane ICP from it
(:func:`~regtr_core.evaluation.lidar_pairs.checked_pair`). An item whose label fails the check is ``None``:
:func:`regtr_core.training.datasets.cache.build_cache` skips it, so the check runs in the cache's worker
processes. A verified item's ``pose`` is the ICP-refined label (source -> target), and with ``random_yaw`` the
source is turned about its sensor's z axis by the protocol's per-pair yaw.

**Split.** :data:`TEST_SEQUENCES` (the Ouster sequence, issue #25's held-out drive) never enter: naming one
raises ``ValueError``. ``split="train"`` is every other sequence of ``root`` minus ``val_sequences``,
``split="val"`` is ``val_sequences`` (default :data:`VAL_SEQUENCES`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from regtr_core.evaluation.lidar_pairs import LabelCheck, candidate_pairs, checked_pair, draw_pairs
from regtr_core.evaluation.lidar_sequences import LidarSequence, load_lidar_sequence
from regtr_core.training.datasets import register_dataset
from regtr_core.training.datasets.transforms import Sample

__all__ = ["LidarKeyframePairs", "TEST_SEQUENCES", "VAL_SEQUENCES", "resolve_sequences"]

TEST_SEQUENCES = ("new_Riverside02_bag_281",)
VAL_SEQUENCES = ("HKU_2_bag",)


def resolve_sequences(root: Path, split: str, val_sequences: Sequence[str],
                      sequences: Optional[Sequence[str]] = None) -> list[str]:
    """The sequence names of ``split`` ("train" / "val") under ``root``, or ``sequences`` when given; ValueError
    when any of them is a test sequence, is missing, or the split is empty."""
    available = sorted(p.stem for p in root.glob("*.npz"))
    if sequences is None:
        if split not in ("train", "val"):
            raise ValueError(f"split must be 'train' or 'val', got {split!r}")
        chosen = [s for s in available if s not in TEST_SEQUENCES and (s in val_sequences) == (split == "val")]
    else:
        chosen = list(sequences)
    held_out = sorted(set(chosen) & set(TEST_SEQUENCES))
    if held_out:
        raise ValueError(f"{held_out} are held out for testing (issue #25) and never train or select a model")
    missing = sorted(set(chosen) - set(available))
    if missing:
        raise ValueError(f"no sequence {missing} in {root} (sequences: {available})")
    if not chosen:
        raise ValueError(f"split {split!r} of {root} holds no sequence")
    return chosen


@register_dataset("lidar_keyframes")
class LidarKeyframePairs(torch.utils.data.Dataset):
    """Drawn pairs of the chosen sequences (module docstring), in sequence then (tgt, src) order.

    Item: None when the label check refuses the pair, else a pair sample with ``src_xyz`` (N, 3) float32 (source
    sensor frame, turned by the pair's yaw), ``tgt_xyz`` (M, 3) float32 (target sensor frame), ``pose`` (4, 4)
    float64 source -> target, ``name`` ``"<sequence>/<tgt>-<src>"``, ``distance_m``.
    """

    def __init__(self, root: str | Path, split: str = "train", sequences: Optional[Sequence[str]] = None,
                 val_sequences: Sequence[str] = VAL_SEQUENCES, min_distance: float = 0.0,
                 max_distance: float = 40.0, pairs_per_sequence: int = 1000, random_yaw: bool = True,
                 seed: int = 0) -> None:
        root = Path(root)
        names = resolve_sequences(root, split, tuple(val_sequences), sequences)
        self.sequences: list[LidarSequence] = [load_lidar_sequence(root, name) for name in names]
        self.random_yaw, self.seed, self.check = bool(random_yaw), int(seed), LabelCheck()
        rows = []
        for k, seq in enumerate(self.sequences):
            drawn = draw_pairs(candidate_pairs(seq.positions(), min_distance, max_distance), pairs_per_sequence, seed)
            rows.extend((k, int(tgt), int(src)) for tgt, src in drawn)
        self.pairs = np.array(rows, dtype=np.int64).reshape(-1, 3)

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> Optional[Sample]:
        k, tgt, src = (int(v) for v in self.pairs[index])
        seq = self.sequences[k]
        pair = checked_pair(seq, tgt, src, self.random_yaw, self.seed, self.check)
        if not pair.verdict.verified:
            return None
        src_xyz, tgt_xyz = pair.clouds(seq)
        return {"src_xyz": src_xyz, "tgt_xyz": tgt_xyz.copy(), "pose": pair.pose_gt, "name": f"{seq.name}/{tgt}-{src}",
                "distance_m": pair.distance_m}
