"""Record the poses the default pipeline gives on a handful of real inputs (issue #26's before/after check).

Runs the processing behind the ``registrar`` node with its defaults (bundled weights, ``profile: auto`` in pair
mode, ``lidar`` in odometry mode; CPU, 2 threads) on:

* seven pairs of the two 3DMatch test scenes of ``../shared/data/3dmatch_real`` (:data:`REAL_PAIRS`; the last one
  a fragment of another scene, which the acceptance rule refuses);
* the pairs of ``bags/3dmatch_demo`` and ``bags/synthetic_pairs``;
* the two consecutive ``kitti00_sample`` pairs;
* odometry over the first :data:`ODOMETRY_SWEEPS` KITTI-360 sweeps (10 Hz stamps), with ``local_map`` and, over
  the first :data:`SCAN_TO_SCAN_SWEEPS` of them, ``scan_to_scan``.

and writes, per pair / scan, the status, where the pose came from and the pose itself (pair: source -> target;
odometry: the scan's pose in the odometry frame) to ``test/data/reference_poses.json``.
``test/test_reference_poses.py`` recomputes them with the code of the day and compares within stated tolerances.

    python benchmarks/record_reference_poses.py [--shared ../shared] [--out test/data/reference_poses.json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_core.inference.records import Cloud  # noqa: E402

OUT = REPO / "test" / "data" / "reference_poses.json"
BAGS = ("3dmatch_demo", "synthetic_pairs")
HOTEL3 = "sun3d-hotel_umd-maryland_hotel3"
LAB_HJ = "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika"
#: (name, source scene, source fragment, target scene, target fragment): 3DMatch pairs of both test scenes (two
#: of them confirmed by the reverse registration, two refused) and a fragment of hotel3 onto one of mit_lab_hj
REAL_PAIRS = (("hotel3_1_0", HOTEL3, 1, HOTEL3, 0), ("hotel3_14_10", HOTEL3, 14, HOTEL3, 10),
              ("hotel3_13_11", HOTEL3, 13, HOTEL3, 11), ("hotel3_16_10", HOTEL3, 16, HOTEL3, 10),
              ("lab_hj_10_0", LAB_HJ, 10, LAB_HJ, 0), ("lab_hj_27_0", LAB_HJ, 27, LAB_HJ, 0),
              ("hotel3_8_on_lab_hj_33", HOTEL3, 8, LAB_HJ, 33))
ODOMETRY_SWEEPS = 10
SCAN_TO_SCAN_SWEEPS = 4
PERIOD_NS = 100_000_000
THREADS = 2


def _pairs(shared: Path) -> Iterator[tuple[str, Cloud, Cloud]]:
    """(name, source, target) of every pair input, in a fixed order."""
    from msg_tools.bags import read_messages
    from msg_tools.pointcloud2 import read_xyz
    from msg_tools.real_sweeps import kitti00_pairs
    from regtr_core.training.datasets.scene_fragments import SceneFragments

    root = shared / "data" / "3dmatch_real"
    scenes = {name: SceneFragments.load(root, name) for name in (HOTEL3, LAB_HJ)}
    for name, src_scene, src, tgt_scene, tgt in REAL_PAIRS:
        yield (name, Cloud(scenes[src_scene].fragment(src), 0, "src"),
               Cloud(scenes[tgt_scene].fragment(tgt), 0, "tgt"))
    for bag in BAGS:
        clouds: dict[str, list[Cloud]] = {"/source/points": [], "/target/points": []}
        for topic, _, msg in read_messages(REPO / "bags" / bag, list(clouds)):
            clouds[topic].append(Cloud(read_xyz(msg, skip_nans=True), 0, msg.header.frame_id))
        for k, (source, target) in enumerate(zip(clouds["/source/points"], clouds["/target/points"])):
            yield f"{bag}_{k}", source, target
    for name, (target, source), _ in kitti00_pairs(shared):
        yield name, Cloud(source, 0, "src"), Cloud(target, 0, "tgt")


def _entry(name: str, record: Any, pose: Optional[np.ndarray]) -> dict[str, Any]:
    return {"name": name, "status": record.status, "pose_source": record.pose_source,
            "reverse_confirmed": bool(record.reverse_confirmed),
            "pose": None if pose is None else np.asarray(pose, dtype=np.float64).round(10).tolist()}


def pair_poses(shared: Path) -> list[dict[str, Any]]:
    """One entry per pair (status, pose_source, reverse_confirmed, pose (4, 4) source -> target or None)."""
    from regtr_core import Registrar

    pipeline = Pipeline(Registrar.default(profile="auto"), PipelineConfig())
    out = []
    for name, source, target in _pairs(shared):
        pipeline.reset()  # each pair's seeded subsampling independent of the others
        record = pipeline.register_pair(source, target)
        out.append(_entry(name, record, record.pose))
    return out


def odometry_poses(shared: Path) -> list[dict[str, Any]]:
    """One entry per scan and method (``local_map``, ``scan_to_scan``): status, pose_source and the scan's pose
    (4, 4) in the odometry frame (the first scan's frame)."""
    from msg_tools.real_sweeps import kitti360_sweeps
    from regtr_core import Registrar

    registrar = Registrar.default(profile="lidar")
    sweeps = kitti360_sweeps(shared, ODOMETRY_SWEEPS)
    out = []
    for method, count in (("local_map", ODOMETRY_SWEEPS), ("scan_to_scan", SCAN_TO_SCAN_SWEEPS)):
        pipeline = Pipeline(registrar, PipelineConfig(odometry_method=method))
        for k, sweep in enumerate(sweeps[:count]):
            record = pipeline.odometry_step(Cloud(sweep, (k + 1) * PERIOD_NS, "velodyne"))
            pose = None if record.odometry is None else record.odometry.pose
            out.append(_entry(f"{method}_{k}", record, pose))
    return out


def reference_poses(shared: Path) -> dict[str, list[dict[str, Any]]]:
    """``{"pairs": pair_poses, "odometry": odometry_poses}`` with the node's defaults on CPU, 2 threads."""
    import torch

    torch.set_num_threads(THREADS)
    return {"pairs": pair_poses(shared), "odometry": odometry_poses(shared)}


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(reference_poses(args.shared), indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
