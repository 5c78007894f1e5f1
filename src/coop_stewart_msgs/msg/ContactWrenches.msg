# Step-tagged contact wrenches exerted BY each platform ON the object (what the grasp F/T
# sensors measure), published by object_world for the step that ended at state k.
# header.stamp: sim time of step k (s); header.frame_id: "world".
std_msgs/Header header
# Lockstep step index k of the state these wrenches produced (they act over step k-1 -> k).
uint64 step
# One wrench per grasp, platform order: force (N) and moment about that grasp point (N m), world
# coordinates.
geometry_msgs/Wrench[] wrench
# Frame name of each grasp point ("platform1_grasp", ...), same order as wrench.
string[] frame_id
