"""Local-map odometry (``odometry_method: local_map``, the default), KISS-ICP style with the network as a rescue.

:meth:`LocalMapOdometry.register_frame` reads top to bottom: each full scan is tracked on a voxel local map
(:class:`regtr_core.inference.tracking.LocalMapTracker`) from the constant-velocity prediction; the fitness gate
(:class:`regtr_core.inference.tracking.FitnessGate`: ``fitness >= max(min_tracking_fitness, tracking_fitness_ratio x median
of the last 20 accepted steps)``) decides. Where tracking cannot be trusted (a first motion tracked from identity
with a fitness below :data:`FIRST_MOTION_FITNESS`, a fitness the gate refuses: sudden large motions, lost track) the
network registers the scan against the reference scan, and the best-fitting of its pose, no motion and the
prediction, each tracked on the map, is kept unless it is a jump from the prediction. Where the gate still refuses (the sensor jumped: a block of sweeps
missing, a kidnap), the global recovery (``odometry_global_recovery``) registers the scan against the reference
scan without any prior (``PairRegistration.register_pair``: the network, its acceptance rule, the FPFH + RANSAC
fallback on the full scans) and keeps an accepted pose only when the local map agrees too (tracked on it, its
fitness, little movement, and no pose elsewhere along the sensor's axes fitting nearly as well): two independent checks, so that a wrong relocalisation is refused (predicted and
flagged) rather than chained. An accepted scan joins the map; a pose of the global recovery is chained as a
jump (no velocity measured from it); after ``relocalize_after``
refused scans in a row the map restarts at the predicted pose. docs/ODOMETRY.md has the calibration and the
jump-recovery evaluation.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np

from regtr_core.errors import RegistrationInputError
from regtr_core.inference.classical_fallback import CLASSICAL_FALLBACKS
from regtr_core.inference.frame_odometry import FrameOdometry
from regtr_core.inference.odometry import ScanOdometry, relative_motion
from regtr_core.inference.pair_registration import PairRegistration
from regtr_core.inference.records import ACCEPTED, INVALID, REJECTED, Cloud, RegistrationRecord, registrar_timings
from regtr_core.inference.refine import shifted_poses
from regtr_core.inference.tracking import FitnessGate, LocalMapTracker, ScanPoints, TrackResult

#: the first motion (no velocity yet, tracked from identity) needs the network unless its fitness is at least this
#: (98.8 % of wrong alignments refused on the calibration pairs, docs/ODOMETRY.md)
FIRST_MOTION_FITNESS = 0.8
NETWORK_SOURCE, GLOBAL_SOURCE = "network+local_map", "global+local_map"
#: a pose departing from the motion prediction by more than the tracker's correspondence distance (3 voxels) or
#: by more than this many degrees is a jump: the network's rescue does not accept one (on Riverside02 it accepted a
#: pose 51 m off after a 30 m jump: a straight street repeats), only the global recovery's two checks may, and it
#: is chained without measuring a velocity from it (the rescue takes fast real turns up to ~20 deg off the
#: prediction on the handheld HKU_1 keyframes: motions)
JUMP_VOXELS, JUMP_DEGREES = 3.0, 45.0
#: the global recovery's pose must pass the fitness gate on the map and tracking it there must move it by less
#: than this many voxels and degrees (the pair pose and the map agree: correct poses move ~0.1 m, the wrong ones
#: the pair rule let through 0.5-1.5 m on KITTI-360; docs/ODOMETRY.md, "Jump recovery")
RECOVERY_AGREEMENT_VOXELS, RECOVERY_AGREEMENT_DEGREES = 0.5, 2.0
#: ... and no other pose may fit the map nearly as well: tracked from seeds this many voxels away along the
#: sensor's x and y axes, every pose it converges to more than a jump away (:meth:`LocalMapOdometry._departs`)
#: must score below DISTINCT_RATIO x the recovery's fitness. A straight street repeats: on Riverside02 poses 9-24
#: m along it reached a map fitness of 0.77-0.84, some above the gate, where the right ones had 0.84-0.96 (at
#: most 0.90 x the right one's wherever the jump was recoverable; benchmarks/map_ambiguity.py, docs/ODOMETRY.md)
DISTINCT_OFFSETS_VOXELS, DISTINCT_RATIO = (5.0, 10.0, 17.0, 25.0), 0.95
#: a recovery pose below the gate but at least RECOVERY_GATE_RATIO x its relative part (never below the configured
#: min_tracking_fitness) may still pass, when every other pose scores below RECOVERY_DISTINCT_RATIO x its fitness:
#: a scan far from the last mapped one sees less of the map (KITTI-360, 19.5 m on: 0.82 at the right pose where the
#: gate wants 0.84, every other pose at most 0.85 x that), while a wrong pose along a repeating street that gets
#: this far has the right one close to it in fitness (docs/ODOMETRY.md, "Jump recovery")
RECOVERY_GATE_RATIO, RECOVERY_DISTINCT_RATIO = 0.9, 0.9


class LocalMapOdometry(FrameOdometry):
    """Tracker, fitness gate, network rescue and relocalisation of the local-map odometry (module docstring)."""

    def __init__(self, pairs: PairRegistration, chain: ScanOdometry) -> None:
        super().__init__(pairs, chain)
        cfg = pairs.config
        self.tracker = LocalMapTracker(cfg.tracking_voxel_size or None)
        self.gate = FitnessGate(cfg.min_tracking_fitness, cfg.tracking_fitness_ratio)
        self._rejected_in_row = 0
        self._jump_turn: Optional[np.ndarray] = None  # (3, 3) how the last jump turned the sensor, until a step

    def reset(self) -> None:
        """Forget the odometry and the local map."""
        super().reset()
        self.tracker.reset()
        self.gate.reset()
        self._rejected_in_row = 0
        self._jump_turn = None

    def _step(self, scan: Cloud) -> RegistrationRecord:
        """Track ``scan`` on the local map from the motion prediction; the network where that fails."""
        t0 = time.perf_counter()
        try:
            full = self.pairs.finite_points(scan)
        except RegistrationInputError as exc:
            record = RegistrationRecord(INVALID, f"invalid input: {exc}", scan.stamp_ns, scan.frame_id)
            record.timings_ms = {"total": (time.perf_counter() - t0) * 1e3}
            return record
        ref = self.chain.reference
        if ref is None:
            try:  # the network's subsampled copy is made only if the network runs, as for every step
                self.tracker.integrate(self.tracker.downsample(full), np.eye(4))
            except RegistrationInputError as exc:
                self.tracker.reset()
                return RegistrationRecord(INVALID, f"invalid input: {exc}", scan.stamp_ns, scan.frame_id)
            return self._start(scan, None, full.shape[0])
        ref_scan = ref.payload[0]
        cfg = self.pairs.config
        record = RegistrationRecord(INVALID, "", scan.stamp_ns, scan.frame_id, ref_scan.stamp_ns, ref_scan.frame_id,
                                    num_source_points=int(full.shape[0]))
        timings = {"prepare": (time.perf_counter() - t0) * 1e3}
        predicted = self.chain.predict(scan.stamp_ns)
        recovered, unrecovered = False, ""  # the global recovery's verdict, why it found no pose
        try:
            t1 = time.perf_counter()
            points = self.tracker.downsample(full)
            track = self.tracker.align(points, ref.pose @ (np.eye(4) if predicted is None else predicted))
            if self._jump_turn is not None and predicted is not None:
                track = self._track_after_jump(points, track, predicted)
            timings["track"] = (time.perf_counter() - t1) * 1e3
            record.pose_source = "local_map"
            self.gate.floor, self.gate.ratio = cfg.min_tracking_fitness, cfg.tracking_fitness_ratio
            first_motion_unsure = predicted is None and track.fitness < FIRST_MOTION_FITNESS
            if first_motion_unsure or not self.gate.accepts(track.fitness):
                track = self._network_rescue(scan, points, track, predicted, record, timings)
            if cfg.odometry_global_recovery and not self.gate.accepts(track.fitness):
                track, recovered, unrecovered = self._global_recovery(scan, points, track, record, timings)
        except RegistrationInputError as exc:
            record.reason = f"invalid input: {exc}"
            record.finish({**timings, "total": (time.perf_counter() - t0) * 1e3}, scan)
            return record
        relative = np.linalg.inv(ref.pose) @ track.pose
        rot_ref = np.kron(np.eye(2), ref.pose[:3, :3].T)  # odom-frame covariance -> reference frame
        finite = np.all(np.isfinite(track.covariance))  # not without inliers (a fitness of 0, refused below)
        record.pose = relative
        record.covariance = rot_ref @ track.covariance @ rot_ref.T if finite else np.full((6, 6), np.inf)
        record.confidence = track.fitness
        if recovered or self.gate.accepts(track.fitness):
            record.status = ACCEPTED
            self.gate.record(track.fitness)
            self._rejected_in_row = 0
            # the network's copy of the scan is subsampled only if the network ever needs it
            record.odometry = self.chain.update(scan.stamp_ns, relative, (scan, None), record.covariance,
                                                jump=recovered)
            self._jump_turn = self._turn(predicted, relative) if recovered else None
            t2 = time.perf_counter()
            self.tracker.integrate(points, track.pose)
            timings["integrate"] = (time.perf_counter() - t2) * 1e3
        elif cfg.relocalize_after and self._rejected_in_row >= cfg.relocalize_after:
            record.status, record.reason = REJECTED, (
                f"track lost for {self._rejected_in_row} scans (fitness {track.fitness:.3f}): local map restarted at "
                f"the predicted pose{unrecovered}")
            predicted_state = self.chain.reject(scan.stamp_ns)
            record.odometry = self.chain.restart_at(scan.stamp_ns, predicted_state.pose, (scan, None),
                                                    predicted_state.covariance)
            self.tracker.restart(points, predicted_state.pose)
            self.gate.reset()
            self._rejected_in_row = 0
            self._jump_turn = None
        else:
            self._rejected_in_row += 1
            record.status, record.reason = REJECTED, (
                f"local-map fitness {track.fitness:.3f} < threshold {self.gate.threshold:.3f} (min_tracking_fitness "
                f"{cfg.min_tracking_fitness:.2f}, tracking_fitness_ratio {cfg.tracking_fitness_ratio:.2f} x recent)"
                f"{unrecovered}")
            record.odometry = self.chain.reject(scan.stamp_ns)
        record.finish({**timings, "total": (time.perf_counter() - t0) * 1e3, **registrar_timings(record.result)}, scan)
        return record

    def _network_rescue(self, scan: Cloud, points: ScanPoints, track: TrackResult, predicted: Optional[np.ndarray],
                        record: RegistrationRecord, timings: dict) -> TrackResult:
        """The network's pose of ``scan`` against the reference scan, the reference pose itself (no motion) and
        the motion prediction, each tracked on the local map with wide correspondences first; returns whichever
        of them and ``track`` fits the map best, leaving out those that land more than a jump
        (:meth:`_departs`) from the prediction (and notes the network's result and the winner in ``record``)."""
        ref = self.chain.reference
        ref_scan, ref_xyz = ref.payload
        t0 = time.perf_counter()
        if ref_xyz is None:
            ref_xyz = self.pairs.prepare(ref_scan)
        net, _, _ = self.pairs.register(scan, ref_scan, target_xyz=ref_xyz, initial_guess=self._prior(predicted))
        timings["network"] = (time.perf_counter() - t0) * 1e3
        if net.pose is None:
            return track
        record.result, record.detail = net.result, net.detail
        record.inlier_keypoints = net.inlier_keypoints
        seeds = [(NETWORK_SOURCE, ref.pose @ net.pose), ("local_map", ref.pose)]
        if predicted is not None:
            seeds.append(("local_map", ref.pose @ predicted))
        for source, seed in seeds:
            rescued = self.tracker.align(points, seed, wide=True)
            if predicted is not None and self._departs(ref.pose @ predicted, rescued.pose):
                continue  # a jump: only the global recovery's two checks may accept one
            if rescued.fitness > track.fitness:
                record.pose_source, track = source, rescued
        return track

    def _global_recovery(self, scan: Cloud, points: ScanPoints, track: TrackResult, record: RegistrationRecord,
                         timings: dict) -> tuple[TrackResult, bool, str]:
        """Register ``scan`` against the reference scan with no prior, both in their sensor frames (so the
        acceptance rule's free-space test holds): the pair pipeline's network, acceptance rule, reverse
        confirmation and classical fallback on the full scans (:meth:`PairRegistration.register_pair`). An
        accepted pose is tracked on the local map from ``T_odom_ref @ pose`` with wide correspondences.

        When the map refuses an accepted network pose, the fallback's pose is tried too
        (:meth:`PairRegistration.fallback_pair`: the rule has accepted wrong network poses on real sweeps).
        Returns (result, recovered, why not): (the tracked result, True, "") when the map accepts it too
        (:meth:`_map_check`; ``record`` then has the pair's result and ``pose_source`` :data:`GLOBAL_SOURCE`), else
        (``track``, False, "; ..." for the reason)."""
        ref = self.chain.reference
        t0 = time.perf_counter()
        pair = self.pairs.register_pair(scan, ref.payload[0], full_resolution_fallback=True)
        if pair.accepted and pair.pose_source not in CLASSICAL_FALLBACKS:
            recovered, why = self._map_check(points, ref.pose @ pair.pose, pair.pose_source)
            if not why:
                timings["global"] = (time.perf_counter() - t0) * 1e3
                return self._recovered(record, pair, recovered)
            pair = self.pairs.fallback_pair(scan, ref.payload[0], pair, why)  # the network's pose refused by the map
        timings["global"] = (time.perf_counter() - t0) * 1e3
        if not pair.accepted:
            return track, False, f"; global registration refused: {pair.reason}"
        recovered, why = self._map_check(points, ref.pose @ pair.pose, pair.pose_source)
        return (track, False, why) if why else self._recovered(record, pair, recovered)

    def _map_check(self, points: ScanPoints, seed: np.ndarray, source: str) -> tuple[TrackResult, str]:
        """``points`` tracked on the map from ``seed`` (4, 4) ``T_odom_scan`` (the pair pose from ``source``) with
        wide correspondences, and "" when the map agrees (the gate accepts the fitness, tracking moved it less
        than RECOVERY_AGREEMENT_VOXELS / _DEGREES, no other pose fits nearly as well: :meth:`_ambiguity` at
        DISTINCT_RATIO; a fitness below the gate but within RECOVERY_GATE_RATIO of it, and not below its floor,
        passes at the stricter RECOVERY_DISTINCT_RATIO), else why not ("; ..." for the reason)."""
        tracked = self.tracker.align(points, seed, wide=True)
        moved, degrees = relative_motion(np.linalg.inv(seed) @ tracked.pose)
        above, relaxed = self.gate.accepts(tracked.fitness), self.gate.relaxed_threshold(RECOVERY_GATE_RATIO)
        if ((above or tracked.fitness >= relaxed) and moved <= RECOVERY_AGREEMENT_VOXELS * float(self.tracker.voxel)
                and degrees <= RECOVERY_AGREEMENT_DEGREES):
            return tracked, self._ambiguity(points, tracked, source, DISTINCT_RATIO if above else
                                            RECOVERY_DISTINCT_RATIO)
        return tracked, (f"; the global registration's pose ({source}) does not fit the local map: fitness "
                         f"{tracked.fitness:.3f} (needs {self.gate.threshold:.3f}, or {relaxed:.3f} when unambiguous), "
                         f"tracking moved it {moved:.2f} / {degrees:.1f} deg")

    def _ambiguity(self, points: ScanPoints, tracked: TrackResult, source: str, ratio: float) -> str:
        """"" when ``points`` fit the map at ``tracked.pose`` clearly better than at any other pose reached from
        seeds DISTINCT_OFFSETS_VOXELS along the sensor's x and y axes (every other one below ``ratio`` x its
        fitness), else why not."""
        best, where = 0.0, 0.0
        distances = [offset * float(self.tracker.voxel) for offset in DISTINCT_OFFSETS_VOXELS]
        for seed in shifted_poses(tracked.pose, tracked.pose[:3, :2].T, distances):  # along the sensor's x and y
            other = self.tracker.align(points, seed, wide=True)
            if other.fitness > best and self._departs(tracked.pose, other.pose):
                best, where = other.fitness, relative_motion(np.linalg.inv(tracked.pose) @ other.pose)[0]
        if best < ratio * tracked.fitness:
            return ""
        return (f"; the global registration's pose ({source}) is ambiguous on the local map: a pose {where:.1f} away "
                f"fits it nearly as well ({best:.3f} against {tracked.fitness:.3f}, needs < {ratio:.2f} x)")

    @staticmethod
    def _recovered(record: RegistrationRecord, pair: RegistrationRecord,
                   tracked: TrackResult) -> tuple[TrackResult, bool, str]:
        """Note the recovering ``pair`` in ``record`` (its result, ``pose_source`` GLOBAL_SOURCE)."""
        record.result, record.detail, record.inlier_keypoints = pair.result, pair.detail, pair.inlier_keypoints
        record.pose_source = GLOBAL_SOURCE
        return tracked, True, ""

    def _track_after_jump(self, points: ScanPoints, track: TrackResult, predicted: np.ndarray) -> TrackResult:
        """The first steps after a jump: besides ``track`` (from the velocity kept in the sensor's frame), the scan
        is tracked from the velocity kept in the odom frame (turned back by the jump's turn: the sensor turned,
        not its path) and from no motion, with wide correspondences; returns the best-fitting. Which of them
        holds is unknown after a jump (a kidnap turns the path with the sensor, a turned mount does not), and a
        wrong guess metres off can hold a minimum the gate accepts."""
        ref_pose, turn = self.chain.reference.pose, np.eye(4)
        turn[:3, :3] = self._jump_turn
        for seed in (ref_pose @ turn.T @ predicted @ turn, ref_pose):
            other = self.tracker.align(points, seed, wide=True)
            if other.fitness > track.fitness:
                track = other
        return track

    @staticmethod
    def _turn(predicted: Optional[np.ndarray], relative: np.ndarray) -> np.ndarray:
        """(3, 3) rotation of the accepted ``relative`` (4, 4) against the ``predicted`` one (identity without a
        prediction): how a jump turned the sensor beyond the motion model."""
        expected = np.eye(4) if predicted is None else predicted
        return expected[:3, :3].T @ relative[:3, :3]

    def _departs(self, predicted: np.ndarray, pose: np.ndarray) -> bool:
        """Whether ``pose`` (4, 4) ``T_odom_scan`` is a jump from ``predicted`` (4, 4): more than JUMP_VOXELS
        tracking voxels or JUMP_DEGREES away."""
        translation, degrees = relative_motion(np.linalg.inv(predicted) @ pose)
        return translation > JUMP_VOXELS * float(self.tracker.voxel) or degrees > JUMP_DEGREES
