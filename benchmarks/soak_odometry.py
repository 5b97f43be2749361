"""Soak benchmark of the odometry node over DDS: thousands of raw real sweeps at sensor rate, then an
overload at a multiple of the node's capacity.

    ROS_DOMAIN_ID=49 python benchmarks/soak_odometry.py [--sweeps 2000] [--rate 10] [--overload 3] [--write-doc]

The 50 raw KITTI-360 sweeps are played forward and backward (0..49, 48..1, 0..49, ...: a continuous,
drivable trajectory; the velocity flips at each end) with stamps at ``--rate`` Hz, paced by the wall clock,
into the real ``registrar`` node (mode odometry, bundled weights, 2 threads, otherwise its defaults:
its input follows this reliable publisher). Measured:

* **soak**: every sweep's ``~/odometry`` arrives (none lost while input is within capacity); publish ->
  odometry latency percentiles per block of sweeps; the node's resident memory (RSS) per block, growth
  after warm-up (the first block);
* **overload**: ``--overload`` x the measured capacity (sweeps / s the node sustained in lock-step) for
  ``--overload-sweeps`` sweeps: the node keeps the newest sweeps (a two-scan queue), counts the dropped ones
  in ``/diagnostics`` (``count/queue_drops``) and answers the rest.

Prints the tables and a figure (``docs/figures/soak_odometry.png``); ``--write-doc`` writes them into
docs/robustness.md (section "Odometry soak"), with the machine and command.
"""
from __future__ import annotations

import argparse
import os
import platform
import re
import sys
import time
from pathlib import Path

import numpy as np
import psutil
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from msg_tools.real_sweeps import kitti360_sweeps  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402

SEC = 1_000_000_000
NODE = "registrar_soak"
BLOCK = 200


