"""One scene file of the ``3dmatch_real`` layout (``../shared/data/3dmatch_real/<scene>.npz``), numpy only.

:class:`SceneFragments` reads the fragments and their poses (layout and frames:
:mod:`regtr_core.training.datasets.threedmatch_real`). It imports no torch, so ``msg_tools`` (which writes the
``bags/3dmatch_demo`` fixture from these files) can use it; the training dataset re-exports it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from regtr_core.training.datasets.transforms import apply_pose
from regtr_core.evaluation.metrics import invert_poses

__all__ = ["SceneFragments"]


@dataclass(frozen=True)
class SceneFragments:
    """All fragments of one scene file (see module docstring for the arrays and their frames)."""

    name: str
    points: np.ndarray        # (P, 3) float32, fragment frames
    offsets: np.ndarray       # (F + 1,) int64
    fragment_ids: np.ndarray  # (F,) int64
    poses: np.ndarray         # (F, 4, 4) float64 fragment -> world

    @classmethod
    def load(cls, root: str | Path, scene: str) -> "SceneFragments":
        """Read ``root/<scene>.npz``; raises ``ValueError`` when absent or malformed."""
        path = Path(root) / f"{scene}.npz"
        if not path.is_file():
            raise ValueError(f"scene file {path} does not exist")
        with np.load(path, allow_pickle=False) as z:
            missing = {"points", "offsets", "fragment_ids", "poses"} - set(z.files)
            if missing:
                raise ValueError(f"{path} lacks arrays {sorted(missing)}")
            out = cls(scene, np.asarray(z["points"], dtype=np.float32), np.asarray(z["offsets"], dtype=np.int64),
                      np.asarray(z["fragment_ids"], dtype=np.int64), np.asarray(z["poses"], dtype=np.float64))
        if len(out.offsets) != len(out.fragment_ids) + 1 or out.poses.shape != (len(out.fragment_ids), 4, 4) \
                or out.offsets[-1] != len(out.points):
            raise ValueError(f"{path}: offsets / fragment_ids / poses / points do not agree in length")
        return out

    def __len__(self) -> int:
        return len(self.fragment_ids)

    def row(self, fragment_id: int) -> int:
        """Row k of 3DMatch fragment number ``fragment_id``; ``KeyError`` when the scene lacks it."""
        hits = np.flatnonzero(self.fragment_ids == int(fragment_id))
        if not len(hits):
            raise KeyError(f"{self.name} has no fragment {fragment_id}")
        return int(hits[0])

    def fragment(self, fragment_id: int) -> np.ndarray:
        """(N, 3) float32 points of fragment ``fragment_id`` in its own frame (a view)."""
        k = self.row(fragment_id)
        return self.points[self.offsets[k]:self.offsets[k + 1]]

    def world(self, fragment_id: int) -> np.ndarray:
        """(N, 3) float64 points of fragment ``fragment_id`` in the scene frame."""
        return apply_pose(self.poses[self.row(fragment_id)], self.fragment(fragment_id).astype(np.float64))

    def relative_pose(self, i: int, j: int) -> np.ndarray:
        """(4, 4) pose mapping fragment ``j`` into fragment ``i``'s frame: ``inv(poses[i]) @ poses[j]``."""
        return invert_poses(self.poses[self.row(i)]) @ self.poses[self.row(j)]
