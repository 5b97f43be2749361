"""Checkpoint loading and saving (official layout and our own format, docs/DESIGN.md).

* Official: ``{'state_dict', 'step', 'optimizer', 'scheduler'}`` (or a bare state dict), keys
  without prefix; it carries no configuration, so ``config`` (preset name, yaml path, dict or
  :class:`RegTRConfig`) is required.
* Ours: ``{'format': 'regtr_ros.checkpoint/1', 'config': dict, 'state_dict', 'metadata', 'step',
  ['optimizer', 'scheduler']}``; loads with no other argument.

Files are always read with ``torch.load(..., weights_only=True)``; a file that needs arbitrary
unpickling is refused.  Every problem except a missing file raises ``CheckpointMismatchError``
(a ``ValueError``) whose message lists missing / unexpected keys, shape differences and the
preset whose layout fits.
"""
from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import torch
from torch import nn

from regtr_core.inference.config import PRESETS, RegTRConfig, preset, resolve_config
from regtr_core.errors import CheckpointMismatchError
from regtr_core.inference.model import RegTR

FORMAT = "regtr_ros.checkpoint/1"
ConfigLike = Union[None, str, Path, Mapping[str, Any], RegTRConfig]
_MAX_LISTED = 40


@dataclass
class LoadedCheckpoint:
    """A model in eval mode (on the requested device) with what the checkpoint said about it."""

    model: RegTR
    config: RegTRConfig
    metadata: dict[str, Any] = field(default_factory=dict)
    step: int = 0
    format: str = "official"


def expected_shapes(config: RegTRConfig) -> dict[str, tuple[int, ...]]:
    """State-dict key -> shape of a :class:`RegTR` built from ``config`` (no memory allocated)."""
    with torch.device("meta"):
        model = RegTR(config)
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def _layout_diff(state_dict: Mapping[str, torch.Tensor],
                 expected: Mapping[str, tuple[int, ...]]) -> tuple[list[str], list[str], list[str]]:
    """(missing keys, unexpected keys, 'key: got X, expected Y' shape differences)."""
    missing = [k for k in expected if k not in state_dict]
    unexpected = [k for k in state_dict if k not in expected]
    shapes = [f"{k}: checkpoint {tuple(state_dict[k].shape)}, model {expected[k]}"
              for k in expected if k in state_dict and tuple(state_dict[k].shape) != expected[k]]
    return missing, unexpected, shapes


def matching_presets(state_dict: Mapping[str, torch.Tensor]) -> list[str]:
    """Names of the presets whose state-dict layout equals the checkpoint's exactly."""
    return [name for name in PRESETS if not any(_layout_diff(state_dict, expected_shapes(preset(name))))]


def _listing(title: str, items: list[str]) -> str:
    more = f" ... (+{len(items) - _MAX_LISTED} more)" if len(items) > _MAX_LISTED else ""
    return f"\n  {title} ({len(items)}): " + ", ".join(items[:_MAX_LISTED]) + more


def check_layout(state_dict: Mapping[str, torch.Tensor], config: RegTRConfig, source: str) -> None:
    """Raise ``CheckpointMismatchError`` unless ``state_dict`` fits a model built from ``config``."""
    missing, unexpected, shapes = _layout_diff(state_dict, expected_shapes(config))
    if not (missing or unexpected or shapes):
        return
    msg = f"checkpoint {source} does not fit the requested architecture:"
    for title, items in (("missing keys", missing), ("unexpected keys", unexpected), ("shape differences", shapes)):
        if items:
            msg += _listing(title, items)
    fits = matching_presets(state_dict)
    msg += (f"\n  the checkpoint's layout matches preset {fits[0]!r}: pass config={fits[0]!r}" if fits
            else f"\n  it matches none of the presets {sorted(PRESETS)}; pass the yaml config it was trained with")
    raise CheckpointMismatchError(msg)


def _read(path: Path) -> Any:
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointMismatchError(
            f"checkpoint {path} cannot be loaded with weights_only=True (it holds arbitrary pickled "
            f"objects, which are refused for safety; re-save it with tensors and plain python types only): "
            f"{str(exc).splitlines()[0]}") from None
    except (RuntimeError, EOFError, ValueError) as exc:
        raise CheckpointMismatchError(f"checkpoint {path} is not a readable torch file: {exc}") from None


def load_checkpoint(path: Union[str, Path], config: ConfigLike = None,
                    device: Union[str, torch.device] = "cpu") -> LoadedCheckpoint:
    """Load a checkpoint of either format into an eval-mode :class:`RegTR` (strict key check).

    ``config`` overrides the stored configuration of our format and is required for the official
    one.  Raises ``FileNotFoundError`` for a missing file, ``CheckpointMismatchError`` otherwise.
    """
    path = Path(path)
    ckpt = _read(path)
    if not isinstance(ckpt, Mapping):
        raise CheckpointMismatchError(f"checkpoint {path} holds a {type(ckpt).__name__}, not a dict")
    ours = ckpt.get("format") == FORMAT
    if ours or "state_dict" in ckpt:
        state_dict = ckpt["state_dict"]
    elif ckpt and all(isinstance(v, torch.Tensor) for v in ckpt.values()):
        state_dict = ckpt  # bare state dict
    else:
        raise CheckpointMismatchError(f"checkpoint {path} has no 'state_dict' (keys: {sorted(map(str, ckpt))[:10]})")
    if config is None and ours:
        cfg = RegTRConfig.from_dict(ckpt["config"])
    elif config is None:
        fits = matching_presets(state_dict)
        hint = f"its layout matches preset {fits[0]!r}" if fits else f"it matches none of {sorted(PRESETS)}"
        raise CheckpointMismatchError(
            f"checkpoint {path} is in the official layout, which stores no configuration; pass config= "
            f"(a preset name or the run's yaml file); {hint}")
    else:
        cfg = resolve_config(config)
    check_layout(state_dict, cfg, str(path))
    with torch.device("meta"):
        model = RegTR(cfg)
    model.load_state_dict(state_dict, strict=True, assign=True)
    model = model.to(device).eval()
    return LoadedCheckpoint(model=model, config=cfg, metadata=dict(ckpt.get("metadata", {})) if ours else {},
                            step=int(ckpt.get("step", 0) or 0), format=FORMAT if ours else "official")


def _check_plain(value: Any, where: str) -> None:
    """Metadata must load under weights_only=True: tensors and plain python containers only."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, (str, int)):
                raise ValueError(f"metadata key {where}.{k!r} must be str or int")
            _check_plain(v, f"{where}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
    elif not isinstance(value, (str, int, float, bool, type(None), torch.Tensor)):
        raise ValueError(f"metadata {where} has type {type(value).__name__}; only plain types and tensors")


def save_checkpoint(path: Union[str, Path], model: nn.Module, config: RegTRConfig,
                    metadata: Optional[Mapping[str, Any]] = None, optimizer: Optional[torch.optim.Optimizer] = None,
                    scheduler: Optional[Any] = None, step: int = 0) -> Path:
    """Write our format (config + metadata inside) so that ``load_checkpoint(path)`` needs nothing else.

    ``metadata`` holds plain python values (e.g. ``{"input_scaling": {"mode": "auto", ...}}``).
    """
    metadata = dict(metadata or {})
    _check_plain(metadata, "metadata")
    payload: dict[str, Any] = {"format": FORMAT, "config": config.to_dict(),
                               "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                               "metadata": metadata, "step": int(step)}
    if optimizer is not None:
        payload["optimizer"] = optimizer.state_dict()
    if scheduler is not None:
        payload["scheduler"] = scheduler.state_dict()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, path)
    return path
