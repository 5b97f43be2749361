"""REGTR itself behind the baseline interface (for benchmark-dataset comparisons)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from regtr_core.evaluation.baselines.base import Timer, check_cloud


@dataclass
class RegtrMethod:
    """``regtr_core.Registrar``: ``checkpoint`` None = the bundled weights of ``profile`` ("auto": picked
    per pair, :mod:`regtr_core.inference.profiles`; ``config`` = preset name / yaml for official-layout
    checkpoints), or a ready ``registrar``; ``voxel_size`` and ``sensor_frames`` passed
    to ``Registrar.register`` (None = its automatic choice; False for clouds not in their sensor's frame, such as
    ModelNet's object-centred shapes). ``init`` is ignored (global method).
    ``last_result`` keeps the last ``RegistrationResult`` (keypoints, correspondences, overlap)."""

    checkpoint: Optional[str] = None
    config: Optional[str] = None
    profile: str = "auto"
    device: str = "cpu"
    voxel_size: Optional[float] = None
    sensor_frames: bool = True
    registrar: Any = None
    name: str = "regtr"
    last_result: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.registrar is None:
            from regtr_core import Registrar

            self.registrar = (Registrar.default(profile=self.profile, device=self.device) if self.checkpoint is None
                              else Registrar.from_checkpoint(self.checkpoint, config=self.config, device=self.device))

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Pose (4, 4) source -> target and wall time (ms) of ``Registrar.register``."""
        src = check_cloud(src_xyz, "source").astype(np.float32)
        tgt = check_cloud(tgt_xyz, "target").astype(np.float32)
        with Timer() as timer:
            self.last_result = self.registrar.register(src, tgt, voxel_size=self.voxel_size,
                                                       sensor_frames=self.sensor_frames)
        return np.asarray(self.last_result.pose, dtype=np.float64), timer.ms
