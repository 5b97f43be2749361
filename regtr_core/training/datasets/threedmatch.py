"""3DMatch / 3DLoMatch fragment pairs in the Predator layout.

``info`` pickle (``train_info.pkl``, ``val_info.pkl``, ``test_3DMatch_info.pkl`` ...): a dict with
``src`` / ``tgt`` (K relative paths such as ``test/7-scenes-redkitchen/cloud_bin_0.pth``), ``rot``
(K, 3, 3), ``trans`` (K, 3, 1) mapping source into the target frame, ``overlap`` (K,). Fragments
are ``cloud_bin_*.pth`` files under ``root`` (read by :func:`regtr_core.pointcloud_io.load_points`,
restricted unpickler). The info pickle is read with a restricted unpickler as well (numpy arrays
and scalars only).

Training augmentation = the paper's (spec §11): small rigid perturbation, jitter 0.005, shuffle +
truncation to 30 000 points, random src/tgt swap. GT overlap radius 0.0375 m.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from regtr_core.training.datasets import register_dataset
from regtr_core.training.datasets.transforms import make_pose, paper_augment, with_overlap
from regtr_core.pointcloud_io import load_info_pickle, load_points

__all__ = ["ThreeDMatchPairs"]

OVERLAP_RADIUS = 0.0375


@register_dataset("3dmatch")
class ThreeDMatchPairs(torch.utils.data.Dataset):
    """Pairs of a Predator info file whose fragments exist under ``root``.

    ``root``: folder holding the info's relative paths (e.g. ``.../indoor``); ``info``: the pickle;
    ``augment``: paper augmentation (training) when True; ``skip_missing``: drop entries whose
    fragments are absent (the conformance data holds only the demo fragments) instead of raising.
    Items are pair samples (see :mod:`regtr_core.training.datasets.transforms`) with ``overlap_ratio``.
    """

    def __init__(self, root: str | Path, info: str | Path, *, augment: bool = False, skip_missing: bool = False,
                 overlap_radius: float = OVERLAP_RADIUS, max_points: Optional[int] = 30000, seed: int = 0) -> None:
        self.root = Path(root)
        data = load_info_pickle(info)
        entries = list(zip(data["src"], data["tgt"], data["rot"], data["trans"],
                           data.get("overlap", [np.nan] * len(data["src"]))))
        present = [e for e in entries if (self.root / e[0]).is_file() and (self.root / e[1]).is_file()]
        if len(present) < len(entries) and not skip_missing:
            missing = next(e for e in entries if e not in present)
            raise ValueError(f"{len(entries) - len(present)} of {len(entries)} pairs of {info} have missing "
                             f"fragments under {self.root} (first: {missing[0]} / {missing[1]}); "
                             f"pass skip_missing=True to use only the pairs present")
        self.entries = present
        self.augment, self.overlap_radius, self.max_points = bool(augment), float(overlap_radius), max_points
        self.seed, self.epoch = int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation stream of training epoch ``epoch``."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, index: int) -> dict[str, Any]:
        src_path, tgt_path, rot, trans, overlap = self.entries[index]
        sample = {
            "src_xyz": load_points(self.root / src_path),
            "tgt_xyz": load_points(self.root / tgt_path),
            "pose": make_pose(np.asarray(rot, dtype=np.float64), np.asarray(trans, dtype=np.float64)),
            "name": f"{src_path}|{tgt_path}",
            "overlap_ratio": float(overlap),
        }
        sample = with_overlap(sample, self.overlap_radius)
        if not self.augment:
            return sample
        rng = np.random.default_rng([self.seed, self.epoch, index])
        return paper_augment(sample, rng, max_points=self.max_points)
