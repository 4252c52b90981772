//! A trial's recorded data: the streams of its MCAP log, decoded into time series that metrics and figures read.
//! Time is the sim clock of the message headers, s.

use std::path::Path;

use comanip_protocol::msgs::{
    Belief, DriverMode, DriverStatus, ImpedancePlan, RobotState, SimTruth, SolverStatus,
};
use comanip_protocol::{Message, decode, streams};
use serde::Serialize;

use super::ExperimentError;
use crate::monitor::Summary;

/// The simulator's ground truth at one step.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TruthSample {
    /// Sim time, s.
    pub t_s: f64,
    /// Contact force on the tool, N (world frame).
    pub contact_force: [f64; 3],
    /// The person's force on the tool, N.
    pub human_force: [f64; 3],
    /// The tool touches the environment.
    pub in_contact: bool,
    /// Deepest penetration, m.
    pub penetration: f64,
    /// Index of the person's goal.
    pub goal_index: u32,
}

/// The robot's measured state at one step.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct StateSample {
    /// Sim time, s.
    pub t_s: f64,
    /// Flange position, m.
    pub position: [f64; 3],
    /// Flange linear velocity, m/s.
    pub velocity: [f64; 3],
}

/// The driver's rendered impedance at one status report.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct DriverSample {
    /// Sim time, s.
    pub t_s: f64,
    /// Rendering the planner's plan (not idle, fallback, hold or stopped).
    pub mpc: bool,
    /// Translational mass rendered, kg.
    pub mass: [f64; 3],
    /// Translational damping rendered, Ns/m.
    pub damping: [f64; 3],
    /// Force reference, N.
    pub force_reference: [f64; 3],
}

/// One plan as published.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PlanSample {
    /// Sim time of its stamp, s.
    pub t_s: f64,
    /// Solver status: 0 converged, 1 iteration limit, 2 softened, 3 failed.
    pub status: u8,
    /// Solve time, s (wall clock).
    pub solve_time_s: f64,
    /// First step's translational mass, kg.
    pub mass: [f64; 3],
    /// First step's translational damping, Ns/m.
    pub damping: [f64; 3],
    /// First step's force reference, N.
    pub force_reference: [f64; 3],
}

/// The belief at one update.
#[derive(Debug, Clone, Serialize)]
pub struct BeliefSample {
    /// Sim time, s.
    pub t_s: f64,
    /// Probability per mode, in [`TrialData::modes`] order.
    pub probabilities: Vec<f64>,
}

/// Everything a trial recorded that metrics use.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TrialData {
    /// Ground truth, every step.
    pub truth: Vec<TruthSample>,
    /// Robot state, every step.
    pub states: Vec<StateSample>,
    /// Driver status reports.
    pub driver: Vec<DriverSample>,
    /// Plans.
    pub plans: Vec<PlanSample>,
    /// The belief's mode names.
    pub modes: Vec<String>,
    /// Belief updates, at most one per 10 ms of sim time.
    pub belief: Vec<BeliefSample>,
    /// The run monitor's summary.
    pub summary: Summary,
    /// The scenario the trial ran (with its run seed), for metrics that need the geometry.
    #[serde(skip)]
    pub scenario: Option<comanip_sim::Scenario>,
}

fn is<M: Message>(topic: &str, stream: &streams::Stream<M>) -> bool {
    streams::find(topic).is_some_and(|i| i.name == stream.name)
}

fn three(v: &[f64; 6]) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

