# The human arm model at the tool (eqs. 10-11, 15).
std_msgs/Header header
# Shoulder rotations q1..q3 and elbow q4, rad.
float64[4] joint_angles
# Joint torques tau = J^T f, N m.
float64[4] joint_torques
# sqrt(det(J J^T)), m^3.
float64 manipulability
# Ergonomic cost tau^T Q tau.
float64 cost
geometry_msgs/Point shoulder
geometry_msgs/Point elbow
geometry_msgs/Point hand
# False when the tool is out of the arm's reach (angles then describe the clamped, stretched arm).
bool reachable
