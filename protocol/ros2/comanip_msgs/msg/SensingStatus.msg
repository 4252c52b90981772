# Health of the F/T sensing chain.
std_msgs/Header header
# Bias removed by the last tare, in the sensor frame.
geometry_msgs/Wrench bias
uint64 samples
uint64 rejected
# Faults active now: "stale", "not_tared", "implausible_jump", "tare_refused_force", ...
string[] faults
# The faults of `faults` as bits (bit i: fault i, in this order): stale, not_tared, no_robot_state,
# implausible_non_finite, implausible_out_of_range, implausible_saturated, implausible_jump, decode_rejected,
# tare_refused_force, tare_refused_motion.
uint64 fault_flags
# The bias before the last tare, sensor frame (with `bias`: the old and the new bias).
geometry_msgs/Wrench previous_bias
# Tares completed (the start-up tare included) and refused since start.
uint64 tares
uint64 tares_refused
