//! The monitor: condenses a running cell's streams into a [`Summary`].

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use comanip_bus::{Bus, BusError, Subscription};
use comanip_protocol::msgs::{DriverMode, LoopTiming, SolverStatus};
use comanip_protocol::streams;
use serde::Serialize;

/// The belief at one moment.
#[derive(Debug, Clone, Serialize)]
pub struct BeliefSample {
    /// Simulated time, s.
    pub t_s: f64,
    /// The person's true goal then.
    pub true_goal: String,
    /// Probability per mode (in [`Summary::modes`] order).
    pub probabilities: Vec<f64>,
}

/// A stretch of the run during which the person held one goal.
#[derive(Debug, Clone, Serialize)]
pub struct GoalSegment {
    /// The goal.
    pub goal: String,
    /// When the person started heading for it, s.
    pub start_s: f64,
    /// When they switched away (or the run ended), s.
    pub end_s: f64,
    /// Seconds from `start_s` until the belief in this goal first reached 0.9 (None: it never did).
    pub time_to_belief_90_s: Option<f64>,
    /// Belief in this goal at `end_s`.
    pub belief_at_end: f64,
}

/// What the cell did, as far as its streams tell.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// Latest simulated time, s.
    pub sim_time_s: f64,
    /// The belief's mode names.
    pub modes: Vec<String>,
    /// Latest belief per mode.
    pub belief: Vec<f64>,
    /// The belief every 0.25 s of simulated time.
    pub belief_series: Vec<BeliefSample>,
    /// The person's goals over time and how fast the belief found each.
    pub segments: Vec<GoalSegment>,
    /// Peak contact force (norm), N.
    pub peak_contact_force_n: f64,
    /// RMS contact force over the run, N.
    pub rms_contact_force_n: f64,
    /// Peak force of the person (norm), N.
    pub peak_human_force_n: f64,
    /// RMS force of the person, N.
    pub rms_human_force_n: f64,
    /// First contact with the environment, s.
    pub first_contact_s: Option<f64>,
    /// Times contact was lost for at least 5 ms after first touch.
    pub contact_losses: u64,
    /// Latest tool position, m.
    pub tool_position: [f64; 3],
    /// Plans received.
    pub plans: u64,
    /// Plans per simulated second.
    pub plans_per_sim_s: f64,
    /// Plans per wall second.
    pub plans_per_wall_s: f64,
    /// Plans by solver status: converged, iteration limit, softened, failed.
    pub plan_status: [u64; 4],
    /// Median solve time of the plans, ms.
    pub solve_time_p50_ms: f64,
    /// Driver mode now.
    pub driver_mode: String,
    /// Driver status reports per mode: idle, mpc, fallback, hold, stopped, compliant.
    pub driver_mode_reports: [u64; 6],
    /// Every driver fault seen.
    pub faults: Vec<String>,
    /// Plans the driver rejected.
    pub plans_rejected: u64,
    /// Driver ticks.
    pub driver_ticks: u64,
    /// Ticks on which a driver limit clipped the command.
    pub limit_hits: u64,
    /// Driver ticks whose wait for the wrench of their state's instant ran out.
    pub wrench_late: u64,
    /// The driver's loop timing over the run: each percentile the median over the driver's status windows in
    /// which it ticked on robot states (not idle, not stopped); `period_max_us` the longest period of those
    /// windows and `overruns` the run's total.
    pub loop_timing: LoopTiming,
    /// The largest period p99 of those windows, us.
    pub loop_period_p99_worst_us: f64,
    /// Status windows the loop timing summarises.
    pub loop_windows: usize,
}

#[derive(Default)]
struct State {
    s: Summary,
    /// Loop timing of each driver status window in which the loop ran.
    loop_windows: Vec<LoopTiming>,
    goal: String,
    in_contact_since: Option<f64>,
    out_of_contact_since: Option<f64>,
    lost_counted: bool,
    contact_sq: f64,
    human_sq: f64,
    truth_samples: u64,
    next_series_t: f64,
    solve_times: Vec<f64>,
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl State {
    fn belief_of(&self, goal: &str) -> f64 {
        self.s
            .modes
            .iter()
            .position(|m| m == goal)
            .map_or(0.0, |i| self.s.belief[i])
    }
}

/// Subscriptions that keep a [`Summary`] up to date.
pub struct Monitor {
    state: Arc<Mutex<State>>,
    started: Instant,
    _subscriptions: Vec<Subscription>,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Monitor")
    }
}

