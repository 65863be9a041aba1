"""``~/balance`` (std_srvs/Trigger): device-style electronic balancing while the Imu publishes.

The call identifies the split-induced drift from the sensor's own readout
(:func:`mrig_sim.sensor.calibration.identify_trims`, docs/model.md 7.4) on a replica of the
running device, in a worker process (:mod:`.balance_worker`, nice 19: the publishing thread
keeps its core and its GIL), then applies the trims through the node's own parameter path
(``excitation.trim_voltages``: validated, recorded as a parameter event, shown by
get_parameters) and answers with the trims and the residual drift; /diagnostics shows the
same (``balance *`` keys).

Why a second rclpy node: the node's executors (EventsExecutor, SingleThreadedExecutor) run one
callback at a time and do not resume coroutine service callbacks, so a Trigger that waits for
a seconds-long result would stop the publishing timer.  The service therefore lives on a small
helper node (``<node>_balance``, same context and namespace) spun by its own executor thread,
under the gyro node's name ``<node>/balance``; the wait there is a blocking pipe read (no GIL).
The trims are applied on the gyro node's executor thread (a 10 Hz steady-clock timer), never
from the helper thread.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from .rebuild import PARENT_PID_ENV

#: wall-clock limit of one identification [s] (measured 2-6 s; the machine may be loaded)
WALL_LIMIT = 300.0
#: how long the service waits for the node's thread to apply the trims [s]
APPLY_TIMEOUT = 10.0


class BalanceService:
    """The ``~/balance`` service of ``node`` (a :class:`~mrig_sim.node.gyro_node.GyroNode`)."""

    def __init__(self, node) -> None:
        import rclpy  # noqa: PLC0415

        self._node = node
        self._proc: subprocess.Popen | None = None
        self._pending: tuple | None = None          # trims to apply on the node's thread
        self._applied = threading.Event()
        self._apply_reason = ""
        self.state = "idle"
        self.message = "not run"
        self.residual: float | None = None        # [rad/s], None until a run succeeds
        self._closed = False
        self._helper = rclpy.create_node(f"{node.get_name()}_balance", context=node.context,
                                         namespace=node.get_namespace(),
                                         use_global_arguments=False,   # no __node remap
                                         start_parameter_services=False)
        self._helper.create_service(Trigger, f"{node.get_fully_qualified_name()}/balance",
                                    self._on_call)
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._helper)
        self._thread = threading.Thread(target=self._spin, name="mrig_balance", daemon=True)
        self._thread.start()
        node.create_timer(0.1, node._guarded(self._apply_on_node_thread),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _spin(self) -> None:
        context = self._node.context
        while not self._closed and context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001  (context shut down while closing)
                if self._closed or not context.ok():
                    return
                raise

    # -- the call (helper thread) --------------------------------------------------------------
    def _on_call(self, request, response):
        """One identification; calls are served one after the other (one helper thread)."""
        try:
            response.success, response.message = self._run()
        except Exception as exc:  # noqa: BLE001
            response.success, response.message = False, f"~/balance failed: {exc}"
        self.state = "done" if response.success else "failed"
        self.message = response.message
        self._node.get_logger().info(response.message)
        return response

    def _run(self) -> tuple[bool, str]:
        node = self._node
        params = node._applied                    # the running set (replica of the device)
        start = tuple(float(v) for v in params["excitation.trim_voltages"])
        self.state, self.message = "running", "identifying from the readout (replica)"
        t0 = time.monotonic()
        status, payload = self._identify(params, start)
        if status != "ok":
            return False, f"~/balance: identification failed: {payload}"
        trims = [float(v) for v in payload["trim_voltages"]]
        self.residual = float(payload["residual_drift_amplitude_rad_s"])
        self._applied.clear()
        self._pending = (trims,)
        if not self._applied.wait(APPLY_TIMEOUT):
            return False, "~/balance: the node did not apply the trims (timer not running?)"
        if self._apply_reason:
            return False, f"~/balance: trims {trims} rejected: {self._apply_reason}"
        text = ", ".join(f"{t:+.6f}" for t in trims)
        return bool(payload["converged"]), (
            f"trims [{text}] V applied (excitation.trim_voltages); residual drift: first "
            f"harmonic {self.residual:.3g} rad/s, largest probed |theta'| "
            f"{payload['residual_max_drift_rad_s']:.3g} rad/s"
            + ("" if payload["converged"] else " (NOT converged within the budget)")
            + f"; {payload['measurements']} probe sweeps, {payload['simulated_time_s']:.2f} s "
            f"simulated, {payload['wall_time_s']:.2f} s in the worker, "
            f"{time.monotonic() - t0:.2f} s wall in all")

    def _identify(self, params, start) -> tuple[str, object]:
        env = dict(os.environ)
        env[PARENT_PID_ENV] = str(os.getpid())
        proc = subprocess.Popen([sys.executable, "-m", "mrig_sim.node.balance_worker"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                                close_fds=True)
        self._proc = proc
        try:
            out, _ = proc.communicate(pickle.dumps((params, start)), timeout=WALL_LIMIT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return "error", f"no result within {WALL_LIMIT:g} s (worker stopped)"
        finally:
            self._proc = None
        if self._closed:
            return "error", "node shutting down"
        try:
            return pickle.loads(out)
        except Exception:  # noqa: BLE001
            return "error", f"worker exited with code {proc.returncode} without a result"

    # -- applying (the gyro node's executor thread) -----------------------------------------------
    def _apply_on_node_thread(self) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        (trims,) = pending
        result = self._node.set_parameters([Parameter(
            "excitation.trim_voltages", Parameter.Type.DOUBLE_ARRAY, trims)])[0]
        self._apply_reason = "" if result.successful else result.reason
        self._applied.set()

    # -- reporting ------------------------------------------------------------------------------
    def diagnostic_values(self) -> list[tuple[str, object]]:
        return [("balance", self.state), ("balance result", self.message),
                ("balance residual drift [rad/s]",
                 float(self.residual) if self.residual is not None else "not run")]

    def close(self) -> None:
        self._closed = True
        proc = self._proc
        if proc is not None:
            proc.kill()
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._helper.destroy_node()
