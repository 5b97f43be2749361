"""Bag replay through the node's processing: the jobs a bag's messages form (:func:`jobs_of`, as the node pairs
them), in process (:func:`run_offline`: :mod:`regtr_core.inference.pipeline` + the node's message builders, no
DDS) or live (:func:`run_live`: the ``registrar`` node over DDS, lock-step or paced). Both write the node's output
topics to a bag with record time = header stamp. ``regtr-replay`` (:mod:`regtr_ros.cli.replay`) is the command.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Iterator, Optional

from tqdm import tqdm

from msg_tools.bags import BagWriter, read_messages
from msg_tools.sync import ApproximateTimeSynchronizer
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.records import RegistrationRecord
from regtr_ros import messages
from regtr_ros.diagnostics import Stats
from regtr_ros.messages import cloud_from_msg
from regtr_ros.parameters import DEFAULTS, load_registrar, pipeline_config

STEP_TIMEOUT_S = 300.0


def jobs_of(events: Iterator[tuple[int, Any]], values: dict[str, Any]) -> Iterator[tuple[int, list]]:
    """For each (input index, message): the jobs it triggers, exactly as the node forms them:
    ``[(source Cloud, target Cloud | None)]`` (empty for a bad or unmatched message)."""
    sync = ApproximateTimeSynchronizer(values["input.sync_queue_size"], values["input.sync_slop"])
    for index, msg in events:
        try:
            cloud = cloud_from_msg(msg, values["input.min_points"])
        except ValueError:
            yield index, []
            continue
        if values["mode"] == "odometry":
            yield index, [(cloud, None)]
        else:
            yield index, [(s, t) for s, t in sync.add(index, (cloud.stamp_ns, cloud))]


def _bag_events(bag: Path, topics: list[str], raw: bool) -> Iterator[tuple[int, Any, int]]:
    for topic, record_ns, msg in read_messages(bag, topics, raw=raw):
        yield topics.index(topic), msg, record_ns


def run_offline(bag: Path, out: Path, values: dict[str, Any], topics: list[str],
                node_name: str = "registrar") -> list[RegistrationRecord]:
    """Process ``bag`` in-process and write the node's outputs to ``out``; returns the records."""
    registrar, weights = load_registrar(values)
    pipeline = Pipeline(registrar, pipeline_config(values))
    builder = messages.output_builder(values)
    stats, records = Stats(), []
    names = ["received_source", "received_target"] if values["mode"] == "pair" else ["received_points"]
    events = list(_bag_events(bag, topics, raw=False))
    with BagWriter(out, overwrite=True) as writer:
        for index, jobs in tqdm(jobs_of(((i, m) for i, m, _ in events), values), total=len(events),
                                desc="offline replay", unit="msg"):
            stats.count(names[index])
            if not jobs and values["mode"] == "odometry":
                stats.count("bad_messages")
            for source, target in jobs:
                record = (pipeline.register_pair(source, target) if target is not None
                          else pipeline.odometry_step(source))
                records.append(record)
                stats.record(record)
                for name, msg in builder.build(record):
                    if name != "tf":  # /tf is not an output topic of the node (--live does not record it either)
                        writer.write(f"/{node_name}/{name}", msg, messages.record_stamp_ns(msg))
                level, text, kv = stats.values([("mode", values["mode"]), ("weights", weights)], 0)
                writer.write("/diagnostics", messages.diagnostics_msg(
                    record.source_stamp_ns, f"{node_name}: registration", level, text, kv,
                    hardware_id=f"/{node_name}"))
    return records


def _changed(values: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if v != DEFAULTS[k]}


def run_live(bag: Path, out: Path, values: dict[str, Any], topics: list[str], rate: float = 0.0,
             node_name: str = "registrar", log_path: Optional[Path] = None) -> int:
    """Start the node, publish ``bag`` into it, record its outputs into ``out``; returns the number
    of jobs the node handled. Raises RuntimeError when the node dies or stops answering."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2

    from regtr_ros.live import ClientSession, NodeProcess, Recorder, output_topics

    node_inputs = ["/source/points", "/target/points"] if values["mode"] == "pair" else ["/points"]
    params = _changed(values)
    proc = NodeProcess(params, node_name, remaps=dict(zip(node_inputs, topics)), log_path=log_path)
    raw_events = list(_bag_events(bag, topics, raw=True))
    msgs = [deserialize_message(m.data, PointCloud2) for _, m, _ in raw_events]
    expected = [len(jobs) for _, jobs in jobs_of(((i, m) for (i, _, _), m in zip(raw_events, msgs)), values)]
    with proc, ClientSession(f"{node_name}_replay") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, output_topics(values["mode"], node_name))
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        pubs = [session.node.create_publisher(PointCloud2, t, qos) for t in topics]
        outs = list(output_topics(values["mode"], node_name))
        session.spin_until(lambda: all(p.get_subscription_count() for p in pubs) and all(
            session.node.count_publishers(t) for t in outs), 30.0)

        def handled() -> int:
            return rec.count("processed", node_name)

        done, start_wall, start_rec = 0, time.monotonic(), raw_events[0][2] if raw_events else 0
        for (index, _, record_ns), msg, n_jobs in tqdm(list(zip(raw_events, msgs, expected)),
                                                       desc="live replay", unit="msg"):
            if rate > 0:
                session.spin_until(lambda: time.monotonic() - start_wall >= (record_ns - start_rec) * 1e-9 / rate,
                                   STEP_TIMEOUT_S)
            pubs[index].publish(msg)
            done += n_jobs
            if rate == 0 and n_jobs and not session.spin_until(lambda: handled() >= done or not proc.alive(),
                                                               STEP_TIMEOUT_S):
                raise RuntimeError(f"node did not handle job {done} in {STEP_TIMEOUT_S} s:\n{proc.log()[-3000:]}")
            if not proc.alive():
                raise RuntimeError(f"node died:\n{proc.log()[-3000:]}")
        last = -1
        while handled() < done and handled() != last:  # rate > 0: wait while the node makes progress
            last = handled()
            session.spin_until(lambda: handled() > last, STEP_TIMEOUT_S)
        session.spin_until(lambda: False, 1.0)  # let the last outputs arrive
        received = list(rec.messages)
        count = handled()
    with BagWriter(out, overwrite=True) as writer:
        for topic, msg, _ in received:
            if topic == "/diagnostics" and not any(s.name.startswith(f"{node_name}:") for s in msg.status):
                continue
            writer.write(topic, msg, messages.record_stamp_ns(msg))
    return count
