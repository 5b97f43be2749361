"""Product checkpoints from trainer checkpoints: the weights of one step with a run's ``export.metadata``.

The trainer writes its best validation step to ``export.path`` by itself; :func:`export_step` does the same
for any ``ckpt/model-<step>.pth`` (model selection on another criterion, e.g. the full registration
pipeline on the validation pairs, docs/TRAINING.md).
"""
from __future__ import annotations

from pathlib import Path
from typing import Union

from regtr_core.inference.checkpoint import load_checkpoint, save_checkpoint
from regtr_core.training.settings import RunConfig

__all__ = ["export_step"]


def export_step(run: RunConfig, checkpoint: Union[str, Path], out: Union[str, Path]) -> Path:
    """Write ``checkpoint``'s model (layout checked against ``run.model``) to ``out`` with the run's
    ``export.metadata`` plus ``training: {step, source}``; returns ``out``."""
    loaded = load_checkpoint(checkpoint, run.model)
    metadata = dict((run.export or {}).get("metadata") or {})
    metadata["training"] = {"step": loaded.step, "source": str(checkpoint), "run_config": run.raw}
    return save_checkpoint(out, loaded.model, run.model, metadata=metadata, step=loaded.step)
