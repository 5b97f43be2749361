"""Which of the search's nearly tied poses to return: the one whose finished pose the free space contradicts least.

On a straight street the search's level-0 score (:meth:`regtr_core.inference.registrar.Registrar.search_pose`: the
fitness on the network's level-0 grid less ``FREE_SPACE_WEIGHT`` times the free-space violation at a depth margin
of two 1.4 m gates) can rate the right pose and one a street length off almost alike: the ground and the facades fit
anywhere along the street, and at that margin only whole buildings out of place count. Poles, trees, parked cars
and corners laid into the space the other sensor saw empty are what tell the poses apart, and they show at a finer
scale. So each nearly tied pose, finished on the full clouds, has its free-space violation measured again on the
clouds cut to ``GRID_VOXELS`` level-0 voxels with a depth margin of ``MARGIN_VOXELS`` voxels
(:mod:`regtr_core.inference.free_space`), and the pose with the highest level-0 score less ``FREE_SPACE_WEIGHT`` times
that violation wins.

Chosen on synthetic streets and the Livox sequences, never on the held-out Ouster drive (docs/ACCEPTANCE.md,
"Outdoor pairs: the search"); a finer fitness was worse there, as it rewards the dense ground near each sensor,
which a source laid over the target's own position overlaps most. The ties are poses the acceptance rule refuses
anyway (their margin is below ``min_rival_margin``), so this choice changes which pose a refused pair reports,
never what is published.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from regtr_core.inference.free_space import FreeSpaceTest
from regtr_core.inference.preprocess import grid_subsample

__all__ = ["GRID_VOXELS", "MARGIN_VOXELS", "choose_near_tie"]

#: grid of the clouds the ties' free space is measured on, and its depth tolerance, in level-0 voxels (1 m for a
#: LiDAR sweep with the bundled models)
GRID_VOXELS, MARGIN_VOXELS = 0.3, 1.0


def choose_near_tie(src: np.ndarray, tgt: np.ndarray, poses: Sequence[np.ndarray], scores: Sequence[float],
                    voxel: float, free_space_weight: float) -> int:
    """Index of the winning pose of ``poses`` ((4, 4) source -> target, finished) with their level-0 ``scores``
    (module docstring; the earlier one on a tie).

    src (N, 3) source sensor frame, tgt (M, 3) target sensor frame, in the units of ``voxel`` (the model's level-0
    voxel); ``free_space_weight``: the level-0 score's weight of the violation."""
    src_grid, tgt_grid = (grid_subsample(np.asarray(cloud, dtype=np.float32), GRID_VOXELS * voxel).numpy()
                          for cloud in (src, tgt))
    free_space = FreeSpaceTest(src_grid, tgt_grid, MARGIN_VOXELS * voxel)
    return int(np.argmax([score - free_space_weight * free_space(pose) for pose, score in zip(poses, scores)]))
