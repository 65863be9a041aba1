"""Start the ``mrig_gyro`` node as its own process and talk to it (tests, benchmarks, demos).

Only for use inside a loopback-only network namespace (``tools/netns_run.sh``): the node and
the calling process both join DDS. :func:`require_netns` refuses otherwise.

    from mrig_sim.node.harness import NodeProcess, write_params_file

    path = write_params_file(tmp / "p.yaml", {"publish_rate": 100.0})
    with NodeProcess(path) as proc:        # python -m mrig_sim.node --ros-args --params-file
        ...                                # proc.pid, proc.signal(SIGINT), proc.output()
"""

from __future__ import annotations

import os
import signal as _signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

from mrig_sim.params import SPECS_BY_NAME
from mrig_sim.params.values import NODE_NAME


def require_netns() -> None:
    """Raise RuntimeError unless running inside tools/netns_run.sh (MRIG_SIM_NETNS=1)."""
    if os.environ.get("MRIG_SIM_NETNS") != "1":
        raise RuntimeError("ROS processes must run inside tools/netns_run.sh (loopback-only "
                           "network namespace, MRIG_SIM_NETNS=1); refusing to start DDS")


def _typed(name: str, value: object) -> object:
    spec = SPECS_BY_NAME.get(name)
    if spec is not None and spec.kind == "float" and isinstance(value, int) \
            and not isinstance(value, bool):
        return float(value)
    return value


def params_tree(values: Mapping[str, object], node_name: str = NODE_NAME) -> dict:
    """``{node: {ros__parameters: nested}}`` of dotted ``values``."""
    tree: dict = {}
    for name, value in values.items():
        parts = name.split(".")
        level = tree
        for part in parts[:-1]:
            level = level.setdefault(part, {})
        level[parts[-1]] = _typed(name, value)
    return {node_name: {"ros__parameters": tree}}


def write_params_file(path: str | Path, values: Mapping[str, object],
                      node_name: str = NODE_NAME) -> Path:
    """Write a ROS 2 params file (nested form) of dotted ``values``; returns the path."""
    path = Path(path)
    path.write_text(yaml.safe_dump(params_tree(values, node_name), sort_keys=True))
    return path


