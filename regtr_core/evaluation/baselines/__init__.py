"""Baseline registration methods behind one registry (interface in :mod:`regtr_core.evaluation.baselines.base`).

>>> from regtr_core.evaluation.baselines import make_pair_method, make_odometry_method
>>> icp = make_pair_method("icp", voxel_size=0.05)
>>> pose, ms = icp.register(src_xyz, tgt_xyz)
>>> kiss = make_odometry_method("kiss_icp")        # pair methods are chained scan-to-scan

Methods are imported lazily, so a missing optional package (small_gicp, kiss-icp) only fails for
the method that needs it, with a message naming the pip package.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any, Iterable

from regtr_core.evaluation.baselines.base import OdometryMethod, PairMethod, PairwiseOdometry

__all__ = ["PAIR_METHODS", "ODOMETRY_METHODS", "METHODS", "make_pair_method", "make_odometry_method", "method_list",
           "PairMethod", "OdometryMethod", "PairwiseOdometry", "UnknownMethodError"]

# name -> (module, class, pip package)
PAIR_METHODS = {
    "regtr": ("regtr_core.evaluation.baselines.regtr", "RegtrMethod", "regtr_ros"),
    "regtr_network": ("regtr_core.evaluation.baselines.regtr", "regtr_network", "regtr_ros"),
    "regtr_exhaustive": ("regtr_core.evaluation.baselines.regtr", "regtr_exhaustive", "regtr_ros"),
    "fpfh_ransac": ("regtr_core.evaluation.baselines.fpfh_ransac", "FpfhRansac", "open3d"),
    "fpfh_ransac_fast": ("regtr_core.evaluation.baselines.fpfh_ransac", "fast_fpfh_ransac", "open3d"),
    "icp": ("regtr_core.evaluation.baselines.icp", "PointToPlaneIcp", "open3d"),
    "gicp": ("regtr_core.evaluation.baselines.gicp", "SmallGicp", "small-gicp"),
}
ODOMETRY_METHODS = {
    "kiss_icp": ("regtr_core.evaluation.baselines.kiss_icp", "KissIcpOdometry", "kiss-icp"),
}
METHODS = tuple(PAIR_METHODS) + tuple(ODOMETRY_METHODS)


class UnknownMethodError(ValueError):
    """A method name is not registered, not usable in the requested mode, or its package is missing."""


def method_list(text: str, available: Iterable[str]) -> list[str]:
    """The method names of a comma-separated ``text`` (a CLI's ``--methods``), in order, repeats kept;
    UnknownMethodError when one is not in ``available`` or there is none."""
    known = list(available)
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in known]
    if unknown or not names:
        raise UnknownMethodError(f"unknown method(s) {unknown or [text]}; available: {', '.join(known)}")
    return names


def _load(table: dict, name: str, params: dict) -> Any:
    module, cls, package = table[name]
    try:
        factory = getattr(import_module(module), cls)
    except ImportError as exc:
        raise UnknownMethodError(f"method {name!r} needs the pip package {package!r} ({exc})") from exc
    return factory(**params)


def make_pair_method(name: str, **params: Any) -> PairMethod:
    """Instantiate pair method ``name`` with its keyword parameters."""
    if name not in PAIR_METHODS:
        hint = " (odometry only)" if name in ODOMETRY_METHODS else ""
        raise UnknownMethodError(f"unknown pair method {name!r}{hint}; available: {sorted(PAIR_METHODS)}")
    return _load(PAIR_METHODS, name, params)


def make_odometry_method(name: str, **params: Any) -> OdometryMethod:
    """Instantiate odometry method ``name``; pair methods are wrapped in :class:`PairwiseOdometry`."""
    if name in ODOMETRY_METHODS:
        return _load(ODOMETRY_METHODS, name, params)
    if name in PAIR_METHODS:
        return PairwiseOdometry(make_pair_method(name, **params))
    raise UnknownMethodError(f"unknown method {name!r}; available: {sorted(METHODS)}")
