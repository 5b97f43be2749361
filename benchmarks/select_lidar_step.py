"""Model selection for the lidar profile: score checkpoints with the node's pair mode on the validation sequence
of ``configs/train_lidar.yaml`` (never the held-out Ouster sequence).

    python benchmarks/select_lidar_step.py regtr_core/weights/default.pth runs/lidar/sel/step4000.pth ... \
        [--sequence HKU_2_bag] [--limit 200] [--out runs/lidar_sel] [--threads 2]

Each checkpoint runs ``regtr-benchmark lidar`` (method ``regtr``: pair mode with the node's defaults) on the same
seeded draw of pairs 10-30 m apart, source under a uniform random yaw, with labels checked by ICP; its files go
to ``<out>/<checkpoint stem>/``. A checkpoint without acceptance thresholds is judged by the thresholds of the
bundled lidar model (``--acceptance-from``), so that the network is what differs. Prints one row per checkpoint.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Optional, Sequence

REPO = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO.parent))
sys.path.insert(0, str(REPO))

from calibrate_pair_acceptance import stored_acceptance, write_acceptance  # noqa: E402
from regtr_core.training.datasets.lidar_keyframes import VAL_SEQUENCES, resolve_sequences  # noqa: E402


def with_acceptance(ckpt: Path, source: Path) -> None:
    """Give ``ckpt`` the acceptance thresholds of ``source`` when it has none (its weights unchanged)."""
    if not stored_acceptance(ckpt):
        rule = stored_acceptance(source)
        if not rule:
            raise ValueError(f"--acceptance-from {source} stores no acceptance thresholds")
        write_acceptance(ckpt, rule)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--shared", default=str(REPO.parents[1] / "shared"))
    parser.add_argument("--sequence", default=VAL_SEQUENCES[0])
    parser.add_argument("--limit", type=int, default=200)
    parser.add_argument("--acceptance-from", default=str(REPO.parent / "regtr_core" / "weights" / "default.pth"))
    parser.add_argument("--out", default=str(REPO.parent / "runs" / "lidar_sel"))
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    data = Path(args.shared) / "data" / "lidar_keyframes"
    resolve_sequences(data, "val", [args.sequence], [args.sequence])  # refuses the held-out sequence
    rows = []
    for ckpt in map(Path, args.checkpoints):
        with_acceptance(ckpt, Path(args.acceptance_from))
        out = Path(args.out) / ckpt.stem
        subprocess.run([sys.executable, "-m", "regtr_core.cli.benchmark", "lidar", "--data", str(data), "--sequence",
                        args.sequence, "--min-distance", "10", "--max-distance", "30", "--random-yaw", "--limit",
                        str(args.limit), "--method", "regtr", "--checkpoint", str(ckpt), "--threads", str(args.threads),
                        "--out", str(out), "--no-progress"], cwd=REPO.parent, check=True)
        s = json.loads((out / "summary.json").read_text())
        acc = s.get("acceptance", {})
        rows.append(f"| {ckpt} | {s['successes']} / {s['pairs_evaluated']} | {100 * s['recall']:.1f} | "
                    f"{s['rre_deg_median']:.2f} | {100 * s['rte_m_median']:.1f} | {acc.get('accepted', '-')} | "
                    f"{100 * acc.get('precision', float('nan')):.1f} |")
    print(f"| checkpoint ({args.sequence}, 10-30 m, random yaw) | registered | RR % | RRE ° | RTE cm | accepted | "
          f"precision % |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
