# Measured state of the tool centre point, in the robot base frame (header.frame_id).
std_msgs/Header header
geometry_msgs/Pose pose
geometry_msgs/Twist twist
# Counts up by one per sample; a gap means samples were lost.
uint64 sequence
