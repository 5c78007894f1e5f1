# Step-tagged vector of actuator (leg) forces. Positive force pushes (extends the leg).
# header.stamp: sim time of step k (s); header.frame_id: the platform base frame ("platform1_base")
# for a single platform's command, or "world" for a stacked vector of all platforms.
std_msgs/Header header
# Lockstep step index k the forces belong to.
uint64 step
# Which part this is: "command" (applied), "motion" (position controller part),
# "internal" (internal-force controller part).
string part
# Leg forces (N): 6 per platform, platform-major (platform1 leg1..leg6, platform2 leg1..leg6, ...).
float64[] force
# Per leg: true where the actuator limit clipped the force (same length as force, or empty).
bool[] saturated
