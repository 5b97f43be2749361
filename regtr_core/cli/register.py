"""``regtr-register``: register two point-cloud files as the node's pair mode does and print the 4x4 pose.

    regtr-register SRC TGT [--checkpoint CK] [--config NAME|YAML] [--profile auto|lidar|rgbd]
                   [--device cpu|cuda|auto] [--voxel-size V] [--refine auto|on|off] [--not-sensor-frames]
                   [--json OUT]

SRC and TGT: .ply, .pcd, .npy, .npz or 3DMatch .pth fragments (``regtr_core.pointcloud_io``).
Without ``--checkpoint`` the bundled model of ``--profile`` (``Registrar.default``; auto = picked from the
clouds, :mod:`regtr_core.inference.profiles`) is used; an official-layout checkpoint needs ``--config`` (preset name ``3dmatch`` / ``modelnet`` or a yaml file).
The registration is the node's pair mode on the whole files (``PairRegistration.register_pair``: the network, the
acceptance rule and, for a refused pose, the classical fallback); the output says whether the rule accepts the pose,
why not, and which method produced it (``pose_source``). The printed pose maps SRC points into the TGT frame
(``x_tgt = R x_src + t``), in the files' units.  Exit codes: 0 success, 2 unusable input (file, checkpoint, config, point cloud).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from regtr_core.allocator import reuse_freed_memory
from regtr_core.errors import PointCloudFileError
from regtr_core.pointcloud_io import SUFFIXES, load_points
from regtr_core.inference.profiles import add_profile_argument
from regtr_core.inference.refine import REFINE_MODES

EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``regtr-register``."""
    parser = argparse.ArgumentParser(
        prog="regtr-register",
        description="Register SRC onto TGT with REGTR; prints the 4x4 pose (SRC -> TGT) and timings.")
    parser.add_argument("src", type=Path, help=f"source cloud ({', '.join(SUFFIXES)})")
    parser.add_argument("tgt", type=Path, help="target cloud (same formats)")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="checkpoint file (our format or the official one); default: bundled model")
    parser.add_argument("--config", default=None,
                        help="preset name (3dmatch, modelnet) or yaml file; needed for official checkpoints")
    add_profile_argument(parser)
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"), help="torch device")
    parser.add_argument("--voxel-size", type=float, default=None,
                        help="first voxel size in the files' units; rescales the input so that it "
                             "matches the model's first_subsampling_dl (default: model's own rule)")
    parser.add_argument("--refine", default="auto", choices=REFINE_MODES,
                        help="ICP refinement of the network's Kabsch pose (auto: as the checkpoint says; "
                             "on for the bundled model, off for official checkpoints)")
    parser.add_argument("--initial-guess", type=Path, default=None, metavar="POSE",
                        help="text file with a 4x4 source -> target pose (16 numbers, e.g. from a motion model); "
                             "the refinement polishes it next to the network's pose and keeps the better fit")
    parser.add_argument("--not-sensor-frames", dest="sensor_frames", action="store_false",
                        help="the clouds are not each in their sensor's frame (a map, object-centred shapes): the "
                             "refinement then chooses its pose without the free-space test")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT",
                        help="also write pose, timings and keypoint counts to this JSON file")
    return parser


def format_pose(pose: np.ndarray) -> str:
    """4x4 matrix, one row per line, fixed-point with 6 decimals."""
    return "\n".join(" ".join(f"{v: .6f}" for v in row) for row in pose)


