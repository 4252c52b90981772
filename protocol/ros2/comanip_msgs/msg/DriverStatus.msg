# State of the 1 kHz admittance driver, the only process that commands the robot.
uint8 MODE_IDLE=0
uint8 MODE_MPC=1
uint8 MODE_FALLBACK=2
uint8 MODE_HOLD=3
uint8 MODE_STOPPED=4
uint8 MODE_COMPLIANT=5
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
# The faults of `faults` as bits (bit i: fault i, in this order): no_plan, plan_expired, wrench_stale,
# wrench_invalid, state_stale, state_invalid, limit, invalid_command, outside_workspace, wrench_decode_rejected,
# wrench_late, wrench_stamp_ahead, wrench_silent, state_stamp_future, clock_reset, plan_silent,
# force_quasi_static, force_transient, protective_stop, plan_rejected.
uint64 fault_flags
# Largest measured force (norm) in the report's window, N.
float64 peak_force_n
# Force limits in force (the lowest of the cell's body regions, ISO/TS 15066 Annex A by default), N.
float64 quasi_static_limit_n
float64 transient_limit_n
# Times the measured force crossed a limit (compliant or stop) since start.
uint64 force_limit_events
# Ticks with a clock fault since start, robot clock resets since start, protective stops since start.
uint64 clock_faults
uint64 clock_resets
uint64 stops
