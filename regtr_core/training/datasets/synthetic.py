"""Procedurally generated registration pairs (indoor depth fragments, outdoor LiDAR sweeps).

Item ``i`` of a split is generated from seed ``SPLIT_SEED_BASE[split] + seed_offset + i``; the
split ranges never overlap, and the bag fixtures use seeds >= ``FIXTURE_SEED_BASE``:

=========  ===========================
split      seeds
=========  ===========================
train      [0, 1 000 000)
val        [1 000 000, 2 000 000)
test       [2 000 000, 3 000 000)
fixtures   [9 000 000, ...)
=========  ===========================

Kinds alternate with ``i`` (balanced batches); a per-seed draw makes a pair a *low-overlap* pair
(overlap in ``low_overlap_range``, probability ``low_overlap_fraction``), a *consecutive-scan* pair
(probability ``consecutive_fraction``) or a regular pair (overlap in ``overlap_range``).
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
import torch

from regtr_core.training.datasets import register_dataset
from regtr_core.training.synthetic.pairs import KINDS, PairGenerator, SyntheticGenerationError, make_pair
from regtr_core.training.synthetic.sensors import SpinningLidar

__all__ = ["SyntheticPairs", "SPLIT_SEED_BASE", "SEEDS_PER_SPLIT", "FIXTURE_SEED_BASE"]

SEEDS_PER_SPLIT = 1_000_000
SPLIT_SEED_BASE = {"train": 0, "val": SEEDS_PER_SPLIT, "test": 2 * SEEDS_PER_SPLIT}
FIXTURE_SEED_BASE = 9 * SEEDS_PER_SPLIT
_MODE_STREAM = 7


@register_dataset("synthetic")
class SyntheticPairs(torch.utils.data.Dataset):
    """Pair samples (see :mod:`regtr_core.training.datasets.transforms`) from :func:`make_pair`.

    Item keys: ``src_xyz`` (N, 3) float32 source-sensor frame, ``tgt_xyz`` (M, 3) float32 target-sensor
    frame, ``pose`` (4, 4) float64 src->tgt, ``src_overlap`` (N,) bool, ``tgt_overlap`` (M,) bool (GT
    overlap at ``overlap_radius`` metres, default per kind), ``name``, plus ``overlap`` (float),
    ``kind`` and ``seed``. ``lidar_resolution_deg``: horizontal step of the 64-beam LiDAR (default 0.6
    deg = 38k rays instead of the 128k of a full 0.18 deg sweep: the network sees sweeps after voxel
    subsampling anyway, and generation stays cheap); ``generator`` overrides all sensor settings.
    ``transform``: optional callable applied to every sample (e.g. an
    augmentation); it receives the sample and a generator seeded from the item seed.
    """

    def __init__(self, split: str = "train", length: int = 10_000, seed_offset: int = 0,
                 kinds: Sequence[str] = KINDS, overlap_range: tuple[float, float] = (0.3, 1.0),
                 low_overlap_range: tuple[float, float] = (0.1, 0.3), low_overlap_fraction: float = 0.2,
                 consecutive_fraction: float = 0.2, overlap_radius: dict[str, float] | None = None,
                 lidar_resolution_deg: float = 0.6, generator: PairGenerator | None = None,
                 transform: Callable[[dict[str, Any], np.random.Generator], dict[str, Any]] | None = None) -> None:
        if split not in SPLIT_SEED_BASE:
            raise ValueError(f"split must be one of {sorted(SPLIT_SEED_BASE)}, got {split!r}")
        if length < 0 or seed_offset < 0 or seed_offset + length > SEEDS_PER_SPLIT:
            raise ValueError(f"seed_offset + length must lie in [0, {SEEDS_PER_SPLIT}], got {seed_offset} + {length}")
        if not kinds or any(k not in KINDS for k in kinds):
            raise ValueError(f"kinds must be a non-empty subset of {KINDS}, got {kinds!r}")
        if not (0.0 <= low_overlap_fraction and 0.0 <= consecutive_fraction
                and low_overlap_fraction + consecutive_fraction <= 1.0):
            raise ValueError("low_overlap_fraction and consecutive_fraction must be >= 0 with sum <= 1")
        gen = generator or PairGenerator(lidar=SpinningLidar(horizontal_resolution=lidar_resolution_deg))
        if overlap_radius is not None:
            gen = PairGenerator(gen.camera, gen.lidar, tuple({**dict(gen.radius), **overlap_radius}.items()),
                                gen.fragment_spread_deg, gen.fragment_baseline)
        self.split, self.length, self.seed_offset = split, int(length), int(seed_offset)
        self.kinds = tuple(kinds)
        self.overlap_range, self.low_overlap_range = tuple(overlap_range), tuple(low_overlap_range)
        self.low_overlap_fraction, self.consecutive_fraction = low_overlap_fraction, consecutive_fraction
        self.generator = gen
        self.transform = transform

    def __len__(self) -> int:
        return self.length

    def seed_of(self, index: int) -> int:
        """Generator seed of item ``index``."""
        return SPLIT_SEED_BASE[self.split] + self.seed_offset + int(index)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not -self.length <= index < self.length:
            raise IndexError(f"index {index} out of range for {self.length} pairs")
        index %= self.length
        seed = self.seed_of(index)
        kind = self.kinds[index % len(self.kinds)]
        rng = np.random.default_rng(np.random.SeedSequence([seed, _MODE_STREAM]))
        u = rng.random()
        consecutive = u < self.consecutive_fraction
        low = not consecutive and u < self.consecutive_fraction + self.low_overlap_fraction
        try:
            pair = make_pair(seed, kind, self.low_overlap_range if low else self.overlap_range,
                             consecutive=consecutive, generator=self.generator)
        except SyntheticGenerationError as err:
            raise SyntheticGenerationError(f"{self.split} item {index}: {err}") from err
        sample = {key: pair[key] for key in ("src_xyz", "tgt_xyz", "pose", "src_overlap", "tgt_overlap", "name",
                                              "overlap", "kind", "seed")}
        return self.transform(sample, rng) if self.transform is not None else sample
