"""The ROS 2 node ``mrig_gyro`` (executable ``mrig_gyro_node``, or ``python -m mrig_sim.node``).

Modules: :mod:`.gyro_node` (the node class, a thin shell over
:class:`mrig_sim.sensor.core.GyroCore`), :mod:`.messages` (pure message builders and the
topic table, shared with offline bag writing), :mod:`.parameters` (descriptors from the
schema), :mod:`.inputs` (rate input and step timing, ROS-free), :mod:`.recorder` (bag
recording), :mod:`.harness` (starting the node in a subprocess for tests and benchmarks),
:mod:`.main` (entry point), :mod:`.balance_service` and :mod:`.balance_worker` (the
``~/balance`` service and its worker process). Importing this package does not import rclpy.
"""
