"""Matplotlib PNG figures of evaluation results (Agg backend, no display needed)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def trajectory_top_view(path: Path, estimates: Mapping[str, np.ndarray], ground_truth: Optional[np.ndarray] = None,
                        title: str = "trajectory (top view)") -> Path:
    """x-y plot of (K, 4, 4) trajectories: ground truth (black) and one line per estimate."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    if ground_truth is not None and len(ground_truth):
        ax.plot(ground_truth[:, 0, 3], ground_truth[:, 1, 3], "k-", lw=2, label="ground truth")
    for name, traj in estimates.items():
        if len(traj):
            ax.plot(traj[:, 0, 3], traj[:, 1, 3], "-", lw=1.2, label=name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def error_cdfs(path: Path, panels: Sequence[tuple[str, Mapping[str, np.ndarray]]], title: str = "") -> Path:
    """One panel per (x label, {series name: values}) with empirical CDFs (non-finite values = failures,
    so a curve ends below 1)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4), squeeze=False)
    for ax, (xlabel, series) in zip(axes[0], panels):
        for name, values in series.items():
            values = np.asarray(values, dtype=np.float64)
            finite = np.sort(values[np.isfinite(values)])
            if values.size:
                ax.step(finite, np.arange(1, finite.size + 1) / values.size, where="post", label=name)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("fraction ≤ x")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def correspondence_errors(path: Path, errors: np.ndarray, title: str = "predicted correspondences inside the "
                          "GT overlap (cf. paper Fig. 7)") -> Path:
    """Histogram + CDF of correspondence errors (m) of keypoints inside the ground-truth overlap."""
    plt = _pyplot()
    errors = np.asarray(errors, dtype=np.float64)
    fig, (ax_h, ax_c) = plt.subplots(1, 2, figsize=(10, 4))
    if errors.size:
        ax_h.hist(errors, bins=min(50, max(5, errors.size // 5)), color="tab:blue")
        s = np.sort(errors)
        ax_c.plot(s, np.arange(1, s.size + 1) / s.size)
    else:
        for ax in (ax_h, ax_c):
            ax.text(0.5, 0.5, "no keypoints inside the overlap", ha="center", transform=ax.transAxes)
    ax_h.set_xlabel("error [m]")
    ax_h.set_ylabel("keypoints")
    ax_c.set_xlabel("error [m]")
    ax_c.set_ylabel("fraction ≤ x")
    ax_c.grid(alpha=0.3)
    fig.suptitle(f"{title} — {errors.size} keypoints")
    return _save(fig, path)


def latency_per_frame(path: Path, series: Mapping[str, np.ndarray], ylabel: str = "latency [ms]") -> Path:
    """Latency (or processing time) per pair / frame, one line per series."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, values in series.items():
        ax.plot(np.arange(len(values)), values, ".-", label=name)
    ax.set_xlabel("pair / frame")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def method_bars(path: Path, methods: Sequence[str], panels: Sequence[tuple[str, Sequence[float]]]) -> Path:
    """Bar charts, one panel per (metric label, value per method); nan bars are left empty."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.6), squeeze=False)
    x = np.arange(len(methods))
    for ax, (label, values) in zip(axes[0], panels):
        vals = np.asarray(values, dtype=np.float64)
        ax.bar(x, np.nan_to_num(vals), color=[f"C{i}" for i in range(len(methods))])
        ax.set_xticks(x, methods, rotation=30, ha="right", fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)
