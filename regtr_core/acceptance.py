"""Pair-mode acceptance: the evidence one registration carries about its own correctness.

A pair result is trusted or refused from what it measures itself (no ground truth): the network's
confidence (:mod:`regtr_core.confidence`), and the geometric check of the ICP polish
(:mod:`regtr_core.refine`): the fraction of the network's level-0 source points that land within
the polish's final gate of a target point (``fitness``), how tightly those inliers sit, how far the polish
had to move the network's pose, whether those inliers fix the translation in every direction
(:func:`regtr_core.refine.translation_conditioning`) and whether the pose leaves each sensor's observed free
space empty (:mod:`regtr_core.free_space`). docs/ACCEPTANCE.md shows how these separate correct from wrong poses on real
pairs.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from regtr_core.confidence import CONFIDENT_OVERLAP, Confidence
from regtr_core.metrics import rotation_angle_deg

__all__ = ["pair_evidence", "geometric_rejection", "relaxed_thresholds", "rule_thresholds", "MIN_FITNESS", "MAX_INLIER_RMS",
           "MAX_FREE_SPACE_VIOLATION", "MIN_TRANSLATION_CONDITIONING", "RULE_KEYS", "RULE_OFF"]

#: library defaults of the geometric rule, for checkpoints whose metadata has no ``acceptance`` block; the
#: bundled models carry their own, calibrated by benchmarks/calibrate_pair_acceptance.py (docs/ACCEPTANCE.md)
MIN_FITNESS = 0.3
MAX_INLIER_RMS = 0.5
#: 1.0 = the free-space test off: it holds only for clouds in their sensor's frame, which a checkpoint's
#: calibration establishes for its data
MAX_FREE_SPACE_VIOLATION = 1.0
#: 0.0 = the conditioning test off (a checkpoint's calibration sets it)
MIN_TRANSLATION_CONDITIONING = 0.0
#: the thresholds of the rule, in the order of :func:`rule_thresholds` and :func:`geometric_rejection`; the
#: ``agreed_*`` two relax ``min_fitness`` / ``min_translation_conditioning`` for poses the polish's seeds
#: converged to (``RegistrationResult.seeds_agree``)
RULE_KEYS = ("min_fitness", "max_inlier_rms", "max_free_space_violation", "min_translation_conditioning",
             "agreed_min_fitness", "agreed_min_translation_conditioning")
_DEFAULTS = dict(zip(RULE_KEYS[:4], (MIN_FITNESS, MAX_INLIER_RMS, MAX_FREE_SPACE_VIOLATION,
                                     MIN_TRANSLATION_CONDITIONING)))
#: an ``agreed_*`` threshold the model does not set defaults to the base threshold it relaxes (no relaxation)
_RELAXES = {"agreed_min_fitness": "min_fitness", "agreed_min_translation_conditioning": "min_translation_conditioning"}
#: thresholds that accept every measured pose (scoring every pose, showing untrained weights' poses)
RULE_OFF = dict(zip(RULE_KEYS, (0.0, 1.0, 1.0, 0.0, 0.0, 0.0)))


def pair_evidence(result: Any, confidence: Confidence) -> dict[str, float]:
    """Evidence of one :class:`~regtr_core.registrar.RegistrationResult` and its :class:`Confidence`.

    Keys: ``score``, ``agreement``, ``certainty``, ``inlier_keypoints`` (Confidence);
    ``confident_fraction`` (keypoints, both clouds, with predicted overlap >= 0.5);
    ``fitness`` (ICP inlier fraction of the returned pose, nan without refinement);
    ``inlier_rms_ratio`` (RMS distance of those inliers over the polish's last gate, nan without refinement);
    ``free_space_violation``, ``translation_conditioning`` (result fields of those names, nan without
    refinement); ``seeds_agree`` (1.0 when the polish's seeds converged to the returned pose, else 0.0);
    ``polish_rotation_deg`` / ``polish_translation`` (coarse -> returned pose; translation in network
    units, i.e. input units times ``result.scale``).
    """
    overlap = np.concatenate([np.asarray(result.src_overlap, dtype=np.float64).ravel(),
                              np.asarray(result.tgt_overlap, dtype=np.float64).ravel()])
    coarse, pose = np.asarray(result.coarse_pose, dtype=np.float64), np.asarray(result.pose, dtype=np.float64)
    delta = pose @ np.linalg.inv(coarse)
    return {
        "score": float(confidence.score),
        "agreement": float(confidence.agreement),
        "certainty": float(confidence.certainty),
        "inlier_keypoints": float(confidence.inlier_keypoints),
        "confident_fraction": float(np.mean(overlap >= CONFIDENT_OVERLAP)) if overlap.size else 0.0,
        "fitness": float(result.fitness),
        "inlier_rms_ratio": float(result.inlier_rms_ratio),
        "free_space_violation": float(result.free_space_violation),
        "translation_conditioning": float(result.translation_conditioning),
        "seeds_agree": float(bool(getattr(result, "seeds_agree", False))),
        "polish_rotation_deg": float(rotation_angle_deg(delta[:3, :3])),
        "polish_translation": float(np.linalg.norm(delta[:3, 3]) * result.scale),
    }


def rule_thresholds(model_values: Mapping[str, float], *given: float) -> tuple[float, ...]:
    """The thresholds in force, in RULE_KEYS order: each ``given`` value, or where it is negative (the node's
    "the model's own") the model's calibrated ``model_values`` entry, else the library default (for an
    ``agreed_*`` key: the base threshold in force that it relaxes)."""
    if len(given) != len(RULE_KEYS):
        raise TypeError(f"rule_thresholds needs {len(RULE_KEYS)} values ({', '.join(RULE_KEYS)}), got {len(given)}")
    values: dict[str, float] = {}
    for key, value in zip(RULE_KEYS, given):
        default = values[_RELAXES[key]] if key in _RELAXES else _DEFAULTS[key]
        values[key] = value if value >= 0 else float(model_values.get(key, default))
    return tuple(values[key] for key in RULE_KEYS)


def relaxed_thresholds(seeds_agree: Any, min_fitness: float, min_translation_conditioning: float,
                       agreed_min_fitness: float, agreed_min_translation_conditioning: float) -> tuple[Any, Any]:
    """(fitness threshold, conditioning threshold) in force: the base ones, or where ``seeds_agree`` (a bool, or
    an (N,) bool array for N poses) the smaller of each base threshold and its ``agreed_*`` one."""
    return (np.where(seeds_agree, min(min_fitness, agreed_min_fitness), min_fitness),
            np.where(seeds_agree, min(min_translation_conditioning, agreed_min_translation_conditioning),
                     min_translation_conditioning))


def geometric_rejection(fitness: float, inlier_rms_ratio: float, free_space: float, conditioning: float,
                        seeds_agree: bool, min_fitness: float, max_inlier_rms: float, max_free_space_violation: float,
                        min_translation_conditioning: float, agreed_min_fitness: float,
                        agreed_min_translation_conditioning: float) -> str:
    """Why the polished pose fails the geometric rule, or "" when it passes (or was not measured: nan).

    Accepted when at least ``min_fitness`` of the source lands within the polish's last gate of the target,
    those inliers sit tightly (RMS distance at most ``max_inlier_rms`` of that gate), at most
    ``max_free_space_violation`` of either cloud lies in the other sensor's observed free space
    (``free_space``, :mod:`regtr_core.free_space`) and the matched surfaces fix the translation in every
    direction (``conditioning`` at least ``min_translation_conditioning``). A wrong pose can still lay some
    planes onto each other (indoor floors and walls); its inliers then spread over the gate, the rest of the
    cloud ends up where the other sensor saw nothing, or the planes leave it free to slide.
    When ``seeds_agree`` (the polish converged to this pose from more than one start, so it is pinned down
    where a sliding pose is not), the fitness and conditioning tests use the smaller of each base threshold
    and its ``agreed_*`` one.
    """
    if not np.isfinite(fitness):
        return ""
    agreed = " (seeds agree)" if seeds_agree else ""
    min_fitness, min_translation_conditioning = map(float, relaxed_thresholds(
        seeds_agree, min_fitness, min_translation_conditioning, agreed_min_fitness, agreed_min_translation_conditioning))
    if fitness < min_fitness:
        return f"ICP inlier fraction {fitness:.3f} < min_fitness {min_fitness:.3f}{agreed}"
    if np.isfinite(inlier_rms_ratio) and inlier_rms_ratio > max_inlier_rms:
        return f"inlier RMS {inlier_rms_ratio:.3f} of the ICP gate > max_inlier_rms {max_inlier_rms:.3f}"
    if np.isfinite(free_space) and free_space > max_free_space_violation:
        return (f"free-space violation {free_space:.3f} > max_free_space_violation "
                f"{max_free_space_violation:.3f}")
    if np.isfinite(conditioning) and conditioning < min_translation_conditioning:
        return (f"translation conditioning {conditioning:.3f} < min_translation_conditioning "
                f"{min_translation_conditioning:.3f}{agreed} (the matched surfaces let the clouds slide)")
    return ""
