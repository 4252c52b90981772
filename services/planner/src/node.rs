//! The bus wrapper: state, belief, wrench and driver status in; one validated plan per solve out.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown, wall_clock_ns};
use comanip_models::{GpError, ModelSet};
use comanip_mpc::{Planner, PlannerError, PlannerInput, PlannerModel, SolveStatus};
use comanip_protocol::Validate;
use comanip_protocol::msgs::{Belief, DriverMode};
use comanip_protocol::ros::Time;
use comanip_protocol::streams;

use crate::clock::{ClockGuard, StampVerdict};
use crate::config::{Config, ConfigError};
use crate::plan_msg::{PlanContext, PlanMessage};
use crate::predict::{LatencyEstimator, RobotClock, predict_state};

/// Why the planner service could not start.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The model file could not be loaded.
    #[error("planner model `{path}`: {source}")]
    Model {
        /// The model file.
        path: String,
        /// Why.
        source: GpError,
    },
    /// The MPC refused the models or settings.
    #[error("planner: {0}")]
    Planner(#[from] PlannerError),
    /// Subscribing or publishing could not be set up.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// What the service did, returned by [`run_counted`] when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PlannerCounters {
    /// Solves made.
    pub solves: u64,
    /// Solves that converged.
    pub converged: u64,
    /// Solves that stopped at the iteration limit.
    pub iteration_limit: u64,
    /// Solves with a softened constraint.
    pub softened: u64,
    /// Solves that failed (the plan is the previous one shifted and clamped).
    pub failed: u64,
    /// Solves refused by the library (a bad input).
    pub input_errors: u64,
    /// Plans that failed validation and were not published.
    pub invalid_plans: u64,
    /// Plans published.
    pub published: u64,
    /// Plans the bus refused.
    pub publish_failures: u64,
    /// Solves made with the uniform belief (no belief, a stale one or one with other mode names).
    pub uniform_belief: u64,
    /// Solves whose prediction used zero force (no fresh wrench).
    pub stale_wrench: u64,
    /// Solves whose prediction used the impedance reported by the driver.
    pub driver_impedance: u64,
    /// The latency estimate when the service stopped, s.
    pub latency_estimate_s: f64,
    /// Sum of the lookaheads used, s (divide by `solves` for the mean).
    pub lookahead_sum_s: f64,
    /// Sum of the solve wall times, s.
    pub solve_time_sum_s: f64,
    /// Robot clock resets (each dropped the warm start, the latency estimate and the last plan).
    pub clock_resets: u64,
    /// States set aside as stamped too far in the future.
    pub clock_faults: u64,
}

/// Newest robot state: stamp (ns), position (m), linear velocity (m/s), wall-clock receive time (ns).
type StateSlot = Option<(u64, [f64; 3], [f64; 3], u64)>;
/// Newest force on the tool: stamp (ns), force (N).
type ForceSlot = Option<(u64, [f64; 3])>;
/// Newest rendered impedance: stamp (ns), mass, damping, force reference (translational).
type ImpedanceSlot = Option<(u64, [f64; 3], [f64; 3], [f64; 3])>;

fn slot<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Runs the planner service until `shutdown` is triggered (blocking; give it a thread).
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    run_counted(bus, config, shutdown).map(|_| ())
}

