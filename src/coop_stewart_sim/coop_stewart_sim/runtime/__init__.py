"""Runtime layer of the plant side (no rclpy): what a run needs besides the physics.

* :mod:`.faults`: the scenario's faults as data, the F/T sensor model and the contact-wrench
  channel (drops, delays) between the object and the controllers;
* :mod:`.monitors`: the runtime monitors (stroke, joint cones, cond(H), forces, internal wrench,
  tracking, non-finite values), their event log and the safe hold;
* :mod:`.gate`: the step gate of a lockstep node (which inputs step k needs, in order).

It sits between the physics of :mod:`coop_stewart_sim.model` (which never imports it) and the
embedded simulation and ROS nodes that call it (DESIGN.md "Layers").
"""
