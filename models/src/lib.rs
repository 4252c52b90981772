//! The paper's models as pure functions and plain structs (Haninger, Hegeler, Peternel 2023, sections 3-4).
//!
//! No I/O, no threads, no zenoh: every equation of the paper that comanip uses has its one home here, so the
//! planner, the estimators and the services share the same code, and each piece is tested and benchmarked alone.
//!
//! (Module overview and the errata table are filled in by the modules' authors.)
#![deny(missing_docs)]

mod force_model;

pub use force_model::{ForceModel, ForcePrediction, MAX_DIM};
