"""REGTR itself behind the baseline interface (for benchmark-dataset comparisons)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from regtr_core.errors import RegistrationInputError
from regtr_core.evaluation.baselines.base import Timer, check_cloud
from regtr_core.inference.feature_ransac import LITERATURE_RANSAC_ITERATIONS


@dataclass
class RegtrMethod:
    """REGTR as the node's pair mode runs it (``pair_mode``, the default: ``PairRegistration.register_pair`` with the
    default :class:`~regtr_core.inference.pipeline_config.PipelineConfig`: subsampling, acceptance rule, reverse
    confirmation, classical fallback; ``pipeline``: options that differ from the defaults, as for
    ``regtr_exhaustive``), or the network alone (``Registrar.register``; ``regtr_network``).
    ``checkpoint`` None = the bundled weights of ``profile`` ("auto": picked per pair,
    :mod:`regtr_core.inference.profiles`; ``config`` = preset name / yaml for official-layout checkpoints), or a
    ready ``registrar``; ``voxel_size`` and ``sensor_frames`` passed to ``Registrar.register`` (None = its automatic
    choice; False for clouds not in their sensor's frame, such as ModelNet's object-centred shapes). ``init`` is
    ignored (global method). ``last_result`` keeps the last ``RegistrationResult`` (keypoints, correspondences,
    overlap), ``last_record`` the last pair-mode ``RegistrationRecord``."""

    checkpoint: Optional[str] = None
    config: Optional[str] = None
    profile: str = "auto"
    device: str = "cpu"
    voxel_size: Optional[float] = None
    sensor_frames: bool = True
    registrar: Any = None
    pair_mode: bool = True
    pipeline: dict[str, Any] = field(default_factory=dict)
    name: str = "regtr"
    last_result: Any = field(default=None, init=False, repr=False)
    last_record: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.registrar is None:
            from regtr_core import Registrar

            self.registrar = (Registrar.default(profile=self.profile, device=self.device) if self.checkpoint is None
                              else Registrar.from_checkpoint(self.checkpoint, config=self.config, device=self.device))
        if self.pair_mode:
            from regtr_core.inference.pair_registration import PairRegistration
            from regtr_core.inference.pipeline_config import PipelineConfig

            rule_off = {} if self.sensor_frames else {"max_free_space_violation": 1.0}  # as docs/NODE.md says
            self._pairs = PairRegistration(self.registrar, PipelineConfig(
                voxel_size=self.voxel_size or 0.0, sensor_frames=self.sensor_frames, **rule_off, **self.pipeline))

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Pose (4, 4) source -> target and wall time (ms) of the pair registration (the network's alone for
        ``pair_mode`` False); a pair mode refusal still returns its pose (benchmarks score every pose)."""
        src = check_cloud(src_xyz, "source").astype(np.float32)
        tgt = check_cloud(tgt_xyz, "target").astype(np.float32)
        if not self.pair_mode:
            with Timer() as timer:
                self.last_result = self.registrar.register(src, tgt, voxel_size=self.voxel_size,
                                                           sensor_frames=self.sensor_frames)
            return np.asarray(self.last_result.pose, dtype=np.float64), timer.ms
        from regtr_core.inference.records import Cloud

        with Timer() as timer:
            self.last_record = self._pairs.register_pair(Cloud(src, 0, "source"), Cloud(tgt, 0, "target"))
        self.last_result = self.last_record.result
        if self.last_record.pose is None:
            raise RegistrationInputError(self.last_record.reason)
        return np.asarray(self.last_record.pose, dtype=np.float64), timer.ms

    def outcome(self) -> dict[str, Any]:
        """The last pair's verdict (pair mode; empty for the network alone): ``status`` ("accepted" / "rejected"),
        ``pose_source``, ``rival_margin`` (the searched pose's score margin, inf when not searched, nan without a
        result) and ``reason`` (why it was refused; empty when accepted)."""
        record = self.last_record if self.pair_mode else None
        if record is None:
            return {}
        margin = record.result.rival_margin if record.result is not None else float("nan")
        return {"status": record.status, "pose_source": record.pose_source, "rival_margin": float(margin),
                "reason": record.reason or ""}


def regtr_network(**params: Any) -> RegtrMethod:
    """``regtr_network``: the network and its ICP polish alone (``Registrar.register``), no acceptance, no
    fallback."""
    return RegtrMethod(**{"pair_mode": False, "name": "regtr_network", **params})


def regtr_exhaustive(**params: Any) -> RegtrMethod:
    """``regtr_exhaustive``: pair mode with its opt-in last step, FPFH + RANSAC at the baseline's budget for the
    RGB-D pairs every other step refuses (``fallback.exhaustive_iterations``: 4 000 000)."""
    return RegtrMethod(**{"pipeline": {"exhaustive_iterations": LITERATURE_RANSAC_ITERATIONS},
                          "name": "regtr_exhaustive", **params})
