# Step-tagged state of the rigid object, published by object_world once per step.
# header.stamp: sim time of step k (s); header.frame_id: "world".
std_msgs/Header header
# Lockstep step index k (step k is at t = k * dt).
uint64 step
# Pose of the object CoM frame in the world frame: position (m), orientation (unit quaternion, body to world).
geometry_msgs/Pose pose
# Twist of the object in world coordinates: linear = CoM velocity p_dot (m/s), angular = omega (rad/s).
geometry_msgs/Twist twist
# Acceleration of the object at state k-1 (the one that led to this state; it is known only once
# step k-1 was solved), world coordinates: linear = p_ddot (m/s^2), angular = omega_dot (rad/s^2).
# Zero at step 0.
geometry_msgs/Accel accel
