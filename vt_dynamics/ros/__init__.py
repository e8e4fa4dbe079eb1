"""
The runtime layer: what the product (nodes, CLI) and the test kit share.

- :mod:`vt_dynamics.ros.processes`: nodes and commands as child processes (``NodeProcess``).
- :mod:`vt_dynamics.ros.domain`: ROS domain choice and localhost discovery.
- :mod:`vt_dynamics.ros.background`: an rclpy node in its own context, spun in a background
  thread (``InProcessNode``), and ``message_class`` for ``'pkg/msg/Name'`` type names.

Nothing here knows the model; the contract (topic names, keys) is in
:mod:`vt_dynamics.contract`.
"""