class NodeProcess:
    """``python -m mrig_sim.node --ros-args --params-file FILE [extra]`` in a subprocess.

    stdout and stderr go to a temporary file (read it with :meth:`output`); :meth:`stop` sends
    SIGINT (or another signal) and waits.
    """

    def __init__(self, params_file: str | Path | None = None,
                 ros_args: Sequence[str] = (), cwd: str | Path | None = None,
                 env: Mapping[str, str] | None = None) -> None:
        require_netns()
        cmd = [sys.executable, "-m", "mrig_sim.node", "--ros-args"]
        if params_file is not None:
            cmd += ["--params-file", str(params_file)]
        cmd += list(ros_args)
        self.cmd = cmd
        self._log = tempfile.TemporaryFile(mode="w+b")
        full_env = dict(os.environ)
        full_env.update(env or {})
        full_env.setdefault("PYTHONUNBUFFERED", "1")
        full_env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     cwd=None if cwd is None else str(cwd), env=full_env)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.proc.send_signal(sig)

    def stop(self, sig: int = _signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` and wait; SIGKILL after ``timeout``. Returns the exit status."""
        if self.alive():
            self.proc.send_signal(sig)
            try:
                return self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        return self.proc.wait()

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")

    def wait_for_output(self, text: str, timeout: float = 15.0) -> bool:
        """Wait until ``text`` appears in the output (or the process exits)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.alive():
                return text in self.output()
            time.sleep(0.05)
        return False

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        self._log.close()


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of a process, from /proc/<pid>/stat."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


class Probe:
    """An rclpy node in the calling process (own context, background spin thread) that records
    everything ``mrig_gyro`` publishes and can drive it (rate input, /clock, parameters, reset).

    ``probe.messages[key]`` is a list of ``(receive_monotonic, msg)`` for every key of
    :data:`mrig_sim.node.messages.TOPICS` (or only ``topics``); subscriptions are reliable
    with a deep queue.
    """

    def __init__(self, target: str = "/" + NODE_NAME, name: str = "mrig_probe",
                 depth: int = 5000, topics: Sequence[str] | None = None) -> None:
        require_netns()
        import threading  # noqa: PLC0415

        import rclpy  # noqa: PLC0415
        from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
        from rclpy.parameter_client import AsyncParameterClient  # noqa: PLC0415
        from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: PLC0415
        from std_srvs.srv import Trigger  # noqa: PLC0415

        from .messages import TOPICS  # noqa: PLC0415

        self.target = target.rstrip("/")
        base = self.target.rsplit("/", 1)[0]       # namespace of the node
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = {key: [] for key in TOPICS}
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        for key, spec in TOPICS.items():
            if topics is not None and key not in topics:
                continue
            topic = spec.name if spec.name.startswith("/") else f"{base}/{spec.name}"
            self.node.create_subscription(
                spec.msg_class, topic,
                lambda msg, key=key: self.messages[key].append((time.monotonic(), msg)), qos)
        self.params = AsyncParameterClient(self.node, self.target)
        self._reset = self.node.create_client(Trigger, f"{self.target}/reset")
        self._base = base
        self._publishers: dict = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001  (context shut down while closing)
                if self._stop.is_set():
                    return
                raise

    # -- waiting -----------------------------------------------------------------------------
    @staticmethod
    def wait_until(predicate, timeout: float = 10.0, period: float = 0.01) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(period)
        return bool(predicate())

    def wait_for(self, key: str, count: int = 1, timeout: float = 20.0) -> bool:
        """Wait until ``count`` more messages of ``key`` arrived."""
        start = len(self.messages[key])
        return self.wait_until(lambda: len(self.messages[key]) >= start + count, timeout)

    def result(self, future, timeout: float = 10.0):
        if not self.wait_until(future.done, timeout, 0.002):
            raise TimeoutError("no reply from the node")
        return future.result()

    # -- driving -----------------------------------------------------------------------------
    def publisher(self, msg_class, topic: str, depth: int = 100):
        from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: PLC0415

        key = (msg_class, topic)
        if key not in self._publishers:
            for other in [k for k in self._publishers if k[1] == topic]:
                # DDS refuses a second type on one topic name within a participant
                self.node.destroy_publisher(self._publishers.pop(other))
            name = topic if topic.startswith("/") else f"{self._base}/{topic}"
            qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
            deadline = time.monotonic() + 5.0
            while True:
                try:
                    self._publishers[key] = self.node.create_publisher(msg_class, name, qos)
                    break
                except Exception:  # noqa: BLE001
                    # the destroyed publisher's event handlers are still in the spinning
                    # executor's wait set: its DDS topic goes away on the next iteration
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.05)
        return self._publishers[key]

    def set(self, values: Mapping[str, object], atomically: bool = False, timeout: float = 10.0):
        """Set parameters through the node's services; returns the SetParametersResult list
        (one per parameter) or the single result of an atomic request."""
        from rclpy.parameter import Parameter  # noqa: PLC0415

        if not self.params.wait_for_services(timeout_sec=timeout):
            raise TimeoutError("parameter services not available")
        params = [Parameter(k, value=v) for k, v in values.items()]
        if atomically:
            return self.result(self.params.set_parameters_atomically(params), timeout).result
        return self.result(self.params.set_parameters(params), timeout).results

    def get(self, names: Sequence[str], timeout: float = 10.0) -> list:
        from rclpy.parameter import parameter_value_to_python  # noqa: PLC0415

        self.params.wait_for_services(timeout_sec=timeout)
        reply = self.result(self.params.get_parameters(list(names)), timeout)
        return [parameter_value_to_python(v) for v in reply.values]

    def describe(self, names: Sequence[str], timeout: float = 10.0) -> list:
        self.params.wait_for_services(timeout_sec=timeout)
        return self.result(self.params.describe_parameters(list(names)), timeout).descriptors

    def reset(self, timeout: float = 10.0):
        from std_srvs.srv import Trigger  # noqa: PLC0415

        if not self._reset.wait_for_service(timeout_sec=timeout):
            raise TimeoutError("~/reset not available")
        return self.result(self._reset.call_async(Trigger.Request()), timeout)

    # -- reading -----------------------------------------------------------------------------
    def last(self, key: str):
        items = self.messages[key]
        return items[-1][1] if items else None

    def diagnostics(self) -> tuple[str, str, dict[str, str]] | None:
        """(level, message, key-values) of the newest /diagnostics status of the node."""
        msg = self.last("diagnostics")
        if msg is None:
            return None
        status = msg.status[0]
        level = {b"\x00": "OK", b"\x01": "WARN", b"\x02": "ERROR"}.get(bytes(status.level),
                                                                       "STALE")
        return level, status.message, {kv.key: kv.value for kv in status.values}

    def wait_diagnostics(self, predicate, timeout: float = 10.0):
        """Wait for a /diagnostics status (level, message, values) satisfying ``predicate``."""
        found = []

        def check():
            d = self.diagnostics()
            if d is not None and predicate(*d):
                found.append(d)
                return True
            return False

        self.wait_until(check, timeout, 0.02)
        return found[0] if found else self.diagnostics()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def stamp_seconds(msg) -> float:
    """header.stamp of a message as float seconds."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class NodeStartError(RuntimeError):
    """The node did not start publishing (the message includes its output)."""


class RunningNode:
    """A node process plus a :class:`Probe`, started from a dict of parameter values.

        with RunningNode(tmp_path, {"publish_rate": 100.0}) as run:
            run.probe.messages["imu"] ...; run.proc.stop(signal.SIGINT)
    """

    def __init__(self, workdir: str | Path, values: Mapping[str, object],
                 ros_args: Sequence[str] = (), target: str = "/" + NODE_NAME,
                 wait_key: str | None = "imu", timeout: float = 30.0,
                 topics: Sequence[str] | None = None) -> None:
        workdir = Path(workdir)
        workdir.mkdir(parents=True, exist_ok=True)
        self.params_file = write_params_file(workdir / "params.yaml", values)
        self.probe = Probe(target, topics=topics)
        self.proc = NodeProcess(self.params_file, ros_args, cwd=workdir)
        if wait_key is not None and not self.probe.wait_for(wait_key, 1, timeout):
            out = self.output()
            self.close()
            raise NodeStartError(f"node did not publish {wait_key} within {timeout} s:\n{out}")

    def output(self) -> str:
        return self.proc.output()

    def close(self) -> None:
        try:
            self.proc.stop()
        finally:
            self.probe.close()

    def __enter__(self) -> RunningNode:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
