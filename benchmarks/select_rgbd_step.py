"""Model selection for the rgbd profile: score exported training steps with the node's whole pipeline on the
validation scene (never the test scenes).

    python benchmarks/select_rgbd_step.py runs/rgbd/sel/step2000.pth runs/rgbd/sel/step4000.pth ... \
        [--cache runs/accept] [--threads 2]

Each checkpoint (our format, ``regtr-train RUN --export CKPT OUT``) registers every scored pair of the 3DMatch
and 3DLoMatch lists of the held-back train scene (``--scenes val``; a pair in both lists once, under 3DMatch)
through ``regtr_core.inference.pipeline.Pipeline.register_pair`` with the node's defaults and nothing rejected, exactly
as ``calibrate_pair_acceptance.py`` does; per-pair rows are cached as ``<cache>/<checkpoint stem>/rgbd_val.csv``.
Prints one row per checkpoint: pairs registered under the 3DMatch criterion, per list and in all.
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
    args = parser.parse_args(argv)
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(args.threads)
    root = Path(args.shared) / "data" / "3dmatch_real"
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
