"""Robustness benchmark of the registrar node: N hostile PointCloud2 messages (default 10,000, all kinds of
``regtr_ros.fuzz``) interleaved with valid pairs, over real DDS on loopback.

    ROS_DOMAIN_ID=47 python benchmarks/bench_robustness.py [--hostile 10000] [--rounds 10] [--checkpoint CK --config C]

Prints a table: messages sent per kind, what the node counted (bad messages, invalid jobs, processed), valid
pairs answered and correct (== Registrar.register on the same clouds), node RSS, wall time; writes it to
docs/robustness.md with the machine and command when ``--write-doc`` is given. Default weights: the ModelNet
conformance weights generated from ../shared (fast; correctness of the node, not of the model, is measured).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from regtr_ros.shared_data import SHARED, conformance_weights  # noqa: E402
from regtr_ros.fuzz import publish_hostile  # noqa: E402
from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402

SEC = 1_000_000_000
NODE = "registrar_bench"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hostile", type=int, default=10_000)
    parser.add_argument("--rounds", type=int, default=10, help="valid pairs (one after each hostile batch)")
    parser.add_argument("--checkpoint", default="")
    parser.add_argument("--config", default="modelnet")
    parser.add_argument("--write-doc", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "47")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import torch
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from scipy.spatial.transform import Rotation
    from sensor_msgs.msg import PointCloud2

    from regtr_core import Registrar

    torch.set_num_threads(2)
    checkpoint = args.checkpoint or str(conformance_weights(SHARED, "modelnet"))
    z = np.load(SHARED / "conformance" / "expected" / "modelnet_pair0_seed1234.npz")
    src, tgt = z["src_xyz"], z["tgt_xyz"]
    registrar = Registrar.from_checkpoint(checkpoint, config=args.config)
    params = {"checkpoint": checkpoint, "config": args.config, "device": "cpu", "num_threads": 2,
              "acceptance.min_confidence": 0.0, "acceptance.min_inlier_keypoints": 0,
              "input.qos_reliability": "reliable"}
    per_round = args.hostile // args.rounds
    rng = np.random.default_rng(0)
    kinds_total: dict[str, int] = {}
    answered = correct = 0
    t0 = time.monotonic()
    log = Path(tempfile.mkdtemp(prefix="bench_robustness_")) / "node.log"
    with NodeProcess(params, NODE, log_path=log) as proc, ClientSession("bench_robustness") as s:
        s.wait_for_node(proc)
        rss = psutil.Process(proc.proc.pid)
        rec = Recorder(s.node, output_topics("pair", NODE))
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # every hostile message arrives
        pubs = [s.node.create_publisher(PointCloud2, t, qos) for t in ("/source/points", "/target/points")]
        s.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 20.0)
        rss_start = rss.memory_info().rss
        for k in tqdm(range(args.rounds), desc="rounds"):
            kinds = publish_hostile(pubs, rng, per_round, (1000 + k * 10 * per_round) * SEC,
                                    pause=lambda: s.spin_until(lambda: False, 0.02), burst=10)
            for name, n in kinds.items():
                kinds_total[name] = kinds_total.get(name, 0) + n
            stamp = (10 ** 7 + k) * SEC
            pair = (src, tgt @ Rotation.from_euler("z", 10 * k, degrees=True).as_matrix().T.astype(np.float32))
            pubs[0].publish(cloud_msg(pair[0], stamp, "src"))
            pubs[1].publish(cloud_msg(pair[1], stamp, "tgt"))

            def answer():
                return [m for m in rec.on(f"/{NODE}/transform") if stamp_to_ns(m.header.stamp) == stamp]
            if s.spin_until(lambda: answer() or not proc.alive(), 120.0) and answer():
                answered += 1
                pose = pose_from_msg(answer()[0].transform)
                correct += int(np.allclose(pose, registrar.register(*pair).pose, atol=2e-4))
            if not proc.alive():
                break
        s.spin_until(lambda: False, 2.0)
        diag = rec.diagnostics(NODE)
        alive = proc.alive()
        rss_end = rss.memory_info().rss if alive else 0
    wall = time.monotonic() - t0
    rows = [("hostile messages sent", sum(kinds_total.values()))]
    rows += [(f"  {name}", n) for name, n in sorted(kinds_total.items())]
    rows += [("node: received (source + target, incl. valid and hostile pairs)", int(diag.get("count/received_source", 0)) +
              int(diag.get("count/received_target", 0))),
             ("node: bad messages", diag.get("count/bad_messages", "?")),
             ("node: invalid jobs (decodable hostile pairs)", diag.get("count/invalid", "?")),
             ("node: processed jobs", diag.get("count/processed", "?")),
             ("node: errors", diag.get("count/errors", "?")),
             ("valid pairs sent / answered / correct", f"{args.rounds} / {answered} / {correct}"),
             ("node alive at the end", alive),
             ("node RSS start -> end (MiB)", f"{rss_start / 2**20:.0f} -> {rss_end / 2**20:.0f}"),
             ("wall time (s)", f"{wall:.1f}")]
    table = "| quantity | value |\n|---|---:|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)
    print(table)
    if args.write_doc:
        cmd = "ROS_DOMAIN_ID=47 .venv/bin/python benchmarks/bench_robustness.py " + " ".join(sys.argv[1:])
        (REPO / "docs" / "robustness.md").write_text(
            f"# Node robustness benchmark\n\nMachine: {platform.node()} ({platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} CPUs, shared), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n\n"
            f"Command: `{cmd}`\n\n{table}\n")
    return 0 if alive and correct == args.rounds else 1


if __name__ == "__main__":
    sys.exit(main())
