"""Training-run configuration (one yaml file per run) and its validation.

Layout::

    model:          # RegTRConfig keys; optional `preset: 3dmatch|modelnet` to start from
      preset: 3dmatch
      first_feats_dim: 64
    data:
      train: {name: <registered dataset>, ...kwargs}
      val:   {name: ..., ...}               # optional
    train:          # TrainSettings fields (defaults = spec §11, 3DMatch)
      out_dir: runs/my_run
      max_steps: 1000
    export:         # optional: product checkpoint written from the best validation step
      path: regtr_core/weights/default.pth
      metadata: {input_scaling: {mode: auto, coarse_voxel: 0.2, target_coarse_points: 256}}

Relative paths are resolved against the current working directory.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping, Optional


from regtr_core.inference.config import PRESETS, RegTRConfig, read_yaml_mapping

__all__ = ["TrainSettings", "RunConfig", "parse_run_config", "load_run_config"]


@dataclass
class TrainSettings:
    """Optimisation / bookkeeping settings of a run."""

    out_dir: str = "runs/train"
    seed: int = 0
    batch_size: int = 2
    val_batch_size: int = 1
    lr: float = 1e-4
    weight_decay: float = 1e-4
    clip_grad_norm: float = 0.1
    lr_step: int = 205860
    lr_gamma: float = 0.5
    max_steps: int = 1000
    ckpt_every: int = 500
    val_every: int = 500
    log_every: int = 10
    num_workers: int = 0
    val_max_batches: Optional[int] = None
    device: str = "cpu"
    threads: Optional[int] = None
    stop_at_utc: Optional[str] = None  # ISO time; the run checkpoints and stops when reached
    init_weights: Optional[str] = None  # checkpoint whose model weights start the run (fine-tuning)
    progress: bool = True

    def __post_init__(self) -> None:
        for key in ("batch_size", "val_batch_size", "max_steps", "ckpt_every", "val_every", "log_every", "lr_step"):
            if int(getattr(self, key)) < 1:
                raise ValueError(f"train.{key} must be >= 1, got {getattr(self, key)}")
        if self.lr <= 0 or self.clip_grad_norm <= 0 or not 0 < self.lr_gamma <= 1:
            raise ValueError("train.lr and train.clip_grad_norm must be > 0 and train.lr_gamma in (0, 1]")
        if self.stop_at_utc is not None:
            self.stop_time()

    def stop_time(self) -> Optional[datetime]:
        """``stop_at_utc`` as an aware datetime (None when unset)."""
        if self.stop_at_utc is None:
            return None
        try:
            stamp = datetime.fromisoformat(str(self.stop_at_utc).replace("Z", "+00:00"))
        except ValueError as exc:
            raise ValueError(f"train.stop_at_utc {self.stop_at_utc!r} is not an ISO time") from exc
        return stamp if stamp.tzinfo else stamp.replace(tzinfo=timezone.utc)


@dataclass
class RunConfig:
    """A parsed run file: model config, dataset specs, settings, optional export section."""

    model: RegTRConfig
    train_data: dict[str, Any]
    val_data: Optional[dict[str, Any]]
    train: TrainSettings
    export: Optional[dict[str, Any]] = None
    raw: dict[str, Any] = field(default_factory=dict)


def _model_config(section: Mapping[str, Any]) -> RegTRConfig:
    """``model:`` section -> RegTRConfig (``preset`` key = starting point)."""
    values = dict(section)
    base = values.pop("preset", None)
    if base is not None and base not in PRESETS:
        raise ValueError(f"model.preset {base!r} unknown; available: {sorted(PRESETS)}")
    merged = dict(PRESETS[base]) if base is not None else {}
    if "num_layers" in values and "architecture" not in values and base is not None:
        merged.pop("architecture", None)
    merged.update(values)
    return RegTRConfig.from_dict(merged)


def _dataset_spec(section: Any, where: str) -> dict[str, Any]:
    """A ``{name: ..., **kwargs}`` mapping, checked."""
    if not isinstance(section, Mapping) or "name" not in section:
        raise ValueError(f"{where} must be a mapping with a 'name' key (a registered dataset)")
    return dict(section)


def parse_run_config(tree: Mapping[str, Any]) -> RunConfig:
    """Validate a run-config mapping (see module docstring)."""
    unknown = set(tree) - {"model", "data", "train", "export"}
    if unknown:
        raise ValueError(f"unknown top-level keys {sorted(unknown)} (allowed: model, data, train, export)")
    if "model" not in tree or "data" not in tree:
        raise ValueError("a run config needs 'model' and 'data' sections")
    data = tree["data"]
    if not isinstance(data, Mapping) or "train" not in data:
        raise ValueError("data section needs a 'train' dataset")
    names = {f.name for f in dataclasses.fields(TrainSettings)}
    train_kw = dict(tree.get("train") or {})
    bad = set(train_kw) - names
    if bad:
        raise ValueError(f"unknown train keys {sorted(bad)}; allowed: {sorted(names)}")
    export = tree.get("export")
    if export is not None and (not isinstance(export, Mapping) or "path" not in export):
        raise ValueError("export section needs a 'path'")
    return RunConfig(
        model=_model_config(tree["model"]),
        train_data=_dataset_spec(data["train"], "data.train"),
        val_data=_dataset_spec(data["val"], "data.val") if data.get("val") is not None else None,
        train=TrainSettings(**train_kw),
        export=dict(export) if export is not None else None,
        raw=dict(tree),
    )


def load_run_config(path: str | Path) -> RunConfig:
    """Read and validate a run yaml file."""
    return parse_run_config(read_yaml_mapping(path, "run config"))
