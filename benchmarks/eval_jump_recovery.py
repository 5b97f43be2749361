"""Jump recovery of the default odometry on real streams with a block of sweeps removed (docs/ODOMETRY.md,
"Jump recovery").

    .venv/bin/python benchmarks/eval_jump_recovery.py [--plot docs/figures/jump_recovery.png] [STREAM ...]

For each stream (the 50 consecutive KITTI-360 HDL-64 sweeps; the first keyframes of the Ouster
``new_Riverside02_bag_281`` and the Livox ``HKU_MB_2020-09-20-13-34-51_bag`` lidar_keyframes sequences) the
odometry (``Pipeline.odometry_step``, bundled weights, default parameters, 10 Hz stamps) first runs on the full
stream: the reference trajectory (there is no ground truth for kitti360_sweeps). Then, on a fresh pipeline, the
same stream with the sweeps after ``last`` removed up to a jump of 5, 10, 20 m (the block length chosen from the
reference trajectory) and the stamps going on as if nothing were missing; separately with every later sweep
turned by 90 deg about the sensor z axis (no block and a 10 m block: the pose after it is the reference composed
with the turn), beyond the requirement a 30 m jump, and a scan of an unrelated place inserted (a lidar_keyframes
scan in the KITTI-360 stream, a KITTI-360 sweep in the keyframe streams) that must be refused.

Per case: the jump, sweeps until recovery (1 = the first sweep after the jump), the worst position / rotation
error from then on against the reference's own pose of those sweeps, wrong relocalisations (an accepted pose
more than 0.5 m off, or the unrelated scan accepted), refused scans after the jump (predicted and flagged), the
recovering step's time and the pose sources (stderr: why each refused scan was refused). Writes a PNG of the
trajectories with and without the jumps.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from msg_tools.real_sweeps import kitti360_sweeps, lidar_keyframes  # noqa: E402
from regtr_core.evaluation.jump_streams import (JumpCase, JumpScore, expected_pose, full_stream,  # noqa: E402
                                                jump_stream, pose_error, resume_for_jump, run_stream, score)
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402

OUSTER, LIVOX = "new_Riverside02_bag_281", "HKU_MB_2020-09-20-13-34-51_bag"
JUMPS_M = (5.0, 10.0, 20.0, 30.0)
AFTER = 10  # sweeps kept after the jump


KITTI360 = "kitti360_sweeps"
STREAMS = (KITTI360, OUSTER, LIVOX)


def stream(name: str) -> tuple[list[np.ndarray], int, np.ndarray]:
    """(sweeps, last sweep before the jump, an unrelated scan) of stream ``name`` (one of STREAMS)."""
    if name == KITTI360:
        return kitti360_sweeps(SHARED), 9, lidar_keyframes(SHARED, OUSTER)[0][0]
    return lidar_keyframes(SHARED, name)[0][:40], 9, kitti360_sweeps(SHARED, 1)[0]


def cases(reference: list[np.ndarray], last: int, foreign: np.ndarray) -> list[JumpCase]:
    """The jump cases of one stream (module docstring)."""
    positions = np.array([pose[:3, 3] for pose in reference])
    out = [JumpCase(f"{metres:g} m", last, resume_for_jump(positions, last, metres), AFTER) for metres in JUMPS_M]
    return out + [JumpCase("90 deg yaw, no block", last, last + 1, AFTER, yaw_deg=90.0),
                  JumpCase("90 deg yaw, 10 m", last, resume_for_jump(positions, last, 10.0), AFTER, yaw_deg=90.0),
                  JumpCase("unrelated scan inserted", last, last + 1, AFTER, foreign=foreign)]


def row(stream: str, case: JumpCase, result: JumpScore) -> str:
    """One table row."""
    recovered = "never" if result.recovered_after is None else str(result.recovered_after)
    if result.restarted_after is not None:
        recovered += f" (map restarted at {result.restarted_after})"
    error = ("-" if result.recovered_after is None else
             f"{result.max_error_m:.3f} / {result.max_error_deg:.2f}")
    latency = "-" if result.recovered_after is None else f"{result.recovery_ms / 1e3:.1f}"
    jump = "-" if case.foreign is not None else f"{result.jump_m:.1f} m / {result.jump_deg:.0f} deg"
    return (f"| {stream} | {case.name} | {jump} | {case.resume - case.last - 1} | {recovered} | {error} | "
            f"{result.wrong} | {result.flagged} | {latency} | {', '.join(result.sources[:3])} |")


def plot(path: Path, runs: list[tuple[str, list[np.ndarray], list[tuple[JumpCase, list, list]]]]) -> None:
    """Per stream: x-y of the reference trajectory and of each jump run (top), and each run's position error
    against the reference for the scans after the jump (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(runs), figsize=(5.5 * len(runs), 9), squeeze=False)
    for column, (name, reference, results) in enumerate(runs):
        top, bottom = axes[0][column], axes[1][column]
        ref = np.array([pose[:3, 3] for pose in reference])
        top.plot(ref[:, 0], ref[:, 1], "k-", lw=4, alpha=0.3, label="full stream (reference)")
        for case, items, records in results:
            xy = np.array([r.odometry.pose[:3, 3] for r in records])
            top.plot(xy[:, 0], xy[:, 1], ".-", ms=4, lw=1, label=case.name)
            errors = [pose_error(r.odometry.pose, expected_pose(reference, item.index, case))[0]
                      for item, r in zip(items, records) if item.after_jump and item.index is not None]
            bottom.semilogy(range(1, len(errors) + 1), np.maximum(errors, 1e-3), ".-", label=case.name)
        bottom.axhline(0.2, color="g", ls="--", lw=1, label="0.2 m")
        bottom.axhline(0.5, color="r", ls=":", lw=1, label="0.5 m (wrong if accepted)")
        top.set(title=name, xlabel="x (m)", ylabel="y (m)")
        top.axis("equal")
        top.legend(fontsize=7)
        bottom.set(xlabel="sweep after the jump", ylabel="position error vs reference (m)")
        bottom.legend(fontsize=7)
    fig.suptitle("Odometry through a jump (sweeps removed, stamps going on)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plot", type=Path, default=REPO / "docs" / "figures" / "jump_recovery.png")
    parser.add_argument("streams", nargs="*", help=f"stream names (default: all of {', '.join(STREAMS)})")
    args = parser.parse_args()
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(2)
    registrar = Registrar.default(profile="lidar")  # odometry: the node's profile
    started = time.time()
    print("| stream | case | jump | sweeps removed | recovered at sweep | max error after m / deg | wrong "
          "relocalisations | refused after the jump | recovery step s | pose sources after the jump |\n"
          "|---|---|---|---:|---:|---:|---:|---:|---:|---|")
    runs = []
    for name in args.streams or STREAMS:
        sweeps, last, foreign = stream(name)
        reference = [r.odometry.pose for r in run_stream(Pipeline(registrar, PipelineConfig()).odometry_step,
                                                         full_stream(sweeps))]
        results = []
        for case in cases(reference, last, foreign):
            items = jump_stream(sweeps, case)
            with tqdm(total=len(items), desc=f"{name[:20]}: {case.name}", unit="scan", file=sys.stderr) as bar:
                records = run_stream(Pipeline(registrar, PipelineConfig()).odometry_step, items, progress=bar.update)
            print(row(name, case, score(items, records, reference, case)), flush=True)
            for position, (item, record) in enumerate(zip(items, records)):
                if item.after_jump and record.status != "accepted":  # why, for the docs
                    print(f"  {case.name}, scan {position}: {record.reason}", file=sys.stderr)
            results.append((case, items, records))
        runs.append((name, reference, results))
    plot(args.plot, runs)
    print(f"\n{time.time() - started:.0f} s; plot: {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
