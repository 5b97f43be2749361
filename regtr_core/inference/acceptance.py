"""Pair-mode acceptance: the evidence one registration carries about its own correctness.

A pair result is trusted or refused from what it measures itself (no ground truth): the network's
confidence (:mod:`regtr_core.inference.confidence`), and the geometric check of the ICP polish
(:mod:`regtr_core.inference.refine`): the fraction of the network's level-0 source points that land within
the polish's final gate of a target point (``fitness``), how tightly those inliers sit, how far the polish
had to move the network's pose, whether those inliers fix the translation in every direction
(:func:`regtr_core.inference.refine.translation_conditioning`) and whether the pose leaves each sensor's observed free
space empty (:mod:`regtr_core.inference.free_space`). docs/ACCEPTANCE.md shows how these separate correct from wrong poses on real
pairs. In pair mode a pose the rule refuses for its fitness or conditioning alone can still be confirmed by the
registration of the same pair the other way round (:func:`reverse_agreement`), when its inliers sit within
``confirmed_max_inlier_rms`` (a model's calibrated value; 0 = off).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

import numpy as np

from regtr_core.inference.confidence import CONFIDENT_OVERLAP, Confidence
from regtr_core.evaluation.metrics import (invert_poses, relative_rotation_error, relative_translation_error,
                                rotation_angle_deg)

__all__ = ["pair_evidence", "Thresholds", "Evidence", "accepts", "rejection", "needs_confirmation", "decide",
           "reverse_agreement", "poses_agree",
           "MIN_FITNESS", "MAX_INLIER_RMS", "MAX_FREE_SPACE_VIOLATION", "MIN_TRANSLATION_CONDITIONING",
           "CONFIRMED_MAX_INLIER_RMS", "MIN_RIVAL_MARGIN", "RULE_KEYS", "RULE_OFF", "REVERSE_AGREE_DEG", "REVERSE_AGREE_GATES"]

#: library defaults of the geometric rule, for checkpoints whose metadata has no ``acceptance`` block; the
#: bundled models carry their own, calibrated by benchmarks/calibrate_pair_acceptance.py (docs/ACCEPTANCE.md)
MIN_FITNESS = 0.3
MAX_INLIER_RMS = 0.5
#: 1.0 = the free-space test off: it holds only for clouds in their sensor's frame, which a checkpoint's
#: calibration establishes for its data
MAX_FREE_SPACE_VIOLATION = 1.0
#: 0.0 = the conditioning test off (a checkpoint's calibration sets it)
MIN_TRANSLATION_CONDITIONING = 0.0
#: 0.0 = no pose is confirmed by the reverse registration, which then never runs (a checkpoint's calibration sets it)
CONFIRMED_MAX_INLIER_RMS = 0.0
#: 0.0 = the rival test off; it applies to searched poses only (``RegistrationResult.rival_margin``,
#: :meth:`~regtr_core.inference.registrar.Registrar.search_pose`; a checkpoint's calibration sets it)
MIN_RIVAL_MARGIN = 0.0
#: the thresholds of the rule, in the order of :class:`Thresholds`' fields; the
#: ``agreed_*`` two relax ``min_fitness`` / ``min_translation_conditioning`` for poses the polish's seeds
#: converged to (``RegistrationResult.seeds_agree``); ``confirmed_max_inlier_rms``: the inlier RMS at most which a
#: pose the reverse registration confirms needs neither test; ``min_rival_margin``: how much better than any pose
#: elsewhere a searched pose must score
RULE_KEYS = ("min_fitness", "max_inlier_rms", "max_free_space_violation", "min_translation_conditioning",
             "agreed_min_fitness", "agreed_min_translation_conditioning", "confirmed_max_inlier_rms",
             "min_rival_margin")
_DEFAULTS = {"min_fitness": MIN_FITNESS, "max_inlier_rms": MAX_INLIER_RMS,
             "max_free_space_violation": MAX_FREE_SPACE_VIOLATION,
             "min_translation_conditioning": MIN_TRANSLATION_CONDITIONING,
             "confirmed_max_inlier_rms": CONFIRMED_MAX_INLIER_RMS, "min_rival_margin": MIN_RIVAL_MARGIN}
#: an ``agreed_*`` threshold the model does not set defaults to the base threshold it relaxes (no relaxation)
_RELAXES = {"agreed_min_fitness": "min_fitness", "agreed_min_translation_conditioning": "min_translation_conditioning"}
#: thresholds that accept every measured pose (scoring every pose, showing untrained weights' poses)
RULE_OFF = dict(zip(RULE_KEYS, (0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
#: the reverse registration confirms a pose when the inverse of its pose lies within this rotation (degrees) and
#: this many of the polish's last gates of it: the tolerance of seeds that agree (regtr_core.inference.refine.AGREE_DEG)
REVERSE_AGREE_DEG = 2.0
REVERSE_AGREE_GATES = 1.0


def pair_evidence(result: Any, confidence: Confidence) -> dict[str, float]:
    """Evidence of one :class:`~regtr_core.inference.registrar.RegistrationResult` and its :class:`Confidence`.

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


