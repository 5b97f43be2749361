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
from typing import Any, Iterable, NamedTuple, Optional, Sequence, Union

import numpy as np

from msg_tools.bags import BagWriter, from_rclpy, typestore
from msg_tools.errors import BagError, DataFileError
from msg_tools.pointcloud2 import create_cloud_xyz32
from msg_tools.transforms import fill_transform_msg

PathLike = Union[str, Path]
SRC_TOPIC, TGT_TOPIC, GT_TOPIC = "/source/points", "/target/points", "/ground_truth"
SRC_FRAME, TGT_FRAME = "src_camera", "tgt_camera"
DEFAULT_START_NS = 1_700_000_000 * 1_000_000_000  # fixed epoch so fixtures are reproducible
SECOND_NS = 1_000_000_000

MIT_LAB = "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika"
REAL_3DMATCH = Path("data") / "3dmatch_real"


class DemoPair(NamedTuple):
    """One pair of ``bags/3dmatch_demo``: source = fragment ``cloud_bin_<src>``, target = ``cloud_bin_<tgt>``
    (src < tgt). The benchmark lists hold it as ``i = src, j = tgt`` with the pose mapping j into i, so the
    bag's ground truth (source -> target) is that pose inverted."""

    scene: str
    src: int
    tgt: int
    benchmark: str                    # "3DMatch" | "3DLoMatch": the pair list holding it
    info_entry: Optional[int] = None  # entry of conformance data/3dmatch_info/test_<benchmark>_info.pkl;
    #                                   None: read from data/3dmatch_real (npz + benchmarks/.../gt.log)


# Only pairs no model was trained on: redkitchen is no 3dmatch_real scene, hotel3 and mit_lab_hj are its two
# test scenes (test_bags checks the scenes against regtr_core.training.datasets.threedmatch_real.TRAIN_SCENES). The
# mit_lab_hj pairs are, in each list, the first gt.log pair the 3DMatch protocol scores (j - i > 1, not the
# first stored pair) that the other list does not also hold.
DEMO_PAIRS = (
    DemoPair("7-scenes-redkitchen", 0, 5, "3DMatch", 4),
    DemoPair("sun3d-hotel_umd-maryland_hotel3", 8, 15, "3DMatch", 1210),
    DemoPair(MIT_LAB, 0, 8, "3DMatch"),
    DemoPair(MIT_LAB, 0, 7, "3DLoMatch"),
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
    """The :data:`DEMO_PAIRS`, in order: (src (N,3) float32, tgt (M,3) float32, T_src_to_tgt 4x4)."""
    infos: dict = {}
    scenes: dict = {}
    return [_conformance_pair(Path(shared) / "conformance" / "data", pair, infos) if pair.info_entry is not None
            else _real_pair(Path(shared) / REAL_3DMATCH, pair, scenes) for pair in DEMO_PAIRS]


def _conformance_pair(data: Path, pair: DemoPair, infos: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pair of the conformance demo fragments; its info pickle entry lists it reversed (tgt -> src)."""
    from regtr_core.errors import PointCloudFileError
    from regtr_core.pointcloud_io import load_info_pickle, load_points  # numpy-only, restricted unpicklers

    info_name, entry = f"test_{pair.benchmark}_info.pkl", pair.info_entry
    try:
        if info_name not in infos:
            infos[info_name] = load_info_pickle(data / "3dmatch_info" / info_name)
    except PointCloudFileError as err:
        raise BagError(str(err)) from err
    info = infos[info_name]
    listed_src, listed_tgt = info["src"][entry], info["tgt"][entry]
    if not (listed_src.endswith(f"{pair.scene}/cloud_bin_{pair.tgt}.pth")
            and listed_tgt.endswith(f"{pair.scene}/cloud_bin_{pair.src}.pth")):
        raise BagError(f"{info_name} entry {entry} is {listed_src} -> {listed_tgt}, not the "
                       f"reversed demo pair {pair.scene} {pair.src} -> {pair.tgt}")
    t_listed = np.eye(4)
    t_listed[:3, :3] = np.asarray(info["rot"][entry], dtype=np.float64)
    t_listed[:3, 3] = np.asarray(info["trans"][entry], dtype=np.float64).reshape(3)
    folder = data / "indoor" / "test" / pair.scene
    try:
        src = load_points(folder / f"cloud_bin_{pair.src}.pth")
        tgt = load_points(folder / f"cloud_bin_{pair.tgt}.pth")
    except PointCloudFileError as err:
        raise BagError(str(err)) from err
    return src, tgt, np.linalg.inv(t_listed)  # listed maps tgt -> src: invert


def _real_pair(root: Path, pair: DemoPair, scenes: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pair of the ``3dmatch_real`` layout: fragments from ``<scene>.npz``; ground truth = the inverse of
    its ``gt.log`` pose (fragment tgt into src), which must agree with the npz fragment poses."""
    from regtr_core.training.datasets.scene_fragments import SceneFragments  # numpy only, like regtr_core.evaluation.metrics
    from regtr_core.evaluation.metrics import invert_poses, read_gt_log

    npz = root / f"{pair.scene}.npz"
    log_path = root / "benchmarks" / pair.benchmark / pair.scene / "gt.log"
    try:
        if pair.scene not in scenes:
            scenes[pair.scene] = SceneFragments.load(root, pair.scene)
        scene = scenes[pair.scene]
        src, tgt = scene.fragment(pair.src), scene.fragment(pair.tgt)
        gt = read_gt_log(log_path)
    except KeyError as err:  # a fragment the scene lacks
        raise DataFileError(f"{npz}: {err.args[0]}") from err
    except (ValueError, OSError) as err:  # missing or malformed npz / gt.log (the message names it)
        raise DataFileError(f"cannot read the demo pair {pair.scene} {pair.src} -> {pair.tgt}: {err}") from err
    hits = np.flatnonzero(np.all(gt.pairs == (pair.src, pair.tgt), axis=1))
    if not len(hits):
        raise DataFileError(f"{log_path} does not list the demo pair {pair.src} {pair.tgt}")
    listed = gt.matrices[hits[0]]
    if not np.allclose(listed, scene.relative_pose(pair.src, pair.tgt), atol=1e-4):
        raise DataFileError(f"{log_path}: the pose of {pair.src} {pair.tgt} disagrees with the poses in {npz}")
    return src, tgt, invert_poses(listed)  # listed maps tgt -> src: invert


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m msg_tools.record", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("3dmatch-demo", help="write the 3DMatch demo pairs bag")
    demo.add_argument("--shared", type=Path, required=True,
                      help="the shared/ folder (conformance data, data/3dmatch_real)")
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
