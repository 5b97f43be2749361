"""One pair registration, from input clouds to a decided :class:`~regtr_core.inference.records.RegistrationRecord`.

:meth:`PairRegistration.register_pair` reads top to bottom:

1. :meth:`~PairRegistration.prepare` both clouds (finite rows, subsampled to ``max_points``:
   :mod:`regtr_core.inference.subsample`);
2. ``registrar.register`` (the network and its ICP polish, :class:`regtr_core.Registrar`) and the network's
   confidence and covariance (:mod:`regtr_core.inference.confidence`); for an outdoor-size pair (target wider than
   ``search_min_extent``: LiDAR sweeps) the network also registers the source turned to the other
   ``search_headings`` headings, and ``Registrar.search_pose`` searches around every heading's pose along the
   target's axes and diagonals, scoring each run by the fit of the source's points off the ground
   (:mod:`regtr_core.inference.off_ground`); the best-scoring pose replaces the first (``pose_source``
   "network+search"), and among poses scoring within ``NEAR_TIE_BAND`` (at most the rule's ``min_rival_margin``) of
   each other the finer free-space test picks (:mod:`regtr_core.inference.near_ties`);
3. the acceptance decision (:meth:`~PairRegistration.decide`): the geometric rule of
   :func:`regtr_core.inference.acceptance.accepts` on the polish's :class:`~regtr_core.inference.acceptance.Evidence` with the
   :class:`~regtr_core.inference.acceptance.Thresholds` in force, then, without a motion prior, the network's own confidence
   (``min_confidence`` / ``min_inlier_keypoints``; off by default);
4. a pose the geometric rule refuses for its fitness or conditioning alone, whose inlier RMS is within
   ``confirmed_max_inlier_rms``, is registered the other way round and accepted when that registration confirms it
   (:func:`regtr_core.inference.acceptance.reverse_agreement`); only such refused pairs pay for the second registration;
5. a pose still refused is registered again by the network at a finer input scale (its input voxel times
   ``rescale_factor``), decided like the first (reverse confirmation included) and replaced when accepted
   (``pose_source`` RESCALE_SOURCE; for RGB-D pairs only, by the profile rule of :mod:`regtr_core.inference.profiles`);
6. a pose still refused goes to the classical fallback (``pair_fallback``,
   :class:`regtr_core.inference.classical_fallback.ClassicalFallback`: a global registration from FPFH matches
   guided by the network's overlap; on the clouds' full finite points and at any extent with ``full_resolution_fallback``, as the
   odometry's jump recovery asks), whose pose is polished on the same clouds (``Registrar.polish_pose``) and accepted
   when the geometric rule accepts it, or confirmed by the fallback the other way round as in step 4 (``pose_source``
   then names the fallback); only refused pairs pay for it.
7. a pose still refused is registered again by the network with the source turned about its camera's vertical axis
   by each of +-``turn_deg`` and +-2 ``turn_deg`` (:mod:`regtr_core.inference.camera_turns`), each pose decided like
   the first (reverse confirmation included); the first accepted pose that a second registration confirms (its
   reverse registration, or another turn's or the first registration's pose agreeing with it) replaces the refused
   one (``pose_source`` TURN_SOURCE; RGB-D pairs only, as step 5).
8. with ``exhaustive_iterations`` set (off by default: seconds per pair), a pose still refused is registered by
   FPFH + RANSAC with that many hypotheses (the ``fpfh_ransac`` baseline's 4 000 000), every point matched, and
   decided like the classical fallback's pose (``pose_source`` EXHAUSTIVE_SOURCE; RGB-D pairs only, as step 5).

The rule and its calibration: docs/ACCEPTANCE.md. Every call returns a record, never raises for bad data: a cloud
that cannot be registered gives ``status == "invalid"``, a refused result ``"rejected"`` (both with a reason).
Not thread-safe: use one worker thread.
"""
from __future__ import annotations

import dataclasses
import inspect
import time
from contextlib import contextmanager
from typing import Any, Iterator, Optional

import numpy as np

from regtr_core.evaluation.metrics import axis_rotation_pose, yaw_pose
from regtr_core.inference.acceptance import (RULE_KEYS, Evidence, Thresholds, needs_confirmation, poses_agree,
                                            rejection, reverse_agreement)
