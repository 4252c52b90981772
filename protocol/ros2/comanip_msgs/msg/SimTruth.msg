# Ground truth from the simulator, for tests and evaluation.
std_msgs/Header header
geometry_msgs/Wrench human_force
geometry_msgs/Wrench contact_force
geometry_msgs/Wrench disturbance_force
string goal
uint32 goal_index
bool in_contact
# Penetration depth of the contact, m (0 when not in contact).
float64 penetration
geometry_msgs/Point shoulder
