"""Batch pair samples into the network input: stacked ``Pyramid`` + GT pose + GT overlap pyramid.

:class:`PairCollate` is a picklable callable, so it runs inside ``DataLoader`` worker processes
(pyramid construction is the expensive CPU part of a training step).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import torch

from regtr_core.training.losses import overlap_pyramid
from regtr_core.inference.preprocess import Pyramid, build_pyramid

__all__ = ["PairBatch", "PairCollate"]


@dataclass
class PairBatch:
    """One batch of B pairs.

    ``pyramid``: stacked [src_0..src_{B-1}, tgt_0..tgt_{B-1}]; ``poses`` (B, 4, 4) float32 src->tgt;
    ``overlap``: GT overlap per pyramid level, (n_l,) float32 in stacked order; ``names`` (B,);
    ``extras``: per-item values of any additional sample keys (e.g. ModelNet ``raw`` clouds).
    """

    pyramid: Pyramid
    poses: torch.Tensor
    overlap: list[torch.Tensor]
    names: list[str]
    extras: dict[str, list[Any]] = field(default_factory=dict)

    @property
    def batch_size(self) -> int:
        """Number of pairs B."""
        return int(self.poses.shape[0])


_CORE_KEYS = {"src_xyz", "tgt_xyz", "pose", "src_overlap", "tgt_overlap", "name"}


class PairCollate:
    """``collate_fn`` building a :class:`PairBatch` with the pyramid of a given model geometry.

    ``pyramid_kwargs``: keyword arguments of ``build_pyramid`` (``RegTRConfig.pyramid_kwargs()``).
    """

    def __init__(self, pyramid_kwargs: dict[str, Any]) -> None:
        self.pyramid_kwargs = dict(pyramid_kwargs)

    def __call__(self, samples: Sequence[dict[str, Any]]) -> PairBatch:
        """Stack ``samples`` (list of pair samples) into one batch."""
        if not samples:
            raise ValueError("cannot collate an empty list of samples")
        clouds = [s["src_xyz"] for s in samples] + [s["tgt_xyz"] for s in samples]
        masks = [s["src_overlap"] for s in samples] + [s["tgt_overlap"] for s in samples]
        points = torch.from_numpy(np.ascontiguousarray(np.concatenate(clouds, axis=0), dtype=np.float32))
        lengths = [int(c.shape[0]) for c in clouds]
        pyramid = build_pyramid(points, lengths, **self.pyramid_kwargs)
        level0 = torch.from_numpy(np.concatenate(masks).astype(np.float32))
        poses = torch.from_numpy(np.stack([s["pose"] for s in samples]).astype(np.float32))
        extra_keys = sorted(set().union(*(s.keys() for s in samples)) - _CORE_KEYS)
        return PairBatch(
            pyramid=pyramid,
            poses=poses,
            overlap=overlap_pyramid(level0, pyramid.pools),
            names=[str(s.get("name", "")) for s in samples],
            extras={k: [s.get(k) for s in samples] for k in extra_keys},
        )
