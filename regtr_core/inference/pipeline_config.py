"""Options of the pair registration and the odometry (:class:`PipelineConfig`; the ``registrar`` node's
parameters of the same names)."""
from __future__ import annotations

from dataclasses import dataclass

from regtr_core.inference.acceptance import RULE_KEYS
from regtr_core.inference.odometry import FALLBACKS
from regtr_core.inference.refine import REFINE_MODES
from regtr_core.inference.subsample import SUBSAMPLE_METHODS

ODOMETRY_PRIORS = ("constant_velocity", "none")
ODOMETRY_METHODS = ("local_map", "scan_to_scan")


@dataclass(frozen=True)
class PipelineConfig:
    """Processing options (the node's parameters of the same names).

    max_points: clouds with more points are subsampled to at most this many (0 = never);
    subsample: "random" (uniform, seeded) or "voxel" (one point per cell of the smallest cubic grid
    with at most ``max_points`` occupied cells); voxel_size: passed to ``Registrar.register`` (0 = the
    registrar's own choice); refine: "auto" (as the checkpoint says), "on" or "off" — the
    registrar's ICP refinement of its Kabsch pose; sensor_frames: each cloud is in its sensor's frame, sensor at
    the origin (False for clouds in a map frame: ``Registrar.register(..., sensor_frames=False)``, the polish then
    chooses its pose without the free-space test; set ``max_free_space_violation`` 1.0 as well);
    min_points: fewer finite points than this -> invalid;
    min_fitness, max_inlier_rms, max_free_space_violation, min_translation_conditioning, agreed_min_fitness,
    agreed_min_translation_conditioning, confirmed_max_inlier_rms, min_confidence, min_inlier_keypoints: acceptance
    rule (docs/ACCEPTANCE.md, :mod:`regtr_core.inference.pair_registration`; negative for the first seven = the model's calibrated value,
    ``RegistrationResult.acceptance``);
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
    restarts at the predicted pose of the next rejected scan ("relocalized", covariance kept inflated); seed: random subsampling seed (results are reproducible).
    """

    max_points: int = 20000
    subsample: str = "random"
    voxel_size: float = 0.0
    refine: str = "auto"
    sensor_frames: bool = True
    min_points: int = 16
    min_confidence: float = 0.0
    min_inlier_keypoints: int = 0
    min_fitness: float = -1.0
    max_inlier_rms: float = -1.0
    max_free_space_violation: float = -1.0
    min_translation_conditioning: float = -1.0
    agreed_min_fitness: float = -1.0
    agreed_min_translation_conditioning: float = -1.0
    confirmed_max_inlier_rms: float = -1.0
    keyframe_min_translation: float = 0.0
    keyframe_min_rotation_deg: float = 0.0
    odometry_fallback: str = "constant_velocity"
    odometry_prior: str = "constant_velocity"
    odometry_method: str = "local_map"
    tracking_voxel_size: float = 0.0
    min_tracking_fitness: float = 0.5
    tracking_fitness_ratio: float = 0.85
    relocalize_after: int = 5
    seed: int = 0

    def __post_init__(self) -> None:
        checks = [
            (self.max_points >= 0, "max_points must be >= 0"),
            (self.subsample in SUBSAMPLE_METHODS, f"subsample must be one of {SUBSAMPLE_METHODS}"),
            (self.voxel_size >= 0.0, "voxel_size must be >= 0"),
            (self.refine in REFINE_MODES, f"refine must be one of {REFINE_MODES}"),
            (self.min_points >= 1, "min_points must be >= 1"),
            (0.0 <= self.min_confidence <= 1.0, "min_confidence must be in [0, 1]"),
            (self.min_inlier_keypoints >= 0, "min_inlier_keypoints must be >= 0"),
            *((-1.0 <= getattr(self, key) <= 1.0, f"{key} must be in [-1, 1] (negative: the model's value)")
              for key in RULE_KEYS),
            (self.keyframe_min_translation >= 0.0, "keyframe_min_translation must be >= 0"),
            (self.keyframe_min_rotation_deg >= 0.0, "keyframe_min_rotation_deg must be >= 0"),
            (self.odometry_fallback in FALLBACKS, f"odometry_fallback must be one of {FALLBACKS}"),
            (self.odometry_prior in ODOMETRY_PRIORS, f"odometry_prior must be one of {ODOMETRY_PRIORS}"),
            (self.odometry_method in ODOMETRY_METHODS, f"odometry_method must be one of {ODOMETRY_METHODS}"),
            (self.tracking_voxel_size >= 0.0, "tracking_voxel_size must be >= 0"),
            (0.0 <= self.min_tracking_fitness <= 1.0, "min_tracking_fitness must be in [0, 1]"),
            (0.0 <= self.tracking_fitness_ratio <= 1.0, "tracking_fitness_ratio must be in [0, 1]"),
            (self.relocalize_after >= 0, "relocalize_after must be >= 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
