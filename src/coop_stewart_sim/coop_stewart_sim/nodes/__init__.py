"""ROS 2 wiring of the plants: one rclpy node per process, no math (the core is ``model/``).

* :mod:`.platform_node` (``platform``): one Stewart platform's plant, run once per platform.
* :mod:`.object_world_node` (``object_world``): the object, the grasp constraint and the clock.
* :mod:`.convert`: messages <-> numpy, the only place that knows message layouts.
* :mod:`.lockstep`: what every lockstep node shares (parameters, QoS, step gate, deadlines).
* :mod:`.monitoring`: a node's share of the runtime monitors (/diagnostics) and of the faults.
* :mod:`.graph`: the process graph as data (node names, parameter schemas, wiring), no rclpy.
"""
