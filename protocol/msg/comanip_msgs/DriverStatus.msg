# State of the 1 kHz admittance driver, the only process that commands the robot.
uint8 MODE_IDLE=0
uint8 MODE_MPC=1
uint8 MODE_FALLBACK=2
uint8 MODE_HOLD=3
uint8 MODE_STOPPED=4
std_msgs/Header header
uint8 mode
uint64 active_plan_id
# Admittance being rendered now, per axis (see ImpedanceStep).
float64[6] mass
float64[6] damping
geometry_msgs/Wrench force_reference
# Faults active now, as short reason strings.
string[] faults
uint64 ticks
uint64 plans_accepted
uint64 plans_rejected
# Reasons plans were rejected, with their counts (same length).
string[] reject_reasons
uint64[] reject_counts
uint64 wrench_stale
uint64 state_stale
uint64 limit_hits
# Ticks whose bounded wait for the wrench of their state's instant ran out (an older wrench, or none, was used).
uint64 wrench_late
LoopTiming timing