def read_pose(path: Path) -> np.ndarray:
    """(4, 4) float64 pose from a text file holding 16 numbers (whitespace / comma separated, ``#``
    comments); ValueError naming the file otherwise (rigidity is checked by ``register``)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"cannot read pose file {path}: {exc}") from None
    values = [v for line in text.splitlines() for v in line.split("#")[0].replace(",", " ").split()]
    try:
        numbers = np.array([float(v) for v in values], dtype=np.float64)
    except ValueError:
        raise ValueError(f"pose file {path} holds something other than numbers") from None
    if numbers.size != 16:
        raise ValueError(f"pose file {path} must hold 16 numbers (a 4x4 matrix), found {numbers.size}")
    return numbers.reshape(4, 4)


def register_files(registrar: Any, src: np.ndarray, tgt: np.ndarray, args: argparse.Namespace,
                   guess: Optional[np.ndarray]) -> Any:
    """The pair registration of the node's pair mode (``PairRegistration``: acceptance rule, reverse confirmation,
    classical fallback) on the whole files (no subsampling), with ``--voxel-size`` / ``--refine`` /
    ``--not-sensor-frames``; with ``guess`` (4, 4) the motion-prior path instead (``register(..., initial_guess)``,
    no fallback). Returns the ``RegistrationRecord``; ValueError when the clouds cannot be registered."""
    from regtr_core.inference.pair_registration import PairRegistration
    from regtr_core.inference.pipeline_config import PipelineConfig
    from regtr_core.inference.records import Cloud

    if args.voxel_size is not None and not args.voxel_size > 0:
        raise ValueError(f"--voxel-size must be a positive number, got {args.voxel_size}")
    free_space_off = {} if args.sensor_frames else {"max_free_space_violation": 1.0}  # as docs/NODE.md says
    pairs = PairRegistration(registrar, PipelineConfig(max_points=0, voxel_size=args.voxel_size or 0.0,
                                                       refine=args.refine, sensor_frames=args.sensor_frames,
                                                       **free_space_off))
    clouds = Cloud(src, 0, str(args.src)), Cloud(tgt, 0, str(args.tgt))
    record = pairs.register_pair(*clouds) if guess is None else pairs.register(*clouds, initial_guess=guess)[0]
    if record.pose is None:
        raise ValueError(record.reason)
    return record


def _run(args: argparse.Namespace) -> dict[str, Any]:
    from regtr_core.inference.registrar import Registrar  # torch import only once the arguments are valid

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    src = load_points(args.src)
    tgt = load_points(args.tgt)
    timings["read_files"] = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    if args.checkpoint is None:
        if args.config is not None:
            raise ValueError("--config applies to --checkpoint only (the bundled model carries its own config)")
        registrar = Registrar.default(profile=args.profile, device=args.device)
    else:
        if not args.checkpoint.is_file():
            raise ValueError(f"checkpoint {args.checkpoint} does not exist")
        registrar = Registrar.from_checkpoint(args.checkpoint, config=args.config, device=args.device)
    timings["load_model"] = (time.perf_counter() - t0) * 1e3
    guess = None if args.initial_guess is None else read_pose(args.initial_guess)
    record = register_files(registrar, src, tgt, args, guess)
    result = record.result
    timings.update({k: float(v) for k, v in result.timings_ms.items()})
    timings.update({f"pair/{k}": float(v) for k, v in record.timings_ms.items() if "/" not in k})
    return {
        "status": record.status, "reason": record.reason,
        "src": str(args.src), "tgt": str(args.tgt),
        "checkpoint": str(args.checkpoint) if args.checkpoint is not None else "bundled",
        "profile": result.profile,
        "device": str(registrar.device),
        "num_points": [int(src.shape[0]), int(tgt.shape[0])],
        "num_keypoints": [int(result.src_keypoints.shape[0]), int(result.tgt_keypoints.shape[0])],
        "scale": float(result.scale),
        "pose": np.asarray(result.pose, dtype=np.float64).tolist(),
        "coarse_pose": np.asarray(result.coarse_pose, dtype=np.float64).tolist(),
        "refined": bool(result.refined),
        "pose_source": record.pose_source,
        "timings_ms": timings,
    }


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input)."""
    args = build_parser().parse_args(argv)
    reuse_freed_memory()
    try:
        report = _run(args)
    except (PointCloudFileError, ValueError, FileNotFoundError) as exc:
        # PointCloudFileError, RegistrationInputError and CheckpointMismatchError are ValueErrors
        print(f"regtr-register: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    verdict = report["status"] + (f" ({report['reason']})" if report["reason"] else "")
    print(f"pose (source -> target), {report['num_keypoints'][0]} / {report['num_keypoints'][1]} keypoints, "
          f"profile {report['profile']}, from {report['pose_source']}, {verdict}:")
    print(format_pose(np.asarray(report["pose"])))
    print("timings [ms]: " + ", ".join(f"{k} {v:.1f}" for k, v in report["timings_ms"].items()))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(report, indent=2) + "\n")
        except OSError as exc:
            print(f"regtr-register: error: cannot write {args.json}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