/// Like [`run`], returning the counters when it stops.
pub fn run_counted(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<PlannerCounters, Error> {
    config.validate()?;
    let set = ModelSet::load(&config.model).map_err(|source| Error::Model {
        path: config.model.display().to_string(),
        source,
    })?;
    let names: Vec<String> = set.modes().iter().map(|m| m.name().to_string()).collect();
    let mut planner = Planner::new(PlannerModel::Gp(set), config.mpc.clone())?;
    let _alive = bus.declare_alive("planner")?;

    let state: Arc<Mutex<StateSlot>> = Arc::default();
    let force: Arc<Mutex<ForceSlot>> = Arc::default();
    let impedance: Arc<Mutex<ImpedanceSlot>> = Arc::default();
    let belief: Arc<Mutex<Option<Belief>>> = Arc::default();
    let _subs = (
        {
            let s = state.clone();
            // The latest state as received: the loop judges its stamp (a clock that jumped back must not be
            // ignored as older, nor one far-future stamp hide every state after it).
            bus.subscribe(&streams::ROBOT_STATE, move |r| {
                let m = &r.message;
                let t = m.header.stamp.as_nanos();
                let (p, v) = (m.pose.position.to_array(), m.twist.linear.to_array());
                *slot(&s) = Some((t, p, v, r.received_ns));
            })?
        },
        {
            let s = force.clone();
            bus.subscribe(&streams::SENSING_WRENCH, move |r| {
                let m = &r.message;
                *slot(&s) = Some((m.header.stamp.as_nanos(), m.wrench.force.to_array()));
            })?
        },
        {
            let s = impedance.clone();
            bus.subscribe(&streams::DRIVER_STATUS, move |r| {
                let m = &r.message;
                // Only a driver rendering an admittance tells us the impedance the tool moves with.
                if matches!(m.mode, DriverMode::Mpc | DriverMode::Fallback) {
                    let a3 = |a: &[f64; 6]| [a[0], a[1], a[2]];
                    let fr = m.force_reference.force.to_array();
                    *slot(&s) = Some((m.header.stamp.as_nanos(), a3(&m.mass), a3(&m.damping), fr));
                }
            })?
        },
        {
            let s = belief.clone();
            bus.subscribe(&streams::INTENT_BELIEF, move |r| {
                *slot(&s) = Some(r.message);
            })?
        },
    );
    let mut publisher = bus.publisher(&streams::PLANNER_PLAN)?;

    let s = &config.mpc;
    let modes = names.len();
    let step_dt = s.dt;
    let valid_for = config.valid_for();
    let ns = |secs: f64| (secs * 1e9) as u64;
    let mut message = PlanMessage::new(&names, "control");
    let mut latency = LatencyEstimator::new(
        config.initial_latency_s,
        config.latency_window,
        config.max_lookahead_s,
    );
    let mut clock = RobotClock::new();
    let mut counters = PlannerCounters::default();
    let mut belief_now = vec![1.0 / modes as f64; modes];
    let mut clock_guard = ClockGuard::new(
        config.clock_reset_s,
        config.max_clock_jump_s,
        config.clock_confirm_states,
    );
    // The receive time of the last state judged, to tell a new state from the same one read again.
    let mut last_received: Option<u64> = None;
    // The last published plan's stamp (ns), to read the impedance it asks for when no driver reports one.
    let mut last_plan_stamp: Option<u64> = None;
    let mut plan_id = 0u64;
    let period = Duration::from_secs_f64(config.period_s);
    let mut last_start: Option<Instant> = None;

    while !shutdown.is_triggered() {
        if let Some(t) = last_start {
            let elapsed = t.elapsed();
            if elapsed < period && shutdown.wait_timeout(period - elapsed) {
                break;
            }
        }
        let Some((stamp, mut pose, mut velocity, received)) = *slot(&state) else {
            shutdown.wait_timeout(Duration::from_millis(1));
            continue;
        };
        if last_received == Some(received) {
            // Nothing new to plan from.
            shutdown.wait_timeout(Duration::from_micros(200));
            continue;
        }
        last_received = Some(received);
        match clock_guard.observe(stamp, received) {
            StampVerdict::Newer => {}
            StampVerdict::Repeat => continue,
            StampVerdict::Future => {
                counters.clock_faults += 1;
                continue;
            }
            StampVerdict::Reset => {
                // The robot clock restarted: the warm start, the latency measured on the old clock and the
                // last plan's stamp mean nothing on the new one.
                counters.clock_resets += 1;
                planner.reset();
                latency = LatencyEstimator::new(
                    config.initial_latency_s,
                    config.latency_window,
                    config.max_lookahead_s,
                );
                clock = RobotClock::new();
                last_plan_stamp = None;
            }
        }
        last_start = Some(Instant::now());
        clock.observe(stamp, received);

        // The impedance the tool moves with until the plan arrives: the driver's report, else the step of our
        // last plan in effect now, else the configured initial values.
        let mut mass = [config.initial_mass; 3];
        let mut damping = [config.initial_damping; 3];
        let mut force_reference = [0.0; 3];
        let reported = *slot(&impedance);
        // Fresh: stamped at most `max_s` before the state, and not far after it (a report on a clock from
        // before a reset).
        let fresh = |t: u64, max_s: f64| {
            t <= stamp.saturating_add(ns(config.max_lookahead_s)) && stamp.saturating_sub(t) <= ns(max_s)
        };
        match (reported, last_plan_stamp) {
            (Some((t, m, d, fr)), _)
                if fresh(t, config.max_driver_status_age_s)
                    && m.iter().chain(&d).all(|v| v.is_finite() && *v > 0.0) =>
            {
                (mass, damping, force_reference) = (m, d, fr);
                counters.driver_impedance += 1;
            }
            (_, Some(t0)) if stamp >= t0 && stamp - t0 <= ns(valid_for) => {
                let steps = &message.message().steps;
                let k = (((stamp - t0) as f64 * 1e-9 / step_dt) as usize).min(steps.len().saturating_sub(1));
                if let Some(st) = steps.get(k) {
                    mass.copy_from_slice(&st.mass[..3]);
                    damping.copy_from_slice(&st.damping[..3]);
                    force_reference.copy_from_slice(&st.force_reference.force.to_array());
                }
            }
            _ => {}
        }
        let f = match *slot(&force) {
            Some((t, f)) if fresh(t, config.max_wrench_age_s) => f,
            _ => {
                counters.stale_wrench += 1;
                [0.0; 3]
            }
        };
        if !belief_for(
            &slot(&belief),
            &names,
            stamp,
            ns(config.max_belief_age_s),
            ns(config.max_lookahead_s),
            &mut belief_now,
        ) {
            counters.uniform_belief += 1;
        }

        // Plan for the moment the plan will be applied.
        let lookahead = (latency.estimate_s() + config.extra_latency_s).min(config.max_lookahead_s);
        predict_state(
            &mut pose,
            &mut velocity,
            &f,
            &force_reference,
            &mass,
            &damping,
            s.integrator,
            lookahead,
            config.prediction_substep_s,
        );
        let input = PlannerInput {
            pose: &pose,
            velocity: &velocity,
            belief: &belief_now,
            mass: &mass,
            damping: &damping,
        };
        let plan = match planner.solve(&input) {
            Ok(plan) => plan,
            Err(_) => {
                counters.input_errors += 1;
                continue;
            }
        };
        counters.solves += 1;
        counters.lookahead_sum_s += lookahead;
        counters.solve_time_sum_s += plan.solve_time_s;
        match plan.status {
            SolveStatus::Converged => counters.converged += 1,
            SolveStatus::IterationLimit => counters.iteration_limit += 1,
            SolveStatus::Softened => counters.softened += 1,
            SolveStatus::Failed => counters.failed += 1,
        }
        plan_id += 1;
        let plan_stamp = stamp + ns(lookahead);
        let msg = message.fill(
            plan,
            &PlanContext {
                stamp: Time::from_nanos(plan_stamp),
                plan_id,
                step_dt,
                valid_for,
                belief: &belief_now,
                rotational_mass: config.rotational_mass,
                rotational_damping: config.rotational_damping,
            },
        );
        // The latency of this plan in robot time: how far the robot clock moved while we planned.
        // (Not from a state on another clock: one stamped far ahead, or after a reset.)
        if let Some((newest, _, _, received)) = *slot(&state)
            && newest >= stamp
            && newest - stamp <= ns(config.max_clock_jump_s)
        {
            clock.observe(newest, received);
            let now = clock.now(newest, received, wall_clock_ns(), ns(config.max_lookahead_s));
            latency.observe(now.saturating_sub(stamp) as f64 * 1e-9);
        }
        if msg.validate().is_err() {
            counters.invalid_plans += 1;
            // Do not warm-start from a plan we refused to send.
            planner.reset();
            continue;
        }
        match publisher.put(msg) {
            Ok(()) => {
                counters.published += 1;
                last_plan_stamp = Some(plan_stamp);
            }
            Err(_) => counters.publish_failures += 1,
        }
    }
    counters.latency_estimate_s = latency.estimate_s();
    Ok(counters)
}

/// The belief in the planner's mode order from the latest belief message; the uniform belief (and `false`) when
/// there is none, it is older than `max_age_ns` at `stamp` or stamped more than `max_ahead_ns` after it (a
/// belief on the clock from before a reset), or its modes are not the planner's.
fn belief_for(
    msg: &Option<Belief>,
    names: &[String],
    stamp: u64,
    max_age_ns: u64,
    max_ahead_ns: u64,
    out: &mut [f64],
) -> bool {
    let uniform = |out: &mut [f64]| {
        let p = 1.0 / out.len() as f64;
        out.iter_mut().for_each(|b| *b = p);
        false
    };
    let Some(b) = msg else {
        return uniform(out);
    };
    let t = b.header.stamp.as_nanos();
    if stamp.saturating_sub(t) > max_age_ns || t > stamp.saturating_add(max_ahead_ns) {
        return uniform(out);
    }
    for (o, name) in out.iter_mut().zip(names) {
        match b.modes.iter().position(|m| m == name) {
            Some(i) => *o = b.probabilities[i],
            None => return uniform(out),
        }
    }
    let sum: f64 = out.iter().sum();
    if sum.is_nan() || sum <= 0.0 {
        return uniform(out);
    }
    out.iter_mut().for_each(|b| *b /= sum);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use comanip_protocol::ros::Header;

    fn belief(t: u64, modes: &[&str], p: &[f64]) -> Option<Belief> {
        Some(Belief {
            header: Header::new(Time::from_nanos(t), "base"),
            modes: modes.iter().map(|s| s.to_string()).collect(),
            probabilities: p.to_vec(),
            log_likelihoods: vec![0.0; p.len()],
            updated: true,
        })
    }

    #[test]
    fn belief_is_matched_by_name_and_falls_back_to_uniform() {
        let names = vec!["a".to_string(), "b".to_string()];
        let mut out = [0.0; 2];
        // Reordered modes are mapped by name.
        assert!(belief_for(
            &belief(100, &["b", "a"], &[0.8, 0.2]),
            &names,
            100,
            10,
            10,
            &mut out
        ));
        assert_eq!(out, [0.2, 0.8]);
        // Stale, missing or foreign beliefs give the uniform one.
        assert!(!belief_for(
            &belief(0, &["a", "b"], &[0.8, 0.2]),
            &names,
            100,
            10,
            10,
            &mut out
        ));
        assert_eq!(out, [0.5, 0.5]);
        assert!(!belief_for(&None, &names, 100, 10, 10, &mut out));
        assert!(!belief_for(
            &belief(100, &["a", "c"], &[0.8, 0.2]),
            &names,
            100,
            10,
            10,
            &mut out
        ));
        assert_eq!(out, [0.5, 0.5]);
    }

    #[test]
    fn a_belief_from_before_a_clock_reset_is_not_fresh() {
        let names = vec!["a".to_string(), "b".to_string()];
        let mut out = [0.0; 2];
        // The robot clock restarted near zero; intent's last belief is stamped on the old clock, far ahead.
        let old = belief(1_000_000_000_000, &["a", "b"], &[0.9, 0.1]);
        assert!(!belief_for(
            &old,
            &names,
            5_000_000,
            50_000_000,
            100_000_000,
            &mut out
        ));
        assert_eq!(out, [0.5, 0.5]);
        // One stamped a little after the state (the wrench it came from is newer) is fresh.
        let newer = belief(5_500_000, &["a", "b"], &[0.9, 0.1]);
        assert!(belief_for(
            &newer,
            &names,
            5_000_000,
            50_000_000,
            100_000_000,
            &mut out
        ));
        assert_eq!(out, [0.9, 0.1]);
    }
}
