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
