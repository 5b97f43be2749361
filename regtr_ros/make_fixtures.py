"""Write the synthetic fixture bags ``synthetic_pairs/`` and ``synthetic_sequence/``.

    python -m regtr_ros.make_fixtures --out bags/

Seeds start at ``FIXTURE_SEED_BASE`` (9 000 000), disjoint from the train/val/test ranges of
:mod:`regtr_core.training.datasets.synthetic`. Output is deterministic on one machine (same code, same bytes);
other CPUs may round the float payloads differently in the last bits (tests compare decoded content:
test/bag_compare.py).

* ``synthetic_pairs``: 6 pairs in the ``3dmatch_demo`` layout (``msg_tools.record.write_pair_bag``):
  indoor fragments (regular, 10-30 % low overlap, consecutive) then outdoor LiDAR sweeps (same three
  modes, each sweep randomly subsampled to ``PAIR_SWEEP_POINTS``).
* ``synthetic_sequence``: 20 LiDAR sweeps at 10 Hz on ``/points`` (frame ``lidar``), each randomly
  subsampled to ``SEQUENCE_SWEEP_POINTS``, with ``world -> lidar`` ground truth on ``/tf``
  (``msg_tools.record.write_sequence_bag``).
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from msg_tools.record import write_pair_bag, write_sequence_bag
from regtr_core.training.datasets.synthetic import FIXTURE_SEED_BASE
from regtr_core.training.synthetic.pairs import make_pair, make_sequence

PAIR_SPECS = (  # (kind, overlap range, consecutive)
    ("indoor", (0.3, 1.0), False),
    ("indoor", (0.1, 0.3), False),
    ("indoor", (0.0, 1.0), True),
    ("outdoor", (0.3, 1.0), False),
    ("outdoor", (0.1, 0.3), False),
    ("outdoor", (0.0, 1.0), True),
)
PAIR_SWEEP_POINTS = 60_000
SEQUENCE_SCANS = 20
SEQUENCE_SWEEP_POINTS = 25_000
SEQUENCE_SEED = FIXTURE_SEED_BASE + 100


def _subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``n`` rows of ``points`` (N, 3), drawn without replacement, original order kept."""
    if points.shape[0] <= n:
        return points
    return points[np.sort(rng.choice(points.shape[0], size=n, replace=False))]


def fixture_pairs() -> list[dict]:
    """The fixture pairs (:func:`make_pair` dicts; outdoor sweeps subsampled, overlap of the full sweeps)."""
    rng = np.random.default_rng(FIXTURE_SEED_BASE)
    out = []
    for k, (kind, overlap_range, consecutive) in enumerate(PAIR_SPECS):
        pair = make_pair(FIXTURE_SEED_BASE + k, kind, overlap_range, consecutive=consecutive)
        if kind == "outdoor":
            pair = {**pair, "src_xyz": _subsample(pair["src_xyz"], PAIR_SWEEP_POINTS, rng),
                    "tgt_xyz": _subsample(pair["tgt_xyz"], PAIR_SWEEP_POINTS, rng)}
        out.append(pair)
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m regtr_ros.make_fixtures",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("bags"), help="folder receiving the two bags")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    pairs = fixture_pairs()
    write_pair_bag(args.out / "synthetic_pairs", ((p["src_xyz"], p["tgt_xyz"], p["pose"]) for p in pairs),
                   storage=args.storage, overwrite=True)
    print(f"{args.out / 'synthetic_pairs'}: {len(pairs)} pairs")
    for k, p in enumerate(pairs):
        print(f"  pair {k}: seed {p['seed']} {p['kind']:<7} src {p['src_xyz'].shape[0]:>6} tgt "
              f"{p['tgt_xyz'].shape[0]:>6} points, overlap {p['overlap']:.2f}, "
              f"|t| {np.linalg.norm(p['pose'][:3, 3]):.2f} m")

    seq = make_sequence(SEQUENCE_SEED, SEQUENCE_SCANS)
    rng = np.random.default_rng(SEQUENCE_SEED)
    scans = [_subsample(s, SEQUENCE_SWEEP_POINTS, rng) for s in seq["scans"]]
    write_sequence_bag(args.out / "synthetic_sequence", scans, seq["poses"], storage=args.storage,
                       overwrite=True, sensor_frame="lidar")
    path_length = float(np.linalg.norm(np.diff(seq["poses"][:, :3, 3], axis=0), axis=1).sum())
    print(f"{args.out / 'synthetic_sequence'}: {len(scans)} scans (seed {SEQUENCE_SEED}), "
          f"{path_length:.1f} m driven")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
