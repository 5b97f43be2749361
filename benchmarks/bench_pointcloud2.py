"""Time PointCloud2 <-> numpy conversions on 100k-point XYZI clouds; prints a table (median ms).

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_pointcloud2.py [--points 100000] [--repeats 50]``
Target (issue 4): converting a 100k-point XYZI cloud takes <= 5 ms.
"""
from __future__ import annotations

import argparse
import platform
import time
from typing import Callable

import numpy as np
from tqdm import tqdm

from msg_tools.bags import from_rclpy
from msg_tools.pointcloud2 import FLOAT32, create_cloud, point_fields, read_points, read_points_numpy, read_xyz


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def _big_endian(cloud: object) -> object:
    """Same cloud with every 4-byte field byte-swapped and is_bigendian set."""
    swapped = from_rclpy(cloud)
    swapped.data = np.frombuffer(bytes(cloud.data), dtype="<f4").astype(">f4").view(np.uint8)
    swapped.is_bigendian = True
    return swapped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()

    from std_msgs.msg import Header

    rng = np.random.default_rng(0)
    xyzi = rng.standard_normal((args.points, 4)).astype(np.float32)
    holes = xyzi.copy()
    holes[rng.random(args.points) < 0.1, :3] = np.nan
    fields16, step16 = point_fields([(n, FLOAT32) for n in ("x", "y", "z", "intensity")])
    fields32, step32 = point_fields([(n, FLOAT32) for n in ("x", "y", "z", "intensity")], 32)
    dense = create_cloud(Header(frame_id="lidar"), fields16, xyzi)
    padded = create_cloud(Header(frame_id="lidar"), fields32, xyzi, step32)
    nan_cloud = create_cloud(Header(frame_id="lidar"), fields16, holes)
    width = 1000
    organised = create_cloud(Header(frame_id="camera"), fields16,
                             holes[: (args.points // width) * width].reshape(-1, width, 4))
    organised_rosbags = from_rclpy(organised)
    row = organised_rosbags.row_step + 64  # add row_step padding
    data = np.zeros(row * organised_rosbags.height, dtype=np.uint8)
    data.reshape(organised_rosbags.height, row)[:, :organised_rosbags.row_step] = np.asarray(
        organised_rosbags.data).reshape(organised_rosbags.height, -1)
    organised_rosbags.data, organised_rosbags.row_step = data, row
    big = _big_endian(dense)
    rosbags_msg = from_rclpy(dense)

    cases = [
        ("read_xyz, XYZI point_step 16 (rclpy msg)", lambda: read_xyz(dense)),
        ("read_xyz, XYZI point_step 32 (padding)", lambda: read_xyz(padded)),
        ("read_xyz, XYZI 10% NaN, skip_nans", lambda: read_xyz(nan_cloud)),
        ("read_xyz, organised 1000 wide, row_step padding, NaN", lambda: read_xyz(organised_rosbags)),
        ("read_xyz, big-endian", lambda: read_xyz(big)),
        ("read_xyz, rosbags-deserialised msg", lambda: read_xyz(rosbags_msg)),
        ("read_points (structured, all fields)", lambda: read_points(dense)),
        ("read_points skip_nans (10% NaN)", lambda: read_points(nan_cloud, skip_nans=True)),
        ("read_points_numpy (N, 4) float32", lambda: read_points_numpy(dense)),
        ("read_points_numpy, big-endian", lambda: read_points_numpy(big)),
        ("create_cloud from (N, 4) float32", lambda: create_cloud(Header(), fields16, xyzi)),
        ("create_cloud point_step 32", lambda: create_cloud(Header(), fields32, xyzi, step32)),
    ]
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()} "
          f"numpy {np.__version__}; {args.points} points, median of {args.repeats}")
    results = [(name, _median_ms(fn, args.repeats)) for name, fn in tqdm(cases, desc="cases")]
    width_name = max(len(n) for n, _ in results)
    print(f"| {'case':<{width_name}} | median ms |")
    print(f"|{'-' * (width_name + 2)}|-----------|")
    for name, ms in results:
        print(f"| {name:<{width_name}} | {ms:9.3f} |")


if __name__ == "__main__":
    main()
