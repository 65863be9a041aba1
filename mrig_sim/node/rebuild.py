"""Model rebuilds off the publishing thread: a structure change re-solves the eigenproblem.

:meth:`GyroCore.prepare <mrig_sim.sensor.core.GyroCore.prepare>` is pure and thread-safe, but a
re-solve (~60-130 ms of scipy/numpy) in a *thread* of the node process holds the GIL in long C
calls: measured stamp gaps of the 200 Hz Imu stream grew from 5 ms to 9-18 ms (the limit is 3
periods = 15 ms, and at 1 kHz 3 ms). :class:`Rebuilder` therefore runs it in one worker
*process* (``python -m mrig_sim.node.rebuild``, started and warmed up with the node, at nice
19 so that on a busy machine the worker, not the publishing thread, waits for a core) and falls
back to a thread (also at the lowest priority, Linux) if the process cannot be used.

Not ``multiprocessing``: its "spawn" start method re-imports the parent's ``__main__`` module in
the child, so a user script that creates a ``GyroNode`` without an ``if __name__ ==
"__main__"`` guard would start a second node. The worker here is a plain subprocess speaking
length-prefixed pickles over its stdin/stdout: request ``(model, params)``, reply
``("ok", model)`` or ``("error", text)``; it exits at EOF, and on Linux it is killed the moment
the node dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, set first thing at start-up), so it never
outlives a SIGKILLed node by more than the kernel's reaping.

:func:`prepare_model` is what ``GyroCore.prepare`` does (``model.retuned(params)``), as a
function of the running model, so that it can be sent to another process.
"""

from __future__ import annotations

import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor

#: nice value of the worker
WORKER_NICE = 19
_HEADER = struct.Struct("<Q")


class RebuildWorkerError(RuntimeError):
    """The worker process died or cannot be started (the node then uses a thread)."""


def prepare_model(model, params):
    """The model for ``params``, derived from the running ``model`` (= GyroCore.prepare)."""
    return model.retuned(params)


