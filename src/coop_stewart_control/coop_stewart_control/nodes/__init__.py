"""ROS 2 wiring of the controllers: one rclpy node per process, no math (the core is ``core/``).

* :mod:`.position_controller_node` (``position_controller``): adaptive FL law and adaptation.
* :mod:`.internal_force_controller_node` (``internal_force_controller``): internal-force law.
* :mod:`.coordinator_node` (``coordinator``): sum, limits, one command per platform.

Messages, parameters and the lockstep machinery are shared with the plants'
(``coop_stewart_sim.nodes``).
"""
