# Status of a node or of the whole run.
# header.stamp: sim time (s); header.frame_id: "world".
uint8 RUNNING=0
uint8 FINISHED=1
uint8 STOPPED=2
uint8 FAULT=3
std_msgs/Header header
# Last completed lockstep step.
uint64 step
# One of the constants above.
uint8 state
# Name of the reporting node ("object_world", "coordinator", ...).
string node
# Human-readable reason, empty while RUNNING.
string message
# Id of the run the node belongs to (scripts/coop run prints it and writes it to run.json);
# empty from an observer or a tool outside a run. Nodes refuse a status of another run id.
string run_id
