"""``regtr-train CONFIG.yaml [--resume CKPT]``: train a REGTR model from a run file.

Data-parallel: ``torchrun --nproc_per_node N -m regtr_core.cli.train CONFIG.yaml`` (gloo on CPU,
nccl with ``train.device: cuda``). See docs/TRAINING.md for the run-file layout.
"""
from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from regtr_core.training.distributed import init_distributed, shutdown_distributed
from regtr_core.training.settings import load_run_config


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the process exit status."""
    parser = argparse.ArgumentParser(prog="regtr-train", description=__doc__.splitlines()[0])
    parser.add_argument("config", help="run yaml (model / data / train / export sections)")
    parser.add_argument("--resume", help="trainer checkpoint ckpt/model-<step>.pth to continue from")
    parser.add_argument("--out-dir", help="override train.out_dir")
    parser.add_argument("--max-steps", type=int, help="override train.max_steps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--export", nargs=2, metavar=("CKPT", "OUT"),
                        help="do not train: write CKPT's weights with the run's export metadata to OUT")
    args = parser.parse_args(argv)
    try:
        run = load_run_config(args.config)
        if args.export:
            from regtr_core.training.export import export_step

            print(f"wrote {export_step(run, *args.export)}")
            return 0
        if args.out_dir:
            run.train.out_dir = args.out_dir
        if args.max_steps:
            run.train.max_steps = args.max_steps
        if args.no_progress:
            run.train.progress = False
        from regtr_core.training.trainer import Trainer

        dist_info = init_distributed(run.train.device)
        try:
            last = Trainer(run, dist_info).fit(resume=args.resume)
        finally:
            shutdown_distributed()
    except (ValueError, FileNotFoundError) as exc:
        print(f"regtr-train: error: {exc}", file=sys.stderr)
        return 2
    if dist_info.is_main:
        print(f"last checkpoint: {last}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
