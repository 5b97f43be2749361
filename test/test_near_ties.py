"""The search's near ties (regtr_core.inference.near_ties): of poses the level-0 score rates alike, the one whose
finished pose lays less of the clouds into the other sensor's observed free space, measured on a finer grid."""
from __future__ import annotations

import numpy as np

from regtr_core.inference.near_ties import choose_near_tie

from test_baselines import make_pose  # shared pose helper (same test folder)


def street() -> np.ndarray:
    """(N, 3) float32 points of a street seen from a sensor at the origin, 1.5 m up (metres, z up): the ground, a
    facade 8 m to each side along x, and one pole 3 m ahead and 2 m to the left. Moving along x slides the ground
    and the facades onto themselves; only the pole tells where the sensor is."""
    grid = np.arange(-30.0, 30.0, 0.1)
    along, across = np.meshgrid(grid, np.arange(-8.0, 8.0, 0.1), indexing="ij")
    ground = np.stack([along.ravel(), across.ravel(), np.full(along.size, -1.5)], axis=1)
    x, z = np.meshgrid(grid, np.arange(-1.5, 6.0, 0.1), indexing="ij")
    facades = [np.stack([x.ravel(), np.full(x.size, side), z.ravel()], axis=1) for side in (-8.0, 8.0)]
    angle, height = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False), np.arange(-1.5, 3.0, 0.05))
    pole = np.stack([3.0 + 0.2 * np.cos(angle.ravel()), 2.0 + 0.2 * np.sin(angle.ravel()), height.ravel()], axis=1)
    return np.concatenate([ground, *facades, pole]).astype(np.float32)


def test_the_pose_that_keeps_the_pole_out_of_free_space_wins():
    tgt = street()
    src = tgt.copy()  # the same place: the identity is right
    slid = make_pose((0, 0, 0), (6.0, 0.0, 0.0))  # a street length off: ground and facades still fit
    assert choose_near_tie(src, tgt, [slid, np.eye(4)], [0.0, 0.0], 1.0, 4.0) == 1
    assert choose_near_tie(src, tgt, [np.eye(4), slid], [0.0, 0.0], 1.0, 4.0) == 0
    # a level-0 lead larger than the weighted violation keeps the level-0 winner
    assert choose_near_tie(src, tgt, [slid, np.eye(4)], [0.0, -1.0], 1.0, 4.0) == 0


def test_units_follow_the_level_0_voxel():
    """The grid and the depth margin scale with the model's level-0 voxel: the same street in network units (a
    twentieth of a metre per unit, as the bundled LiDAR model's input) gives the same choice."""
    scale = 0.05
    tgt = street() * scale
    slid = make_pose((0, 0, 0), (6.0 * scale, 0.0, 0.0))
    assert choose_near_tie(tgt, tgt, [slid, np.eye(4)], [0.0, 0.0], 1.0 * scale, 4.0) == 1
