"""``synthetic_mix``: the training mixture of the bundled model, drawn from
:func:`regtr_core.training.synthetic.pairs.make_pair` by a fixed schedule over the item index.

Item i uses seed ``seed_offset + i``; its kind alternates indoor / outdoor (``kinds``) and its regime
cycles through ``regimes`` (default: consecutive frames, low overlap 10-40 %, general 30-100 %), so
any prefix of the dataset is balanced. Disjoint ``seed_offset`` ranges give train / val / test splits.
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import torch

from regtr_core.training.datasets import register_dataset
from regtr_core.training.synthetic.pairs import SyntheticGenerationError, make_pair

__all__ = ["SyntheticMix", "DEFAULT_REGIMES"]

DEFAULT_REGIMES: tuple[dict[str, Any], ...] = (
    {"consecutive": True},
    {"overlap_range": (0.1, 0.4)},
    {"overlap_range": (0.3, 1.0)},
    {"overlap_range": (0.3, 1.0)},
)


@register_dataset("synthetic_mix")
class SyntheticMix(torch.utils.data.Dataset):
    """``n`` procedural pairs (metres, sensor frames; see ``make_pair``) in a balanced schedule.

    A seed whose pair cannot be generated is replaced by the next seeds ``+ n`` (deterministic).
    """

    def __init__(self, n: int, seed_offset: int = 0, kinds: Sequence[str] = ("indoor", "outdoor"),
                 regimes: Optional[Sequence[dict[str, Any]]] = None) -> None:
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        self.n, self.seed_offset, self.kinds = int(n), int(seed_offset), list(kinds)
        self.regimes = [dict(r) for r in (regimes if regimes is not None else DEFAULT_REGIMES)]

    def __len__(self) -> int:
        return self.n

    def spec(self, index: int) -> dict[str, Any]:
        """Kind and make_pair options of item ``index``."""
        kind = self.kinds[index % len(self.kinds)]
        regime = self.regimes[(index // len(self.kinds)) % len(self.regimes)]
        return {"kind": kind, **{k: tuple(v) if isinstance(v, list) else v for k, v in regime.items()}}

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not 0 <= index < self.n:
            raise IndexError(index)
        spec = self.spec(index)
        for attempt in range(4):
            try:
                pair = make_pair(self.seed_offset + index + attempt * self.n, **spec)
                break
            except SyntheticGenerationError:
                continue
        else:
            raise SyntheticGenerationError(f"no pair for item {index} ({spec}) after 4 seeds")
        regime = "consecutive" if spec.get("consecutive") else f"overlap{spec.get('overlap_range')}"
        pair["name"] = f"{pair['name']}/{regime}"
        return pair
