"""Model rebuilds off the publishing thread: a structure change re-solves the eigenproblem.

:meth:`GyroCore.prepare <mrig_sim.sensor.core.GyroCore.prepare>` is pure and thread-safe, but a
re-solve (~70-130 ms of scipy/numpy) in a *thread* of the node process holds the GIL in long C
calls: measured stamp gaps of the 200 Hz Imu stream grew from 5 ms to 9-18 ms (the limit is 3
periods = 15 ms, and at 1 kHz 3 ms). :class:`Rebuilder` therefore runs it in one spawned worker
process (started and warmed up when the node starts) and falls back to a thread if a process
cannot be used; either runs at the lowest CPU priority (nice 19), so that on a busy machine
the worker, not the publishing thread, waits for a core. :func:`prepare_model` is what ``GyroCore.prepare`` does
(``model.retuned(params)``), as a module-level function that can be sent to a process.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool


def prepare_model(model, params):
    """The model for ``params``, derived from the running ``model`` (= GyroCore.prepare)."""
    return model.retuned(params)


#: nice value of the worker: the publishing thread gets the CPU first on a busy machine
WORKER_NICE = 19


def _lower_priority() -> None:
    """Run the calling process (or, on Linux, the calling thread) at the lowest priority."""
    try:
        import threading  # noqa: PLC0415

        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), WORKER_NICE)
    except (AttributeError, OSError):
        pass


def _init_worker() -> None:
    import signal  # noqa: PLC0415

    # Ctrl-C in a terminal reaches the whole process group: the node shuts the worker down
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _lower_priority()
    import mrig_sim.dynamics.model  # noqa: F401, PLC0415


def _noop() -> bool:
    return True


class Rebuilder:
    """``submit(model, params) -> Future[GyroModel]`` in a worker process (or a thread)."""

    def __init__(self, use_process: bool = True) -> None:
        self.kind = "thread"
        self._pool = None
        if use_process:
            try:
                self._pool = ProcessPoolExecutor(
                    max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                    initializer=_init_worker)
                self._pool.submit(_noop)             # spawn + import now, not at the first use
                self.kind = "process"
            except (OSError, ValueError, RuntimeError):
                self._pool = None
        if self._pool is None:
            self._pool = self._thread_pool()

    @staticmethod
    def _thread_pool() -> ThreadPoolExecutor:
        return ThreadPoolExecutor(max_workers=1, thread_name_prefix="mrig_rebuild",
                                  initializer=_lower_priority)

    def submit(self, model, params) -> Future:
        try:
            return self._pool.submit(prepare_model, model, params)
        except (BrokenProcessPool, RuntimeError, OSError):
            self.fall_back()
            return self._pool.submit(prepare_model, model, params)

    def fall_back(self) -> None:
        """Use a thread from now on (the worker process died or cannot start)."""
        if self.kind == "thread":
            return
        old = self._pool
        self._pool = self._thread_pool()
        self.kind = "thread"
        old.shutdown(wait=False, cancel_futures=True)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
