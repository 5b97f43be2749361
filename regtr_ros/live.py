"""Running the ``registrar`` node as a process and talking to it over DDS: used by
``regtr-replay --live``, ``make demo``, the node tests and the robustness benchmark.

* :class:`NodeProcess`: starts the ``registrar`` console script (``python -m regtr_ros.registrar_node``
  where the package is not installed) with parameters (loopback
  discovery, the caller's ``ROS_DOMAIN_ID``), logs to a file, always stops it (SIGINT, then SIGKILL).
* :class:`Recorder`: subscribes to the node's outputs and keeps every message (thread-safe).
* :func:`spin_until`: spin an executor until a predicate holds or a timeout passes.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

REPO_ROOT = Path(__file__).resolve().parents[1]
STOP_TIMEOUT_S = 15.0
# The Fast DDS profile for sensor-size clouds (docs/NODE.md, "Large clouds over DDS"), and the variables
# through which Fast DDS 2.x (ROS 2 Jazzy) and 3.x read a user's own profile.
LARGE_DATA_PROFILE = Path(__file__).resolve().parent / "config" / "fastdds.xml"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def output_topics(mode: str, node_name: str = "registrar") -> dict[str, type]:
    """Absolute topics the node publishes (``/<node_name>/<output>`` and ``/diagnostics``) -> class."""
    from diagnostic_msgs.msg import DiagnosticArray

    from regtr_ros.messages import output_types

    topics = {f"/{node_name}/{name}": cls for name, cls in output_types(mode).items()}
    topics["/diagnostics"] = DiagnosticArray
    return topics


def ros_env(extra: Optional[Mapping[str, str]] = None) -> dict[str, str]:
    """Environment for a node process: loopback discovery, the repo on PYTHONPATH."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra or {})
    return env


def large_data_profile(env: Mapping[str, str]) -> dict[str, str]:
    """The variables that give a process started with ``env`` the shipped Fast DDS profile: none when
    ``env`` already names a profile of the user's."""
    if any(env.get(name) for name in PROFILE_VARIABLES):
        return {}
    return {name: str(LARGE_DATA_PROFILE) for name in PROFILE_VARIABLES}


def profile_env(large_data: bool) -> dict[str, str]:
    """:func:`ros_env` with no Fast DDS profile of the user's: Fast DDS's defaults, or (``large_data``) the
    shipped profile. For tests and benchmarks that compare the two."""
    env = {k: v for k, v in ros_env().items() if k not in PROFILE_VARIABLES}
    return {**env, **large_data_profile({})} if large_data else env


def use_large_data_profile() -> None:
    """Give this process and the processes it starts the shipped profile (unless the user set one). Call it
    before the process's first ``rclpy.init``: Fast DDS reads the profile once, at its first participant."""
    os.environ.update(large_data_profile(os.environ))


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value) if value != "" else "''"


def registrar_executable() -> list[str]:
    """The installed ``registrar`` console script next to this interpreter, else ``python -m``."""
    script = Path(sys.executable).with_name("registrar")
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, "-m", "regtr_ros.registrar_node"]


def node_command(params: Mapping[str, Any], node_name: str = "registrar",
                 remaps: Optional[Mapping[str, str]] = None) -> list[str]:
    """Command line starting the node with ``params`` (name -> value) and topic ``remaps``."""
    cmd = registrar_executable() + ["--ros-args", "-r", f"__node:={node_name}"]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={_param_text(value)}"]
    for src, dst in (remaps or {}).items():
        cmd += ["-r", f"{src}:={dst}"]
    return cmd


class NodeProcess:
    """The node as a subprocess (context manager); its stdout/stderr go to ``log_path``; its environment is
    ``env`` (default :func:`ros_env`)."""

    def __init__(self, params: Mapping[str, Any], node_name: str = "registrar",
                 remaps: Optional[Mapping[str, str]] = None, log_path: Optional[Path] = None,
                 env: Optional[Mapping[str, str]] = None) -> None:
        self.command = node_command(params, node_name, remaps)
        self.env = dict(env) if env is not None else ros_env()
        self.node_name = node_name
        self.log_path = Path(log_path) if log_path else Path(tempfile.mkstemp(prefix="registrar_", suffix=".log")[1])
        self.proc: Optional[subprocess.Popen] = None

    def __enter__(self) -> "NodeProcess":
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def start(self) -> None:
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(self.command, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                                         cwd=str(REPO_ROOT))

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def stop(self) -> Optional[int]:
        """SIGINT, wait, then SIGKILL; returns the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(STOP_TIMEOUT_S)
        return self.proc.returncode


def spin_until(executor: Any, predicate: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    """Spin ``executor`` until ``predicate()`` is true (returns True) or ``timeout`` seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return predicate()


