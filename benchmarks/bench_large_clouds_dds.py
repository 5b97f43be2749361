"""Sensor-size clouds over DDS: how many of a driver's sweeps reach the node, per publisher set-up.

    ROS_DOMAIN_ID=49 python benchmarks/bench_large_clouds_dds.py [--count 100] [--rate 10] \
        [--plot docs/figures/large_clouds_dds.png]

A separate process (``test/cloud_stream_publisher.py``) publishes ``--count`` real KITTI-360 sweeps at
``--rate`` Hz, 1.4 MB (x y z) or 3.9 MB (32-byte driver points) each, reliable or best effort, with Fast DDS's
defaults or the shipped ``regtr_ros/config/fastdds.xml``, into the real ``registrar`` node (mode odometry,
no profile of its own) with its input QoS ``auto`` (the default) and with ``best_effort`` (the default before
``auto``). One table row per case: received (``count/received_points``), processed, queue drops, the node's
subscription while the publisher ran and whether it warned; each case runs once, in this order, on one node
per setting.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "test"))

from cloud_stream_publisher import publisher_process, summary  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402
from regtr_ros.live import (PROFILE_VARIABLES, ClientSession, NodeProcess, Recorder, output_topics,  # noqa: E402
                            profile_env)

NODE = "registrar_large_bench"
CASES = [(reliability, profile, layout) for layout in ("xyz", "lidar32")
         for reliability in ("reliable", "best_effort") for profile in (False, True)]



def run_setting(qos: str, count: int, rate: float) -> list[dict]:
    """One node with input QoS ``qos``; every case of CASES streamed into it in turn."""
    rows = []
    with NodeProcess({"mode": "odometry", "input.qos_reliability": qos}, NODE, env=profile_env(False)) as proc, \
            ClientSession("bench_large_clouds") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, output_topics("odometry", NODE))
        for reliability, profile, layout in tqdm(CASES, desc=f"node input {qos}", unit="case"):
            env = profile_env(profile)
            before = session.settled_counts(rec, NODE)
            publisher = publisher_process(SHARED, reliability, layout, ["/points"], count, rate, env)
            warned, subscribed = False, set()

            def finished() -> bool:
                nonlocal warned
                diag = rec.diagnostics(NODE)
                warned |= bool(diag.get("input/points/warning"))
                subscribed.add(diag.get("input/points/subscription", "none"))
                return publisher.poll() is not None
            session.spin_until(finished, 60.0 + 2 * count / rate)
            sent = summary(publisher)
            after = session.settled_counts(rec, NODE)
            rows.append({"qos": qos, "publisher": reliability, "profile": profile, "layout": layout,
                         "mb": sent["bytes"] / 1e6, "sent": sent["sent"],
                         **{k: after.get(k, 0) - before.get(k, 0) for k in ("received_points", "processed",
                                                                             "queue_drops")},
                         "subscription": "/".join(sorted(subscribed - {"none"})), "warned": warned})
    return rows


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r['publisher']} publisher\n{'+ fastdds.xml' if r['profile'] else 'DDS defaults'}\n{r['mb']:.1f} MB"
              for r in rows[:len(CASES)]]
    fig, ax = plt.subplots(figsize=(11, 4.5))
    width = 0.4
    for i, qos in enumerate(("best_effort", "auto")):
        values = [100 * r["received_points"] / r["sent"] for r in rows if r["qos"] == qos]
        ax.bar([k + (i - 0.5) * width for k in range(len(values))], values, width,
               label=f"node input {qos}" + (" (default)" if qos == "auto" else " (old default)"))
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_ylabel("sweeps received (%)")
    ax.set_ylim(0, 125)
    ax.axhline(99, color="grey", lw=0.8, ls="--")
    ax.legend(loc="upper center", ncol=2)
    ax.set_title("KITTI-360 sweeps at 10 Hz from a separate process into the registrar node (one host)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--rate", type=float, default=10.0)
    parser.add_argument("--plot", type=Path, help="write a bar chart PNG here")
    args = parser.parse_args()
    if not (SHARED / "data" / "kitti360_sweeps").is_dir():
        print(f"bench_large_clouds_dds: {SHARED / 'data' / 'kitti360_sweeps'} not found (is ../shared beside the "
              "repository, or REGTR_SHARED set?)", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_DOMAIN_ID", "49")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    for name in PROFILE_VARIABLES:
        os.environ.pop(name, None)
    rows = run_setting("best_effort", args.count, args.rate) + run_setting("auto", args.count, args.rate)
    print(f"{args.count} sweeps at {args.rate:g} Hz per case; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs\n")
    print("| node input | publisher | publisher profile | sweep | received | processed | queue drops | "
          "node subscribed | node warned |\n|---|---|---|---:|---:|---:|---:|---|---|")
    for r in rows:
        print(f"| {r['qos']}{' (default)' if r['qos'] == 'auto' else ''} | {r['publisher']} | "
              f"{'fastdds.xml' if r['profile'] else 'Fast DDS defaults'} | {r['mb']:.2f} MB | "
              f"{r['received_points']} / {r['sent']} | {r['processed']} | {r['queue_drops']} | {r['subscription']} | "
              f"{'yes' if r['warned'] else 'no'} |")
    if args.plot:
        plot(rows, args.plot)
        print(f"\nplot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
