"""Scan-to-scan odometry (``odometry_method: scan_to_scan``): the network registers every scan against the
reference scan (the previous scan or keyframe), with the constant-velocity prediction as its prior
(docs/ODOMETRY.md)."""
from __future__ import annotations

from regtr_core.errors import RegistrationInputError
from regtr_core.inference.frame_odometry import FrameOdometry
from regtr_core.inference.records import ACCEPTED, INVALID, REJECTED, Cloud, RegistrationRecord


class ScanToScanOdometry(FrameOdometry):
    """:meth:`register_frame`: the network on each scan against the reference scan; an accepted pose is chained, a
    refused one replaced by the odometry's fallback (:class:`regtr_core.inference.odometry.ScanOdometry`)."""

    def _step(self, scan: Cloud) -> RegistrationRecord:
        ref = self.chain.reference
        if ref is None:
            try:
                xyz = self.pairs.prepare(scan)
            except RegistrationInputError as exc:
                return RegistrationRecord(INVALID, f"invalid input: {exc}", scan.stamp_ns, scan.frame_id)
            return self._start(scan, xyz, xyz.shape[0])
        ref_scan, ref_xyz = ref.payload
        guess = self._prior(self.chain.predict(scan.stamp_ns))
        record, xyz, _ = self.pairs.register(scan, ref_scan, target_xyz=ref_xyz, initial_guess=guess)
        if record.status == ACCEPTED:
            record.odometry = self.chain.update(scan.stamp_ns, record.pose, (scan, xyz), record.covariance)
        elif record.status == REJECTED:
            record.odometry = self.chain.reject(scan.stamp_ns)
        return record
