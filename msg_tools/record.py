"""Write fixture bags: registration pairs and scan sequences, plus the 3DMatch demo fixture.

Library helpers (used by the synthetic-scene generator too):

* :func:`write_pair_bag` — pair k at stamp ``start_ns + k * period_ns``: PointCloud2 (float32 x, y, z)
  on ``/source/points`` (frame ``src_camera``) and ``/target/points`` (frame ``tgt_camera``) with the
  same header stamp, and the ground truth as TransformStamped on ``/ground_truth``
  (header.frame_id = target frame, child_frame_id = source frame, transform = T_src_to_tgt,
  i.e. it maps source points into the target frame), same stamp.
* :func:`write_sequence_bag` — scan k on ``/points`` in ``sensor_frame`` and its pose
  T_world_sensor on ``/tf`` (tf2_msgs/TFMessage, ``world_frame -> sensor_frame``), same stamp.

Record time = header stamp; output is deterministic on one machine (same inputs, same bytes); on another CPU
float payloads may differ in the last bits (numpy / torch pick SIMD kernels by CPU), so tests compare decoded
content within float tolerances (test/bag_compare.py), never bytes.

Command line (regenerates ``bags/3dmatch_demo``; writes bags of the real KITTI sweeps, which are
academic-use data and never committed)::

    python -m msg_tools.record 3dmatch-demo --shared ../shared --out bags/3dmatch_demo
    python -m msg_tools.record kitti00 --shared ../shared --out DIR   # DIR/kitti00_94_95, DIR/kitti00_198_199
    python -m msg_tools.record kitti360 --shared ../shared --out BAG [--count N]   # raw stream, no GT
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from msg_tools.bags import BagWriter, from_rclpy, typestore
from msg_tools.errors import BagError
from msg_tools.pointcloud2 import create_cloud_xyz32
from msg_tools.transforms import fill_transform_msg

PathLike = Union[str, Path]
SRC_TOPIC, TGT_TOPIC, GT_TOPIC = "/source/points", "/target/points", "/ground_truth"
SRC_FRAME, TGT_FRAME = "src_camera", "tgt_camera"
DEFAULT_START_NS = 1_700_000_000 * 1_000_000_000  # fixed epoch so fixtures are reproducible
SECOND_NS = 1_000_000_000

# (scene, source bin, target bin, info pickle, entry index); the pickles list these pairs reversed
DEMO_PAIRS = (
    ("7-scenes-redkitchen", 0, 5, "test_3DMatch_info.pkl", 4),
    ("sun3d-hotel_umd-maryland_hotel3", 8, 15, "test_3DMatch_info.pkl", 1210),
    ("sun3d-home_at-home_at_scan1_2013_jan_1", 38, 41, "test_3DLoMatch_info.pkl", 766),
)


def _header(frame_id: str, stamp_ns: int) -> Any:
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    return Header(frame_id=frame_id, stamp=Time(sec=stamp_ns // SECOND_NS, nanosec=stamp_ns % SECOND_NS))


def _xyz(points: Any, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float32)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{what} must be (N, 3), got shape {arr.shape}")
    return arr


def transform_stamped(parent: str, child: str, stamp_ns: int, t_parent_child: np.ndarray) -> Any:
    """rclpy geometry_msgs/TransformStamped with ``t_parent_child`` (maps child points into parent)."""
    from geometry_msgs.msg import TransformStamped

    t = np.asarray(t_parent_child, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"transform must be 4x4, got shape {t.shape}")
    msg = TransformStamped(header=_header(parent, stamp_ns), child_frame_id=child)
    fill_transform_msg(msg.transform, t)
    return msg


def write_pair_bag(out: PathLike, pairs: Iterable[tuple[Any, Any, Optional[np.ndarray]]], *,
                   storage: str = "mcap", overwrite: bool = False,
                   src_frame: str = SRC_FRAME, tgt_frame: str = TGT_FRAME,
                   src_topic: str = SRC_TOPIC, tgt_topic: str = TGT_TOPIC, gt_topic: str = GT_TOPIC,
                   start_ns: int = DEFAULT_START_NS, period_ns: int = SECOND_NS) -> int:
    """Write ``(src_xyz (N,3) source frame, tgt_xyz (M,3) target frame, T_src_to_tgt 4x4 or None)``
    pairs; returns the number of pairs. A None transform writes no ground-truth message."""
    count = 0
    with BagWriter(out, storage, overwrite=overwrite) as bag:
        for k, (src, tgt, t_src_tgt) in enumerate(pairs):
            stamp = int(start_ns) + k * int(period_ns)
            bag.write(src_topic, create_cloud_xyz32(_header(src_frame, stamp), _xyz(src, "source points")))
            bag.write(tgt_topic, create_cloud_xyz32(_header(tgt_frame, stamp), _xyz(tgt, "target points")))
            if t_src_tgt is not None:
                bag.write(gt_topic, transform_stamped(tgt_frame, src_frame, stamp, t_src_tgt))
            count += 1
    return count


def tf_message(transforms: Sequence[Any]) -> Any:
    """rosbags tf2_msgs/TFMessage from rclpy TransformStamped messages (tf2_msgs has no rclpy package here)."""
    cls = typestore().types["tf2_msgs/msg/TFMessage"]
    return cls(transforms=[from_rclpy(t) for t in transforms])


def write_sequence_bag(out: PathLike, scans: Iterable[Any], poses: Iterable[np.ndarray], *,
                       storage: str = "mcap", overwrite: bool = False, topic: str = "/points",
                       sensor_frame: str = "sensor", world_frame: str = "world",
                       start_ns: int = DEFAULT_START_NS, period_ns: int = 100_000_000) -> int:
    """Write scan k ((N_k, 3) in ``sensor_frame``) and pose k (4x4 T_world_sensor) on ``/tf`` at
    ``start_ns + k * period_ns``; returns the number of scans. Scans and poses must pair up."""
    count = 0
    with BagWriter(out, storage, overwrite=overwrite) as bag:
        poses_iter = iter(poses)
        for k, scan in enumerate(scans):
            try:
                pose = next(poses_iter)
            except StopIteration:
                raise ValueError(f"fewer poses than scans ({k})") from None
            stamp = int(start_ns) + k * int(period_ns)
            bag.write(topic, create_cloud_xyz32(_header(sensor_frame, stamp), _xyz(scan, f"scan {k}")))
            tf = tf_message([transform_stamped(world_frame, sensor_frame, stamp, pose)])
            bag.write("/tf", tf, stamp_ns=stamp)
            count += 1
        if next(poses_iter, None) is not None:
            raise ValueError(f"more poses than scans ({count})")
    return count


def demo_pairs(shared: PathLike) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The three 3DMatch demo pairs: (src (N,3) float32, tgt (M,3) float32, T_src_to_tgt 4x4)."""
    from regtr_core.errors import PointCloudFileError
    from regtr_core.pointcloud_io import load_info_pickle, load_points  # numpy-only, restricted unpicklers

    data = Path(shared) / "conformance" / "data"
    infos: dict = {}
    pairs = []
    for scene, src_bin, tgt_bin, info_name, entry in DEMO_PAIRS:
        try:
            if info_name not in infos:
                infos[info_name] = load_info_pickle(data / "3dmatch_info" / info_name)
        except PointCloudFileError as err:
            raise BagError(str(err)) from err
        info = infos[info_name]
        listed_src, listed_tgt = info["src"][entry], info["tgt"][entry]
        if not (listed_src.endswith(f"{scene}/cloud_bin_{tgt_bin}.pth")
                and listed_tgt.endswith(f"{scene}/cloud_bin_{src_bin}.pth")):
            raise BagError(f"{info_name} entry {entry} is {listed_src} -> {listed_tgt}, not the "
                           f"reversed demo pair {scene} {src_bin} -> {tgt_bin}")
        t_listed = np.eye(4)
        t_listed[:3, :3] = np.asarray(info["rot"][entry], dtype=np.float64)
        t_listed[:3, 3] = np.asarray(info["trans"][entry], dtype=np.float64).reshape(3)
        folder = data / "indoor" / "test" / scene
        try:
            src = load_points(folder / f"cloud_bin_{src_bin}.pth")
            tgt = load_points(folder / f"cloud_bin_{tgt_bin}.pth")
        except PointCloudFileError as err:
            raise BagError(str(err)) from err
        pairs.append((src, tgt, np.linalg.inv(t_listed)))  # listed maps tgt_bin -> src_bin: invert
    return pairs


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m msg_tools.record", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("3dmatch-demo", help="write the 3DMatch demo pairs bag")
    demo.add_argument("--shared", type=Path, required=True, help="the shared/ folder (conformance data)")
    demo.add_argument("--out", type=Path, required=True, help="output bag directory (replaced if a bag)")
    demo.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    kitti = sub.add_parser("kitti00", help="one odometry bag per consecutive kitti00_sample pair (GT on /tf)")
    k360 = sub.add_parser("kitti360", help="a bag of the raw KITTI-360 sweeps at 10 Hz (no GT)")
    k360.add_argument("--count", type=int, default=0, help="first N sweeps (0 = all 50)")
    for sub_parser in (kitti, k360):
        sub_parser.add_argument("--shared", type=Path, required=True, help="the shared/ folder")
        sub_parser.add_argument("--out", type=Path, required=True, help="output directory / bag")
    args = parser.parse_args(argv)
    try:
        if args.command == "3dmatch-demo":
            n = write_pair_bag(args.out, demo_pairs(args.shared), storage=args.storage, overwrite=True)
            print(f"wrote {n} pairs to {args.out}")
        elif args.command == "kitti00":
            for path in write_kitti00_bags(args.shared, args.out):
                print(f"wrote {path}")
        else:
            n = write_kitti360_bag(args.shared, args.out, args.count)
            print(f"wrote {n} sweeps to {args.out}")
    except (ValueError, OSError) as err:  # BagError, DataFileError: both name the file
        parser.exit(2, f"error: {err}\n")
    return 0