fn lock(state: &Mutex<State>) -> std::sync::MutexGuard<'_, State> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Monitor {
    /// Subscribes to the cell's truth, belief, plans, robot state and driver status.
    pub fn start(bus: &Bus) -> Result<Self, BusError> {
        let state = Arc::new(Mutex::new(State::default()));
        let mut subs = Vec::new();
        let st = state.clone();
        subs.push(bus.subscribe(&streams::SIM_TRUTH, move |r| {
            let m = r.message;
            let t = m.header.stamp.as_secs_f64();
            let mut g = lock(&st);
            g.s.sim_time_s = g.s.sim_time_s.max(t);
            // Goal segments.
            if m.goal != g.goal {
                let end_belief = if g.goal.is_empty() {
                    0.0
                } else {
                    g.belief_of(&g.goal.clone())
                };
                if let Some(last) = g.s.segments.last_mut() {
                    last.end_s = t;
                    last.belief_at_end = end_belief;
                }
                g.goal = m.goal.clone();
                g.s.segments.push(GoalSegment {
                    goal: m.goal.clone(),
                    start_s: t,
                    end_s: t,
                    time_to_belief_90_s: None,
                    belief_at_end: 0.0,
                });
            }
            let c = norm(m.contact_force.force.to_array());
            let h = norm(m.human_force.force.to_array());
            g.s.peak_contact_force_n = g.s.peak_contact_force_n.max(c);
            g.s.peak_human_force_n = g.s.peak_human_force_n.max(h);
            g.contact_sq += c * c;
            g.human_sq += h * h;
            g.truth_samples += 1;
            let n = g.truth_samples as f64;
            g.s.rms_contact_force_n = (g.contact_sq / n).sqrt();
            g.s.rms_human_force_n = (g.human_sq / n).sqrt();
            // Contact losses: out of contact for 5 ms or more after the first touch.
            if m.in_contact {
                g.s.first_contact_s.get_or_insert(t);
                g.in_contact_since.get_or_insert(t);
                g.out_of_contact_since = None;
                g.lost_counted = false;
            } else if g.s.first_contact_s.is_some() {
                g.in_contact_since = None;
                let since = *g.out_of_contact_since.get_or_insert(t);
                if t - since >= 0.005 && !g.lost_counted {
                    g.s.contact_losses += 1;
                    g.lost_counted = true;
                }
            }
            if let Some(seg) = g.s.segments.last_mut() {
                seg.end_s = t;
            }
            if t >= g.next_series_t && !g.s.modes.is_empty() {
                g.next_series_t = t + 0.25;
                let sample = BeliefSample {
                    t_s: t,
                    true_goal: g.goal.clone(),
                    probabilities: g.s.belief.clone(),
                };
                g.s.belief_series.push(sample);
            }
        })?);
        let st = state.clone();
        subs.push(bus.subscribe(&streams::INTENT_BELIEF, move |r| {
            let m = r.message;
            let t = m.header.stamp.as_secs_f64();
            let mut g = lock(&st);
            g.s.modes = m.modes;
            g.s.belief = m.probabilities;
            let goal = g.goal.clone();
            let b = g.belief_of(&goal);
            if let Some(seg) = g.s.segments.last_mut() {
                seg.belief_at_end = b;
                if seg.time_to_belief_90_s.is_none() && b >= 0.9 && t >= seg.start_s {
                    seg.time_to_belief_90_s = Some(t - seg.start_s);
                }
            }
        })?);
        let st = state.clone();
        subs.push(bus.subscribe(&streams::ROBOT_STATE, move |r| {
            lock(&st).s.tool_position = r.message.pose.position.to_array();
        })?);
        let st = state.clone();
        let started = Instant::now();
        subs.push(bus.subscribe(&streams::PLANNER_PLAN, move |r| {
            let m = r.message;
            let mut g = lock(&st);
            g.s.plans += 1;
            let i = match m.solver_status {
                SolverStatus::Converged => 0,
                SolverStatus::IterationLimit => 1,
                SolverStatus::Softened => 2,
                SolverStatus::Failed => 3,
            };
            g.s.plan_status[i] += 1;
            if g.solve_times.len() < 1_000_000 {
                g.solve_times.push(m.solve_time * 1e3);
            }
        })?);
        let st = state.clone();
        subs.push(bus.subscribe(&streams::DRIVER_STATUS, move |r| {
            let m = r.message;
            let mut g = lock(&st);
            let (name, i) = match m.mode {
                DriverMode::Idle => ("idle", 0),
                DriverMode::Mpc => ("mpc", 1),
                DriverMode::Fallback => ("fallback", 2),
                DriverMode::Hold => ("hold", 3),
                DriverMode::Stopped => ("stopped", 4),
                DriverMode::Compliant => ("compliant", 5),
            };
            g.s.driver_mode = name.into();
            g.s.driver_mode_reports[i] += 1;
            for f in m.faults {
                if !g.s.faults.contains(&f) {
                    g.s.faults.push(f);
                }
            }
            g.s.plans_rejected = m.plans_rejected;
            g.s.driver_ticks = m.ticks;
            g.s.limit_hits = m.limit_hits;
            g.s.wrench_late = m.wrench_late;
            g.s.loop_timing.overruns = m.timing.overruns;
            if !matches!(m.mode, DriverMode::Idle | DriverMode::Stopped) && m.timing.period_p50_us > 0.0 {
                g.loop_windows.push(m.timing);
            }
        })?);
        Ok(Self {
            state,
            started,
            _subscriptions: subs,
        })
    }

    /// The summary so far.
    pub fn summary(&self) -> Summary {
        let mut g = lock(&self.state);
        let mut s = g.s.clone();
        s.plans_per_sim_s = if s.sim_time_s > 0.0 {
            s.plans as f64 / s.sim_time_s
        } else {
            0.0
        };
        s.plans_per_wall_s = s.plans as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        let times = &mut g.solve_times;
        if !times.is_empty() {
            times.sort_by(f64::total_cmp);
            s.solve_time_p50_ms = times[times.len() / 2];
        }
        let windows = &g.loop_windows;
        if !windows.is_empty() {
            let median = |field: fn(&LoopTiming) -> f64| {
                let mut v: Vec<f64> = windows.iter().map(field).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            s.loop_timing.period_p50_us = median(|t| t.period_p50_us);
            s.loop_timing.period_p99_us = median(|t| t.period_p99_us);
            s.loop_timing.period_max_us = windows.iter().map(|t| t.period_max_us).fold(0.0, f64::max);
            s.loop_timing.compute_p50_us = median(|t| t.compute_p50_us);
            s.loop_timing.compute_p99_us = median(|t| t.compute_p99_us);
            s.loop_period_p99_worst_us = windows.iter().map(|t| t.period_p99_us).fold(0.0, f64::max);
            s.loop_windows = windows.len();
        }
        s
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "simulated time        {:.2} s", self.sim_time_s)?;
        writeln!(
            f,
            "belief over time (every 0.5 s; true goal, then P per mode {:?}):",
            self.modes
        )?;
        for b in self.belief_series.iter().step_by(2) {
            let p: Vec<String> = b.probabilities.iter().map(|p| format!("{p:.2}")).collect();
            writeln!(
                f,
                "  t={:>6.2} s  goal={:<10} P=[{}]",
                b.t_s,
                b.true_goal,
                p.join(", ")
            )?;
        }
        writeln!(f, "goals:")?;
        for s in &self.segments {
            let ttb = s
                .time_to_belief_90_s
                .map_or("never".to_owned(), |t| format!("{t:.2} s"));
            writeln!(
                f,
                "  {:<10} {:>6.2}-{:>6.2} s  belief>=0.9 after {:<8} belief at end {:.3}",
                s.goal, s.start_s, s.end_s, ttb, s.belief_at_end
            )?;
        }
        writeln!(
            f,
            "force                 contact peak {:.1} N, RMS {:.1} N; person peak {:.1} N, RMS {:.1} N",
            self.peak_contact_force_n,
            self.rms_contact_force_n,
            self.peak_human_force_n,
            self.rms_human_force_n
        )?;
        let first = self
            .first_contact_s
            .map_or("none".to_owned(), |t| format!("{t:.2} s"));
        writeln!(
            f,
            "contact               first at {first}, lost {} times after",
            self.contact_losses
        )?;
        let p = self.tool_position;
        writeln!(
            f,
            "tool at end           [{:.3}, {:.3}, {:.3}] m",
            p[0], p[1], p[2]
        )?;
        writeln!(
            f,
            "MPC                   {} plans, {:.1} per simulated s, {:.1} per wall s, solve p50 {:.2} ms; \
             converged/limit/softened/failed {:?}",
            self.plans, self.plans_per_sim_s, self.plans_per_wall_s, self.solve_time_p50_ms, self.plan_status
        )?;
        let t = &self.loop_timing;
        writeln!(
            f,
            "driver                {} ticks, mode {}, reports idle/mpc/fallback/hold/stopped/compliant {:?}, \
             {} plans rejected, {} limit hits, {} ticks without the wrench of their instant",
            self.driver_ticks,
            self.driver_mode,
            self.driver_mode_reports,
            self.plans_rejected,
            self.limit_hits,
            self.wrench_late
        )?;
        writeln!(
            f,
            "driver loop           period p50 {:.0} us, p99 {:.0} us (medians of {} status windows; worst window p99 \
             {:.0} us, longest {:.0} us), {} overruns; compute p50 {:.1} us, p99 {:.1} us",
            t.period_p50_us,
            t.period_p99_us,
            self.loop_windows,
            self.loop_period_p99_worst_us,
            t.period_max_us,
            t.overruns,
            t.compute_p50_us,
            t.compute_p99_us
        )?;
        let faults = if self.faults.is_empty() {
            "none".to_owned()
        } else {
            self.faults.join(", ")
        };
        write!(f, "faults                {faults}")
    }
}
