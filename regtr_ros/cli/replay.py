"""``regtr-replay``: run the registrar over a bag and record everything it publishes.

    regtr-replay BAG [--mode pair|odometry] [--source-topic T --target-topic T | --points-topic T]
                 [--live | --offline] --out OUTBAG [--checkpoint CK] [--config C] [--profile P]
                 [-p NAME=VALUE ...]
                 [--rate R] [--node-name registrar]

``--offline`` (default) runs the node's processing code (:mod:`regtr_core.inference.pipeline` + the node's
message builders) directly over the bag: fast, no DDS. ``--live`` starts the ``registrar`` node,
publishes the bag's clouds on its input topics with their original header stamps and records what it
publishes. ``--rate R`` paces the live publication at R x the bag's record-time speed; ``--rate 0``
(default) is lock-step: the next message is published once the node has handled the previous pair /
scan, so no input is dropped and both modes give the same results. Both write the same topics
(``/<node-name>/transform|pose|correspondences|overlap|markers[|odometry|path]`` and ``/diagnostics``),
with record time = header stamp, so evaluation tools read either.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

from regtr_core.allocator import reuse_freed_memory
from regtr_core.inference.profiles import add_profile_argument
from regtr_ros.bag_replay import run_live, run_offline
from regtr_ros.live import use_large_data_profile
from regtr_ros.parameters import DEFAULTS, ParameterValueError, parse_param


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="regtr-replay", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("bag", type=Path)
    p.add_argument("--mode", choices=("pair", "odometry"), default="pair")
    p.add_argument("--source-topic", default="/source/points")
    p.add_argument("--target-topic", default="/target/points")
    p.add_argument("--points-topic", "--topic", dest="points_topic", default="/points",
                   help="odometry mode: scans (--topic is an alias)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--live", action="store_true", help="through a running node over DDS")
    how.add_argument("--offline", action="store_true", help="the node's code in-process (default)")
    p.add_argument("--out", type=Path, required=True, help="output rosbag2 directory (replaced if it exists)")
    p.add_argument("--checkpoint", default="", help="weights (default: bundled)")
    p.add_argument("--config", default="", help="model config for an official-layout checkpoint")
    add_profile_argument(p)
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                   help="any node parameter (see docs/NODE.md), repeatable")
    p.add_argument("--rate", type=float, default=0.0, help="live: bag speed factor; 0 = lock-step (default)")
    p.add_argument("--node-name", default="registrar")
    return p


def node_values(args: argparse.Namespace) -> dict[str, Any]:
    """Full parameter mapping for the run (defaults + CLI)."""
    values = dict(DEFAULTS, mode=args.mode, checkpoint=args.checkpoint, config=args.config, profile=args.profile)
    values.update(parse_param(t) for t in args.param)
    return values


def input_topics(args: argparse.Namespace) -> list[str]:
    return [args.source_topic, args.target_topic] if args.mode == "pair" else [args.points_topic]


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    reuse_freed_memory()
    try:
        values = node_values(args)
    except ParameterValueError as err:
        print(f"regtr-replay: {err}", file=sys.stderr)
        return 2
    topics = input_topics(args)
    try:
        if args.live:
            use_large_data_profile()
            count = run_live(args.bag, args.out, values, topics, args.rate, args.node_name)
            print(f"live replay: node handled {count} jobs; outputs in {args.out}")
        else:
            records = run_offline(args.bag, args.out, values, topics, args.node_name)
            accepted = sum(r.accepted for r in records)
            print(f"offline replay: {len(records)} jobs, {accepted} accepted; outputs in {args.out}")
    except (ValueError, OSError, RuntimeError) as err:  # BagError, checkpoint errors, node failures
        print(f"regtr-replay: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