KITTI_FRAME, KITTI_WORLD = "velodyne", "world"


def write_kitti00_bags(shared: PathLike, out_dir: PathLike) -> list[Path]:
    """One odometry bag per consecutive kitti00_sample pair (scans on /points in frame ``velodyne`` at
    10 Hz, ground truth world -> velodyne on /tf); returns the bag paths."""
    from msg_tools.real_sweeps import kitti00_pairs

    paths = []
    for name, scans, poses in kitti00_pairs(shared):
        path = Path(out_dir) / name
        write_sequence_bag(path, scans, poses, overwrite=True, sensor_frame=KITTI_FRAME, world_frame=KITTI_WORLD)
        paths.append(path)
    return paths


def write_kitti360_bag(shared: PathLike, out: PathLike, count: int = 0) -> int:
    """The raw KITTI-360 sweeps on /points (frame ``velodyne``, 10 Hz, no ground truth); returns the count."""
    from msg_tools.real_sweeps import kitti360_sweeps

    n = 0
    with BagWriter(out, "mcap", overwrite=True) as bag:
        for k, scan in enumerate(kitti360_sweeps(shared, count)):
            stamp = DEFAULT_START_NS + k * 100_000_000
            bag.write("/points", create_cloud_xyz32(_header(KITTI_FRAME, stamp), scan))
            n += 1
    return n


if __name__ == "__main__":
    raise SystemExit(main())
