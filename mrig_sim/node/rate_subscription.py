"""The ``angular_rate`` subscription of the ``mrig_gyro`` node (a mixin of GyroNode).

One subscription of the type ``rate_input.type`` (or none with a built-in profile). A type change
destroys it and creates the new one a little later (DDS refuses two types on one topic name in a
participant while the executor still holds the old one). Each subscription's callback is bound
to its own type: a message still queued on a destroyed subscription (the crash of issue 14
item 1: ``'NoneType' object has no attribute 'rate_of'``) is recognised, counted ("input
ignored after a type change") and ignored. Every accepted-type message feeds the input-loss
counters (:class:`~mrig_sim.node.inputs.InputLossMonitor`: header stamp gaps, the
subscription's ``message_lost`` QoS event).
"""

from __future__ import annotations

import time

from rclpy.event_handler import SubscriptionEventCallbacks

from mrig_sim.sensor.profiles import parse_profile

from .inputs import ProfileRateInput
from .messages import RATE_INPUT_TYPES
from .qos import overriding_options

_THROTTLE = 2.0  # s between repeated warnings of one kind
_RESUBSCRIBE_DELAY = 0.05  # s between destroying the angular_rate subscription and a new one


class RateSubscription:
    """Methods of GyroNode that own the rate input (see the module docstring)."""

    def _setup_input(self, params) -> None:
        """(Re)configure the rate source for ``params`` (subscription only in topic mode)."""
        self._topic_input.timeout = float(params["rate_input.timeout"])
        self._topic_input.max_rate = float(params["rate_input.max_rate"])
        if params["rate_input.source"] == "profile":
            profile = parse_profile(str(params["rate_input.profile"]), duration=None)
            self._profile_input = ProfileRateInput(profile, self._origin)
            self._want_input = None
        else:
            self._profile_input = None
            self._want_input = RATE_INPUT_TYPES[str(params["rate_input.type"])]
        if self._sub is not None and self._input_type is not self._want_input:
            self.destroy_subscription(self._sub)
            self._sub, self._input_type = None, None
            # created a little later, once the executor has let go of the old one
            self._input_retry_at = time.monotonic() + _RESUBSCRIBE_DELAY
            return
        self._ensure_input()

    def _ensure_input(self) -> None:
        """Create the wanted subscription if it is missing. A destroyed subscription of another
        type on the same topic may linger until the executor lets go of it (DDS refuses two
        types on one topic name in a participant): then this is retried at the next step."""
        kind = self._want_input
        if kind is None or self._sub is not None or time.monotonic() < self._input_retry_at:
            return
        try:
            # the callback is bound to its own type: a message still queued on a destroyed
            # subscription of another type is recognised (and ignored), never misread
            self._sub = self.create_subscription(
                kind.spec.msg_class, kind.spec.name,
                lambda msg, kind=kind: self._on_rate(msg, kind), kind.spec.rclpy_qos(),
                qos_overriding_options=overriding_options(),
                event_callbacks=SubscriptionEventCallbacks(
                    message_lost=lambda info, kind=kind: self._on_message_lost(info, kind)))
        except Exception as exc:  # noqa: BLE001  (rclpy raises RCLError; retried next step)
            self.get_logger().info(f"angular_rate subscription ({kind.key}) not ready yet: "
                                   f"{exc}; retrying", throttle_duration_sec=_THROTTLE)
            self._input_retry_at = time.monotonic() + _RESUBSCRIBE_DELAY
            return
        self._input_type = kind
        self._loss.restart()
        if getattr(self, "_recorder", None) is not None:
            self._recorder.set_input(self._sub.topic_name, kind.spec)

    def _on_rate(self, msg, kind) -> None:
        """Subscription callback: an unexpected error is reported (ERROR in /diagnostics),
        never allowed to end the node."""
        try:
            self._take_rate(msg, kind)
        except Exception as exc:  # noqa: BLE001
            self._callback_error = f"angular_rate callback failed: {type(exc).__name__}: {exc}"
            self.get_logger().error(self._callback_error, throttle_duration_sec=_THROTTLE)

    def _take_rate(self, msg, kind) -> None:
        if kind is not self._input_type or self._profile_input is not None:
            self._stale_inputs += 1     # queued before a rate_input change: not the input now
            return
        stamp = msg.header.stamp
        self._loss.observe(stamp.sec * 1_000_000_000 + stamp.nanosec)
        t_ns = self.get_clock().now().nanoseconds
        if self._recorder is not None:
            self._recorder.write_input(msg, t_ns)
        why = self._topic_input.offer(self._steps.seconds(t_ns), kind.rate_of(msg))
        if why is not None:
            self.get_logger().warning(
                f"dropped an angular_rate message: {why} ({self._topic_input.dropped} dropped "
                f"so far)", throttle_duration_sec=_THROTTLE)

    def _on_message_lost(self, info, kind) -> None:
        if kind is self._input_type:
            self._loss.on_message_lost(info.total_count)