from regtr_core.inference.camera_turns import turned_headings, untwisted, vertical_axis
from regtr_core.inference.classical_fallback import FPFH_RANSAC, NONE, ClassicalFallback, keypoint_overlap
from regtr_core.inference.confidence import Confidence, compute_confidence, stack_correspondences
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.profiles import RGBD, choose_profile, robust_extent
from regtr_core.inference.records import ACCEPTED, INVALID, REJECTED, Cloud, RegistrationRecord, registrar_timings
from regtr_core.inference.refine import refine_flag
from regtr_core.inference.subsample import finite_points, subsample


#: pose_source of pair mode's searched poses (PairRegistration._search)
SEARCH_SOURCE = "network+search"
#: pose_source of the network's poses at another input scale (PairRegistration._rescaled)
RESCALE_SOURCE = "network+rescale"
#: pose_source of the network's poses with the source turned about its camera's vertical axis
#: (PairRegistration._turned)
TURN_SOURCE = "network+turn"
#: pose_source of the last step's FPFH + RANSAC poses (PairRegistration._exhaustive)
EXHAUSTIVE_SOURCE = "fpfh_ransac+exhaustive"
#: the search's moves of every heading's pose along the target's x and y axes (XY_AXES), in level-0 voxels (the model's
#: ``first_subsampling_dl``: 1 m for a LiDAR sweep with the bundled model): the network's translation of sweeps 10-30 m
#: apart falls short by up to their distance, and the polish's first gate (8 voxels) pulls in what lies between
#: (35: chosen on the development sets, docs/ACCEPTANCE.md "Outdoor pairs: the search")
SEARCH_OFFSETS_VOXELS = (5.0, 10.0, 17.0, 25.0, 35.0)
#: the search's moves of every heading's pose along the target's two xy diagonals (XY_DIAGONALS), in level-0 voxels: a
#: sensor that moves at an angle to its x axis needs both axes' offsets at once, which the axis moves reach only when
#: one of them is small (one offset: each costs as many seeds as one on the axes; chosen on the development sets, as
#: above)
SEARCH_DIAGONAL_OFFSETS_VOXELS = (25.0,)
#: searched poses that score within this of the winner are near ties, which the finer free-space test decides (or
#: within the rule's ``min_rival_margin`` when that is smaller: a tie decides only which refused pose is reported,
#: never a published one; docs/ACCEPTANCE.md "Outdoor pairs: the search")
NEAR_TIE_BAND = 0.08
#: (2, 3) unit directions of the search's moves, target frame
XY_AXES = np.eye(3)[:2]
XY_DIAGONALS = np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0]]) / np.sqrt(2.0)


