//! comanip planner service.
