"""The search's near-tie choice on the data it was chosen on: pair mode with and without it, pair by pair.

    .venv/bin/python benchmarks/eval_near_ties.py [--draw 1600000:40] [--draw 1700000:50] [--limit 100]
                                                  [--sequence NAME ...] [--figure docs/figures/near_ties_dev.png]

Development sets only (never the held-out Ouster drive Riverside02, docs/ACCEPTANCE.md "Outdoor pairs: the search"):
* synthetic spinning-LiDAR streets: ``make_pair(seed, "outdoor", (0.2, 0.8))`` of the validation seeds from each
  ``--draw START:COUNT``, the first COUNT whose sensors are 10-30 m apart, the source under the uniform random yaw of
  ``pair_yaw_deg(0, seed, 0)``;
* the Livox ``lidar_keyframes`` sequences (``--sequence``; default HKU_MB, HKU_1, HKU_2): the verified pairs of
  ``build_pairs(..., 10, 30, --limit, random_yaw=True, seed=0)``, as ``regtr-benchmark lidar`` draws them.
Each pair goes through the node's pair mode (``RegtrMethod``, bundled weights, defaults) twice, with the near-tie
choice and without it (``refine.MAX_NEAR_TIES = 0``: the level-0 winner is returned); each mode has its own
``PairRegistration``, so both draw the same random subsample sequence (full synthetic sweeps are cut to 20 000
points). A pose is right at RRE < 5 deg and RTE < 2 m. Prints one row per set and writes a bar figure.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from regtr_core.evaluation.metrics import (relative_rotation_error, relative_translation_error,  # noqa: E402
                                           transform_points, yaw_pose)
from regtr_ros.shared_data import SHARED  # noqa: E402

LIVOX = ("HKU_MB_2020-09-20-13-34-51_bag", "HKU_1_bag", "HKU_2_bag")
Pair = tuple[np.ndarray, np.ndarray, np.ndarray]  # source, target, label (source -> target)


def synthetic_pairs(start: int, count: int) -> Iterator[Pair]:
    """The first ``count`` synthetic street pairs 10-30 m apart from seed ``start`` on (module docstring)."""
    from regtr_core.evaluation.lidar_pairs import pair_yaw_deg, yawed_label
    from regtr_core.training.synthetic.pairs import SyntheticGenerationError, make_pair

    seed, found = start, 0
    while found < count:
        seed += 1
        try:
            pair = make_pair(seed - 1, "outdoor", (0.2, 0.8))
        except SyntheticGenerationError:
            continue
        if not 10.0 <= np.linalg.norm(pair["src_sensor_pose"][:3, 3] - pair["tgt_sensor_pose"][:3, 3]) <= 30.0:
            continue
        found += 1
        yaw = pair_yaw_deg(0, seed - 1, 0)
        yield (transform_points(yaw_pose(yaw), pair["src_xyz"]).astype(np.float32), pair["tgt_xyz"],
               yawed_label(pair["pose"], yaw))


def livox_pairs(name: str, limit: int) -> list[Pair]:
    """The verified pairs 10-30 m apart of ``name``, the source under its random yaw (module docstring)."""
    from regtr_core.evaluation.lidar_pairs import build_pairs
    from regtr_core.evaluation.lidar_sequences import load_lidar_sequence

    sequence = load_lidar_sequence(SHARED / "data" / "lidar_keyframes", name)
    return [(*pair.clouds(sequence), pair.pose_gt)
            for pair in build_pairs(sequence, 10.0, 30.0, limit, True, 0, show_progress=False).verified]


def score(pairs: Iterator[Pair], total: int, label: str, registrar) -> dict[str, int]:
    """Right poses and accepted poses of pair mode without / with the near-tie choice on ``pairs``."""
    import regtr_core.inference.refine as refine
    from regtr_core.evaluation.baselines.regtr import RegtrMethod

    shipped = refine.MAX_NEAR_TIES
    methods = {"without": RegtrMethod(registrar=registrar), "with": RegtrMethod(registrar=registrar)}
    counts = {f"{what} {mode}": 0 for what in ("right", "accepted", "accepted wrong") for mode in methods}
    counts["pairs"] = 0
    for src, tgt, label_pose in tqdm(pairs, total=total, desc=label, unit="pair"):
        counts["pairs"] += 1
        for mode, method in methods.items():
            refine.MAX_NEAR_TIES = 0 if mode == "without" else shipped
            try:
                pose, _ = method.register(src, tgt)
            finally:
                refine.MAX_NEAR_TIES = shipped
            right = bool(relative_rotation_error(label_pose, pose) < 5.0
                         and relative_translation_error(label_pose, pose) < 2.0)
            accepted = method.outcome()["status"] == "accepted"
            counts[f"right {mode}"] += right
            counts[f"accepted {mode}"] += accepted
            counts[f"accepted wrong {mode}"] += accepted and not right
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--draw", action="append", help="synthetic START:COUNT (default 1600000:40, 1700000:50)")
    parser.add_argument("--sequence", action="append", help=f"Livox sequence (default {', '.join(LIVOX)})")
    parser.add_argument("--limit", type=int, default=100, help="Livox pairs drawn per sequence")
    parser.add_argument("--figure", type=Path, default=REPO / "docs" / "figures" / "near_ties_dev.png")
    args = parser.parse_args()
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(2)
    registrar = Registrar.default(profile="lidar")
    rows = []
    for draw in args.draw or ["1600000:40", "1700000:50"]:
        start, count = (int(part) for part in draw.split(":"))
        rows.append((f"synthetic streets, seeds {start}+", score(synthetic_pairs(start, count), count,
                                                                 f"synthetic {start}", registrar)))
    for name in args.sequence or LIVOX:
        pairs = livox_pairs(name, args.limit)
        rows.append((name, score(iter(pairs), len(pairs), name, registrar)))
    print("| set | pairs | right without | right with | accepted without / with | accepted wrong without / with |\n"
          "|---|---:|---:|---:|---:|---:|")
    for name, c in rows:
        print(f"| {name} | {c['pairs']} | {c['right without']} | {c['right with']} | {c['accepted without']} / "
              f"{c['accepted with']} | {c['accepted wrong without']} / {c['accepted wrong with']} |")
    plot(rows, args.figure)
    return 0


def plot(rows: list[tuple[str, dict[str, int]]], path: Path) -> None:
    """Bar chart of the share of right poses per set, without and with the near-tie choice."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for offset, mode in ((-0.2, "without"), (0.2, "with")):
        ax.bar(x + offset, [100.0 * c[f"right {mode}"] / max(c["pairs"], 1) for _, c in rows], 0.4,
               label=f"{mode} the near-tie choice")
    ax.set_xticks(x, [name.replace("synthetic streets, seeds ", "synthetic\n").split("_2020")[0] for name, _ in rows],
                  fontsize=8)
    ax.set_ylabel("right poses %")
    ax.set_title("Pair mode on the development sets (10-30 m apart, any yaw)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")


if __name__ == "__main__":
    raise SystemExit(main())
