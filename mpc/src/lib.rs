//! The GP-MPC planner: force reference and admittance planned by SQP.
