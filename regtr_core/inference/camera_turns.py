"""Turns of a depth camera's cloud about the camera's vertical axis, for pair mode's turned registrations
(:meth:`regtr_core.inference.pair_registration.PairRegistration.register_pair`, step 7).

A hand-held or robot-mounted RGB-D camera turns mostly about its vertical axis, and the network registers pairs
turned by less than about 60 deg best: on the validation scene the pairs whose pose it got right and published are
turned by a median 33-44 deg, the refused ones with a wrong pose by 55-62 deg, mostly about that axis
(docs/ACCEPTANCE.md, "When the rule refuses: the network with the source turned"). Turning the source cloud about
the sensor's origin by a fixed angle before the network brings some of them into that range; the sensor stays at
the origin, so the free-space test of the polish still holds.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

#: indices of the vertical axis in a camera optical frame (x right, y down, z forward: REP 103 ``*_optical``,
#: and 3DMatch fragments) and in a body frame (x forward, y left, z up)
OPTICAL_VERTICAL, BODY_VERTICAL = 1, 2


def vertical_axis(xyz: np.ndarray) -> int:
    """The index of the camera's vertical axis in the frame of ``xyz`` (N, 3), the sensor at the origin:
    OPTICAL_VERTICAL (y) when at least as many points lie in front along +z as along +x (an optical frame; a
    depth camera sees nothing behind it), else BODY_VERTICAL (z)."""
    points = np.asarray(xyz)
    return OPTICAL_VERTICAL if np.mean(points[:, 2] > 0) >= np.mean(points[:, 0] > 0) else BODY_VERTICAL


def turned_headings(step_deg: float) -> tuple[float, ...]:
    """The turns tried for a refused pair, nearest first: +-step and +-2 step degrees. The half turn is left out:
    rooms are often nearly symmetric under it, and on the validation and training scenes most of its accepted
    poses were that mirror pose (docs/ACCEPTANCE.md)."""
    return (step_deg, -step_deg, 2.0 * step_deg, -2.0 * step_deg)


def untwisted(result: Any, turn: np.ndarray) -> Any:
    """``result`` (a ``RegistrationResult``) of the source cloud turned by ``turn`` (4, 4, a rotation about the
    origin: turned points = turn applied to the source's) expressed for the source as it was: ``pose`` and
    ``coarse_pose`` map the unturned source into the target frame, ``src_keypoints`` and ``tgt_corr`` (source
    frame) are turned back; everything measured between the clouds (fitness, free space, overlap) is unchanged."""
    rotation = np.asarray(turn, dtype=np.float64)[:3, :3]

    def back(points: np.ndarray) -> np.ndarray:  # (K, 3) turned source frame -> source frame
        return (np.asarray(points, dtype=np.float64) @ rotation).astype(np.asarray(points).dtype)

    coarse = None if result.coarse_pose is None else np.asarray(result.coarse_pose, dtype=np.float64) @ turn
    return dataclasses.replace(result, pose=np.asarray(result.pose, dtype=np.float64) @ turn, coarse_pose=coarse,
                               src_keypoints=back(result.src_keypoints), tgt_corr=back(result.tgt_corr))
