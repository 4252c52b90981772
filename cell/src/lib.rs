//! The whole cell wired together, for `comanip demo`, `comanip teach` and `comanip fit`.
//!
//! - [`run_cell`]: every service of a cell on its own thread over one bus (the demo's embedded zenoh session),
//!   the sim as the robot, optionally the recorder, until the scenario ends; returns a [`CellReport`].
//! - [`Monitor`]: subscribes to truth, belief, plans and driver status and condenses a run into a [`Summary`]
//!   (belief over time and time to the true goal, peak and RMS force, contact losses, MPC rate, loop timing,
//!   faults). The end-to-end tests use it on cells whose services run in separate processes.
//! - [`teach`] and [`fit`]: the simulated person demonstrates each goal with the driver at a fixed low impedance;
//!   the recordings become a GP [`comanip_models::ModelSet`].
//! - [`experiment`]: `comanip experiment`, the paper's section 6 experiments as seeded trials of teach, fit and
//!   run per planner configuration, with metrics, effects, figures and a report.
//! - [`check`]: `comanip check faults`, the fault matrix: driver, sensing and the simulated robot in one
//!   process, each fault injected in turn, detection, reaction time, force, speed and final mode against limits.
//! - [`bundled_model`]: the model sets shipped for the bundled scenarios (made by `teach` + `fit`).
//! - [`run_cell_bench`]: `comanip bench cell`, the running cell's sensor-to-command latency, loop period error
//!   and MPC rate, with the services in their own processes.
#![deny(missing_docs)]

mod bench;
mod cell;
pub mod check;
pub mod experiment;
mod monitor;
mod teach;

pub use bench::{
    CellBenchError, CellBenchOptions, CellBenchReport, Children, PhaseReport, run_cell_bench, spawn_burner,
};
pub use cell::{CellError, CellOptions, CellReport, LiveStatus, run_cell};
pub use monitor::{BeliefSample, GoalSegment, Monitor, Summary};
pub use teach::{
    DemoFile, FitDimReport, FitModeReport, FitReport, PoseForce, TeachReport, TeachSettings, demo_scenario,
    fit, load_demonstration, teach,
};

/// The GP model set shipped for a bundled scenario, as model-file JSON, if there is one.
pub fn bundled_model(scenario: &str) -> Option<&'static str> {
    match scenario {
        "peg-in-hole" => Some(include_str!("../models/peg-in-hole.json")),
        _ => None,
    }
}
