# The mean trajectory the planner predicts for one mode (human goal), with its position variance.
string mode
float64 belief
geometry_msgs/Point[] position
# Per step, the variance of x, y and z in m^2.
geometry_msgs/Vector3[] position_variance