impl TrialData {
    /// Reads a trial's recording (messages that do not decode are skipped) and sorts every series by time.
    pub fn load(
        path: &Path,
        summary: Summary,
        scenario: Option<comanip_sim::Scenario>,
    ) -> Result<Self, ExperimentError> {
        let bad = |e: &dyn std::fmt::Display| ExperimentError::Recording {
            path: path.to_owned(),
            reason: e.to_string(),
        };
        let log = comanip_recorder::Log::open(path).map_err(|e| bad(&e))?;
        let mut d = TrialData {
            summary,
            scenario,
            ..Default::default()
        };
        let mut next_belief_t = f64::NEG_INFINITY;
        log.for_each(|m| {
            let topic = m.channel.topic.as_str();
            if is(topic, &streams::SIM_TRUTH) {
                if let Ok(s) = decode::<SimTruth>(&m.data) {
                    d.truth.push(TruthSample {
                        t_s: s.header.stamp.as_secs_f64(),
                        contact_force: s.contact_force.force.to_array(),
                        human_force: s.human_force.force.to_array(),
                        in_contact: s.in_contact,
                        penetration: s.penetration,
                        goal_index: s.goal_index,
                    });
                }
            } else if is(topic, &streams::ROBOT_STATE) {
                if let Ok(s) = decode::<RobotState>(&m.data) {
                    d.states.push(StateSample {
                        t_s: s.header.stamp.as_secs_f64(),
                        position: s.pose.position.to_array(),
                        velocity: s.twist.linear.to_array(),
                    });
                }
            } else if is(topic, &streams::DRIVER_STATUS) {
                if let Ok(s) = decode::<DriverStatus>(&m.data) {
                    d.driver.push(DriverSample {
                        t_s: s.header.stamp.as_secs_f64(),
                        mpc: s.mode == DriverMode::Mpc,
                        mass: three(&s.mass),
                        damping: three(&s.damping),
                        force_reference: s.force_reference.force.to_array(),
                    });
                }
            } else if is(topic, &streams::PLANNER_PLAN) {
                if let Ok(p) = decode::<ImpedancePlan>(&m.data)
                    && let Some(step) = p.steps.first()
                {
                    d.plans.push(PlanSample {
                        t_s: p.header.stamp.as_secs_f64(),
                        status: match p.solver_status {
                            SolverStatus::Converged => 0,
                            SolverStatus::IterationLimit => 1,
                            SolverStatus::Softened => 2,
                            SolverStatus::Failed => 3,
                        },
                        solve_time_s: p.solve_time,
                        mass: three(&step.mass),
                        damping: three(&step.damping),
                        force_reference: step.force_reference.force.to_array(),
                    });
                }
            } else if is(topic, &streams::INTENT_BELIEF)
                && let Ok(b) = decode::<Belief>(&m.data)
            {
                let t = b.header.stamp.as_secs_f64();
                if t >= next_belief_t {
                    next_belief_t = t + 0.01;
                    if d.modes.is_empty() {
                        d.modes = b.modes.clone();
                    }
                    if b.modes == d.modes {
                        d.belief.push(BeliefSample {
                            t_s: t,
                            probabilities: b.probabilities,
                        });
                    }
                }
            }
            Ok(())
        })
        .map_err(|e| bad(&e))?;
        d.truth.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        d.states.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        d.driver.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        d.plans.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        d.belief.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        Ok(d)
    }

    /// Time of the first truth sample in contact, s.
    pub fn first_contact_s(&self) -> Option<f64> {
        self.truth.iter().find(|s| s.in_contact).map(|s| s.t_s)
    }

    /// The driver's rendered impedance at time `t` (the last report at or before it).
    pub fn driver_at(&self, t: f64) -> Option<&DriverSample> {
        let i = self.driver.partition_point(|s| s.t_s <= t);
        i.checked_sub(1).and_then(|i| self.driver.get(i))
    }

    /// The robot state at time `t` (the last at or before it).
    pub fn state_at(&self, t: f64) -> Option<&StateSample> {
        let i = self.states.partition_point(|s| s.t_s <= t);
        i.checked_sub(1).and_then(|i| self.states.get(i))
    }

    /// Sim time of the last truth sample, s.
    pub fn end_s(&self) -> f64 {
        self.truth.last().map_or(0.0, |s| s.t_s)
    }
}
