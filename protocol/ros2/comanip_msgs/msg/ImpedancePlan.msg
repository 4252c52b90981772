# A plan of force reference and admittance from the GP-MPC planner (eqs. 13-20).
uint8 STATUS_CONVERGED=0
uint8 STATUS_ITERATION_LIMIT=1
uint8 STATUS_SOFTENED=2
uint8 STATUS_FAILED=3
# header.stamp: the time of the state the plan was computed for; step k applies from stamp + k * step_dt.
std_msgs/Header header
uint64 plan_id
# Duration of each step, s.
float64 step_dt
# The plan may be applied until header.stamp + valid_for, s.
float64 valid_for
uint8 solver_status
# Wall time the solve took, s.
float64 solve_time
uint32 sqp_iterations
uint32 qp_iterations
float64 objective
ImpedanceStep[] steps
PlannedTrajectory[] trajectories
