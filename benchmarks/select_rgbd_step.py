"""Model selection for the rgbd profile: score exported training steps with the node's whole pipeline on the
validation scene (never the test scenes).

    python benchmarks/select_rgbd_step.py runs/rgbd/sel/step2000.pth runs/rgbd/sel/step4000.pth ... \
        [--cache runs/accept] [--threads 2]

Each checkpoint (our format, ``regtr-train RUN --export CKPT OUT``) registers every scored pair of the 3DMatch
and 3DLoMatch lists of the held-back train scene (``--scenes val``; a pair in both lists once, under 3DMatch)
through ``regtr_core.inference.pipeline.Pipeline.register_pair`` with the node's defaults and nothing rejected, exactly
as ``calibrate_pair_acceptance.py`` does; per-pair rows are cached as ``<cache>/<checkpoint stem>/rgbd_val.csv``.
Prints one row per checkpoint: pairs registered under the 3DMatch criterion, per list and in all. ``--plot PNG``
also draws them against the training step, one line per run: a checkpoint named ``<run>-<step>.pth`` is step
``<step>`` of run ``<run>``, one without a step (the bundled model) is drawn as a level line.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

REPO = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO.parent))
sys.path.insert(0, str(REPO))

from calibrate_pair_acceptance import BENCHMARKS, cached, evidence_rows, rgbd_pairs  # noqa: E402
from regtr_core.inference.acceptance import RULE_OFF  # noqa: E402
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--shared", default=str(REPO.parents[1] / "shared"))
    parser.add_argument("--cache", default=str(REPO.parent / "runs" / "accept"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--plot", type=Path, help="also draw the counts against the training step (PNG)")
    args = parser.parse_args(argv)
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(args.threads)
    root = Path(args.shared) / "data" / "3dmatch_real"
    registered: dict[str, int] = {}
    print("| checkpoint | " + " | ".join(f"{b} registered" for b in BENCHMARKS) + " | all |")
    print("|---|" + "---|" * (len(BENCHMARKS) + 1))
    for ckpt in args.checkpoints:
        def make(path: str = ckpt) -> list[dict]:
            config = PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, **RULE_OFF)
            return evidence_rows(Pipeline(Registrar.from_checkpoint(path), config), rgbd_pairs(root, ["val"]), "val")

        rows = cached(Path(args.cache) / Path(ckpt).stem / "rgbd_val.csv", make)
        counts = [f"{sum(r['correct'] for r in rows if r['benchmark'] == b)} / "
                  f"{sum(r['benchmark'] == b for r in rows)}" for b in BENCHMARKS]
        print(f"| {ckpt} | " + " | ".join(counts) + f" | {sum(r['correct'] for r in rows)} / {len(rows)} |")
        registered[Path(ckpt).stem] = sum(r["correct"] for r in rows)
    if args.plot:
        plot_by_step(registered, len(rows), args.plot)
    return 0


def plot_by_step(registered: dict[str, int], n_pairs: int, path: Path) -> None:
    """Validation pairs registered against the training step, one line per run (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs: dict[str, list[tuple[int, int]]] = {}
    levels = {}
    for stem, count in registered.items():
        run, _, step = stem.rpartition("-")
        if run and step.isdigit():
            runs.setdefault(run, []).append((int(step), count))
        else:
            levels[stem] = count
    fig, ax = plt.subplots(figsize=(7, 4))
    for run, points in sorted(runs.items()):
        ax.plot(*zip(*sorted(points)), marker="o", label=run)
    for stem, count in levels.items():
        ax.axhline(count, color="k", linestyle="--", linewidth=1, label=stem)
    ax.set_xlabel("training step")
    ax.set_ylabel(f"validation pairs registered (of {n_pairs})")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
