"""``make demo`` / ``regtr-demo``: the registrar node, live, on the bundled pair bags.

Starts ``registrar`` with the bundled weights (``--profile``, default auto: each pair's model picked from
its clouds, :mod:`regtr_core.inference.profiles`) and live-replays each bag into it (lock-step, real DDS on
loopback): by default ``bags/3dmatch_demo`` (four real 3DMatch fragment pairs of scenes no bundled model
was trained on) and ``bags/synthetic_pairs`` (held-out procedural depth fragments and LiDAR sweeps). It records everything
the node publishes and prints, per bag, one row per pair: accepted/rejected, the method that produced the pose
(``pose_source``: the network or the classical fallback), rotation error (deg) and translation error (m) against
the bag's ``/ground_truth`` (for a refused pair: of the pose it refused, from the diagnostics' ``last/pose``),
confidence and the node's latency (arrival of the pair -> result). When the bundled weights of the profile
(regtr_core/weights/lidar.pth, rgbd.pth) are not installed yet it says so and uses the best weights
available, naming them: ``--checkpoint`` / ``$REGTR_DEMO_CHECKPOINT``, else the deterministic
*untrained* conformance weights generated from ../shared (the pipeline runs end to end, the poses are
meaningless).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence


from msg_tools.bags import bag_info, read_messages
from regtr_core.allocator import reuse_freed_memory
from regtr_core.evaluation.metrics import relative_rotation_error, relative_translation_error
from regtr_core.inference.profiles import AUTO, PROFILES, add_profile_argument
from regtr_ros.bag_replay import run_live
from regtr_ros.diagnostics import parse_values, pose_from_text
from regtr_ros.live import use_large_data_profile
from regtr_ros.messages import pose_from_msg, stamp_to_ns
from regtr_ros.parameters import ACCEPTANCE_OFF, DEFAULTS
from regtr_ros.shared_data import REPO, SHARED, conformance_weights

DEFAULT_BAGS = (REPO / "bags" / "3dmatch_demo", REPO / "bags" / "synthetic_pairs")


def choose_weights(checkpoint: str, config: str, shared: Path, profile: str = AUTO) -> tuple[str, str, str]:
    """(checkpoint parameter, config parameter, sentence naming the weights) for bundled ``profile``. The
    untrained fallback sentence starts with "bundled weights ... are not installed"."""
    if checkpoint:
        return checkpoint, config, f"weights: {checkpoint} (given)"
    paths = [PROFILES[name] for name in (PROFILES if profile == AUTO else (profile,))]
    missing = [str(path) for path in paths if not path.is_file()]
    if not missing:
        return "", "", f"weights: bundled, profile {profile} ({', '.join(map(str, paths))})"
    note = f"bundled weights {', '.join(missing)} are not installed yet; "
    env = os.environ.get("REGTR_DEMO_CHECKPOINT", "")
    if env:
        return env, os.environ.get("REGTR_DEMO_CONFIG", config), note + f"using $REGTR_DEMO_CHECKPOINT = {env}"
    if not (shared / "conformance" / "make_weights.py").is_file():
        raise FileNotFoundError(note + f"and no fallback: {shared} has no conformance/make_weights.py; "
                                       "pass --checkpoint")
    path = conformance_weights(shared)
    return str(path), "3dmatch", note + (f"using the best available: the UNTRAINED conformance weights {path} "
                                         "(3dmatch layout, seed 1234) - the pipeline runs end to end, the poses "
                                         "are not meaningful")


def _messages(bag: Path, topic: str) -> list:
    """Messages of ``topic`` ([] when the bag has none, e.g. no pair was accepted)."""
    return [m for _, _, m in read_messages(bag, [topic])] if topic in bag_info(bag).topics else []


def pair_table(in_bag: Path, out_bag: Path, node_name: str = "registrar") -> list[dict]:
    """One row per ground-truth pair of ``in_bag`` with the node's outcome recorded in ``out_bag``."""
    gt = {stamp_to_ns(m.header.stamp): pose_from_msg(m.transform) for m in _messages(in_bag, "/ground_truth")}
    est = {stamp_to_ns(m.header.stamp): pose_from_msg(m.transform)
           for m in _messages(out_bag, f"/{node_name}/transform")}
    outcome = {}
    for msg in _messages(out_bag, "/diagnostics"):
        for status in msg.status:
            kv = parse_values(status)
            if status.name.startswith(f"{node_name}:") and "last/source_stamp_ns" in kv:
                outcome[int(kv["last/source_stamp_ns"])] = kv
    rows = []
    for stamp in sorted(gt):
        kv = outcome.get(stamp, {})
        row = {"stamp": stamp * 1e-9, "status": kv.get("last/status", "no answer"),
               "pose_source": kv.get("last/pose_source", ""), "confidence": float(kv.get("last/confidence", "nan")),
               "latency_ms": float(kv.get("last/latency_ms", "nan")), "rre_deg": float("nan"), "rte_m": float("nan")}
        # the published pose, else the refused one the diagnostics carry: was the rule right to refuse it?
        pose = est.get(stamp, pose_from_text(kv.get("last/pose", "")))
        if pose is not None:
            row["rre_deg"] = float(relative_rotation_error(gt[stamp], pose))
            row["rte_m"] = float(relative_translation_error(gt[stamp], pose))
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of :func:`pair_table` rows; a refused pair's errors are those of the pose it refused."""
    lines = ["| pair | stamp (s) | status | pose from | RRE (deg) | RTE (m) | confidence | latency (ms) |",
             "|---:|---:|---|---|---:|---:|---:|---:|"]
    for i, r in enumerate(rows):
        lines.append(f"| {i} | {r['stamp']:.3f} | {r['status']} | {r['pose_source'] or '-'} | {r['rre_deg']:.2f} | "
                     f"{r['rte_m']:.3f} | {r['confidence']:.3f} | {r['latency_ms']:.0f} |")
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="regtr-demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--bag", type=Path, action="append",
                        help="pair bag to replay (repeatable; default: bags/3dmatch_demo and bags/synthetic_pairs)")
    parser.add_argument("--out", type=Path, help="output folder (default: a temporary directory)")
    parser.add_argument("--checkpoint", default="")
    parser.add_argument("--config", default="")
    add_profile_argument(parser)
    parser.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    parser.add_argument("--shared", type=Path, default=SHARED)
    args = parser.parse_args(argv)
    reuse_freed_memory()
    bags = args.bag or list(DEFAULT_BAGS)
    try:
        checkpoint, config, sentence = choose_weights(args.checkpoint, args.config, args.shared, args.profile)
    except (FileNotFoundError, subprocess.CalledProcessError) as err:
        print(f"regtr-demo: {err}", file=sys.stderr)
        return 1
    print(sentence, flush=True)
    missing = [b for b in bags if not (b / "metadata.yaml").is_file()]
    if missing:
        print(f"regtr-demo: demo bag {missing[0]} not found (regenerate it: see bags/README.md)", file=sys.stderr)
        return 1
    out_root = args.out or Path(tempfile.mkdtemp(prefix="regtr_demo_"))
    values = dict(DEFAULTS, checkpoint=checkpoint, config=config, profile=args.profile, device=args.device)
    if "UNTRAINED" in sentence:  # untrained weights never pass the acceptance rule: show the poses anyway
        values.update(ACCEPTANCE_OFF)
        sentence += "; acceptance rule disabled (acceptance.* 0 = off)"
    use_large_data_profile()
    report, answered = [sentence], True
    for bag in bags:
        out = out_root / f"{bag.name}_outputs"
        print(f"starting registrar and replaying {bag} live (lock-step) ...", flush=True)
        try:
            handled = run_live(bag, out, values, ["/source/points", "/target/points"], rate=0.0)
        except (RuntimeError, ValueError, OSError) as err:
            print(f"regtr-demo: {err}", file=sys.stderr)
            return 1
        rows = pair_table(bag, out)
        answered &= all(r["status"] != "no answer" for r in rows)
        ok = sum(r["status"] == "accepted" and r["rre_deg"] < 15 and r["rte_m"] < 0.3 for r in rows)
        report.append(f"bag {bag.name}: node handled {handled} pairs, {ok} of {len(rows)} accepted within "
                      f"RRE < 15 deg / RTE < 0.3 m; outputs recorded in {out}\n\n{format_table(rows)}")
    text = "\n\n".join(report)
    print(f"\n{text}")
    (out_root / "demo_table.md").write_text(text + "\n")
    return 0 if answered else 1


if __name__ == "__main__":
    sys.exit(main())
