"""``mrig_gyro_node`` / ``python -m mrig_sim.node``: run the ``mrig_gyro`` node.

    mrig_gyro_node [--executor events|single] --ros-args --params-file config/default.yaml \
        [-p name:=value] [-r ...]

Executor: ``events`` (default) is ``rclpy.experimental.EventsExecutor`` (C++ event queue);
``single`` is rclpy's ``SingleThreadedExecutor``. The plain executor cannot keep 1 kHz cheaply:
an empty 1 kHz timer alone costs it ~37 % of a core and one with the node's five publishers
~66 % (measured here), against ~11 % and ~21 % with the EventsExecutor. The environment
variable ``MRIG_GYRO_EXECUTOR`` sets the default.

SIGINT and SIGTERM stop the node cleanly: the step loop ends, the bag (if recording) is closed
with every published message in it, and the exit status is 0. Invalid start parameters print
one line ``mrig_gyro_node: error: ...`` and exit with status 2.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Sequence

#: GIL switch interval while the node runs: a model rebuild in the worker thread then delays
#: a timer callback by at most ~1 ms (Python's default is 5 ms)
SWITCH_INTERVAL = 0.001


def main(argv: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM. ``argv`` excludes the program name (default:
    ``sys.argv[1:]``); ROS arguments follow ``--ros-args`` as usual."""
    import argparse  # noqa: PLC0415
    import os  # noqa: PLC0415

    import rclpy  # noqa: PLC0415
    from rclpy.exceptions import ParameterException  # noqa: PLC0415
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
    from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415
    from rclpy.utilities import remove_ros_args  # noqa: PLC0415

    from mrig_sim.params import ParameterError  # noqa: PLC0415
    from mrig_sim.recording import RecordingError  # noqa: PLC0415
    from mrig_sim.sensor.errors import ProfileError  # noqa: PLC0415

    from .gyro_node import GyroNode  # noqa: PLC0415

    args = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="mrig_gyro_node", description="virtual MEMS rate-integrating gyroscope node "
        "mrig_gyro; ROS arguments follow --ros-args (e.g. --params-file FILE, -p name:=value)")
    parser.add_argument("--executor", choices=("events", "single"),
                        default=os.environ.get("MRIG_GYRO_EXECUTOR", "events"),
                        help="rclpy executor (default: %(default)s)")
    options = parser.parse_args(remove_ros_args(["mrig_gyro_node", *args])[1:])
    stop = threading.Event()

    def on_signal(signum, frame):  # runs in the main thread between two callbacks
        stop.set()

    rclpy.init(args=["mrig_gyro_node", *args], signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    sys.setswitchinterval(SWITCH_INTERVAL)
    node = None
    try:
        try:
            node = GyroNode()
        except (ParameterError, ProfileError, RecordingError, OSError,
                ParameterException) as exc:
            print(f"mrig_gyro_node: error: {exc}", file=sys.stderr)
            return 2
        if options.executor == "events":
            from rclpy.experimental import EventsExecutor  # noqa: PLC0415

            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        finally:
            node.close()
            executor.shutdown(timeout_sec=1.0)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
