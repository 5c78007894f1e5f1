# Task-space contribution of one platform at its grasp point for step k, from which object_world
# solves the exact rigid-grasp dynamics: the contact wrench on the object is
#   F_e = bias_wrench - apparent_inertia * (G_i^T xdd)
# where xdd is the object acceleration [p_ddot; omega_dot] (world).
# header.stamp: sim time of step k (s); header.frame_id: the grasp frame ("platform1_grasp");
# all vectors are world coordinates, moments about the grasp point.
std_msgs/Header header
# Lockstep step index k.
uint64 step
# Index of the platform (1-based, as in the topic name).
uint32 platform
# Apparent spatial inertia J_i of platform plus legs at the grasp point (6x6, row-major):
# rows/cols [force (N) / linear accel (m/s^2); moment (N m) / angular accel (rad/s^2)].
float64[36] apparent_inertia
# Bias wrench b_i = H_i F_i - eta_i - J_i * d/dt(G_i^T) xd: [force (N); moment about grasp (N m)].
float64[6] bias_wrench
# Leg lengths (m), leg velocities (m/s) and applied leg forces (N) of this platform at step k.
float64[6] leg_length
float64[6] leg_velocity
float64[6] leg_force
# Condition number of the force map H with moment rows scaled by the platform radius (-).
float64 cond_h
