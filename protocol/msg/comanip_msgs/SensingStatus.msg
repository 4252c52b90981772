# Health of the F/T sensing chain.
std_msgs/Header header
# Bias removed by the last tare, in the sensor frame.
geometry_msgs/Wrench bias
uint64 samples
uint64 rejected
# Faults active now: "stale", "implausible", "saturated", ...
string[] faults
