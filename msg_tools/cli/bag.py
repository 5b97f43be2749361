"""``regtr-bag``: inspect bags. ``regtr-bag info BAG`` prints storage, duration, topics, types, counts."""
from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from msg_tools.bags import BagInfo, bag_info
from msg_tools.errors import BagError


def _seconds(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def format_info(info: BagInfo) -> str:
    """Human-readable summary of a bag (one line per topic)."""
    lines = [
        f"path:      {info.path}",
        f"storage:   {info.storage}",
        f"duration:  {info.duration_ns / 1e9:.3f} s",
        f"start:     {_seconds(info.start_ns)} s",
        f"end:       {_seconds(info.end_ns)} s",
        f"messages:  {info.message_count}",
        f"topics:    {len(info.topics)}",
    ]
    width = max((len(t) for t in info.topics), default=5)
    type_width = max((len(t.msgtype) for t in info.topics.values()), default=4)
    lines.append(f"  {'topic':<{width}}  {'type':<{type_width}}  count")
    for topic in info.topics.values():
        lines.append(f"  {topic.name:<{width}}  {topic.msgtype:<{type_width}}  {topic.count}")
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="regtr-bag", description="Inspect rosbag2 / ROS 1 bags.")
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="topics, types, message counts and duration of a bag")
    info.add_argument("bag", help="rosbag2 directory, .mcap / .db3 file, or ROS 1 .bag file")
    args = parser.parse_args(argv)
    try:
        print(format_info(bag_info(args.bag)))
    except BagError as err:
        print(f"regtr-bag: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