def ping_pong(count: int, n: int) -> list[int]:
    """Sweep indices 0..n-1, n-2..1, 0..n-1, ... of length ``count``."""
    cycle = list(range(n)) + list(range(n - 2, 0, -1))
    return [cycle[k % len(cycle)] for k in range(count)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sweeps", type=int, default=2000)
    parser.add_argument("--rate", type=float, default=10.0, help="Hz during the soak")
    parser.add_argument("--overload", type=float, default=3.0, help="x the measured capacity")
    parser.add_argument("--overload-sweeps", type=int, default=300)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--write-doc", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "49")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics
    from regtr_ros.messages import stamp_to_ns

    sweeps = kitti360_sweeps(SHARED)
    msgs = [cloud_msg(x, 0, "velodyne") for x in sweeps]
    params = {"mode": "odometry", "device": "cpu", "num_threads": args.threads}
    topic = f"/{NODE}/odometry"
    with NodeProcess(params, NODE) as proc, ClientSession("soak_odometry") as s:
        s.wait_for_node(proc)
        node_ps = psutil.Process(proc.proc.pid)
        wanted = output_topics("odometry", NODE)  # odometry + diagnostics only: a Path per sweep would pile up here
        rec = Recorder(s.node, {t: c for t, c in wanted.items() if t in (topic, "/diagnostics")}, depth=5000)
        pub = s.node.create_publisher(PointCloud2, "/points", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        s.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
        sent: dict[int, int] = {}
        rss: list[float] = []
        period = 1.0 / args.rate
        order = ping_pong(args.sweeps, len(msgs))
        t0 = time.monotonic()
        for k, idx in enumerate(tqdm(order, desc=f"soak at {args.rate:g} Hz", unit="sweep")):
            stamp = SEC + k * int(SEC / args.rate)
            msg = msgs[idx]
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // SEC, stamp % SEC
            sent[stamp] = time.monotonic_ns()
            pub.publish(msg)
            if k % BLOCK == BLOCK - 1:
                rss.append(node_ps.memory_info().rss / 2 ** 20)
            s.spin_until(lambda: time.monotonic() >= t0 + (k + 1) * period, period + 1.0)
        s.spin_until(lambda: len({stamp_to_ns(m.header.stamp) for m in rec.on(topic)}) >= len(sent), 30.0)
        arrivals = {stamp_to_ns(m.header.stamp): t for tp, m, t in rec.messages if tp == topic}
        soak_diag = rec.diagnostics(NODE)
        latencies = np.array([(arrivals[st] - sent[st]) * 1e-6 if st in arrivals else np.nan for st in sent])
        # capacity: lock-step over one pass of the sweeps
        rec.clear()
        base = SEC + len(order) * int(SEC / args.rate)
        t_cap = time.monotonic()
        cap_order = ping_pong(len(order) + len(msgs), len(msgs))[len(order):]  # the trajectory goes on
        for k, idx in enumerate(cap_order):
            stamp = base + k * int(SEC / args.rate)
            msg = msgs[idx]
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // SEC, stamp % SEC
            pub.publish(msg)
            s.spin_until(lambda: any(stamp_to_ns(m.header.stamp) == stamp for m in rec.on(topic)), 30.0)
        capacity = len(cap_order) / (time.monotonic() - t_cap)
        # overload
        before = rec.diagnostics(NODE)
        drops_before = int(before.get("count/queue_drops", 0))
        received_before = int(before.get("count/received_points", 0))
        rec.clear()
        over_period = 1.0 / (args.overload * capacity)
        base = base + len(cap_order) * int(SEC / args.rate)
        t_over = time.monotonic()
        done = len(order) + len(cap_order)
        over_order = ping_pong(done + args.overload_sweeps, len(msgs))[done:]
        for k, idx in enumerate(tqdm(over_order, desc=f"overload at {args.overload * capacity:.0f} Hz", unit="sweep")):
            stamp = base + k * int(SEC / args.rate)
            msg = msgs[idx]
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // SEC, stamp % SEC
            pub.publish(msg)
            s.spin_until(lambda: time.monotonic() >= t_over + (k + 1) * over_period, over_period + 1.0)
        over_wall = time.monotonic() - t_over
        s.spin_until(lambda: False, 3.0)
        over_diag = rec.diagnostics(NODE)
        answered = len({stamp_to_ns(m.header.stamp) for m in rec.on(topic)})
        drops = int(over_diag.get("count/queue_drops", 0)) - drops_before
        received = int(over_diag.get("count/received_points", 0)) - received_before
        alive = proc.alive()
    blocks = []
    for b in range(len(rss)):
        lat = latencies[b * BLOCK:(b + 1) * BLOCK]
        good = lat[np.isfinite(lat)]
        blocks.append((b * BLOCK, (b + 1) * BLOCK, np.median(good), np.percentile(good, 99), good.max(), rss[b]))
    lost = int(np.isnan(latencies).sum())
    growth = (rss[-1] - rss[0]) / rss[0] * 100 if len(rss) > 1 else 0.0
    table = ("| sweeps | median latency ms | p99 ms | max ms | node RSS MiB |\n|---|---:|---:|---:|---:|\n" +
             "\n".join(f"| {a}-{b} | {m:.0f} | {p:.0f} | {x:.0f} | {r:.0f} |" for a, b, m, p, x, r in blocks))
    summary = [("sweeps sent at %g Hz" % args.rate, len(sent)), ("odometry results received", len(sent) - lost),
               ("results lost", lost),
               ("RSS growth after warm-up (block 1 -> last)", f"{growth:+.1f} %"),
               ("node counts (soak)", f"accepted {soak_diag.get('count/accepted')}, rejected "
                                      f"{soak_diag.get('count/rejected')}, queue drops {soak_diag.get('count/queue_drops')}"),
               ("capacity (lock-step, sweeps/s)", f"{capacity:.1f}"),
               (f"overload: sweeps sent at {args.overload:g}x capacity", len(over_order)),
               ("overload: received by the node / answered / dropped (count/queue_drops)",
                f"{received} / {answered} / {drops}"),
               ("overload: wall time (s)", f"{over_wall:.1f}"),
               ("node alive at the end", alive)]
    summary_table = "| quantity | value |\n|---|---:|\n" + "\n".join(f"| {k} | {v} |" for k, v in summary)
    print(table + "\n\n" + summary_table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.2))
    a1.plot(latencies, lw=0.6)
    a1.set_xlabel("sweep")
    a1.set_ylabel("publish -> odometry (ms)")
    a1.set_title(f"latency at {args.rate:g} Hz")
    a2.plot([b[1] for b in blocks], rss, marker="o")
    a2.set_xlabel("sweep")
    a2.set_ylabel("node RSS (MiB)")
    a2.set_title("resident memory")
    fig.tight_layout()
    fig.savefig(REPO / "docs" / "figures" / "soak_odometry.png", dpi=110)
    if args.write_doc:
        doc = REPO / "docs" / "robustness.md"
        text = doc.read_text() if doc.exists() else "# Node robustness\n"
        text = re.sub(r"\n## Odometry soak.*", "", text, flags=re.S)
        cmd = "ROS_DOMAIN_ID=49 .venv/bin/python benchmarks/soak_odometry.py " + " ".join(sys.argv[1:])
        text += (f"\n## Odometry soak\n\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs "
                 f"(shared), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Command: `{cmd}`\n\n"
                 f"{table}\n\n{summary_table}\n\n![soak](figures/soak_odometry.png)\n")
        doc.write_text(text)
    return 0 if alive and lost == 0 and growth <= 5.0 else 1


if __name__ == "__main__":
    sys.exit(main())
