"""GyroNode in this process (own rclpy context): paths that are hard to reach from outside."""

from __future__ import annotations

import os
import time
from concurrent.futures import Future

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

import mrig_sim.node.gyro_node as gyro_node  # noqa: E402


class FailingRebuilder:
    """Stands in for the worker: every structure change fails to solve."""

    kind = "test"

    def submit(self, model, params):
        future = Future()
        future.set_exception(RuntimeError("eigenproblem did not converge (test)"))
        return future

    def warm_up(self, model, params):
        return self.submit(model, params)

    def fall_back(self):
        pass

    def shutdown(self):
        pass


@pytest.fixture
def node(monkeypatch, request):
    monkeypatch.setattr(gyro_node, "Rebuilder", FailingRebuilder)
    rate = getattr(request, "param", 100.0)
    context = rclpy.Context()
    rclpy.init(context=context, args=["x", "--ros-args", "-p", f"publish_rate:={rate}"])
    n = gyro_node.GyroNode(context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(n)

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    n.spin = spin
    yield n
    n.close()
    executor.shutdown()
    n.destroy_node()
    context.try_shutdown()


def test_failed_rebuild_keeps_running_and_reverts(node):
    node.spin(0.2)
    before = node.published_count
    result = node.set_parameters([Parameter("geometry.outer_radius", value=430e-6)])[0]
    assert result.successful                         # valid value: accepted ...
    node.spin(0.3)
    # ... but the re-solve failed: the node kept running and reverted the parameter
    assert node.published_count > before + 10
    assert node.get_parameter("geometry.outer_radius").value == pytest.approx(420e-6)
    assert node.core.params["geometry.outer_radius"] == pytest.approx(420e-6)
    level, message, values = node.diagnostic_status()
    assert level == "ERROR" and "rebuild failed" in message
    # a later tuning change still works
    assert node.set_parameters([Parameter("excitation.dc_voltage", value=11.0)])[0].successful
    node.spin(0.1)
    assert node.core.params["excitation.dc_voltage"] == 11.0


def test_callback_errors_are_reported_not_fatal(node, monkeypatch):
    node.spin(0.1)

    def broken(*args, **kwargs):
        raise ValueError("boom")

    monkeypatch.setattr(node._messages, "fill", broken)
    node.spin(0.2)
    level, message, _ = node.diagnostic_status()
    assert level == "ERROR" and "boom" in message
    monkeypatch.undo()
    count = node.published_count
    node.spin(0.2)
    assert node.published_count > count


@pytest.mark.parametrize("node", [10.0], indirect=True)
def test_slow_publish_rate_is_not_clamped(node):
    """time.max_jump (0.1 s) below three periods (0.3 s at 10 Hz) does not clamp every tick."""
    node.spin(0.65)
    assert node.published_count >= 5
    assert node._steps.clamped_count == 0
    assert node.core.time == pytest.approx(0.1 * (node.published_count - 1), rel=0.2)


def test_overrun_degrades_visibly_and_keeps_time(node, monkeypatch):
    """The hard cap of the compute budget (issue 14 item 2): with a cap of 5 sub-steps per tick
    (the default model needs 40 per 10 ms tick) every tick overruns: the node keeps publishing,
    its time keeps pace with the clock, /diagnostics says ERROR 'overrun', the rate variance is
    the 'not measured' one."""
    monkeypatch.setattr(gyro_node, "MAX_SUBSTEPS_PER_TICK", 5)
    node.spin(0.1)
    t0, count = node.core.time, node.published_count
    start = time.monotonic()
    node.spin(1.0)
    elapsed = time.monotonic() - start
    assert node.published_count > count + 50
    assert node.core.time - t0 == pytest.approx(elapsed, abs=0.1)
    assert node.core.overruns > 50
    assert node.core.skipped_time > 0.5 * elapsed
    level, message, values = node.diagnostic_status()
    assert level == "ERROR" and "overrun" in message, message
    assert dict(values)["overrun ticks"] == node.core.overruns
    sample = node._last_sample
    assert sample.status == "overrun"
    assert sample.rate_variance >= float(node.core.params["imu.unmeasured_axis_variance"])
