//! comanip ergonomics service.