@contextmanager
def timed_stage(record: RegistrationRecord, stage: str, *clouds: Cloud) -> Iterator[None]:
    """Time the block as ``record.timings_ms[stage]``, add it to the total and update the latency from ``clouds``
    (also when the block raises)."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        record.timings_ms[stage] = (time.perf_counter() - t0) * 1e3
        record.timings_ms["total"] += record.timings_ms[stage]
        record.finish(record.timings_ms, *clouds)


class PairRegistration:
    """The registrar with the input handling and the acceptance decision of ``config``.

    registrar: anything with ``register(src (N,3), tgt (M,3), voxel_size=None, refine=None)`` returning a
    ``regtr_core.RegistrationResult``; the odometry prior is used only when it also takes ``initial_guess`` (as
    ``regtr_core.Registrar`` does). ``config`` may be replaced between calls (the node's parameter updates).
    """

    def __init__(self, registrar: Any, config: PipelineConfig = PipelineConfig()) -> None:
        self.registrar = registrar
        self.config = config
        register = getattr(registrar, "register", None)
        self.takes_guess = register is not None and "initial_guess" in inspect.signature(register).parameters
        self._rng = np.random.default_rng(config.seed)

    def reset(self) -> None:
        """Reseed the random subsampling (results are reproducible from here)."""
        self._rng = np.random.default_rng(self.config.seed)

    def finite_points(self, cloud: Cloud) -> np.ndarray:
        """Finite rows of ``cloud.xyz`` as (N, 3) float32 (no subsampling).

        Raises RegistrationInputError (empty, wrong shape, fewer than ``min_points`` finite points)."""
        return finite_points(cloud.xyz, self.config.min_points, cloud.frame_id)

    def prepare(self, cloud: Cloud) -> np.ndarray:
        """Finite rows of ``cloud.xyz`` as (N, 3) float32, subsampled to ``max_points``.

        Raises RegistrationInputError (empty, wrong shape, too few finite points)."""
        return subsample(self.finite_points(cloud), self.config.max_points, self.config.subsample, self._rng)

    def register_pair(self, source: Cloud, target: Cloud,
                      full_resolution_fallback: bool = False) -> RegistrationRecord:
        """Register ``source`` -> ``target``; the pose maps source-frame points into the target frame. A refused
        pose may be confirmed by the registration the other way round (``confirmed_max_inlier_rms``), else replaced
        by the classical fallback's (``pair_fallback``) when the rule accepts that one.

        full_resolution_fallback: for a caller that checks the pose again itself (the odometry's jump recovery):
        the fallback matches every finite point of the clouds rather than the ``max_points`` subsample the network
        gets (FPFH on a 120k-point HDL-64 sweep cut to 20k random points finds no pose across a 17-20 m jump, on
        all of them it does: docs/ODOMETRY.md, "Jump recovery"; about twice the time), and runs at any extent
        (``fallback_max_extent`` does not apply)."""
        record, src, tgt = self.register(source, target)
        if src is not None and self._searches(tgt):
            self._search(record, src, tgt, source, target)
        if record.status == REJECTED and src is not None:
            self._confirm_by_reverse(record, src, tgt, source, target)
        if record.status == REJECTED and src is not None:
            self._rescaled(record, src, tgt, source, target)
        if record.status == REJECTED and src is not None:
            self._classical_fallback(record, src, tgt, source, target, full_resolution_fallback)
        if record.status == REJECTED and src is not None:
            self._turned(record, src, tgt, source, target)
        if record.status == REJECTED and src is not None:
            self._exhaustive(record, src, tgt, source, target)
        return record

    def fallback_pair(self, source: Cloud, target: Cloud, record: RegistrationRecord,
                      why: str = "") -> RegistrationRecord:
        """A copy of ``record`` (of :meth:`register_pair` on ``source`` -> ``target``, with the network's result)
        with the network's pose set aside: the classical fallback's on the clouds' full finite points, accepted
        when the geometric rule accepts it, else rejected. For a caller whose own check refused the network's
        pose (the odometry's global recovery; ``why``: its reason, "; ..." appended to the record's)."""
        redo = dataclasses.replace(record, status=REJECTED, reason=f"the network's pose set aside{why}",
                                   timings_ms=dict(record.timings_ms))
        try:
            src, tgt = self.prepare(source), self.prepare(target)
        except ValueError as exc:
            redo.reason += f"; invalid input: {exc}"
            return redo
        self._classical_fallback(redo, src, tgt, source, target, full_resolution=True)
        return redo

    def register(self, source: Cloud, target: Cloud, target_xyz: Optional[np.ndarray] = None,
                 initial_guess: Optional[np.ndarray] = None) -> tuple[RegistrationRecord, Optional[np.ndarray],
                                                                      Optional[np.ndarray]]:
        """Register and decide ``source`` -> ``target`` once; ``target_xyz`` = already prepared target points;
        ``initial_guess`` (4,4) source -> target handed to the registrar (only when given).
        Returns the record and the prepared source and target points (None when invalid)."""
        t0 = time.perf_counter()
        record = RegistrationRecord(INVALID, "", source.stamp_ns, source.frame_id, target.stamp_ns, target.frame_id)
        try:
            src = self.prepare(source)
            tgt = self.prepare(target) if target_xyz is None else target_xyz
            record.num_source_points, record.num_target_points = src.shape[0], tgt.shape[0]
            t1 = time.perf_counter()
            result = self._registrar_call(src, tgt, **({} if initial_guess is None else
                                                      {"initial_guess": initial_guess}))
            t2 = time.perf_counter()
            detail = self._confidence(result)
        except ValueError as exc:  # RegistrationInputError and the registrar's other input errors
            record.reason = f"invalid input: {exc}"
            record.finish({"total": (time.perf_counter() - t0) * 1e3}, source, target)
            return record, None, None
        t3 = time.perf_counter()
        record.finish({"prepare": (t1 - t0) * 1e3, "register": (t2 - t1) * 1e3, "confidence": (t3 - t2) * 1e3,
                       "total": (t3 - t0) * 1e3, **registrar_timings(result)}, source, target)
        self._adopt(record, result, detail, str(getattr(result, "pose_source", "network")))
        self.decide(record, initial_guess is not None)
        return record, src, tgt

    @staticmethod
    def _adopt(record: RegistrationRecord, result: Any, detail: Confidence, pose_source: str) -> None:
        """Make ``result`` (its pose, with ``detail`` from :meth:`_confidence`) the pose of ``record``."""
        record.pose, record.covariance, record.result, record.detail = (
            np.asarray(result.pose, dtype=np.float64), detail.covariance, result, detail)
        record.confidence, record.inlier_keypoints = detail.score, detail.inlier_keypoints
        record.pose_source = pose_source

    @staticmethod
    def _confidence(result: Any) -> Confidence:
        """The network's confidence and covariance (:mod:`regtr_core.inference.confidence`) at ``result.pose``."""
        return compute_confidence(stack_correspondences(*(np.asarray(getattr(result, k)) for k in (
            "src_keypoints", "src_corr", "src_overlap", "tgt_keypoints", "tgt_corr", "tgt_overlap"))),
            np.asarray(result.pose, dtype=np.float64))

    def _registrar_call(self, src: np.ndarray, tgt: np.ndarray, voxel_size: Optional[float] = None,
                        **extra: Any) -> Any:
        """``registrar.register(src, tgt)`` with the configured voxel size (or ``voxel_size``), refinement and frames
        (``extra``: the odometry prior)."""
        cfg = self.config
        if not cfg.sensor_frames:
            extra["sensor_frames"] = False
        if voxel_size is None and cfg.voxel_size > 0:
            voxel_size = cfg.voxel_size
        return self.registrar.register(src, tgt, voxel_size=voxel_size, refine=refine_flag(cfg.refine), **extra)

    def thresholds(self, result: Any) -> Thresholds:
        """The geometric rule's thresholds in force for ``result``: the configured ones, the model's calibrated
        ones (``result.acceptance``) where configured negative."""
        return Thresholds.in_force(getattr(result, "acceptance", {}) or {},
                                   {key: getattr(self.config, key) for key in RULE_KEYS})

    def decide(self, record: RegistrationRecord, with_prior: bool, reverse_confirmed: bool = False) -> None:
        """Set ``record.status`` / ``reason`` by the acceptance rule (module docstring) from its result and
        confidence; ``with_prior``: the registrar was given the odometry prior."""
        cfg, detail = self.config, record.detail
        evidence = Evidence.of(record.result)
        geometric = rejection(evidence, self.thresholds(record.result), reverse_confirmed)
        # odometry with a motion prior: the pose is the better-fitting of the refined network pose and the
        # refined prediction, so its evidence is geometric only (the ICP inlier fraction)
        geometric_only = with_prior and evidence is not None
        if geometric_only:
            record.confidence = evidence.fitness
        if geometric:
            record.status, record.reason = REJECTED, geometric
        elif geometric_only:
            record.status = ACCEPTED
        elif detail.score < cfg.min_confidence:
            record.status, record.reason = REJECTED, (
                f"confidence {detail.score:.3f} < min_confidence {cfg.min_confidence:.3f}")
        elif detail.inlier_keypoints < cfg.min_inlier_keypoints:
            record.status, record.reason = REJECTED, (
                f"{detail.inlier_keypoints} confident keypoints < min_inlier_keypoints {cfg.min_inlier_keypoints}")
        else:
            record.status, record.reason = ACCEPTED, ""

    def _confirm_by_reverse(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray,
                            source: Cloud, target: Cloud, voxel_size: Optional[float] = None) -> None:
        """When a confirmation could make the refused ``record`` pass
        (:func:`regtr_core.inference.acceptance.needs_confirmation`), register the prepared ``tgt`` (M, 3) onto ``src``
        (N, 3) (at ``voxel_size``: :meth:`_registrar_call`) and accept the pose when the inverse of that pose confirms
        it (``reverse_confirmed``); else add why not to the reason."""
        result = record.result
        evidence = Evidence.of(result)
        if evidence is None or not needs_confirmation(evidence, self.thresholds(result)):
            return  # refused by the confidence tests, or by a test a confirmation does not waive
        try:
            with timed_stage(record, "reverse", source, target):
                reverse = self._registrar_call(tgt, src, voxel_size)
        except ValueError as exc:
            record.reason += f"; the reverse registration failed: {exc}"
            return
        agrees, degrees, distance = reverse_agreement(record.pose, reverse.pose,
                                                       float(getattr(result, "polish_gate", float("nan"))))
        if not agrees:
            record.reason += (f"; the reverse registration does not confirm it ({degrees:.1f} deg, {distance:.3g} "
                              "apart)")
            return
        reason = record.reason
        self.decide(record, False, reverse_confirmed=True)
        record.reverse_confirmed = record.accepted
        if not record.accepted:
            record.reason = f"{reason}; confirmed by the reverse registration, but {record.reason}"

    def _rescaled(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray, source: Cloud,
                  target: Cloud) -> None:
        """Step 5 (module docstring): register the prepared ``src`` (N, 3) onto ``tgt`` (M, 3) with the network again,
        at ``rescale_factor`` times the input voxel of the refused network result in ``record``, decide that pose
        like the first (:meth:`_network_trial`) and let it replace the refused one when accepted (``pose_source``
        RESCALE_SOURCE); else add why not to the reason. Timed as "rescale". Nothing happens for ``rescale_factor``
        0, without a polished network result, for a registrar without ``input_voxel`` or for a pair that the
        profile rule does not call RGB-D (:meth:`_retries`)."""
        factor = self.config.rescale_factor
        if factor <= 0 or not self._retries(record, src, tgt) or not hasattr(self.registrar, "input_voxel"):
            return
        voxel = factor * self.registrar.input_voxel(record.result)
        try:
            with timed_stage(record, "rescale", source, target):
                trial = self._network_trial(record, src, tgt, source, target, RESCALE_SOURCE, voxel)
        except ValueError as exc:
            record.reason += f"; the network at {factor:g} x its input voxel failed: {exc}"
            return
        if trial.status != ACCEPTED:
            record.reason += f"; at {factor:g} x the input voxel the network's pose is refused too: {trial.reason}"
            return
        self._adopt(record, trial.result, trial.detail, RESCALE_SOURCE)
        record.status, record.reason, record.reverse_confirmed = ACCEPTED, "", trial.reverse_confirmed

    def _turned(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray, source: Cloud,
                target: Cloud) -> None:
        """Step 7 (module docstring): register the prepared ``src`` (N, 3), turned about its camera's vertical axis
        (:func:`~regtr_core.inference.camera_turns.vertical_axis`) by each of
        :func:`~regtr_core.inference.camera_turns.turned_headings` of ``turn_deg``, onto ``tgt`` (M, 3) with the
        network, and decide each pose like the first (:meth:`_network_trial`). The first accepted one that a second
        registration confirms replaces the refused pose (``pose_source`` TURN_SOURCE): its own reverse registration,
        or another turn's pose or the refused first pose within the reverse confirmation's tolerance
        (:func:`~regtr_core.inference.acceptance.poses_agree`). With several tries, one wrong pose that passes the
        rule by chance is likelier than with one, so one pose is not enough. Else add why not to the reason.
        Timed as "turn". Nothing happens for ``turn_deg`` 0, for clouds not in their sensors' frames
        (``sensor_frames`` off: no camera axis to turn about) or where :meth:`_retries` says so."""
        step = self.config.turn_deg
        if step <= 0 or not self.config.sensor_frames or not self._retries(record, src, tgt):
            return
        axis = vertical_axis(src)
        trials = []
        try:
            with timed_stage(record, "turn", source, target):
                for degrees in turned_headings(step):
                    turn = axis_rotation_pose(axis, degrees)
                    turned = (src @ turn[:3, :3].T).astype(np.float32)
                    trial = self._network_trial(record, turned, tgt, source, target, TURN_SOURCE)
                    trials.append((degrees, turn, trial, np.asarray(trial.pose, dtype=np.float64) @ turn))
        except ValueError as exc:
            record.reason += f"; the network with the source turned failed: {exc}"
            return
        poses = [record.pose, *(pose for *_, pose in trials)]
        for degrees, turn, trial, pose in trials:
            if trial.status != ACCEPTED:
                continue
            gate = float(trial.result.polish_gate)
            witnessed = any(poses_agree(pose, other, gate)[0] for other in poses if other is not pose)
            if trial.reverse_confirmed or witnessed:
                result = untwisted(trial.result, turn)
                self._adopt(record, result, self._confidence(result), TURN_SOURCE)
                record.status, record.reason, record.reverse_confirmed = ACCEPTED, "", trial.reverse_confirmed
                return
        outcomes = "; ".join(f"{degrees:+g} deg: " + (trial.reason if trial.status != ACCEPTED else
                                                      "accepted, but no second registration confirms it")
                             for degrees, _, trial, _ in trials)
        record.reason += (f"; with the source turned about its {'xyz'[axis]} axis the network's poses are refused "
                          f"too ({outcomes})")

    def _retries(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray) -> bool:
        """Whether the network may register the refused ``record`` again (steps 5 and 7): it has a polished result
        (the evidence the rule judges) and the profile rule calls the prepared ``src`` / ``tgt`` an RGB-D pair
        (dense, indoor-size clouds: :func:`regtr_core.inference.profiles.choose_profile`), the data these steps
        were validated on."""
        return Evidence.of(record.result) is not None and choose_profile(src, tgt) == RGBD

    def _network_trial(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray, source: Cloud,
                       target: Cloud, pose_source: str, voxel_size: Optional[float] = None) -> RegistrationRecord:
        """A copy of ``record`` with the network's registration of ``src`` (N, 3) onto ``tgt`` (M, 3) (at
        ``voxel_size``: :meth:`_registrar_call`), decided like the first: the rule, then the reverse confirmation
        at the same voxel. Raises ValueError from the registrar."""
        trial = dataclasses.replace(record, reason="", timings_ms={"total": 0.0})
        result = self._registrar_call(src, tgt, voxel_size)
        self._adopt(trial, result, self._confidence(result), pose_source)
        self.decide(trial, False)
        if trial.status == REJECTED:
            self._confirm_by_reverse(trial, src, tgt, source, target, voxel_size)
        return trial

    def _searches(self, tgt: np.ndarray) -> bool:
        """Whether pair mode searches the pair whose prepared target is ``tgt`` (M, 3): an outdoor-size target
        (robust extent above ``search_min_extent``), ``search_headings`` above 1 and a registrar that searches."""
        cfg = self.config
        return (cfg.search_headings > 1 and hasattr(self.registrar, "search_pose")
                and robust_extent(tgt) > cfg.search_min_extent)

    def _search(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray, source: Cloud,
                target: Cloud) -> None:
        """Step 2 (module docstring): register the prepared ``src`` (N, 3), turned to each further heading about its
        z axis, onto ``tgt`` (M, 3) with the network; search around every heading's pose
        (``Registrar.search_pose``, SEARCH_OFFSETS_VOXELS, SEARCH_DIAGONAL_OFFSETS_VOXELS) and decide ``record`` anew
        with the winner (``pose_source`` SEARCH_SOURCE; its ``rival_margin`` is tested too). The network orients
        sweeps within about 45 deg of their relative yaw and places them metres short; the search covers the rest.
        Nothing happens without a polished network pose; a failure is added to the reason."""
        cfg, network = self.config, record.result
        if Evidence.of(network) is None:
            return
        poses = [np.asarray(network.pose, dtype=np.float64)]
        try:
            with timed_stage(record, "search", source, target):
                for k in range(1, cfg.search_headings):
                    turn = yaw_pose(360.0 * k / cfg.search_headings)
                    turned = (src @ turn[:3, :3].T).astype(np.float32)
                    poses.append(np.asarray(self._registrar_call(turned, tgt).pose, dtype=np.float64) @ turn)
                moves = ((XY_AXES, SEARCH_OFFSETS_VOXELS), (XY_DIAGONALS, SEARCH_DIAGONAL_OFFSETS_VOXELS))
                band = min(NEAR_TIE_BAND, self.thresholds(network).min_rival_margin)
                result = self.registrar.search_pose(src, tgt, poses, moves, network, SEARCH_SOURCE,
                                                    cfg.sensor_frames, band)
        except ValueError as exc:
            record.reason += f"; the search failed: {exc}"
            return
        self._adopt(record, result, self._confidence(result), SEARCH_SOURCE)
        self.decide(record, False)

    def _exhaustive(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray, source: Cloud,
                    target: Cloud) -> None:
        """Step 8 (module docstring): register the prepared ``src`` (N, 3) onto ``tgt`` (M, 3) by FPFH + RANSAC with
        ``exhaustive_iterations`` hypotheses, every point matched, and decide its pose as the classical fallback's
        (``pose_source`` EXHAUSTIVE_SOURCE, timed as "exhaustive"). Nothing happens for ``exhaustive_iterations`` 0
        or where :meth:`_retries` says so."""
        cfg = self.config
        if cfg.exhaustive_iterations <= 0 or not self._retries(record, src, tgt):
            return
        self._classical_fallback(record, src, tgt, source, target, fallback=ClassicalFallback(
            cfg.exhaustive_iterations, 0.0, FPFH_RANSAC), pose_source=EXHAUSTIVE_SOURCE, stage="exhaustive")

    def _classical_fallback(self, record: RegistrationRecord, src: np.ndarray, tgt: np.ndarray,
                            source: Cloud, target: Cloud, full_resolution: bool = False,
                            fallback: Optional[ClassicalFallback] = None, pose_source: Optional[str] = None,
                            stage: str = "fallback") -> None:
        """Register the prepared ``src`` (N, 3) onto ``tgt`` (M, 3) with the classical fallback, polish its pose
        like the network's and accept ``record`` with it when the geometric rule accepts it, directly or, refused
        for its fitness or conditioning alone, confirmed by the fallback's registration the other way round (as
        for the network's poses; the network's confidence tests do not apply to a pose it did not produce); else add
        why not to the reason. Nothing happens with ``pair_fallback`` "none", without a polish to judge the pose (no
        refinement) or for a target wider than ``fallback_max_extent``.

        full_resolution: the fallback matches every finite point of ``source`` / ``target`` instead of ``src`` /
        ``tgt``, at any extent: for a caller that checks the pose again itself (the odometry's jump recovery, at
        its local map's fitness gate); ``fallback_max_extent`` guards the poses nothing else checks.

        fallback, pose_source, stage: another estimator than ``pair_fallback``'s (step 8, :meth:`_exhaustive`), the
        ``pose_source`` of its poses (default: its name) and the timing's name."""
        cfg, network = self.config, record.result
        if fallback is None:
            if cfg.pair_fallback == NONE:
                return
            fallback = ClassicalFallback(cfg.fallback_max_iterations, cfg.fallback_min_overlap, cfg.pair_fallback)
        if Evidence.of(network) is None or not hasattr(self.registrar, "polish_pose"):
            return
        if not full_resolution and cfg.fallback_max_extent > 0 and robust_extent(tgt) > cfg.fallback_max_extent:
            return
        pose_source = pose_source or fallback.name
        guides = keypoint_overlap(network, "src"), keypoint_overlap(network, "tgt")
        try:
            with timed_stage(record, stage, source, target):
                matched = (self.finite_points(source), self.finite_points(target)) if full_resolution else (src, tgt)
                clouds = fallback.features(*matched)
                pose = fallback.pose(*clouds, *guides)
                result = self.registrar.polish_pose(src, tgt, pose, network, pose_source, cfg.sensor_frames)
                evidence, rule = Evidence.of(result), self.thresholds(result)
                confirmed = False
                if needs_confirmation(evidence, rule):
                    back = fallback.pose(*reversed(clouds), *reversed(guides))
                    confirmed = reverse_agreement(result.pose, back, result.polish_gate)[0]
        except ValueError as exc:
            record.reason += f"; the {pose_source} fallback failed: {exc}"
            return
        reason = rejection(evidence, rule, confirmed)
        if reason:
            record.reason += f"; the {pose_source} fallback's pose is refused too: {reason}"
            return
        self._adopt(record, result, self._confidence(result), pose_source)
        record.confidence = result.fitness
        record.status, record.reason, record.reverse_confirmed = ACCEPTED, "", confirmed
