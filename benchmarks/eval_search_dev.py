"""The pair-mode search on the data its choices were made on: the shipped search and each choice undone, pair by pair.

    .venv/bin/python benchmarks/eval_search_dev.py [--draw 1600000:40] [--draw 1700000:50] [--limit 100]
                                                   [--sequence NAME ...] [--variant NAME ...]
                                                   [--figure docs/figures/search_dev.png]

Development sets only (never the held-out Ouster drive Riverside02, docs/ACCEPTANCE.md "Outdoor pairs: the search"):
* synthetic spinning-LiDAR streets: ``make_pair(seed, "outdoor", (0.2, 0.8))`` of the validation seeds from each
  ``--draw START:COUNT``, the first COUNT whose sensors are 10-30 m apart, the source under the uniform random yaw of
  ``pair_yaw_deg(0, seed, 0)``;
* the Livox ``lidar_keyframes`` sequences (``--sequence``; default HKU_MB, HKU_1, HKU_2): the verified pairs of
  ``build_pairs(..., 10, 30, --limit, random_yaw=True, seed=0)``, as ``regtr-benchmark lidar`` draws them.
Each pair goes through the node's pair mode (``RegtrMethod``, bundled weights, defaults) once per variant
(:data:`VARIANTS`: the shipped search, and the search with one of its choices undone); each variant has its own
``PairRegistration``, so all draw the same random subsample sequence (full synthetic sweeps are cut to 20 000
points). A pose is right at RRE < 5 deg and RTE < 2 m. Prints one row per set (right, accepted and wrongly accepted
poses of each variant) and the median time per pair of each, and writes a bar figure.
"""
from __future__ import annotations

import argparse
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import regtr_core.inference.off_ground as off_ground  # noqa: E402
import regtr_core.inference.pair_registration as pair_registration  # noqa: E402
import regtr_core.inference.refine as refine  # noqa: E402
from regtr_core.evaluation.metrics import (relative_rotation_error, relative_translation_error,  # noqa: E402
                                           transform_points, yaw_pose)
from regtr_ros.shared_data import SHARED  # noqa: E402

LIVOX = ("HKU_MB_2020-09-20-13-34-51_bag", "HKU_1_bag", "HKU_2_bag")
Pair = tuple[np.ndarray, np.ndarray, np.ndarray]  # source, target, label (source -> target)
#: name -> the (module, attribute, value) settings that undo one choice of the search
VARIANTS: dict[str, tuple[tuple[Any, str, Any], ...]] = {
    "shipped": (),
    "no diagonal moves": ((pair_registration, "SEARCH_DIAGONAL_OFFSETS_VOXELS", ()),),
    "offsets to 25 voxels": ((pair_registration, "SEARCH_OFFSETS_VOXELS",
                              pair_registration.SEARCH_OFFSETS_VOXELS[:-1]),),
    "empty runs scored": ((refine, "run_score",
                           lambda fit, penalty, fit_of=None: (fit.fitness if fit_of is None else fit_of(fit.pose))
                           - (0.0 if penalty is None else penalty(fit.pose))),),
    "all points scored": ((off_ground, "MIN_POINTS", np.inf),),
    "no near-tie choice": ((refine, "MAX_NEAR_TIES", 0),),
}


@contextmanager
def variant(name: str) -> Iterator[None]:
    """The search as variant ``name`` has it, restored afterwards."""
    settings = VARIANTS[name]
    shipped = [getattr(module, attribute) for module, attribute, _ in settings]
    try:
        for module, attribute, value in settings:
            setattr(module, attribute, value)
        yield
    finally:
        for (module, attribute, _), value in zip(settings, shipped):
            setattr(module, attribute, value)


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


def score(pairs: Iterator[Pair], total: int, label: str, registrar: Any,
          names: list[str]) -> dict[str, dict[str, Any]]:
    """Per variant of ``names``: right, accepted and wrongly accepted poses on ``pairs`` and the times (ms)."""
    from regtr_core.evaluation.baselines.regtr import RegtrMethod

    methods = {name: RegtrMethod(registrar=registrar) for name in names}
    counts = {name: {"pairs": 0, "right": 0, "accepted": 0, "accepted wrong": 0, "ms": []} for name in names}
    for src, tgt, label_pose in tqdm(pairs, total=total, desc=label, unit="pair"):
        for name, method in methods.items():
            with variant(name):
                t0 = time.perf_counter()
                pose, _ = method.register(src, tgt)
                elapsed = (time.perf_counter() - t0) * 1e3
            right = bool(relative_rotation_error(label_pose, pose) < 5.0
                         and relative_translation_error(label_pose, pose) < 2.0)
            accepted = method.outcome()["status"] == "accepted"
            c = counts[name]
            c["pairs"] += 1
            c["right"] += right
            c["accepted"] += accepted
            c["accepted wrong"] += accepted and not right
            c["ms"].append(elapsed)
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--draw", action="append", help="synthetic START:COUNT (default 1600000:40, 1700000:50)")
    parser.add_argument("--sequence", action="append", help=f"Livox sequence (default {', '.join(LIVOX)})")
    parser.add_argument("--limit", type=int, default=100, help="Livox pairs drawn per sequence")
    parser.add_argument("--variant", action="append", choices=list(VARIANTS),
                        help="variants to run (default: all; the shipped one always)")
    parser.add_argument("--figure", type=Path, default=REPO / "docs" / "figures" / "search_dev.png")
    args = parser.parse_args()
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(2)
    registrar = Registrar.default(profile="lidar")
    names = ["shipped", *(name for name in VARIANTS if name != "shipped" and (not args.variant or name in args.variant))]
    rows = []
    for draw in args.draw or ["1600000:40", "1700000:50"]:
        start, count = (int(part) for part in draw.split(":"))
        rows.append((f"synthetic streets, seeds {start}+", score(synthetic_pairs(start, count), count,
                                                                 f"synthetic {start}", registrar, names)))
    for name in args.sequence or LIVOX:
        pairs = livox_pairs(name, args.limit)
        rows.append((name, score(iter(pairs), len(pairs), name, registrar, names)))
    print("Right poses (accepted, accepted wrong) per variant:\n")
    print(f"| set | pairs | {' | '.join(names)} |\n|---|---:|{'---:|' * len(names)}")
    for set_name, counts in rows:
        cells = " | ".join(f"{c['right']} ({c['accepted']}, {c['accepted wrong']})" for c in counts.values())
        print(f"| {set_name} | {counts['shipped']['pairs']} | {cells} |")
    medians = " | ".join(f"{np.median([ms for _, counts in rows for ms in counts[name]['ms']]):.0f}" for name in names)
    print(f"| median ms per pair, all sets | | {medians} |")
    plot(rows, names, args.figure)
    return 0


def plot(rows: list[tuple[str, dict[str, dict[str, Any]]]], names: list[str], path: Path) -> None:
    """Bar chart of the share of right poses per set and variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(rows))
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for k, name in enumerate(names):
        ax.bar(x + (k - (len(names) - 1) / 2) * width,
               [100.0 * counts[name]["right"] / max(counts[name]["pairs"], 1) for _, counts in rows], width, label=name)
    ax.set_xticks(x, [name.replace("synthetic streets, seeds ", "synthetic\n").split("_2020")[0] for name, _ in rows],
                  fontsize=8)
    ax.set_ylabel("right poses %")
    ax.set_title("Pair-mode search on the development sets (10-30 m apart, any yaw)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")


if __name__ == "__main__":
    raise SystemExit(main())
