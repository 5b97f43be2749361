"""Registration-pair datasets behind one registry.

Every dataset is a ``torch.utils.data.Dataset`` whose items are *pair samples* (see
:mod:`regtr_core.training.datasets.transforms`): ``src_xyz`` (N, 3) float32, ``tgt_xyz`` (M, 3) float32,
``pose`` (4, 4) float64 src->tgt, ``src_overlap`` (N,) bool, ``tgt_overlap`` (M,) bool, ``name``.
Batch them with :class:`regtr_core.training.datasets.collate.PairCollate`.

Adding a format::

    from regtr_core.training.datasets import register_dataset

    @register_dataset("my_format")
    class MyPairs(torch.utils.data.Dataset): ...

    ds = build_dataset("my_format", root="...", split="train")

Built-in names are imported lazily (the module of a name is loaded on first use), so importing this
package stays cheap and a format whose optional dependency is missing only fails when used.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any, Callable, TypeVar

__all__ = ["DATASETS", "register_dataset", "build_dataset", "available_datasets"]

T = TypeVar("T")

DATASETS: dict[str, Callable[..., Any]] = {}

# name -> module that registers it when imported
_BUILTIN_MODULES = {
    "modelnet": "regtr_core.training.datasets.modelnet",
    "modelnet_h5": "regtr_core.training.datasets.modelnet",
    "modelnet_txt": "regtr_core.training.datasets.modelnet",
    "modelnet_npz": "regtr_core.training.datasets.modelnet",
    "3dmatch": "regtr_core.training.datasets.threedmatch",
    "3dmatch_real": "regtr_core.training.datasets.threedmatch_real",
    "3dmatch_views": "regtr_core.training.datasets.scene_views",
    "cached_pairs": "regtr_core.training.datasets.cache",
    "lidar_keyframes": "regtr_core.training.datasets.lidar_keyframes",
    "synthetic": "regtr_core.training.datasets.synthetic",
    "synthetic_mix": "regtr_core.training.synthetic_mix",
}


def register_dataset(name: str) -> Callable[[T], T]:
    """Class/function decorator adding a dataset factory to :data:`DATASETS` under ``name``.

    Raises ``ValueError`` if ``name`` is already taken by a different object.
    """

    def decorator(factory: T) -> T:
        existing = DATASETS.get(name)
        if existing is not None and existing is not factory:
            raise ValueError(f"dataset name {name!r} is already registered by {existing!r}")
        DATASETS[name] = factory  # type: ignore[assignment]
        return factory

    return decorator


def _ensure_loaded(name: str) -> None:
    """Import the built-in module providing ``name`` if it is not registered yet."""
    if name not in DATASETS and name in _BUILTIN_MODULES:
        module = _BUILTIN_MODULES[name]
        try:
            import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            raise ValueError(f"dataset {name!r} needs module {module}, which is not installed") from exc


def available_datasets() -> list[str]:
    """Sorted names that :func:`build_dataset` accepts (built-in + registered)."""
    return sorted(set(DATASETS) | set(_BUILTIN_MODULES))


def build_dataset(name: str, **kwargs: Any) -> Any:
    """Instantiate the dataset registered as ``name`` with ``kwargs``.

    Raises ``ValueError`` for an unknown name (listing the available ones).
    """
    _ensure_loaded(name)
    if name not in DATASETS:
        raise ValueError(f"unknown dataset {name!r}; available: {available_datasets()}")
    return DATASETS[name](**kwargs)
