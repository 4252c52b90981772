# Pose and velocity the position-controlled robot is to follow, streamed at the control rate.
uint8 MODE_FOLLOW=0
uint8 MODE_HOLD=1
std_msgs/Header header
geometry_msgs/Pose pose
geometry_msgs/Twist twist
# MODE_FOLLOW: track pose and twist; MODE_HOLD: stay where the robot is (pose and twist ignored).
uint8 mode
uint64 sequence
