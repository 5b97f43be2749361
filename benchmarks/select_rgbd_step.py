"""Model selection for the rgbd profile: score exported training steps with the node's whole pipeline on the
validation scene (never the test scenes).

    python benchmarks/select_rgbd_step.py runs/rgbd/sel/step2000.pth runs/rgbd/sel/step4000.pth ... \
        [--cache runs/accept] [--threads 2] [--seed N] [--pair-mode] [--plot PNG]

Each checkpoint (our format, ``regtr-train RUN --export CKPT OUT``) registers every scored pair of the 3DMatch
and 3DLoMatch lists of the held-back train scene (``--scenes val``; a pair in both lists once, under 3DMatch)
through ``regtr_core.inference.pipeline.Pipeline.register_pair`` with the node's defaults and nothing rejected, exactly
as ``calibrate_pair_acceptance.py`` does but without the reverse registration; per-pair rows are cached as
``<cache>/<checkpoint stem>/network_val.csv`` (``network_val_seed<N>.csv`` with ``--seed N``, the pipeline's random
subsampling seed; default 0), never under the calibration's file names, which hold the reverse evidence too.
Prints one row per checkpoint: pairs registered under the 3DMatch criterion, per list and in all.

``--pair-mode`` scores the node's whole pair mode instead (``PairRegistration.register_pair`` with the defaults:
the acceptance rule, the reverse confirmation and every retry of refused pairs): poses published and, of those,
wrong, per list. A checkpoint without calibrated thresholds (metadata ``acceptance``) is judged with the bundled
rgbd model's. Not cached. ``--plot PNG``
also draws them against the training step, one line per run: a checkpoint named ``<run>-<step>.pth`` is step
``<step>`` of run ``<run>``, one without a step (the bundled model) is drawn as a level line.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from tqdm import tqdm

REPO = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO.parent))
sys.path.insert(0, str(REPO))

from calibrate_pair_acceptance import BENCHMARKS, cached, evidence_rows, rgbd_pairs, stored_acceptance  # noqa: E402
from regtr_core.inference.acceptance import RULE_OFF  # noqa: E402
from regtr_core.inference.pair_registration import PairRegistration  # noqa: E402
from regtr_core.inference.profiles import PROFILES, RGBD  # noqa: E402
from regtr_core.inference.records import ACCEPTED, Cloud  # noqa: E402
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--shared", default=str(REPO.parents[1] / "shared"))
    parser.add_argument("--cache", default=str(REPO.parent / "runs" / "accept"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="the pipeline's random subsampling seed")
    parser.add_argument("--pair-mode", action="store_true", help="score the node's whole pair mode (module docstring)")
    parser.add_argument("--plot", type=Path, help="also draw the counts against the training step (PNG)")
    args = parser.parse_args(argv)
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(args.threads)
    root = Path(args.shared) / "data" / "3dmatch_real"
    if args.pair_mode:
        return pair_mode(args.checkpoints, root, args.seed)
    registered: dict[str, int] = {}
    print("| checkpoint | " + " | ".join(f"{b} registered" for b in BENCHMARKS) + " | all |")
    print("|---|" + "---|" * (len(BENCHMARKS) + 1))
    for ckpt in args.checkpoints:
        def make(path: str = ckpt) -> list[dict]:
            config = PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, seed=args.seed, **RULE_OFF)
            return evidence_rows(Pipeline(Registrar.from_checkpoint(path), config), rgbd_pairs(root, ["val"]), "val")

        name = "network_val.csv" if args.seed == 0 else f"network_val_seed{args.seed}.csv"
        rows = cached(Path(args.cache) / Path(ckpt).stem / name, make)
        counts = [f"{sum(r['correct'] for r in rows if r['benchmark'] == b)} / "
                  f"{sum(r['benchmark'] == b for r in rows)}" for b in BENCHMARKS]
        print(f"| {ckpt} | " + " | ".join(counts) + f" | {sum(r['correct'] for r in rows)} / {len(rows)} |")
        registered[Path(ckpt).stem] = sum(r["correct"] for r in rows)
    if args.plot:
        plot_by_step(registered, len(rows), args.plot)
    return 0


def pair_mode(checkpoints: Sequence[str], root: Path, seed: int) -> int:
    """Print, per checkpoint, the poses the node's whole pair mode publishes on the validation scene (module
    docstring)."""
    from regtr_core import Registrar

    bundled = stored_acceptance(PROFILES[RGBD])
    print("| checkpoint | " + " | ".join(f"{b} published (wrong)" for b in BENCHMARKS) + " | correct published |")
    print("|---|" + "---|" * (len(BENCHMARKS) + 1))
    for ckpt in checkpoints:
        registrar = Registrar.from_checkpoint(ckpt, profile=RGBD)
        registrar.metadata.setdefault("acceptance", bundled)
        pairs = PairRegistration(registrar, PipelineConfig(seed=seed))
        published = {b: [0, 0] for b in BENCHMARKS}
        for row, src, tgt, correct in tqdm(list(rgbd_pairs(root, ["val"])), desc=Path(ckpt).stem):
            pairs.reset()
            record = pairs.register_pair(Cloud(src, 0, "source"), Cloud(tgt, 0, "target"))
            if record.status == ACCEPTED:
                published[row["benchmark"]][0] += 1
                published[row["benchmark"]][1] += not correct(record.pose)
        cells = [f"{n} ({wrong})" for n, wrong in published.values()]
        print(f"| {ckpt} | " + " | ".join(cells) + f" | {sum(n - wrong for n, wrong in published.values())} |",
              flush=True)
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
