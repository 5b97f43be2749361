"""Public registration API: :class:`Registrar` and :class:`RegistrationResult`.

``Registrar.register`` follows the paper's pipeline, one sibling module per step:
preprocess (``regtr_core.inference.preprocess.build_pyramid``) -> KPConv backbone -> transformer
cross-encoder -> correspondence decoder -> weighted Kabsch (``regtr_core.inference.model.RegTR`` steps).
:class:`ProfileRegistrar` registers each pair with the bundled model its clouds call for
(:mod:`regtr_core.inference.profiles`).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator, Mapping, Optional, Sequence, Union

import numpy as np
import torch

from regtr_core.inference.arrays import finite_row_mask
from regtr_core.inference.checkpoint import ConfigLike, load_checkpoint
from regtr_core.inference.config import RegTRConfig
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.free_space import FreeSpaceTest
from regtr_core.inference.kabsch import consensus_weights, robust_kabsch, stack_directions
from regtr_core.inference.matching import mutual_nearest
from regtr_core.inference.model import RegTR
from regtr_core.inference.near_ties import choose_near_tie
from regtr_core.inference.off_ground import off_ground_points
from regtr_core.inference.preprocess import build_pyramid, grid_subsample
from regtr_core.inference.profiles import AUTO, CUSTOM, PROFILES, bundled_weights, check_profile, choose_profile
from regtr_core.inference.refine import point_to_plane_icp, polish_best, shifted_poses

# Kabsch needs at least 3 correspondences; fewer coarsest-level points per cloud cannot give a pose.
MIN_KEYPOINTS = 3
#: reweighting steps of the robust Kabsch seed of the ICP polish (scales: first -> last polish gate)
ROBUST_KABSCH_STEPS = 8
#: depth tolerance of the free-space check of a polished pose, in last polish gates (regtr_core.inference.free_space)
FREE_SPACE_MARGIN = 2.0
#: the polish keeps the seed with the highest fitness minus this times its free-space violation (docs/TRAINING.md)
FREE_SPACE_WEIGHT = 4.0
#: the search's winner is finished by ICP on the full input clouds, from the polish's last gate down to this fraction
#: of it (the polish runs on the network's level-0 grid: 1.4 m cells for a LiDAR sweep with the bundled model)
FINISH_GATE_RATIO = 0.1
#: one kind of move of :meth:`Registrar.search_pose`: (K, 3) unit directions (target frame) and offsets (level-0 voxels)
SearchMoves = tuple[np.ndarray, Sequence[float]]
#: names of the polish's seeds fitted to one correspondence direction each (Registrar._seed_poses)
DIRECTIONS = ("source", "target")
#: inlier distance of the consensus seed of the polish, in first polish gates (regtr_core.inference.kabsch.consensus_weights)
CONSENSUS_THRESHOLD = 0.5


@dataclass
class RegistrationResult:
    """Result of one registration; lengths in the caller's units (metres).

    pose (4, 4) float64 maps source points into the target frame (``x_t = R x_s + t``).
    src_keypoints (N', 3) float32 coarsest-level source points (source frame); src_corr (N', 3)
    their predicted positions in the target frame; src_overlap (N',) float32 overlap probabilities
    in [0, 1] (last transformer layer).  tgt_* likewise with tgt_corr in the source frame.
    timings_ms: 'preprocess', 'backbone', 'transformer', 'decode', 'pose', 'refine' (only when
    refinement ran), 'total'.
    scale: factor s applied to the input before the network (1.0 = raw input).
    coarse_pose (4, 4) float64: the network's own weighted-Kabsch pose; equals ``pose`` unless the
    refinement (robust refits of the network's correspondences and ICP, :mod:`regtr_core.inference.refine`) ran
    and moved it (``refined``).
    pose_source: "network" (``pose`` comes from the network's correspondences, refined or not),
    "initial_guess" (the ICP refinement of the caller's ``initial_guess`` explained more of the source) or the name
    given to :meth:`Registrar.polish_pose` (a pose from elsewhere, polished).
    fitness: fraction of the network's source points within the refinement's ``min_distance`` of a
    target point under ``pose`` (NaN when no refinement ran).
    inlier_rms_ratio: root mean square distance of those inliers to their nearest target point over
    ``min_distance``, in [0, 1] (NaN when no refinement ran): small when the clouds really coincide.
    free_space_violation: fraction of each cloud's points that ``pose`` puts into the other sensor's
    observed free space, the larger of the two (:func:`regtr_core.inference.free_space.free_space_violation`, tolerance
    ``FREE_SPACE_MARGIN`` last gates; each cloud taken in its sensor's frame), in [0, 1]; NaN when no
    refinement ran.
    translation_conditioning: how well the matched surfaces fix the translation, in [0, 1]
    (:func:`regtr_core.inference.refine.translation_conditioning`; near 0: the clouds can slide along a direction);
    NaN when no refinement ran.
    seeds_agree: the ICP runs from both per-direction seeds of the polish converged to ``pose``
    (:func:`regtr_core.inference.refine.polish_best`, :meth:`Registrar._seed_poses`); False when no refinement ran.
    polish_gate: the polish's last gate (its inlier distance ``min_distance``) in input units; NaN when no
    refinement ran.
    rival_margin: :meth:`Registrar.search_pose` only: the polish's score of ``pose`` less that of the best pose
    found elsewhere (:func:`regtr_core.inference.refine.polish_best`); inf otherwise (nothing else was searched).
    acceptance: the model's calibrated thresholds of the pair acceptance rule (checkpoint metadata
    ``acceptance``, e.g. ``{"min_fitness": 0.3, "max_inlier_rms": 0.47}``; empty = the library defaults,
    :mod:`regtr_core.inference.acceptance`).
    profile: the model that produced it: a bundled profile ("lidar", "rgbd"; :mod:`regtr_core.inference.profiles`),
    the checkpoint's metadata "profile", else "custom".
    """

    pose: np.ndarray
    src_keypoints: np.ndarray
    src_corr: np.ndarray
    src_overlap: np.ndarray
    tgt_keypoints: np.ndarray
    tgt_corr: np.ndarray
    tgt_overlap: np.ndarray
    timings_ms: dict[str, float] = field(default_factory=dict)
    scale: float = 1.0
    coarse_pose: Optional[np.ndarray] = None
    refined: bool = False
    pose_source: str = "network"
    fitness: float = float("nan")
    inlier_rms_ratio: float = float("nan")
    free_space_violation: float = float("nan")
    translation_conditioning: float = float("nan")
    seeds_agree: bool = False
    polish_gate: float = float("nan")
    rival_margin: float = float("inf")
    profile: str = CUSTOM
    acceptance: dict[str, float] = field(default_factory=dict)


def resolve_device(device: Union[str, torch.device]) -> torch.device:
    """``"auto"`` -> cuda when available else cpu; anything else as ``torch.device``."""
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' requested but CUDA is not available (use 'cpu' or 'auto')")
    return dev


def validate_cloud(points: Any, name: str) -> np.ndarray:
    """(N, 3) finite real coordinates -> float32 numpy array; ``RegistrationInputError`` otherwise."""
    if isinstance(points, torch.Tensor):
        points = points.detach().cpu().numpy()
    try:
        arr = np.asarray(points)
    except (ValueError, TypeError) as exc:
        raise RegistrationInputError(f"{name} is not an (N, 3) array of coordinates: {exc}") from None
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise RegistrationInputError(f"{name} must hold real numbers (float or int), got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise RegistrationInputError(f"{name} must have shape (N, 3) (x, y, z per row), got {arr.shape}")
    if arr.shape[0] == 0:
        raise RegistrationInputError(f"{name} is empty (0 points)")
    if arr.shape[0] < MIN_KEYPOINTS:
        raise RegistrationInputError(f"{name} has {arr.shape[0]} points; at least {MIN_KEYPOINTS} are needed")
    bad = ~finite_row_mask(arr)
    if bad.any():
        raise RegistrationInputError(f"{name} has {int(bad.sum())} rows with NaN or infinite coordinates "
                                     f"(first at row {int(np.argmax(bad))}); drop them before registering")
    return np.ascontiguousarray(arr, dtype=np.float32)


def validate_pose(pose: Any, name: str) -> np.ndarray:
    """(4, 4) finite rigid transform (bottom row 0 0 0 1, orthonormal rotation within 1e-3) -> float64
    array; ``RegistrationInputError`` otherwise."""
    try:
        arr = np.asarray(pose, dtype=np.float64)
    except (ValueError, TypeError) as exc:
        raise RegistrationInputError(f"{name} is not a 4x4 matrix: {exc}") from None
    if arr.shape != (4, 4) or not np.isfinite(arr).all():
        raise RegistrationInputError(f"{name} must be a finite 4x4 matrix, got shape {arr.shape}")
    rot = arr[:3, :3]
    if not (np.allclose(arr[3], [0, 0, 0, 1]) and np.allclose(rot @ rot.T, np.eye(3), atol=1e-3)
            and np.linalg.det(rot) > 0):
        raise RegistrationInputError(f"{name} is not a rigid transform (rotation block must be orthonormal with "
                                     "determinant +1, bottom row 0 0 0 1)")
    return arr


class Registrar:
    """Pairwise REGTR registration with a loaded model.

    Input scale: with ``voxel_size=v`` the clouds are multiplied by ``s = first_subsampling_dl / v``
    before the network; with ``voxel_size=None`` and checkpoint metadata
    ``input_scaling = {"mode": "auto", "coarse_voxel": c, "target_coarse_points": k}``
    ``s = regtr_core.inference.scale.estimate_scale(src, tgt, c, k)``; otherwise (official presets) s = 1.
    When that metadata also has ``input_voxel`` the scaled clouds are grid-subsampled with it
    (see :meth:`network_input`).
    Outputs are mapped back to the input units (translation and points divided by s).

    Refinement: when the metadata holds ``refinement = {"method": "point_to_plane", "max_distance":
    a, "min_distance": b, "iterations": n}`` (network units) the Kabsch pose is polished by robust
    point-to-plane ICP on the network's level-0 clouds (:mod:`regtr_core.inference.refine`), run from robust
    Kabsch poses of the network's correspondences: reweighted fits of each direction alone, a consensus
    (RANSAC) fit of both, and a consensus fit of the keypoints' mutual feature matches (:meth:`_seed_poses`;
    the network's own pose when none is finite). The run kept is
    the one with the highest fitness less ``FREE_SPACE_WEIGHT`` times its free-space violation
    (:mod:`regtr_core.inference.free_space`): a pose that explains a little more of the source but pushes a cloud into
    space the other sensor saw empty loses to one that does not.
    ``register(..., refine=False)`` skips it, ``refine=True`` forces it (defaults ``8·dl`` / ``1.5·dl`` / 15 with
    ``dl = first_subsampling_dl`` when the metadata has none).  Official presets: off by default.

    profile: the name every result carries (``RegistrationResult.profile``): the bundled profile of
    :meth:`default`, else the metadata's "profile", else "custom".
    """

    def __init__(self, model: RegTR, config: RegTRConfig, metadata: Optional[Mapping[str, Any]] = None,
                 device: Union[str, torch.device] = "cpu", profile: Optional[str] = None) -> None:
        self.device = resolve_device(device)
        self.model = model.to(self.device).eval()
        self.config = config
        self.metadata = dict(metadata or {})
        self.profile = profile or str(self.metadata.get("profile", CUSTOM))

    @classmethod
    def from_checkpoint(cls, path: Union[str, Path], config: ConfigLike = None,
                        device: Union[str, torch.device] = "cpu", profile: Optional[str] = None) -> "Registrar":
        """Load a checkpoint (our format, or the official one with ``config`` = preset / yaml path);
        ``profile``: the name its results carry (None: see the class docstring)."""
        dev = resolve_device(device)
        loaded = load_checkpoint(path, config=config, device=dev)
        return cls(loaded.model, loaded.config, loaded.metadata, dev, profile)

    @classmethod
    def default(cls, profile: str = AUTO,
                device: Union[str, torch.device] = "cpu") -> Union["Registrar", "ProfileRegistrar"]:
        """The bundled model of ``profile`` (:mod:`regtr_core.inference.profiles`): "lidar" loads
        ``weights/lidar.pth``, "rgbd" ``weights/rgbd.pth``; "auto" gives a :class:`ProfileRegistrar`
        that picks one per pair. ValueError for another name, FileNotFoundError when not installed."""
        if check_profile(profile) == AUTO:
            return ProfileRegistrar(device)
        return cls.from_checkpoint(bundled_weights(profile), device=device, profile=profile)

    # ------------------------------------------------------------------ scale
    def input_scale(self, src: np.ndarray, tgt: np.ndarray, voxel_size: Optional[float]) -> float:
        """Factor s applied to the input coordinates (see class docstring)."""
        if voxel_size is not None:
            v = float(voxel_size)
            if not (np.isfinite(v) and v > 0):
                raise RegistrationInputError(f"voxel_size must be a positive number, got {voxel_size!r}")
            return self.config.first_subsampling_dl / v
        rule = self.metadata.get("input_scaling")
        if rule and rule.get("mode") == "auto":
            from regtr_core.inference.scale import estimate_scale
            return float(estimate_scale(src, tgt, rule["coarse_voxel"], rule["target_coarse_points"]))
        return 1.0

    def network_input(self, cloud: np.ndarray, scale: float) -> np.ndarray:
        """(N, 3) float32 input cloud -> the network's level-0 points (network units, input frame).

        Multiplies by ``scale``; a checkpoint whose metadata ``input_scaling`` has ``input_voxel``
        (the grid its training clouds were downsampled with, network units) gets the same grid
        subsampling here, so raw dense sweeps look like the training data. Official presets: as is.
        """
        scaled = cloud * np.float32(scale) if scale != 1.0 else cloud
        input_voxel = (self.metadata.get("input_scaling") or {}).get("input_voxel")
        if input_voxel:
            scaled = grid_subsample(scaled, float(input_voxel)).cpu().numpy()
        return np.ascontiguousarray(scaled, dtype=np.float32)

    def input_voxel(self, result: RegistrationResult) -> float:
        """The level-0 voxel, in input units, that ``result`` was registered at (``first_subsampling_dl / scale``):
        the ``voxel_size`` that registers the same clouds at the same input scale."""
        return float(self.config.first_subsampling_dl / result.scale)

    def refinement(self, refine: Optional[bool]) -> Optional[dict[str, Any]]:
        """ICP settings (network units) for ``register(..., refine=refine)``, or None for no ICP."""
        stored = self.metadata.get("refinement")
        if refine is False or (refine is None and not stored):
            return None
        dl = self.config.first_subsampling_dl
        settings = {"max_distance": 8.0 * dl, "min_distance": 1.5 * dl, "iterations": 15}
        settings.update({k: v for k, v in (stored or {}).items() if k in settings})
        return settings

    # ------------------------------------------------------------------ registration
    def register(self, src_xyz: Any, tgt_xyz: Any, voxel_size: Optional[float] = None,
                 refine: Optional[bool] = None, initial_guess: Optional[Any] = None,
                 sensor_frames: bool = True) -> RegistrationResult:
        """Register ``src_xyz`` (N, 3) onto ``tgt_xyz`` (M, 3) (array-likes, metres).

        voxel_size: explicit level-0 voxel (input units) instead of the automatic scale;
        refine: ICP refinement of the Kabsch pose (None = as the checkpoint's metadata says);
        initial_guess: optional (4, 4) source -> target pose from elsewhere (odometry: a
        constant-velocity prediction); when the refinement runs it is refined too, and the result
        that explains more of the source wins (``pose_source``). Ignored without refinement.
        sensor_frames: each cloud is in its sensor's frame, sensor at the origin (what depth cameras and LiDAR
        drivers publish, and 3DMatch fragments), so the polish may prefer poses that keep each cloud out of the
        space the other sensor saw empty. False for clouds in another frame (a map, object-centred shapes such
        as ModelNet's): the polish then chooses by fitness alone, and ``free_space_violation`` means nothing.
        Raises ``RegistrationInputError`` for unusable input (empty, too few points, NaN/inf,
        wrong shape or dtype, too sparse for the network's coarsest level).
        """
        icp = self.refinement(refine)
        guess = None if initial_guess is None else validate_pose(initial_guess, "initial_guess")
        timings: dict[str, float] = {}
        t_start = time.perf_counter()
        with torch.inference_mode():
            with self._timed(timings, "preprocess"):
                src = validate_cloud(src_xyz, "src_xyz")
                tgt = validate_cloud(tgt_xyz, "tgt_xyz")
                scale = self.input_scale(src, tgt, voxel_size)
                src_net, tgt_net = (self.network_input(cloud, scale) for cloud in (src, tgt))
                stacked = torch.from_numpy(np.concatenate([src_net, tgt_net]))
                pyramid = build_pyramid(stacked, [len(src_net), len(tgt_net)], **self.config.pyramid_kwargs())
                self._check_coarse(pyramid, scale)
                pyramid = pyramid.to(self.device)
            with self._timed(timings, "backbone"):
                enc = self.model.encode(pyramid)
            with self._timed(timings, "transformer"):
                state = self.model.cross_encode(enc, pyramid, batch_size=1)
            with self._timed(timings, "decode"):
                src_coor, src_logit, tgt_coor, tgt_logit = self.model.decode(state, last_only=True)
            with self._timed(timings, "pose"):
                pose34 = self.model.estimate_pose(state, src_coor, src_logit, tgt_coor, tgt_logit)[-1, 0]
                net_pose = np.eye(4)
                net_pose[:3, :] = pose34.double().cpu().numpy()
            if not np.isfinite(net_pose).all():
                raise RegistrationInputError("the network produced a non-finite pose for this pair (degenerate "
                                             "geometry or a broken checkpoint); no pose is returned")
            refined_pose, refined, source = net_pose, False, "network"
            fitness = rms = free_space = conditioning = gate = float("nan")
            seeds_agree = False
            if icp is not None:
                with self._timed(timings, "refine"):
                    fits = (self._seed_poses(state, src_coor, src_logit, tgt_coor, tgt_logit, icp)
                            or {"network": net_pose})
                    seeds = list(fits.values())
                    n_network = len(seeds)
                    seeds += [] if guess is None else [self._to_network_units(guess, scale)]
                    best, fit, free_space_test = self._polish(src_net, tgt_net, seeds, icp, sensor_frames,
                                                              [i for i, name in enumerate(fits) if name in DIRECTIONS])
                    free_space = free_space_test(fit.pose)
                refined_pose, refined = fit.pose, not np.array_equal(fit.pose, net_pose)
                source, fitness, rms = ("network" if best < n_network else "initial_guess"), fit.fitness, \
                    fit.inlier_rms_ratio
                conditioning, seeds_agree = fit.translation_conditioning, fit.seeds_agree
                gate = float(icp["min_distance"]) / scale
        coarse_pose, pose = (self._to_input_units(p, scale) for p in (net_pose, refined_pose))
        timings["total"] = (time.perf_counter() - t_start) * 1e3

        def points(t: torch.Tensor) -> np.ndarray:
            return (t.float().cpu().numpy() / np.float32(scale)).astype(np.float32)

        return RegistrationResult(
            pose=pose,
            src_keypoints=points(state.src_xyz[:, 0]), src_corr=points(src_coor[-1, :, 0]),
            src_overlap=torch.sigmoid(src_logit[-1, :, 0, 0]).cpu().numpy().astype(np.float32),
            tgt_keypoints=points(state.tgt_xyz[:, 0]), tgt_corr=points(tgt_coor[-1, :, 0]),
            tgt_overlap=torch.sigmoid(tgt_logit[-1, :, 0, 0]).cpu().numpy().astype(np.float32),
            timings_ms=timings, scale=float(scale), coarse_pose=coarse_pose, refined=refined,
            pose_source=source, fitness=fitness, inlier_rms_ratio=rms, free_space_violation=free_space,
            translation_conditioning=conditioning, seeds_agree=seeds_agree, polish_gate=gate, profile=self.profile,
            acceptance=dict(self.metadata.get("acceptance") or {}))

    def polish_pose(self, src_xyz: Any, tgt_xyz: Any, pose: Any, like: RegistrationResult,
                    pose_source: str, sensor_frames: bool = True) -> RegistrationResult:
        """The ICP polish of a pose from elsewhere (a classical global registration), without the network.

        src_xyz (N, 3) / tgt_xyz (M, 3): the clouds ``like`` was registered from (input units, each in its frame);
        pose (4, 4) source -> target; like: that registration's result, whose input scale and network outputs are
        kept. Returns ``like`` with ``pose`` (the polished pose), ``coarse_pose`` (the given one), ``pose_source``
        and the polish's evidence replaced, measured as for the network's own pose except that the ICP runs at
        the polish's last gate only and that one seed cannot agree with another (``seeds_agree`` False). Raises
        ``RegistrationInputError`` for unusable input, ValueError when this registrar has no refinement (nothing to
        measure the pose with)."""
        # from the last gate only: the pose comes from a global registration with its own fine ICP, and the wide
        # first gates that pull the network's coarse pose in would let a low-overlap pair slide off
        return self._polish_given(src_xyz, tgt_xyz, [pose], (), like, pose_source, sensor_frames, last_gate_only=True)

    def search_pose(self, src_xyz: Any, tgt_xyz: Any, poses: Sequence[Any], moves: Sequence[SearchMoves],
                    like: RegistrationResult, pose_source: str, sensor_frames: bool = True,
                    tie_band: float = 0.0) -> RegistrationResult:
        """A search around given poses: the full polish from each (4, 4) source -> target pose of ``poses`` and
        from each moved, for every (directions, offsets) of ``moves``, both ways along each direction (unit rows
        (K, 3), target frame) by each offset (level-0 voxels: the model's ``first_subsampling_dl``); the
        best-scoring pose wins, scored as in the network's own polish except that, with ``sensor_frames``, the fit
        counted is that of the source's points off the ground (:mod:`regtr_core.inference.off_ground`; of all its
        points when too few stand off it).

        For a pair the network orients but cannot place (far-apart LiDAR sweeps along a street: the network's
        translation falls short by metres, a fraction of its coarsest voxel). Returns ``like`` (see
        :meth:`polish_pose`) with the winner and its evidence, ``seeds_agree`` False, and ``rival_margin``: how much
        better it scores than the best pose the search ended at elsewhere (a repeating street gives two poses that
        fit nearly as well). The winner is finished by ICP on the full clouds (``FINISH_GATE_RATIO``); its evidence
        is the level-0 polish's. ``tie_band`` > 0 (pair mode's ``NEAR_TIE_BAND``) with ``sensor_frames``: when poses
        elsewhere score within it, the winner and each of them (``refine.MAX_NEAR_TIES``) are finished and the one
        the free space at a finer scale contradicts least is returned (:mod:`regtr_core.inference.near_ties`), with its own
        level-0 evidence and margin (at most 0 when it was not the level-0 winner). Raises as
        :meth:`polish_pose`."""
        return self._polish_given(src_xyz, tgt_xyz, poses, moves, like, pose_source, sensor_frames,
                                  last_gate_only=False, tie_band=tie_band if sensor_frames else 0.0)

    def _polish_given(self, src_xyz: Any, tgt_xyz: Any, poses: Sequence[Any], moves: Sequence[SearchMoves],
                      like: RegistrationResult, pose_source: str, sensor_frames: bool,
                      last_gate_only: bool, tie_band: float = 0.0) -> RegistrationResult:
        """:meth:`polish_pose` / :meth:`search_pose`: the polish from ``poses`` and the seeds of their ``moves``."""
        icp = self.refinement(None)
        if icp is None:
            raise ValueError("this model has no ICP refinement, so a pose from elsewhere cannot be checked")
        given = [validate_pose(pose, "pose") for pose in poses]
        scale = like.scale
        t_start = time.perf_counter()
        src_net, tgt_net = (self.network_input(validate_cloud(cloud, name), scale)
                            for cloud, name in ((src_xyz, "src_xyz"), (tgt_xyz, "tgt_xyz")))
        voxel = float(self.config.first_subsampling_dl)
        moves_net = [(directions, [float(offset) * voxel for offset in offsets]) for directions, offsets in moves]
        seeds, origins = [], []  # every seed, and the given pose it came from
        for pose in given:
            seed = self._to_network_units(pose, scale)
            group = [seed, *(moved for directions, distances in moves_net
                             for moved in shifted_poses(seed, directions, distances))]
            seeds += group
            origins += [pose] * len(group)
        gates = {**icp, "max_distance": icp["min_distance"]} if last_gate_only else icp
        # a search scores its runs by the fit of the source's structure off the ground, which the coincident ground
        # discs of two sweeps of one sensor cannot dominate (regtr_core.inference.off_ground)
        scored = off_ground_points(src_net, voxel) if sensor_frames and not last_gate_only else None
        best, fit, free_space_test = self._polish(src_net, tgt_net, seeds, gates, sensor_frames, [], tie_band, scored)
        pose = fit.pose
        if not last_gate_only:  # the evidence stays the level-0 polish's, which the rule's thresholds were set on
            src_full, tgt_full = (np.asarray(cloud, dtype=np.float64) * scale for cloud in (src_xyz, tgt_xyz))
            runs = [(best, fit), *fit.near_ties]
            finished = [point_to_plane_icp(src_full, tgt_full, run.pose, icp["min_distance"],
                                           FINISH_GATE_RATIO * icp["min_distance"], int(icp["iterations"])).pose
                        for _, run in runs]
            pick = 0 if len(runs) == 1 else choose_near_tie(  # level-0 scores relative to the winner's
                src_full, tgt_full, finished, [0.0, *(tie.rival_margin for _, tie in fit.near_ties)],
                float(self.config.first_subsampling_dl), FREE_SPACE_WEIGHT)
            (best, fit), pose = runs[pick], finished[pick]
        free_space = free_space_test(fit.pose)
        timings = {**like.timings_ms, "refine": (time.perf_counter() - t_start) * 1e3}
        return replace(like, pose=self._to_input_units(pose, scale), coarse_pose=origins[best], refined=True,
                       pose_source=pose_source, fitness=fit.fitness,
                       inlier_rms_ratio=fit.inlier_rms_ratio, free_space_violation=free_space,
                       translation_conditioning=fit.translation_conditioning, seeds_agree=False,
                       polish_gate=float(icp["min_distance"]) / scale, rival_margin=fit.rival_margin,
                       timings_ms=timings)

    @staticmethod
    def _polish(src_net: np.ndarray, tgt_net: np.ndarray, seeds: list[np.ndarray], icp: Mapping[str, Any],
                sensor_frames: bool, witnesses: list[int], tie_band: float = 0.0,
                scored: Optional[np.ndarray] = None) -> tuple[int, Any, FreeSpaceTest]:
        """:func:`regtr_core.inference.refine.polish_best` of the (4, 4) network-unit ``seeds`` on the level-0 clouds
        ``src_net`` / ``tgt_net`` with the ``icp`` gates (and its ``tie_band`` and ``scored`` source points), scored
        with the free-space penalty when ``sensor_frames``; returns (index of the best seed, its RefineResult, the
        free-space test of the pair, which gives any pose's violation)."""
        free_space_test = FreeSpaceTest(src_net, tgt_net, FREE_SPACE_MARGIN * icp["min_distance"])
        best, fit = polish_best(src_net, tgt_net, seeds, icp["max_distance"], icp["min_distance"],
                                int(icp["iterations"]),
                                penalty=(lambda pose: FREE_SPACE_WEIGHT * free_space_test(pose))
                                if sensor_frames else None, witnesses=witnesses, tie_band=tie_band, scored=scored)
        return best, fit, free_space_test

    @staticmethod
    def _seed_poses(state: Any, src_coor: torch.Tensor, src_logit: torch.Tensor, tgt_coor: torch.Tensor,
                    tgt_logit: torch.Tensor, icp: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """(4, 4) network-unit seeds of the ICP polish, from the last layer, by name: the
        :func:`regtr_core.inference.kabsch.robust_kabsch` fits of each direction's regressed correspondences alone
        (``DIRECTIONS``: source -> target, target -> source), of the RANSAC consensus set of both ("consensus",
        :func:`regtr_core.inference.kabsch.consensus_weights`, ``CONSENSUS_THRESHOLD`` first gates), and of the RANSAC
        consensus set of the keypoint pairs whose features are mutual nearest neighbours ("features",
        :func:`regtr_core.inference.matching.mutual_nearest`, weighted by the geometric mean of both keypoints' overlap).
        All four are solved as one batch over scales from the polish's first to its last gate; fits without
        weight (fewer than 3 consistent correspondences) or non-finite are left out. The polish reports agreement
        when the two directions' runs end at the returned pose: the consensus fit shares both directions'
        correspondences, so its run is no independent witness, and the features fit stays out so that agreement
        keeps the meaning its thresholds were calibrated for."""
        a, b, w = stack_directions(state.src_xyz[:, 0], src_coor[-1, :, 0], torch.sigmoid(src_logit[-1, :, 0, 0]),
                                   state.tgt_xyz[:, 0], tgt_coor[-1, :, 0], torch.sigmoid(tgt_logit[-1, :, 0, 0]))
        a, b, w = a.double(), b.double(), w.double()
        from_src = torch.arange(len(w), device=w.device) < state.src_xyz.shape[0]
        threshold = CONSENSUS_THRESHOLD * icp["max_distance"]
        src_rows, tgt_rows = mutual_nearest(state.src_feat[-1, :, 0].double(), state.tgt_feat[-1, :, 0].double())
        matched_a, matched_b = state.src_xyz[src_rows, 0].double(), state.tgt_xyz[tgt_rows, 0].double()
        matched_w = (torch.sigmoid(src_logit[-1, src_rows, 0, 0])
                     * torch.sigmoid(tgt_logit[-1, tgt_rows, 0, 0])).double().sqrt()
        none_regressed, none_matched = torch.zeros_like(matched_w), torch.zeros_like(w)
        weightings = torch.stack([  # rows: the regressed correspondences, then the feature matches
            torch.cat([w * from_src, none_regressed]), torch.cat([w * ~from_src, none_regressed]),
            torch.cat([consensus_weights(a, b, w, threshold), none_regressed]),
            torch.cat([none_matched, consensus_weights(matched_a, matched_b, matched_w, threshold)])])
        a, b = torch.cat([a, matched_a]), torch.cat([b, matched_b])
        scales = np.geomspace(icp["max_distance"], icp["min_distance"], ROBUST_KABSCH_STEPS).tolist()
        fits = robust_kabsch(a.expand(len(weightings), -1, -1), b.expand(len(weightings), -1, -1), weightings, scales)
        poses = {}
        for name, fit, weighted in zip((*DIRECTIONS, "consensus", "features"), fits.cpu().numpy(),
                                       (weightings.sum(-1) > 0).tolist()):
            pose = np.eye(4)
            pose[:3, :] = fit
            if weighted and np.isfinite(pose).all():
                poses[name] = pose
        return poses

    @staticmethod
    def _to_input_units(pose: np.ndarray, scale: float) -> np.ndarray:
        """(4, 4) pose in network units -> input units (translation divided by the input scale)."""
        out = pose.copy()
        out[:3, 3] /= scale
        return out

    @staticmethod
    def _to_network_units(pose: np.ndarray, scale: float) -> np.ndarray:
        """(4, 4) pose in input units -> network units (translation times the input scale)."""
        out = pose.copy()
        out[:3, 3] *= scale
        return out

    def _check_coarse(self, pyramid: Any, scale: float) -> None:
        counts = [int(v) for v in pyramid.lengths[-1]]
        if min(counts) < MIN_KEYPOINTS:
            voxel = 2 * self.config.conv_radius_at(self.config.num_layers - 2) / self.config.conv_radius \
                if self.config.num_layers > 1 else self.config.first_subsampling_dl
            raise RegistrationInputError(
                f"clouds reduce to {counts[0]} (src) / {counts[1]} (tgt) points at the network's coarsest "
                f"level (voxel {voxel / scale:.4g} input units); at least {MIN_KEYPOINTS} each are needed. "
                f"The cloud is too small or too sparse for this model: pass a smaller voxel_size or use a "
                f"model configured for this scale")

    @contextmanager
    def _timed(self, timings: dict[str, float], key: str) -> Iterator[None]:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        t0 = time.perf_counter()
        yield
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        timings[key] = (time.perf_counter() - t0) * 1e3


class ProfileRegistrar:
    """The bundled models behind one ``register``: each pair goes to the profile
    :func:`regtr_core.inference.profiles.choose_profile` picks from its clouds; each model is loaded once, on
    its first pair. Checks at construction that every bundled checkpoint is installed.

    device: the torch device of the models; profile: "auto"; last_profile: the profile of the last
    pair (None before the first).
    """

    def __init__(self, device: Union[str, torch.device] = "cpu") -> None:
        self.device = resolve_device(device)
        self.profile = AUTO
        self.last_profile: Optional[str] = None
        self._paths = {name: bundled_weights(name) for name in PROFILES}
        self._loaded: dict[str, Registrar] = {}

    def registrar(self, profile: str) -> Registrar:
        """The :class:`Registrar` of bundled ``profile`` ("lidar" / "rgbd"), loaded on first use."""
        if profile not in self._loaded:
            self._loaded[profile] = Registrar.from_checkpoint(self._paths[profile], device=self.device,
                                                              profile=profile)
        return self._loaded[profile]

    @property
    def config(self) -> RegTRConfig:
        """Model config of the last profile used ("lidar" before the first pair; the bundled models
        share one architecture)."""
        return self.registrar(self.last_profile or "lidar").config

    def register(self, src_xyz: Any, tgt_xyz: Any, voxel_size: Optional[float] = None,
                 refine: Optional[bool] = None, initial_guess: Optional[Any] = None,
                 sensor_frames: bool = True) -> RegistrationResult:
        """:meth:`Registrar.register` with the model of ``choose_profile(src_xyz, tgt_xyz)``; the result's
        ``profile`` names it. Raises ``RegistrationInputError`` for unusable input, like the Registrar."""
        src, tgt = validate_cloud(src_xyz, "src_xyz"), validate_cloud(tgt_xyz, "tgt_xyz")
        self.last_profile = choose_profile(src, tgt)
        return self.registrar(self.last_profile).register(src, tgt, voxel_size=voxel_size, refine=refine,
                                                          initial_guess=initial_guess, sensor_frames=sensor_frames)

    def input_voxel(self, result: RegistrationResult) -> float:
        """:meth:`Registrar.input_voxel` of the model that produced ``result`` (its ``profile``)."""
        return self.registrar(result.profile).input_voxel(result)

    def polish_pose(self, src_xyz: Any, tgt_xyz: Any, pose: Any, like: RegistrationResult,
                    pose_source: str, sensor_frames: bool = True) -> RegistrationResult:
        """:meth:`Registrar.polish_pose` with the model that produced ``like`` (its ``profile``)."""
        return self.registrar(like.profile).polish_pose(src_xyz, tgt_xyz, pose, like, pose_source, sensor_frames)

    def search_pose(self, src_xyz: Any, tgt_xyz: Any, poses: Sequence[Any], moves: Sequence[SearchMoves],
                    like: RegistrationResult, pose_source: str, sensor_frames: bool = True,
                    tie_band: float = 0.0) -> RegistrationResult:
        """:meth:`Registrar.search_pose` with the model that produced ``like`` (its ``profile``)."""
        return self.registrar(like.profile).search_pose(src_xyz, tgt_xyz, poses, moves, like, pose_source,
                                                        sensor_frames, tie_band)
