"""Options of the pair registration and the odometry (:class:`PipelineConfig`): each field's default and allowed
values in one place, which the ``registrar`` node's parameter table (``regtr_ros.parameters``, dotted names such as
``input.max_points`` for ``max_points``) reads too."""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Optional

from regtr_core.inference.classical_fallback import PAIR_FALLBACKS
from regtr_core.inference.odometry import FALLBACKS
from regtr_core.inference.profiles import MAX_RGBD_EXTENT_M
from regtr_core.inference.refine import REFINE_MODES
from regtr_core.inference.subsample import SUBSAMPLE_METHODS

ODOMETRY_PRIORS = ("constant_velocity", "none")
ODOMETRY_METHODS = ("local_map", "scan_to_scan")
#: bounds of the options (inclusive; the node's parameter descriptors need finite ones): counts, lengths
INT_MAX = 2 ** 31 - 1
MAX_LENGTH = 1e6


def option(default: Any, low: Optional[float] = None, high: Optional[float] = None, choices: tuple = ()) -> Any:
    """A :class:`PipelineConfig` field with its default and its allowed range [low, high] or ``choices``, checked
    at construction and read by the node's parameter table (``regtr_ros.parameters``)."""
    return field(default=default, metadata={"low": low, "high": high, "choices": tuple(choices)})


