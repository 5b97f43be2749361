"""A LiDAR driver stand-in for the DDS tests: a separate process that publishes real KITTI-360 sweeps at a
fixed rate, the way a driver does (no lock-step, no waiting for results).

    python test/cloud_stream_publisher.py --shared ../shared --reliability best_effort --layout xyz \
        --count 100 --rate 10 [--topics /points] [--wait 30] [--indices 0 1 2 3 12 13]

Layouts: ``xyz`` (float32 x y z, 12 bytes a point: 1.45 MB a sweep) and ``lidar32`` (x y z intensity
time float32, ring uint16, padded to 32 bytes like a driver's point: 3.9 MB a sweep). With several
``--topics`` each gets the same sweep with the same stamp (pair mode: source and target). The sweeps run
forwards then backwards (a continuous drive), or in the order ``--indices`` names (a block left out: a jump; the
stamps go on at the rate as if no sweep were missing). The publisher waits up to ``--wait`` s for a subscriber on
every topic and ``--settle`` s more (a writer sees a reader match before the reader has matched it, and a
volatile reader skips what was written in between: DDS start-up, not loss in the stream), publishes, keeps
its participant up 3 s so reliable retransmissions finish, and prints one JSON line
``{"sent": N, "bytes": B, "waited_s": W}`` (B: the mean message size). Fast DDS settings come from the
environment (``FASTRTPS_DEFAULT_PROFILES_FILE``), as for a real driver.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SEC = 1_000_000_000
LAYOUTS = ("xyz", "lidar32")


def publisher_process(shared: Path, reliability: str, layout: str, topics: Sequence[str], count: int, rate: float,
                      env: Mapping[str, str], indices: Optional[Sequence[int]] = None) -> subprocess.Popen:
    """This script as a process with environment ``env`` (sweeps in the order ``indices`` when given); its stdout
    (the JSON line) is a text pipe."""
    cmd = [sys.executable, __file__, "--shared", str(shared), "--reliability", reliability, "--layout", layout,
           "--count", str(count), "--rate", str(rate), "--topics", *topics]
    if indices is not None:
        cmd += ["--indices", *map(str, indices)]
    return subprocess.Popen(cmd, env=dict(env), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def summary(publisher: subprocess.Popen) -> dict:
    """The JSON line of a finished publisher process; RuntimeError with its output if it failed."""
    out = publisher.stdout.read()
    if publisher.wait() != 0:
        raise RuntimeError(f"publisher failed:\n{out[-3000:]}")
    return json.loads(out.strip().splitlines()[-1])


def layout_points(xyz: np.ndarray, layout: str) -> tuple[list, np.ndarray, int]:
    """(PointFields, points, point_step) of one sweep (N, 3) float32 in ``layout``: intensity is the range
    and ring the elevation bin, so every field holds data derived from the sweep."""
    from msg_tools.pointcloud2 import FLOAT32, UINT16, point_fields

    if layout == "xyz":
        fields, step = point_fields([("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32)])
        return fields, xyz, step
    fields, step = point_fields([("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32), ("intensity", FLOAT32),
                                 ("time", FLOAT32), ("ring", UINT16)], point_step=32)
    rng = np.linalg.norm(xyz, axis=1)
    elevation = np.degrees(np.arctan2(xyz[:, 2], np.maximum(np.hypot(xyz[:, 0], xyz[:, 1]), 1e-6)))
    ring = np.clip((elevation + 25.0) / 28.0 * 63.0, 0, 63)
    azimuth = (np.arctan2(xyz[:, 1], xyz[:, 0]) + np.pi) / (2 * np.pi) * 0.1
    return fields, np.column_stack([xyz, rng, azimuth, ring]), step


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shared", required=True, help="the ../shared folder")
    parser.add_argument("--reliability", choices=("reliable", "best_effort"), required=True)
    parser.add_argument("--layout", choices=LAYOUTS, default="xyz")
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--rate", type=float, default=10.0)
    parser.add_argument("--topics", nargs="+", default=["/points"])
    parser.add_argument("--wait", type=float, default=30.0, help="seconds to wait for subscribers")
    parser.add_argument("--settle", type=float, default=1.0, help="seconds to wait once they matched")
    parser.add_argument("--first-stamp-s", type=int, default=1000)
    parser.add_argument("--indices", type=int, nargs="+", help="sweeps to publish, in this order (then repeated)")
    args = parser.parse_args()

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2

    from msg_tools.pointcloud2 import create_cloud
    from msg_tools.real_sweeps import kitti360_sweeps
    from regtr_ros.messages import header, ns_to_stamp

    sweeps = kitti360_sweeps(args.shared)
    order = args.indices or list(range(len(sweeps))) + list(range(len(sweeps) - 1, -1, -1))
    msgs = []
    for xyz in sweeps:
        fields, points, step = layout_points(xyz, args.layout)
        msgs.append(create_cloud(header(0, "velodyne"), fields, points, point_step=step))

    rclpy.init()
    node = rclpy.create_node("cloud_stream_publisher")
    qos = (qos_profile_sensor_data if args.reliability == "best_effort"
           else QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    pubs = [node.create_publisher(PointCloud2, topic, qos) for topic in args.topics]
    t0 = time.monotonic()
    while time.monotonic() - t0 < args.wait and not all(p.get_subscription_count() for p in pubs):
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(args.settle)
    waited = time.monotonic() - t0
    period = 1.0 / args.rate
    start, sizes = time.monotonic(), []
    for k in range(args.count):
        time.sleep(max(0.0, start + k * period - time.monotonic()))
        msg = msgs[order[k % len(order)]]
        sizes.append(len(msg.data))
        msg.header.stamp = ns_to_stamp(args.first_stamp_s * SEC + int(k * period * SEC))
        for pub in pubs:
            pub.publish(msg)
    time.sleep(3.0)
    print(json.dumps({"sent": args.count, "bytes": int(np.mean(sizes)), "waited_s": round(waited, 2)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
