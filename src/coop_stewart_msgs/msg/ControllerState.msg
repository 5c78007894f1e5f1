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
