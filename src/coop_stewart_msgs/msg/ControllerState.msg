# State of one controller for step k (the pattern of control_msgs' controller states).
# header.stamp: sim time of step k (s); header.frame_id: frame of the vectors ("world" or "object").
std_msgs/Header header
# Lockstep step index k.
uint64 step
# Names of the entries of the vectors below, with their units, e.g. "x[m]", "rot_x[rad]", "f1_x[N]".
string[] names
# Reference (desired) values.
float64[] reference
# Fed-back (measured) values.
float64[] feedback
# Error = feedback - reference (orientation: rotation vector log(R R_d^T), rad).
float64[] error
# Controller output (e.g. commanded object acceleration v (m/s^2, rad/s^2) or internal wrench (N, N m)).
float64[] output
# Parameter estimate of an adaptive controller used at step k, empty for a controller without
# one: the position controller's theta_hat = [m (kg); Ixx, Ixy, Ixz, Iyy, Iyz, Izz (kg m^2, about
# the CoM, object axes)].
float64[] estimate
# Object wrench the controller asks for at step k, empty for a controller that asks none: the
# position controller's [force (N); moment about the CoM (N m)], world axes.
float64[] wrench
