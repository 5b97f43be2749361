"""REGTR point-cloud registration in pure PyTorch + numpy (no ROS).

Heavy modules (torch) load lazily, so numpy-only helpers such as ``regtr_core.pointcloud_io``
can be imported without torch.
"""
from importlib import import_module
from typing import Any

from regtr_core.errors import CheckpointMismatchError, PointCloudFileError, RegistrationInputError

__all__ = [
    "Registrar",
    "RegistrationResult",
    "RegistrationInputError",
    "CheckpointMismatchError",
    "PointCloudFileError",
    "reuse_freed_memory",
]

_LAZY = {"Registrar": "regtr_core.inference.registrar", "RegistrationResult": "regtr_core.inference.registrar",
         "reuse_freed_memory": "regtr_core.allocator"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'regtr_core' has no attribute {name!r}")
