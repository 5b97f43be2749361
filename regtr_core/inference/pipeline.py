"""The processing behind the ``registrar`` node, ``regtr-replay --offline`` and ``regtr-eval``: one
:class:`Pipeline` per registrar and :class:`~regtr_core.inference.pipeline_config.PipelineConfig`.

* :meth:`Pipeline.register_pair` (``pair`` mode): :class:`regtr_core.inference.pair_registration.PairRegistration`.
* :meth:`Pipeline.odometry_step` (``odometry`` mode): ``odometry_method: local_map`` (default,
  :class:`regtr_core.inference.local_map_odometry.LocalMapOdometry`) or ``scan_to_scan``
  (:class:`regtr_core.inference.scan_to_scan.ScanToScanOdometry`), chained by :class:`regtr_core.inference.odometry.ScanOdometry`.

Inputs are :class:`~regtr_core.inference.records.Cloud`, outputs :class:`~regtr_core.inference.records.RegistrationRecord`; every call
returns a record, never raises for bad data. Not thread-safe: use one worker thread.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from regtr_core.inference.frame_odometry import FrameOdometry
from regtr_core.inference.local_map_odometry import LocalMapOdometry
from regtr_core.inference.odometry import ScanOdometry
from regtr_core.inference.pair_registration import PairRegistration
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import Cloud, RegistrationRecord
from regtr_core.inference.scan_to_scan import ScanToScanOdometry

MODES = ("pair", "odometry")


class Pipeline:
    """Pair registration and odometry on one registrar (module docstring).

    registrar: anything with ``register(src (N,3), tgt (M,3), voxel_size=None, refine=None)`` returning a
    ``regtr_core.RegistrationResult``; the odometry prior is used only when it also takes ``initial_guess`` (as
    ``regtr_core.Registrar`` does). ``config`` may be replaced between calls; the odometry's static options
    (keyframes, fallback, method, tracking voxel) are read once here.
    """

    def __init__(self, registrar: Any, config: PipelineConfig = PipelineConfig()) -> None:
        self.pairs = PairRegistration(registrar, config)
        chain = ScanOdometry(config.keyframe_min_translation, config.keyframe_min_rotation_deg,
                             config.odometry_fallback)
        method = LocalMapOdometry if config.odometry_method == "local_map" else ScanToScanOdometry
        self.frames: FrameOdometry = method(self.pairs, chain)

    @property
    def registrar(self) -> Any:
        return self.pairs.registrar

    @property
    def config(self) -> PipelineConfig:
        return self.pairs.config

    @config.setter
    def config(self, config: PipelineConfig) -> None:
        self.pairs.config = config

    @property
    def tracker(self) -> Any:
        """The local map's tracker (``local_map`` odometry only)."""
        return self.frames.tracker

    def reset(self) -> None:
        """Forget the odometry state (reference scan, pose, velocity, local map) and reseed subsampling."""
        self.frames.reset()
        self.pairs.reset()

    def prepare(self, cloud: Cloud) -> np.ndarray:
        """:meth:`PairRegistration.prepare`: finite rows of ``cloud.xyz`` (N, 3) float32, subsampled."""
        return self.pairs.prepare(cloud)

    def register_pair(self, source: Cloud, target: Cloud) -> RegistrationRecord:
        """Pair mode: :meth:`PairRegistration.register_pair` (pose source -> target)."""
        return self.pairs.register_pair(source, target)

    def odometry_step(self, scan: Cloud) -> RegistrationRecord:
        """Odometry mode: :meth:`FrameOdometry.register_frame` of the configured method."""
        return self.frames.register_frame(scan)