@dataclass(frozen=True)
class Thresholds:
    """The geometric rule's thresholds (:data:`RULE_KEYS`; fractions of the polish's last gate or of a cloud,
    unitless). ``agreed_*`` relax ``min_fitness`` / ``min_translation_conditioning`` for poses the polish's seeds
    converged to (the smaller of each pair applies); ``confirmed_max_inlier_rms`` > 0: the RMS a pose the reverse
    registration confirms needs at most, which then waives the fitness and conditioning tests (0 = no
    confirmation); ``min_rival_margin``: the score margin over the best pose found elsewhere that a searched pose
    needs (0 = off)."""

    min_fitness: float = MIN_FITNESS
    max_inlier_rms: float = MAX_INLIER_RMS
    max_free_space_violation: float = MAX_FREE_SPACE_VIOLATION
    min_translation_conditioning: float = MIN_TRANSLATION_CONDITIONING
    agreed_min_fitness: float = MIN_FITNESS
    agreed_min_translation_conditioning: float = MIN_TRANSLATION_CONDITIONING
    confirmed_max_inlier_rms: float = CONFIRMED_MAX_INLIER_RMS
    min_rival_margin: float = MIN_RIVAL_MARGIN

    @classmethod
    def in_force(cls, model_values: Mapping[str, float], given: Mapping[str, float]) -> "Thresholds":
        """Each ``given`` value (RULE_KEYS -> float), or where it is negative or missing (the model's own) the
        model's calibrated ``model_values`` entry, else the library default (for an ``agreed_*`` key: the base
        threshold in force that it relaxes)."""
        values: dict[str, float] = {}
        for key in RULE_KEYS:
            default = values[_RELAXES[key]] if key in _RELAXES else _DEFAULTS[key]
            value = float(given.get(key, -1.0))
            values[key] = value if value >= 0 else float(model_values.get(key, default))
        return cls(**values)


@dataclass(frozen=True)
class Evidence:
    """What the ICP polish measured of its pose: floats for one pose or (N,) arrays for N poses (fractions,
    unitless; :class:`~regtr_core.inference.registrar.RegistrationResult` fields of the same names). NaN evidence is
    refused by every test; a result without a polish has no Evidence (:meth:`of` gives None)."""

    fitness: Any
    inlier_rms_ratio: Any
    free_space_violation: Any
    translation_conditioning: Any
    seeds_agree: Any = False
    rival_margin: Any = float("inf")

    @classmethod
    def of(cls, result: Any) -> Optional["Evidence"]:
        """The evidence of one registration result, or None when its polish did not run (fitness nan / absent:
        the geometric rule does not apply)."""
        fitness = float(getattr(result, "fitness", float("nan")))
        if not np.isfinite(fitness):
            return None
        return cls(fitness, *(float(getattr(result, key, float("nan"))) for key in (
            "inlier_rms_ratio", "free_space_violation", "translation_conditioning")),
                   bool(getattr(result, "seeds_agree", False)), float(getattr(result, "rival_margin", float("inf"))))


def _tests(evidence: Evidence, rule: Thresholds, reverse_confirmed: Any) -> list[tuple[Any, str]]:
    """(passes: bool or (N,) bool array, reason when it fails: one pose only) for each test of the rule in order."""
    agreed = np.asarray(evidence.seeds_agree, dtype=bool)
    waived = np.logical_and(reverse_confirmed, rule.confirmed_max_inlier_rms > 0.0)  # 0: confirmations do nothing
    min_fitness = np.where(waived, 0.0, np.where(agreed, min(rule.min_fitness, rule.agreed_min_fitness),
                                                 rule.min_fitness))
    min_conditioning = np.where(waived, 0.0, np.where(
        agreed, min(rule.min_translation_conditioning, rule.agreed_min_translation_conditioning),
        rule.min_translation_conditioning))
    max_rms = np.where(waived, min(rule.max_inlier_rms, rule.confirmed_max_inlier_rms), rule.max_inlier_rms)
    fitness, rms, free_space, conditioning = (evidence.fitness, evidence.inlier_rms_ratio,
                                              evidence.free_space_violation, evidence.translation_conditioning)
    margin = evidence.rival_margin
    with np.errstate(invalid="ignore"):
        passes = (fitness >= min_fitness, rms <= max_rms, free_space <= rule.max_free_space_violation,
                  conditioning >= min_conditioning, margin >= rule.min_rival_margin)
    if any(np.ndim(value) for value in (fitness, rms, free_space, conditioning, margin, min_fitness, max_rms)):
        return [(ok, "") for ok in passes]  # several poses: no reasons
    seeds = " (seeds agree)" if agreed else ""
    confirmed = " (confirmed by the reverse registration)" if waived else ""
    reasons = (f"ICP inlier fraction {fitness:.3f} < min_fitness {float(min_fitness):.3f}{seeds}",
               f"inlier RMS {rms:.3f} of the ICP gate > max_inlier_rms {float(max_rms):.3f}{confirmed}",
               f"free-space violation {free_space:.3f} > max_free_space_violation {rule.max_free_space_violation:.3f}",
               f"translation conditioning {conditioning:.3f} < min_translation_conditioning "
               f"{float(min_conditioning):.3f}{seeds} (the matched surfaces let the clouds slide)",
               f"rival margin {margin:.3f} < min_rival_margin {rule.min_rival_margin:.3f} (a pose elsewhere fits "
               "nearly as well: a repeating structure)")
    return list(zip(passes, reasons))


