"""Odometry at sensor rate on raw real sweeps: the registrar node over DDS, and KISS-ICP / small_gicp on the
same sweeps in the same run.

    ROS_DOMAIN_ID=48 python benchmarks/bench_odometry_rate.py [--sweeps 50] [--threads 2]

Input: the 50 consecutive raw KITTI-360 HDL-64E sweeps of ../shared/data/kitti360_sweeps (~121k points each,
~1 m per sweep). Tables:

1. **in-process, per sweep** (no DDS): REGTR's odometry step (the node's own ``Pipeline.odometry_step``,
   bundled weights, defaults: local-map tracking, the network on the first motion and where tracking fails)
   next to the KISS-ICP and small_gicp odometry baselines (regtr_core.evaluation.baselines) fed the same finite
   points; median / p95 / max ms and the implied rate.
2. **node over DDS, end to end**: the real ``registrar`` node (mode odometry, 2 torch threads, otherwise its
   defaults: its input follows this process's reliable publisher) gets every sweep as a PointCloud2 and this process waits for its ``~/odometry`` before sending
   the next (lock-step): latency = publish -> odometry received (conversion, preprocessing, tracking /
   network, publishing, both DDS hops), and the sustained rate = sweeps / wall time from the third sweep
   on (the second, the first motion, always runs the network).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from msg_tools.real_sweeps import kitti360_sweeps  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402

SEC = 1_000_000_000
PERIOD_NS = 100_000_000
NODE = "registrar_rate"


def percentiles(times_ms: list[float]) -> tuple[float, float, float]:
    """(median, p95, max) of a list of milliseconds."""
    arr = np.asarray(times_ms, dtype=np.float64)
    return float(np.median(arr)), float(np.percentile(arr, 95)), float(arr.max())


def in_process(sweeps: list[np.ndarray]) -> list[tuple[str, list[float], str]]:
    """(method, per-step ms after the first sweep, note) for REGTR's pipeline, KISS-ICP and small_gicp."""
    from regtr_core import Registrar
    from regtr_core.evaluation.baselines import make_odometry_method
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig
    from regtr_core.inference.records import Cloud

    rows = []
    pipe = Pipeline(Registrar.default(profile="lidar"), PipelineConfig())  # the node: lidar in odometry mode
    times, sources = [], []
    for k, xyz in enumerate(tqdm(sweeps, desc="regtr in-process", unit="sweep")):
        t0 = time.perf_counter()
        record = pipe.odometry_step(Cloud(xyz, SEC + k * PERIOD_NS, "velodyne"))
        if k:
            times.append((time.perf_counter() - t0) * 1e3)
            sources.append(record.pose_source)
    network = sum(s.startswith("network") for s in sources)
    rows.append(("regtr (local map + network)", times, f"network pose on {network} of {len(sources)} steps"))
    for name in ("kiss_icp", "gicp"):
        method = make_odometry_method(name)
        method.reset()
        times = []
        for k, xyz in enumerate(tqdm(sweeps, desc=f"{name} in-process", unit="sweep")):
            _, ms = method.step(xyz, (SEC + k * PERIOD_NS) * 1e-9)
            if k:
                times.append(ms)
        rows.append((name if name == "kiss_icp" else "small_gicp (gicp baseline)", times, ""))
    return rows


def node_lockstep(sweeps: list[np.ndarray], threads: int) -> tuple[list[float], float, dict[str, str]]:
    """Per-sweep publish -> ~/odometry latencies (ms, after the first sweep), sustained rate (Hz), diagnostics."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics
    from regtr_ros.messages import stamp_to_ns

    params = {"mode": "odometry", "num_threads": threads}  # else the node's defaults
    msgs = [cloud_msg(xyz, SEC + k * PERIOD_NS, "velodyne") for k, xyz in enumerate(sweeps)]
    latencies = []
    with NodeProcess(params, NODE) as proc, ClientSession("bench_odometry_rate") as s:
        s.wait_for_node(proc)
        rec = Recorder(s.node, output_topics("odometry", NODE))
        pub = s.node.create_publisher(PointCloud2, "/points", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        s.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
        t_start = None
        for k, msg in enumerate(tqdm(msgs, desc="node lock-step", unit="sweep")):
            stamp = SEC + k * PERIOD_NS
            if k == 2:  # after the first motion (the network step)
                t_start = time.monotonic()
            t0 = time.monotonic_ns()
            pub.publish(msg)

            def answered() -> bool:
                return any(stamp_to_ns(m.header.stamp) == stamp for m in rec.on(f"/{NODE}/odometry"))
            if not s.spin_until(lambda: answered() or not proc.alive(), 60.0) or not proc.alive():
                raise RuntimeError(f"no odometry for sweep {k}:\n{proc.log()[-3000:]}")
            arrival = [t for topic, m, t in rec.messages
                       if topic == f"/{NODE}/odometry" and stamp_to_ns(m.header.stamp) == stamp][0]
            if k:
                latencies.append((arrival - t0) * 1e-6)
        wall = time.monotonic() - t_start
        s.spin_until(lambda: False, 1.5)
        diag = rec.diagnostics(NODE)
    return latencies, (len(msgs) - 2) / wall, diag


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sweeps", type=int, default=50, help="first N KITTI-360 sweeps (<= 50)")
    parser.add_argument("--threads", type=int, default=2, help="torch / Open3D threads")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "48")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    import torch

    torch.set_num_threads(args.threads)
    sweeps = kitti360_sweeps(SHARED, args.sweeps)
    print(f"{len(sweeps)} raw KITTI-360 sweeps, {np.mean([len(s) for s in sweeps]):.0f} points on average; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, {args.threads} threads\n")
    print("| in-process, per sweep | median ms | p95 ms | max ms | rate at median | note |\n|---|---:|---:|---:|---:|---|")
    for name, times, note in in_process(sweeps):
        med, p95, top = percentiles(times)
        print(f"| {name} | {med:.1f} | {p95:.1f} | {top:.1f} | {1e3 / med:.1f} Hz | {note} |")
    latencies, rate, diag = node_lockstep(sweeps, args.threads)
    med, p95, top = percentiles(latencies)
    print("\n| node over DDS (lock-step) | median ms | p95 ms | max ms | sustained rate |\n|---|---:|---:|---:|---:|")
    print(f"| publish -> ~/odometry | {med:.1f} | {p95:.1f} | {top:.1f} | {rate:.1f} Hz |")
    stages = [k for k in diag if k.startswith("timing_ms/mean/")]
    print("\nnode stage means (ms, diagnostics): " + ", ".join(f"{k.split('/')[-1]} {diag[k]}" for k in stages))
    print(f"node counts: accepted {diag.get('count/accepted')}, rejected {diag.get('count/rejected')}, "
          f"predicted {diag.get('count/predicted')}, invalid {diag.get('count/invalid')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
