# Step-tagged contact wrenches exerted BY each platform ON the object (what the grasp F/T
# sensors measure) at state k, under the leg forces of step k. object_world publishes them once it
# has solved step k, just before the state of step k+1 (the controllers use them one step later).
# header.stamp: sim time of step k (s); header.frame_id: "world".
std_msgs/Header header
# Lockstep step index k of the state at which these wrenches act.
uint64 step
# One wrench per grasp, platform order: force (N) and moment about that grasp point (N m), world
# coordinates.
geometry_msgs/Wrench[] wrench
# Frame name of each grasp point ("platform1_grasp", ...), same order as wrench.
string[] frame_id