class Recorder:
    """Keeps every message received on ``topics`` (absolute name -> class) as (topic, msg, monotonic_ns)."""

    def __init__(self, node: Any, topics: Mapping[str, type], depth: int = 1000) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self._lock = threading.Lock()
        self.messages: list[tuple[str, Any, int]] = []
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self._subs = [node.create_subscription(cls, topic, self._callback(topic), qos)
                      for topic, cls in topics.items()]

    def _callback(self, topic: str) -> Callable[[Any], None]:
        def store(msg: Any) -> None:
            with self._lock:
                self.messages.append((topic, msg, time.monotonic_ns()))
        return store

    def on(self, topic: str) -> list[Any]:
        """Messages received on ``topic`` so far, in arrival order."""
        with self._lock:
            return [m for t, m, _ in self.messages if t == topic]

    def diagnostics(self, node_name: str = "registrar") -> dict[str, str]:
        """Key-values of the newest ``/diagnostics`` status of ``node_name`` ({} before the first)."""
        from regtr_ros.diagnostics import parse_values

        for msg in reversed(self.on("/diagnostics")):
            for status in msg.status:
                if status.name.startswith(f"{node_name}:"):
                    return parse_values(status)
        return {}

    def count(self, key: str, node_name: str = "registrar") -> int:
        """``count/<key>`` of the newest diagnostics (0 before the first)."""
        return int(self.diagnostics(node_name).get(f"count/{key}", 0))

    def counts(self, node_name: str = "registrar") -> dict[str, int]:
        """Every ``count/<key>`` of the newest diagnostics, by key."""
        return {k.split("/", 1)[1]: int(v) for k, v in self.diagnostics(node_name).items() if k.startswith("count/")}

    def clear(self) -> None:
        with self._lock:
            self.messages.clear()


class ClientSession:
    """An rclpy context + node + executor for talking to the registrar from a test or tool.

    >>> with ClientSession("replay") as s:
    ...     s.node.create_publisher(...); s.spin_until(lambda: ..., 10.0)
    """

    def __init__(self, name: str) -> None:
        self.name = name

    def __enter__(self) -> "ClientSession":
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(self.name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        return self

    def __exit__(self, *exc: Any) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def settled_counts(self, rec: Recorder, node_name: str = "registrar", timeout: float = 60.0) -> dict[str, int]:
        """The node's counters once its queue is empty and two diagnostics a second apart agree: every job
        it received is processed or dropped. TimeoutError if that does not happen in ``timeout`` s."""
        last: dict[str, int] = {}

        def settled() -> bool:
            nonlocal last
            self.spin_until(lambda: False, 1.2)  # the node publishes diagnostics every second
            now = rec.counts(node_name)
            done = bool(now) and now == last and rec.diagnostics(node_name).get("queue_depth") == "0"
            last = now
            return done
        if not self.spin_until(settled, timeout):
            raise TimeoutError(f"{node_name}'s counters did not settle in {timeout:.0f} s")
        return last

    def wait_for_node(self, process: NodeProcess, timeout: float = 120.0) -> None:
        """Wait until the node's ``~/reset`` service is up; RuntimeError (with its log) if it died or timed out."""
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, f"/{process.node_name}/reset")
        try:
            ok = self.spin_until(lambda: client.service_is_ready() or not process.alive(), timeout)
            if not (ok and process.alive()):
                raise RuntimeError(f"registrar did not come up in {timeout:.0f} s:\n{process.log()[-4000:]}")
        finally:
            self.node.destroy_client(client)

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service and wait for the response (TimeoutError if none)."""
        client = self.node.create_client(srv_type, name)
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise TimeoutError(f"service {name} not available")
            future = client.call_async(request)
            if not self.spin_until(future.done, timeout):
                raise TimeoutError(f"service {name} did not answer in {timeout} s")
            return future.result()
        finally:
            self.node.destroy_client(client)


    def set_parameter(self, name: str, value: Any, node_name: str = "registrar", timeout: float = 10.0) -> Any:
        """Set one parameter of ``node_name`` through its ``set_parameters`` service; returns the
        rcl_interfaces/SetParametersResult (``successful``, ``reason``)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.call(SetParameters, f"/{node_name}/set_parameters", request, timeout).results[0]


def cloud_msg(xyz: Any, stamp_ns: int, frame_id: str) -> Any:
    """sensor_msgs.msg.PointCloud2 (float32 x y z) of (N, 3) points."""
    from msg_tools.pointcloud2 import create_cloud_xyz32
    from regtr_ros.messages import header

    return create_cloud_xyz32(header(stamp_ns, frame_id), xyz)
