"""What both odometry methods share: the stamp order check and the first scan (:class:`FrameOdometry`)."""
from __future__ import annotations

import numpy as np

from regtr_core.inference.odometry import ScanOdometry
from regtr_core.inference.pair_registration import PairRegistration
from regtr_core.inference.records import INITIAL, INVALID, Cloud, RegistrationRecord


class FrameOdometry:
    """Chains one scan after the other (:meth:`register_frame`) with ``pairs`` (the network, its input handling and
    acceptance rule) and ``chain`` (poses, velocity, keyframes, fallback: :class:`regtr_core.inference.odometry.ScanOdometry`).
    Subclasses implement :meth:`_step` for a scan after the first."""

    def __init__(self, pairs: PairRegistration, chain: ScanOdometry) -> None:
        self.pairs = pairs
        self.chain = chain

    def reset(self) -> None:
        """Forget the odometry (reference scan, pose, velocity)."""
        self.chain.reset()

    def register_frame(self, scan: Cloud) -> RegistrationRecord:
        """Register ``scan`` (N, 3 in its sensor frame, stamped) and chain it, or hold / predict.

        The first scan (or the first after :meth:`reset`) gives status "initial" with the identity pose. A scan whose
        stamp is not after the previous one is invalid. ``record.odometry`` is set for every non-invalid record;
        invalid scans leave the odometry state untouched.
        """
        last = self.chain.last
        if last is not None and scan.stamp_ns <= last.stamp_ns:
            ref_scan = self.chain.reference.payload[0]
            return RegistrationRecord(INVALID, f"stamp {scan.stamp_ns} not after the previous scan "
                                      f"{last.stamp_ns}", scan.stamp_ns, scan.frame_id,
                                      ref_scan.stamp_ns, ref_scan.frame_id)
        return self._step(scan)

    def _step(self, scan: Cloud) -> RegistrationRecord:
        raise NotImplementedError

    def _start(self, scan: Cloud, xyz: np.ndarray | None, count: int) -> RegistrationRecord:
        """Start the odometry at ``scan`` (``xyz``: the network's prepared points of it, None = not made yet;
        ``count``: its points) with the identity pose."""
        state = self.chain.initialize(scan.stamp_ns, (scan, xyz))
        return RegistrationRecord(INITIAL, "", scan.stamp_ns, scan.frame_id, scan.stamp_ns, scan.frame_id,
                                  pose=np.eye(4), num_source_points=count, odometry=state)

    def _prior(self, predicted: np.ndarray | None) -> np.ndarray | None:
        """The constant-velocity prediction handed to the registrar (``odometry_prior``), or None."""
        use = self.pairs.takes_guess and self.pairs.config.odometry_prior == "constant_velocity"
        return predicted if use else None