def _lower_priority() -> None:
    """Run the calling thread (Linux: per thread; elsewhere the process) at nice 19."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), WORKER_NICE)
    except (AttributeError, OSError):
        pass


def _read_frame(stream) -> bytes | None:
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (size,) = _HEADER.unpack(head)
    data = stream.read(size)
    return data if len(data) == size else None


def _write_frame(stream, data: bytes) -> None:
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


class _ProcessPool:
    """One worker process; requests are served in order (the node keeps one in flight)."""

    def __init__(self) -> None:
        env = dict(os.environ)
        env["PYTHONUNBUFFERED"] = "1"
        env[PARENT_PID_ENV] = str(os.getpid())
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "mrig_sim.node.rebuild"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, env=env, close_fds=True)
        self._pending: queue.Queue[Future] = queue.Queue()
        self._outbox: queue.Queue[bytes | None] = queue.Queue()
        self.broken = False
        # the writer thread keeps a (possibly large, ~0.3 MB) pickle off the caller's thread:
        # the pipe blocks until the low-priority worker reads it
        threading.Thread(target=self._write_loop, name="mrig_rebuild_tx", daemon=True).start()
        threading.Thread(target=self._read_loop, name="mrig_rebuild_rx", daemon=True).start()

    def submit(self, model, params) -> Future:
        if self.broken:
            raise RebuildWorkerError("rebuild worker process is not running")
        future: Future = Future()
        future.set_running_or_notify_cancel()
        self._pending.put(future)
        self._outbox.put(pickle.dumps((model, params), protocol=pickle.HIGHEST_PROTOCOL))
        return future

    def _write_loop(self) -> None:
        while True:
            data = self._outbox.get()
            if data is None:
                break
            try:
                _write_frame(self._proc.stdin, data)
            except (OSError, ValueError):
                break
        try:
            self._proc.stdin.close()
        except OSError:
            pass

    def _read_loop(self) -> None:
        while True:
            frame = _read_frame(self._proc.stdout)
            if frame is None:
                break
            future = self._pending.get()
            try:
                status, payload = pickle.loads(frame)
            except Exception as exc:  # noqa: BLE001
                future.set_exception(RebuildWorkerError(f"bad reply: {exc}"))
                continue
            if status == "ok":
                future.set_result(payload)
            else:
                future.set_exception(RuntimeError(payload))
        self.broken = True
        while not self._pending.empty():
            self._pending.get().set_exception(
                RebuildWorkerError("rebuild worker process exited"))

    def shutdown(self) -> None:
        self._outbox.put(None)        # EOF: the worker exits
        try:
            self._proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()


class Rebuilder:
    """``submit(model, params) -> Future[GyroModel]`` in a worker process (or a thread)."""

    def __init__(self, use_process: bool = True) -> None:
        self.kind = "thread"
        self._pool = None
        if use_process:
            try:
                self._pool = _ProcessPool()
                self.kind = "process"
            except OSError:
                self._pool = None
        if self._pool is None:
            self._pool = self._thread_pool()

    @staticmethod
    def _thread_pool() -> ThreadPoolExecutor:
        return ThreadPoolExecutor(max_workers=1, thread_name_prefix="mrig_rebuild",
                                  initializer=_lower_priority)

    def submit(self, model, params) -> Future:
        if self.kind == "process":
            try:
                return self._pool.submit(model, params)
            except RebuildWorkerError:
                self.fall_back()
        return self._pool.submit(prepare_model, model, params)

    def warm_up(self, model, params) -> Future:
        """Submit one throw-away rebuild (the running ``model`` for its own ``params``).

        The first request pays one-off costs in the worker that later ones do not: unpickling
        the model imports ``scipy.interpolate`` (~120 ms) and the first re-solve is ~1.6x
        slower than the next (measured 167 vs 107 ms on the loaded 2-core machine). Done at
        start-up (nice 19, off the publishing thread), a structure change later costs the
        same every time. The reply is discarded; a real request queued behind it waits."""
        return self.submit(model, params)

    def fall_back(self) -> None:
        """Use a thread from now on (the worker process died or cannot start)."""
        if self.kind == "thread":
            return
        old = self._pool
        self._pool = self._thread_pool()
        self.kind = "thread"
        threading.Thread(target=old.shutdown, daemon=True).start()

    def shutdown(self) -> None:
        if self.kind == "process":
            self._pool.shutdown()
        else:
            self._pool.shutdown(wait=False, cancel_futures=True)


#: Linux prctl option: signal to receive when the parent (the thread that started us) dies
_PR_SET_PDEATHSIG = 1
#: environment variable with the node's pid (the worker checks it is still its parent)
PARENT_PID_ENV = "MRIG_SIM_REBUILD_PARENT"


def _die_with_parent() -> None:
    """Exit as soon as the node dies, even by SIGKILL (no EOF wait, no import to finish).

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; the parent may have died before the call, so
    the parent pid is compared with the one the node passed. Elsewhere the EOF on stdin is the
    only signal (the worker exits when it reads it).
    """
    import ctypes  # noqa: PLC0415
    import signal  # noqa: PLC0415

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        return
    expected = os.environ.get(PARENT_PID_ENV)
    if expected is not None and os.getppid() != int(expected):
        os._exit(0)


def worker_main() -> int:
    """The worker: serve (model, params) -> model requests from stdin until EOF."""
    import signal  # noqa: PLC0415

    _die_with_parent()
    # Ctrl-C in a terminal reaches the whole process group: the node ends the worker (EOF)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _lower_priority()
    import mrig_sim.dynamics.model  # noqa: F401, PLC0415  (warm up before the first request)

    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr            # stray prints must not corrupt the reply stream
    while True:
        frame = _read_frame(stdin)
        if frame is None:
            return 0
        try:
            model, params = pickle.loads(frame)
            reply = ("ok", prepare_model(model, params))
        except Exception as exc:  # noqa: BLE001
            reply = ("error", f"{type(exc).__name__}: {exc}")
        _write_frame(stdout, pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))


if __name__ == "__main__":
    sys.exit(worker_main())