def accepts(evidence: Evidence, rule: Thresholds, reverse_confirmed: Any = False) -> Any:
    """Whether the geometric rule accepts the pose(s) of ``evidence``: a bool, or an (N,) bool array for array
    evidence (``reverse_confirmed`` a bool or an (N,) bool array too).

    Accepted when at least ``min_fitness`` of the source lands within the polish's last gate of the target,
    those inliers sit tightly (RMS distance at most ``max_inlier_rms`` of that gate), at most
    ``max_free_space_violation`` of either cloud lies in the other sensor's observed free space
    (:mod:`regtr_core.inference.free_space`) and the matched surfaces fix the translation in every direction
    (``translation_conditioning`` at least ``min_translation_conditioning``). A wrong pose can still lay some
    planes onto each other (indoor floors and walls); its inliers then spread over the gate, the rest of the
    cloud ends up where the other sensor saw nothing, or the planes leave it free to slide.
    When ``seeds_agree`` (the polish converged to this pose from more than one start, so it is pinned down
    where a sliding pose is not), the fitness and conditioning tests use the smaller of each base threshold
    and its ``agreed_*`` one. When ``reverse_confirmed`` (the registration the other way round reached the same
    pose, :func:`reverse_agreement`) and ``confirmed_max_inlier_rms`` is positive, they are not applied, and the
    RMS test uses the smaller of ``max_inlier_rms`` and ``confirmed_max_inlier_rms``; the free-space test is never
    relaxed. A searched pose (``rival_margin`` finite) must also score at least ``min_rival_margin`` better than
    the best pose the search ended at elsewhere. NaN evidence fails its test.
    """
    passes = [ok for ok, _ in _tests(evidence, rule, reverse_confirmed)]
    out = np.logical_and.reduce(np.broadcast_arrays(*passes))
    return bool(out) if out.ndim == 0 else out


def rejection(evidence: Optional[Evidence], rule: Thresholds, reverse_confirmed: bool = False) -> str:
    """Why the rule (:func:`accepts`) refuses the one pose of ``evidence``, or "" when it accepts it or when
    there is no evidence (None: no polish ran)."""
    if evidence is None:
        return ""
    return next((reason for ok, reason in _tests(evidence, rule, reverse_confirmed) if not ok), "")


def needs_confirmation(evidence: Evidence, rule: Thresholds) -> Any:
    """Whether the pose(s) are refused, and a confirmation by the reverse registration would make them pass
    (refused for their fitness or conditioning alone, RMS within ``confirmed_max_inlier_rms``)."""
    return np.logical_and(np.logical_not(accepts(evidence, rule)), accepts(evidence, rule, True))


def decide(evidence: Evidence, rule: Thresholds, reverse_agrees: Any) -> Any:
    """The pair-mode decision: accepted by the rule alone, or confirmed by the reverse registration
    (``reverse_agrees``: whether it agrees, :func:`reverse_agreement`; only consulted where
    :func:`needs_confirmation`). Bool or (N,) bool array like :func:`accepts`."""
    confirmed = np.logical_and(reverse_agrees, accepts(evidence, rule, reverse_agrees))
    return np.logical_or(accepts(evidence, rule), confirmed)


def reverse_agreement(pose: np.ndarray, reverse_pose: np.ndarray, gate: float) -> tuple[bool, float, float]:
    """Whether the registration of the same pair the other way round confirms ``pose``: :func:`poses_agree` of
    ``pose`` (4, 4) source -> target and the inverse of ``reverse_pose`` (4, 4) target -> source."""
    reverse_pose = np.asarray(reverse_pose, dtype=np.float64)
    if not np.isfinite(reverse_pose).all():
        return False, float("nan"), float("nan")
    return poses_agree(pose, invert_poses(reverse_pose), gate)


def poses_agree(pose: np.ndarray, other: np.ndarray, gate: float) -> tuple[bool, float, float]:
    """(agrees, rotation in degrees, translation) between two (4, 4) poses of the same pair, source -> target:
    they agree within ``REVERSE_AGREE_DEG`` and ``REVERSE_AGREE_GATES`` times ``gate`` (the polish's last gate,
    input units like the translations). Non-finite poses never agree."""
    pose, other = np.asarray(pose, dtype=np.float64), np.asarray(other, dtype=np.float64)
    if not (np.isfinite(pose).all() and np.isfinite(other).all() and np.isfinite(gate)):
        return False, float("nan"), float("nan")
    degrees, translation = float(relative_rotation_error(pose, other)), float(relative_translation_error(pose, other))
    return bool(degrees < REVERSE_AGREE_DEG and translation < REVERSE_AGREE_GATES * gate), degrees, translation
