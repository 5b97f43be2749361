"""Training curves: metrics CSV (train + validation rows) -> PNG."""
from __future__ import annotations

import csv
from pathlib import Path

__all__ = ["read_metrics", "plot_curves"]


def read_metrics(path: str | Path) -> list[dict[str, str]]:
    """Rows of a trainer ``metrics.csv`` as dicts of strings (empty string = no value)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _series(rows: list[dict[str, str]], phase: str, key: str) -> tuple[list[int], list[float]]:
    """(steps, values) of column ``key`` over the rows of ``phase`` that have a value."""
    pts = [(int(r["step"]), float(r[key])) for r in rows if r["phase"] == phase and r.get(key, "") != ""]
    return [p[0] for p in pts], [p[1] for p in pts]


def plot_curves(csv_path: str | Path, png_path: str | Path, title: str = "") -> Path:
    """Plot losses (train, log scale), validation recall and validation RRE/RTE; returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(csv_path)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for key in ("total", "overlap", "correspondence", "feature"):
        steps, vals = _series(rows, "train", key)
        if steps:
            axes[0].plot(steps, vals, label=key)
    steps, vals = _series(rows, "val", "total")
    if steps:
        axes[0].plot(steps, vals, "k--o", label="val total")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("step")
    axes[0].set_title("loss")
    axes[0].legend()
    steps, vals = _series(rows, "val", "val_recall")
    axes[1].plot(steps, vals, "o-")
    axes[1].set_ylim(0, 1)
    axes[1].set_xlabel("step")
    axes[1].set_title("validation recall (RRE<10°, RTE<0.1)")
    for key, style in (("val_rre_median", "o-"), ("val_rte_median", "s-")):
        steps, vals = _series(rows, "val", key)
        axes[2].plot(steps, vals, style, label=key)
    axes[2].set_yscale("log")
    axes[2].set_xlabel("step")
    axes[2].set_title("validation median errors (deg / training units)")
    axes[2].legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
    return png_path