@dataclass(frozen=True)
class PipelineConfig:
    """Processing options (fields; the node's ``input.*``, ``acceptance.*``, ``odometry.*`` parameters).

    max_points: clouds with more points are subsampled to at most this many (0 = never);
    subsample: "random" (uniform, seeded) or "voxel" (one point per cell of the smallest cubic grid
    with at most ``max_points`` occupied cells); voxel_size: passed to ``Registrar.register`` (0 = the
    registrar's own choice); refine: "auto" (as the checkpoint says), "on" or "off" — the
    registrar's ICP refinement of its Kabsch pose; sensor_frames: each cloud is in its sensor's frame, sensor at
    the origin (False for clouds in a map frame: ``Registrar.register(..., sensor_frames=False)``, the polish then
    chooses its pose without the free-space test; set ``max_free_space_violation`` 1.0 as well);
    min_points: fewer finite points than this -> invalid;
    min_fitness, max_inlier_rms, max_free_space_violation, min_translation_conditioning, agreed_min_fitness,
    agreed_min_translation_conditioning, confirmed_max_inlier_rms, min_rival_margin, min_confidence,
    min_inlier_keypoints: acceptance rule (docs/ACCEPTANCE.md, :mod:`regtr_core.inference.pair_registration`;
    negative for the first eight = the model's calibrated value, ``RegistrationResult.acceptance``);
    search_headings, search_min_extent: pair mode, pairs whose target's robust extent is above ``search_min_extent``
    (metres; LiDAR sweeps) are registered with the source turned to ``search_headings`` headings about its z axis and
    searched along the target's axes (:meth:`regtr_core.inference.pair_registration.PairRegistration.register_pair`;
    1 = off);
    pair_fallback: pair mode, "fpfh_sc2" or "fpfh_ransac" (a refused pose is replaced by the classical fallback's
    when the rule accepts that one, :mod:`regtr_core.inference.classical_fallback`) or "none"; fallback_max_iterations:
    the fpfh_ransac fallback's RANSAC budget; fallback_min_overlap: the network overlap a point needs to be matched
    (0 = every point);
    fallback_max_extent: the fallback runs only for pairs whose target's robust extent is at most this (metres; 0 = any
    size): by default indoor / RGB-D-size clouds, where it was validated — on outdoor LiDAR sweeps FPFH + RANSAC
    settles on poses near identity, where the sensor's ring pattern matches itself, which the rule cannot tell apart;
    rescale_factor: pair mode, RGB-D pairs (by the profile rule, :func:`regtr_core.inference.profiles.choose_profile`):
    a refused pose is registered again by the network with its input voxel times this, before the classical
    fallback, and replaced when the rule accepts that pose (0 = off; docs/ACCEPTANCE.md);
    turn_deg: pair mode, RGB-D pairs in their sensors' frames still refused after the classical fallback: the
    network registers the source turned about its camera's vertical axis by +-turn_deg and +-2 turn_deg
    (:mod:`regtr_core.inference.camera_turns`), and a pose the rule accepts replaces the refused one when a second
    registration confirms it (0 = off; docs/ACCEPTANCE.md);
    exhaustive_iterations: pair mode, RGB-D pairs still refused after the turned registrations are registered by
    FPFH + RANSAC with this many hypotheses, every point matched, and decided like the classical fallback's pose (0 =
    off, the default: seconds per pair; docs/ACCEPTANCE.md);
    keyframe_* and odometry_fallback:
    see regtr_core.inference.odometry; odometry_prior: "constant_velocity" gives the registrar the
    constant-velocity prediction of each scan's motion as ``initial_guess`` (refined next to the
    network's pose, the better-fitting one wins) or "none"; odometry_method: "local_map" (scan-to-map
    tracking, the network where tracking fails) or "scan_to_scan" (the network on every scan);
    tracking_voxel_size: local-map registration voxel (0 = automatic, regtr_core.inference.tracking);
    min_tracking_fitness, tracking_fitness_ratio: local_map acceptance, ``fitness >= max(min_tracking_fitness,
    tracking_fitness_ratio x median fitness of the last 20 accepted steps)`` with fitness = the fraction of
    the scan's registration points within one voxel of the map (regtr_core.inference.tracking.FitnessGate,
    docs/ODOMETRY.md); relocalize_after: after this many rejected scans in a row (0 = never) the local map
    restarts at the predicted pose of the next rejected scan ("relocalized", covariance kept inflated);
    odometry_global_recovery: local_map, a scan that neither tracking nor the network's rescue can place is
    registered against the reference scan without a prior (the pair pipeline with its acceptance rule and
    ``pair_fallback``) and relocalises the odometry when the local map's fitness gate accepts that pose too
    (docs/ODOMETRY.md, "Jump recovery"); seed: random subsampling seed (results are reproducible).
    """

    max_points: int = option(20000, 0, INT_MAX)
    subsample: str = option("random", choices=SUBSAMPLE_METHODS)
    voxel_size: float = option(0.0, 0.0, MAX_LENGTH)
    refine: str = option("auto", choices=REFINE_MODES)
    sensor_frames: bool = True
    min_points: int = option(16, 1, INT_MAX)
    min_confidence: float = option(0.0, 0.0, 1.0)
    min_inlier_keypoints: int = option(0, 0, INT_MAX)
    min_fitness: float = option(-1.0, -1.0, 1.0)
    max_inlier_rms: float = option(-1.0, -1.0, 1.0)
    max_free_space_violation: float = option(-1.0, -1.0, 1.0)
    min_translation_conditioning: float = option(-1.0, -1.0, 1.0)
    agreed_min_fitness: float = option(-1.0, -1.0, 1.0)
    agreed_min_translation_conditioning: float = option(-1.0, -1.0, 1.0)
    confirmed_max_inlier_rms: float = option(-1.0, -1.0, 1.0)
    min_rival_margin: float = option(-1.0, -1.0, 1.0)
    search_headings: int = option(4, 1, 36)
    search_min_extent: float = option(MAX_RGBD_EXTENT_M, 0.0, MAX_LENGTH)
    pair_fallback: str = option("fpfh_sc2", choices=PAIR_FALLBACKS)
    fallback_max_iterations: int = option(200_000, 1, INT_MAX)
    fallback_min_overlap: float = option(0.3, 0.0, 1.0)
    fallback_max_extent: float = option(MAX_RGBD_EXTENT_M, 0.0, MAX_LENGTH)
    rescale_factor: float = option(0.8, 0.0, 10.0)
    turn_deg: float = option(60.0, 0.0, 85.0)
    exhaustive_iterations: int = option(0, 0, INT_MAX)
    keyframe_min_translation: float = option(0.0, 0.0, MAX_LENGTH)
    keyframe_min_rotation_deg: float = option(0.0, 0.0, 180.0)
    odometry_fallback: str = option("constant_velocity", choices=FALLBACKS)
    odometry_prior: str = option("constant_velocity", choices=ODOMETRY_PRIORS)
    odometry_method: str = option("local_map", choices=ODOMETRY_METHODS)
    tracking_voxel_size: float = option(0.0, 0.0, MAX_LENGTH)
    min_tracking_fitness: float = option(0.5, 0.0, 1.0)
    tracking_fitness_ratio: float = option(0.85, 0.0, 1.0)
    relocalize_after: int = option(5, 0, INT_MAX)
    odometry_global_recovery: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for spec in fields(self):
            value, meta = getattr(self, spec.name), spec.metadata
            if meta.get("choices") and value not in meta["choices"]:
                raise ValueError(f"{spec.name} must be one of {meta['choices']}, got {value!r}")
            if meta.get("low") is not None and not meta["low"] <= value <= meta["high"]:
                raise ValueError(f"{spec.name} must be in [{meta['low']:g}, {meta['high']:g}], got {value!r}")
