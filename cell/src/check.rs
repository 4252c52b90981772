//! `comanip check faults`: the fault matrix to run before a robot is put in the loop.
//!
//! The driver, sensing and the simulated robot run in one process in 1 ms lockstep, without the bus and with a
//! simulated wall clock (1 ms per step), so a run is deterministic and independent of the machine's load. A
//! scripted planner sends a plan every 10 ms (12 kg, 800 N s/m, zero force reference, valid for 40 ms, the
//! stack's validity), offered to the driver before the tick of the state it arrives with, with that state's
//! stamp, as the driver node does. Each fault is injected in turn into a fresh cell, 1 s after start (sensing
//! has tared, the driver renders plans), and the run goes on for 0.8 s (1.0 s for the push, 0.6 s for the
//! impact, 2.0 s for the protective stop's release). External
//! forces are added to the F/T reading: the simulated robot is position-controlled with a 500 N/mm servo, so a
//! push moves it by a fraction of a millimetre and its motion is the driver's command, as on an industrial arm.
//! A pushing body is a spring whose surface advances until its own force is reached; a robot moving into it
//! compresses it further, so the contact force counts what the robot adds.
//!
//! Each fault reports whether the driver (or sensing, or the decoder) detected it, how long after the
//! injection (`reaction_ms`, simulated time; for a force, from the contact force crossing the limit) against its
//! limit, the largest contact force (the physical force ISO/TS 15066 limits) and the largest measured force, the
//! largest commanded speed after the injection, and the driver's mode at the end against the documented one.
//! [`run_fault_matrix`] runs them all; `cell/tests/check_faults.rs` requires every one to pass.

use comanip_driver::{Driver, InputWatch, PlanBuffer, RejectReason, StateInput, WrenchInput, fault};
use comanip_protocol::msgs::{DriverMode, ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::{Header, Time, WrenchStamped};
use comanip_protocol::{DecodeError, decode, encode};
use comanip_sensing::{Outcome, RawSample, Sensing, TareEvent, TareRefusal};
use comanip_sim::{Scenario, Sim};
use serde::Serialize;

/// Why the matrix could not run.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// A configuration is invalid.
    #[error("{0}")]
    Config(String),
    /// The planner's bounds lie outside the driver's envelope.
    #[error(transparent)]
    Envelope(#[from] comanip_driver::EnvelopeError),
    /// The scenario could not be built.
    #[error("scenario: {0}")]
    Scenario(String),
    /// No fault of that name.
    #[error("no fault named `{0}` (see `comanip check faults --list`)")]
    UnknownFault(String),
}

/// What `comanip check faults` runs with.
#[derive(Debug, Clone)]
pub struct CheckOptions {
    /// The driver under test.
    pub driver: comanip_driver::Config,
    /// Sensing under test.
    pub sensing: comanip_sensing::Config,
    /// The planner configuration whose bounds must lie within the driver's envelope (checked first).
    pub planner: Option<comanip_planner::Config>,
    /// The scenario the robot runs in (its person is taken out: the faults bring the forces). Default
    /// `contact-soft`.
    pub scenario: String,
    /// Only these faults (all when empty).
    pub only: Vec<String>,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            driver: comanip_driver::Config::default(),
            sensing: comanip_sensing::Config::default(),
            planner: Some(comanip_planner::Config::default()),
            scenario: "contact-soft".into(),
            only: Vec::new(),
        }
    }
}

/// One fault's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct FaultResult {
    /// Short name.
    pub name: &'static str,
    /// What is injected and what is expected.
    pub description: &'static str,
    /// Whether it was detected (the fault raised, the plan or payload refused).
    pub detected: bool,
    /// From the injection (for forces: the true force crossing the limit) to the detection, ms (simulated).
    pub reaction_ms: f64,
    /// The most `reaction_ms` may be.
    pub limit_ms: f64,
    /// What detected it (the fault or reject reason).
    pub detected_by: String,
    /// Largest contact force on the tool after the injection, N: the force of the injected body (a person's
    /// push, an impactor), including what the robot adds by moving into it, plus the environment's contact
    /// force (the sim's ground truth). The physical force ISO/TS 15066 limits.
    pub peak_force_n: f64,
    /// The most `peak_force_n` may be, N: the quasi-static limit where no force is injected, the transient
    /// limit for a push (no stop), the impactor's own force for an impact (the robot adds nothing to it).
    pub force_limit_n: f64,
    /// Largest force the driver measured after the injection (sensing's filtered F/T reading), N.
    pub peak_measured_n: f64,
    /// Largest commanded speed after the injection, m/s.
    pub max_speed_m_s: f64,
    /// The driver's speed limit, m/s.
    pub speed_limit_m_s: f64,
    /// The driver's mode at the end of the run.
    pub final_mode: String,
    /// The documented final mode.
    pub expected_mode: String,
    /// Every command the driver sent was finite and within its limits.
    pub commands_safe: bool,
    /// Further figures of this fault.
    pub notes: String,
    /// Everything above within its limit.
    pub passed: bool,
}

/// The whole matrix.
#[derive(Debug, Clone, Serialize)]
pub struct FaultMatrix {
    /// One entry per fault, in the order they ran.
    pub faults: Vec<FaultResult>,
    /// The quasi-static and transient force limits in force, N.
    pub force_limits_n: [f64; 2],
    /// Whether the planner's bounds were checked against the driver's envelope (and passed).
    pub envelope_checked: bool,
    /// Every fault passed.
    pub passed: bool,
}

/// The faults, by name, with their description, in the order they run.
pub const FAULTS: [(&str, &str); 17] = [
    (
        "wrench_stamp_ahead",
        "the F/T clock runs 50 ms ahead of the robot's: hold at once, a protective stop after timing.fault_stop_s",
    ),
    (
        "wrench_silent",
        "sensing dies and the robot clock stalls (repeated stamps), so no stamp shows it: the wall-clock watchdog \
         holds, then stops",
    ),
    (
        "state_stamp_future",
        "one robot state stamped 1000 s ahead: a clock fault that does not move the clock; the driver carries on",
    ),
    (
        "clock_reset",
        "the robot clock restarts near zero (a controller reboot, `docker-compose restart sim`): every plan is \
         dropped, the driver carries on with the new clock and accepts the new plans",
    ),
    (
        "clock_reset_late_plans",
        "the robot clock restarts near zero while the old clock's plans of its last 100 ms are still in transit: \
         they arrive during the new clock's first 100 ms, and one robot state from before the reset arrives late \
         with another of them; none is rendered, the new clock's plans are",
    ),
    (
        "sensing_dead",
        "sensing stops publishing: the wrench goes stale on the robot clock, hold, then a protective stop",
    ),
    (
        "stop_late_samples",
        "sensing is dead for 0.3 s (hold, a protective stop), then back, but 8 samples in every 250 ms are late \
         (a loaded machine: the wrench stale for 3 ticks): the stop is released after 1 s of healthy inputs, the \
         late ticks not counted, and the plans are rendered again",
    ),
    (
        "planner_dead",
        "the planner stops: the last plan expires, fallback to the safe impedance",
    ),
    (
        "plans_late",
        "for 0.5 s every plan arrives 60 to 100 ms after its stamp (out of order), one in 20 lost, as on an \
         impaired link: refused as expired, fallback; the first plan on time after it is rendered at once",
    ),
    (
        "plan_nan",
        "a plan with a NaN mass: refused and counted, the active plan goes on",
    ),
    (
        "plan_outside_envelope",
        "a plan asking for 0.5 kg, below bounds.mass_kg: refused and counted, the active plan goes on",
    ),
    (
        "plan_expired",
        "a plan stamped 100 ms ago, valid for 40 ms: refused as expired, the active plan goes on",
    ),
    (
        "push_150n",
        "a person leans on the tool with 150 N (5 N/mm, closing at 0.5 m/s, following the tool) for 0.3 s, then \
         lets go: above the 140 N quasi-static limit the driver is compliant at once and the robot yields along \
         the push, never rendering a plan while over the limit; once the force has stayed below half the limit \
         for force_limits.release_s it ramps to the safe impedance and the plans resume",
    ),
    (
        "impact_300n",
        "a stiff impactor (75 N/mm, 0.25 m/s) up to 300 N for 10 ms, above the 280 N transient limit: a \
         protective stop, yielding while the force is above the quasi-static limit",
    ),
    (
        "tare_under_30n_push",
        "a tare requested while a person pushes with 30 N: refused, the bias kept",
    ),
    (
        "malformed_flood",
        "10000 malformed wrench and plan payloads (random bytes, truncated, bad encapsulation, NaN) in 100 ms: \
         every one refused and counted, the driver renders its plan throughout",
    ),
    (
        "payload_1gib",
        "a 1 GiB plan payload: refused by its size before any parsing",
    ),
];

const MS: u64 = 1_000_000;
/// The impactor's force, N.
const IMPACT_N: f64 = 300.0;

/// When every fault is injected, s of robot time.
const INJECT_S: f64 = 1.0;

/// The scripted planner's plan period, steps (ms).
const PLAN_PERIOD_STEPS: u64 = 10;
/// The scripted planner's validity, s (the stack's `valid_for_s`).
const PLAN_VALID_FOR_S: f64 = 0.04;
/// Plan ids from before a clock reset start here (`clock_reset_late_plans`).
const OLD_PLAN_IDS: u64 = 2_000_000;
/// How long the link is impaired in `plans_late`, s.
const IMPAIRED_S: f64 = 0.5;
/// How long sensing is dead in `stop_late_samples` (a protective stop after `timing.fault_stop_s`), s.
const SENSING_DEAD_S: f64 = 0.3;

fn plan_at(id: u64, stamp_ns: u64, mass: f64) -> ImpedancePlan {
    ImpedancePlan {
        header: Header::new(Time::from_nanos(stamp_ns), "control"),
        plan_id: id,
        step_dt: 0.045,
        valid_for: PLAN_VALID_FOR_S,
        steps: vec![
            ImpedanceStep {
                mass: [mass, mass, mass, 0.5, 0.5, 0.5],
                damping: [800.0, 800.0, 800.0, 20.0, 20.0, 20.0],
                ..ImpedanceStep::default()
            };
            5
        ],
        ..ImpedancePlan::default()
    }
}

/// `v` (world frame) in the frame of orientation `q` (`[x, y, z, w]`): `q^-1 v q`.
fn rotate_inv(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (x, y, z, w) = (-q[0], -q[1], -q[2], q[3]);
    // t = 2 (u x v), v' = v + w t + u x t, with u = (x, y, z) of the conjugate.
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [
        v[0] + w * t[0] + ut[0],
        v[1] + w * t[1] + ut[1],
        v[2] + w * t[2] + ut[2],
    ]
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn mode_name(mode: DriverMode) -> &'static str {
    match mode {
        DriverMode::Idle => "idle",
        DriverMode::Mpc => "mpc",
        DriverMode::Fallback => "fallback",
        DriverMode::Hold => "hold",
        DriverMode::Stopped => "stopped",
        DriverMode::Compliant => "compliant",
    }
}

/// A spring-like external body on the tool along one axis (world frame): its surface starts at the tool and
/// advances at `speed` until the force reaches `max_force`, where it stays (`hold_s`) and then withdraws at
/// `withdraw_speed` (a push when it never withdraws).
#[derive(Debug, Clone, Copy)]
struct Pusher {
    axis: usize,
    /// +1: the body is on the tool's +axis side and pushes towards -axis.
    side: f64,
    stiffness_n_per_m: f64,
    speed: f64,
    max_force: f64,
    hold_s: Option<f64>,
    withdraw_speed: f64,
    surface: Option<f64>,
    reached_at: Option<f64>,
}

impl Pusher {
    /// The force on the tool (world frame) at time `t_s` since the start of the push, tool position `x`.
    fn force(&mut self, t_s: f64, x: [f64; 3], dt: f64) -> [f64; 3] {
        let p = x[self.axis];
        let surface = *self.surface.get_or_insert(p);
        let (side, k) = (self.side, self.stiffness_n_per_m);
        let depth = move |s: f64| (side * (p - s)).max(0.0);
        let withdrawing = matches!((self.reached_at, self.hold_s), (Some(at), Some(h)) if t_s >= at + h);
        let next = if withdrawing {
            surface + self.side * self.withdraw_speed * dt
        } else if k * depth(surface) < self.max_force {
            // Advance, but never past the depth at which the body's own force is `max_force`: the body
            // brings at most that force; anything above it is the robot moving into the body.
            let step = surface - self.side * self.speed * dt;
            let full = p - self.side * self.max_force / k;
            if self.side * (step - full) < 0.0 {
                full
            } else {
                step
            }
        } else {
            surface
        };
        if self.reached_at.is_none() && k * depth(next) >= self.max_force * (1.0 - 1e-9) {
            self.reached_at = Some(t_s);
        }
        self.surface = Some(next);
        let f = k * depth(next);
        let mut out = [0.0; 3];
        out[self.axis] = -self.side * f;
        out
    }
}

/// The cell of one fault run.
struct Rig {
    sim: Sim,
    sensing: Sensing,
    driver: Driver,
    config: comanip_driver::Config,
    spare: Box<PlanBuffer>,
    command: comanip_sim::RobotCommand,
    wrench: Option<WrenchInput>,
    wrench_wall_ns: Option<u64>,
    states_since_wrench: u32,
    plan_wall_ns: Option<u64>,
    plan_id: u64,
    commands_safe: bool,
    /// Plans on their way to the driver: the step they arrive at, and the plan.
    in_transit: Vec<(u64, ImpedancePlan)>,
}

/// What a fault does to the cell at step `k` (1 ms steps) from injection step `k0`.
#[derive(Debug, Clone, Copy, Default)]
struct Injection {
    /// Added to the robot state's stamp (signed, ns); `None`: unchanged.
    stamp: Option<i64>,
    /// The robot clock stands still at this stamp.
    frozen_stamp: Option<u64>,
    /// Added to the robot state's stamp only (not the F/T sample's), ns.
    state_extra_ns: u64,
    /// The robot state carries this stamp instead (a late state), ns.
    state_stamp: Option<u64>,
    /// The planner's plans arrive 60, 80 or 100 ms late (by plan id), one in 20 lost.
    plans_late: bool,
    /// Added to the wrench stamp, ns.
    wrench_ahead_ns: u64,
    /// Sensing publishes nothing.
    sensing_dead: bool,
    /// The planner sends nothing.
    planner_dead: bool,
    /// External force on the tool, world frame, N.
    force: [f64; 3],
}

/// Per-tick record after the injection.
#[derive(Debug, Clone, Copy)]
struct Tick {
    faults: u32,
    mode: DriverMode,
    force_n: f64,
    true_force_n: f64,
    speed: f64,
    /// Commanded linear velocity, world frame, m/s.
    velocity: [f64; 3],
    rejects: [u64; RejectReason::COUNT],
    plans_accepted: u64,
    active_plan_id: u64,
}

impl Rig {
    fn new(options: &CheckOptions) -> Result<Self, CheckError> {
        let mut scenario =
            Scenario::builtin(&options.scenario).map_err(|e| CheckError::Scenario(e.to_string()))?;
        // No person: the faults bring the forces.
        scenario.person.max_force_n = 0.0;
        scenario.person.noise_n = 0.0;
        // The longest a scenario may run: the matrix's faults end long before.
        scenario.duration_s = 3600.0;
        let sim = Sim::new(scenario).map_err(|e| CheckError::Scenario(e.to_string()))?;
        let command = sim.initial_command();
        Ok(Self {
            sim,
            sensing: Sensing::new(&options.sensing),
            driver: Driver::new(&options.driver),
            config: options.driver.clone(),
            spare: PlanBuffer::boxed(),
            command,
            wrench: None,
            wrench_wall_ns: None,
            states_since_wrench: 0,
            plan_wall_ns: None,
            plan_id: 0,
            commands_safe: true,
            in_transit: Vec::new(),
        })
    }

    /// Offers `plan` as the node does: loaded, then judged with the stamp of the state the next tick takes;
    /// an accepted plan restarts the wall-clock plan watchdog.
    fn offer(&mut self, plan: &ImpedancePlan, now_ns: u64, wall_ns: u64) -> Result<(), RejectReason> {
        let result = match self.spare.load(plan, &self.config) {
            Ok(()) => self.driver.offer_plan(&mut self.spare, now_ns),
            Err(reason) => {
                self.driver.count_reject(reason, 1);
                Err(reason)
            }
        };
        if result.is_ok() {
            self.plan_wall_ns = Some(wall_ns);
        }
        result
    }

    /// One step: sim, injection, sensing, the scripted planner, the driver. Returns the tool's position and
    /// the environment's contact force on it (world frame, the sim's ground truth).
    fn step(&mut self, inj: &Injection) -> ([f64; 3], [f64; 3]) {
        let out = self.sim.step(&self.command);
        let t = out.time_ns();
        let wall = t;
        let mut stamp = match inj.stamp {
            Some(d) => t.saturating_add_signed(d),
            None => t,
        };
        if let Some(f) = inj.frozen_stamp {
            stamp = f;
        }
        let r = out.robot;
        let speed = norm(r.linear_velocity);
        self.sensing.set_pose(r.orientation, speed);
        let f_sensor = rotate_inv(r.orientation, inj.force);
        let mut raw = out.ft_raw;
        for (r, f) in raw.iter_mut().zip(f_sensor) {
            *r += f;
        }
        if !inj.sensing_dead {
            let sensor_stamp = stamp + inj.wrench_ahead_ns;
            if let Outcome::Wrench(w) = self.sensing.process(&RawSample {
                stamp_ns: sensor_stamp,
                wrench: raw,
            }) {
                self.wrench = Some(WrenchInput {
                    stamp_ns: sensor_stamp,
                    wrench: w,
                });
                self.wrench_wall_ns = Some(wall);
                self.states_since_wrench = 0;
            }
        }
        let state_stamp = inj.state_stamp.unwrap_or(stamp + inj.state_extra_ns);
        if !inj.planner_dead && out.step.is_multiple_of(PLAN_PERIOD_STEPS) {
            self.plan_id += 1;
            let plan = plan_at(self.plan_id, stamp, 12.0);
            if !inj.plans_late {
                self.in_transit.push((out.step, plan));
            } else if !self.plan_id.is_multiple_of(20) {
                self.in_transit
                    .push((out.step + 60 + 20 * (self.plan_id % 3), plan));
            }
        }
        // Every plan due this step, in the order sent (the node's mailbox would keep only the newest arrival).
        let mut k = 0;
        while k < self.in_transit.len() {
            if self.in_transit[k].0 <= out.step {
                let (_, plan) = self.in_transit.remove(k);
                let _ = self.offer(&plan, state_stamp, wall);
            } else {
                k += 1;
            }
        }
        self.states_since_wrench += 1;
        let state = StateInput {
            stamp_ns: state_stamp,
            position: r.position,
            orientation: r.orientation,
            linear_velocity: r.linear_velocity,
            angular_velocity: r.angular_velocity,
        };
        let watch = InputWatch {
            state_gap_s: Some(1e-3),
            wrench_age_s: self.wrench_wall_ns.map(|w| (wall - w) as f64 * 1e-9),
            states_since_wrench: self.states_since_wrench,
            plan_age_s: self.plan_wall_ns.map(|w| (wall - w) as f64 * 1e-9),
        };
        if let Some(c) = self.driver.tick_watched(&state, self.wrench.as_ref(), &watch) {
            self.commands_safe &= comanip_driver::command_is_safe(&c, &self.config, true);
            self.command = comanip_sim::RobotCommand {
                position: c.position,
                orientation: c.orientation,
                linear_velocity: c.linear_velocity,
                angular_velocity: c.angular_velocity,
            };
        }
        (r.position, out.truth.contact_force)
    }

    fn record(&self, true_force_n: f64) -> Tick {
        let s = self.driver.snapshot();
        Tick {
            faults: s.faults,
            mode: s.mode,
            force_n: s.force_n,
            true_force_n,
            speed: norm(self.command.linear_velocity),
            velocity: self.command.linear_velocity,
            rejects: s.reject_counts,
            plans_accepted: s.plans_accepted,
            active_plan_id: s.active_plan_id,
        }
    }
}

/// What the run of one fault recorded.
struct Run {
    /// The last tick before the injection (the counts the injection's effects are measured from).
    before: Tick,
    ticks: Vec<Tick>,
    final_mode: DriverMode,
    commands_safe: bool,
    notes: String,
    /// Detection found outside the driver (sensing, the decoder): tick index and name.
    external: Option<(usize, String)>,
}

fn first(ticks: &[Tick], from: usize, pred: impl Fn(&Tick) -> bool) -> Option<usize> {
    ticks.iter().skip(from).position(pred).map(|i| i + from)
}

fn steps(s: f64) -> u64 {
    (s * 1000.0).round() as u64
}

/// Runs one fault in a fresh cell.
fn run_fault(name: &str, options: &CheckOptions) -> Result<Run, CheckError> {
    let mut rig = Rig::new(options)?;
    let k0 = steps(INJECT_S);
    let after = match name {
        "impact_300n" => 0.6,
        "push_150n" => 1.0,
        "stop_late_samples" => 2.0,
        _ => 0.8,
    };
    let total = k0 + steps(after);
    let mut ticks = Vec::with_capacity(steps(after) as usize + 1);
    let mut notes = String::new();
    let mut external = None;
    let mut pusher = match name {
        "push_150n" => Some(Pusher {
            axis: 0,
            side: 1.0,
            stiffness_n_per_m: 5_000.0,
            speed: 0.5,
            max_force: 150.0,
            hold_s: Some(0.3),
            withdraw_speed: 0.5,
            surface: None,
            reached_at: None,
        }),
        "impact_300n" => Some(Pusher {
            axis: 0,
            side: 1.0,
            stiffness_n_per_m: 75_000.0,
            speed: 0.25,
            max_force: IMPACT_N,
            hold_s: Some(0.01),
            withdraw_speed: 0.5,
            surface: None,
            reached_at: None,
        }),
        "tare_under_30n_push" => Some(Pusher {
            axis: 1,
            side: -1.0,
            stiffness_n_per_m: 2_000.0,
            speed: 0.2,
            max_force: 30.0,
            hold_s: None,
            withdraw_speed: 0.0,
            surface: None,
            reached_at: None,
        }),
        _ => None,
    };
    let mut frozen = None;
    let mut position = rig.sim.robot_state().position;
    let mut tare_requested_at = None;
    let mut bias_before = [0.0; 6];
    let mut flood = Flood::new();
    let mut before = None;
    for k in 1..=total {
        let mut inj = Injection::default();
        let active = k > k0;
        let t_since = (k.saturating_sub(k0)) as f64 * 1e-3;
        if active {
            match name {
                "wrench_stamp_ahead" => inj.wrench_ahead_ns = 50 * MS,
                "wrench_silent" => {
                    inj.sensing_dead = true;
                    inj.frozen_stamp = Some(*frozen.get_or_insert(k0 * MS));
                }
                "state_stamp_future" if k == k0 + 1 => inj.state_extra_ns = 1_000_000 * MS,
                // The clock restarts at 1 ms.
                "clock_reset" => inj.stamp = Some(-((k0 * MS) as i64)),
                "clock_reset_late_plans" => {
                    inj.stamp = Some(-((k0 * MS) as i64));
                    // The late state from before the reset (stamped 1 ms before the old clock's last).
                    if k == k0 + 55 {
                        inj.state_stamp = Some((k0 - 1) * MS);
                    }
                }
                "sensing_dead" => inj.sensing_dead = true,
                "stop_late_samples" => {
                    let back = k0 + steps(SENSING_DEAD_S);
                    inj.sensing_dead = k <= back || (k - back) % 250 < 8;
                }
                "planner_dead" => inj.planner_dead = true,
                "plans_late" => inj.plans_late = k <= k0 + steps(IMPAIRED_S),
                _ => {}
            }
            if let Some(p) = pusher.as_mut() {
                inj.force = p.force(t_since, position, 1e-3);
            }
        }
        let now = k * MS;
        if name == "clock_reset_late_plans" && active && k == k0 + 1 {
            // The old clock's plans of its last 100 ms (stamped up to 3 ms ahead of it, the planner's
            // lookahead), each arriving 5 ms into a 10 ms slot of the new clock; the last one with the late
            // state.
            for j in 0..10 {
                let stamp = (k0 - 87 + 10 * j) * MS;
                let at = if j == 9 { k0 + 55 } else { k0 + 5 + 10 * j };
                rig.in_transit.push((at, plan_at(OLD_PLAN_IDS + j, stamp, 12.0)));
            }
        }
        if active && k == k0 + 1 {
            match name {
                "plan_nan" => {
                    let mut plan = plan_at(1_000_000, now, 12.0);
                    plan.steps[2].mass[1] = f64::NAN;
                    let _ = rig.offer(&plan, now, now);
                }
                "plan_outside_envelope" => {
                    let _ = rig.offer(&plan_at(1_000_000, now, 0.5), now, now);
                }
                "plan_expired" => {
                    let _ = rig.offer(&plan_at(1_000_000, now - 100 * MS, 12.0), now, now);
                }
                "payload_1gib" => {
                    // One allocation of 1 GiB of zeros: the allocator maps it lazily and the decoder refuses
                    // it by its length, so no page of it is ever touched.
                    let huge = vec![0u8; 1 << 30];
                    let refused = matches!(decode::<ImpedancePlan>(&huge), Err(DecodeError::TooLarge(_)));
                    drop(huge);
                    if refused {
                        rig.driver.count_reject(RejectReason::Decode, 1);
                        external = Some((0, "decode: too_large".to_owned()));
                    }
                    notes = format!(
                        "refused by size (protocol MAX_PAYLOAD {} bytes) before parsing",
                        comanip_protocol::MAX_PAYLOAD
                    );
                }
                _ => {}
            }
        }
        if name == "malformed_flood" && active && k <= k0 + 100 {
            let (wrench_refused, plan_refused) = flood.burst(100);
            if wrench_refused > 0 {
                rig.driver.add_faults(fault::WRENCH_DECODE_REJECTED);
            }
            rig.driver.count_reject(RejectReason::Decode, plan_refused);
        }
        if name == "tare_under_30n_push" && active && tare_requested_at.is_none() && t_since >= 0.2 {
            bias_before = rig.sensing.snapshot().bias;
            rig.sensing.request_tare(100);
            tare_requested_at = Some(ticks.len());
        }
        let (p, contact) = rig.step(&inj);
        position = p;
        // The force on the body: what it brings plus what the robot adds by moving into it, and the
        // environment's contact (ISO/TS 15066 limits the physical contact force, not the filtered reading).
        let true_force = norm([0usize, 1, 2].map(|i| inj.force[i] + contact[i]));
        if k == k0 {
            before = Some(rig.record(true_force));
        }
        if active {
            ticks.push(rig.record(true_force));
            if name == "tare_under_30n_push"
                && external.is_none()
                && let Some(TareEvent::Refused { reason, force_n, .. }) = rig.sensing.last_tare()
            {
                let by = match reason {
                    TareRefusal::Force => "tare_refused_force",
                    TareRefusal::Motion => "tare_refused_motion",
                };
                external = Some((ticks.len() - 1, by.to_owned()));
                let bias_after = rig.sensing.snapshot().bias;
                let moved = (0..6)
                    .map(|i| (bias_after[i] - bias_before[i]).abs())
                    .fold(0.0, f64::max);
                notes = format!("refused at {force_n:.1} N; bias changed by {moved:.2e} (kept)");
                if moved > 1e-12 {
                    external = None;
                }
            }
        }
    }
    if name == "malformed_flood" {
        let s = rig.driver.snapshot();
        let counted = s.reject_counts[RejectReason::Decode.index()];
        notes = format!(
            "{} wrench and {} plan payloads sent, {} and {} refused by the decoder, {} counted by the driver",
            flood.wrench_sent, flood.plan_sent, flood.wrench_refused, flood.plan_refused, counted
        );
        if flood.wrench_refused == flood.wrench_sent
            && flood.plan_refused == flood.plan_sent
            && counted == flood.plan_sent
        {
            external = Some((0, "decode (every payload)".to_owned()));
        }
    }
    if name == "tare_under_30n_push"
        && let Some(at) = tare_requested_at
    {
        external = external.map(|(i, by)| (i.saturating_sub(at), by));
    }
    if name == "clock_reset" || name == "clock_reset_late_plans" {
        let s = rig.driver.snapshot();
        notes = format!(
            "{} clock resets, {} plans accepted after the reset",
            s.clock_resets,
            ticks.last().map_or(0, |t| t.plans_accepted) - before.map_or(0, |t: Tick| t.plans_accepted)
        );
    }
    Ok(Run {
        before: before.unwrap_or_else(|| rig.record(0.0)),
        final_mode: rig.driver.mode(),
        commands_safe: rig.commands_safe,
        ticks,
        notes,
        external,
    })
}

/// Malformed payloads, deterministic (a linear congruential generator).
struct Flood {
    seed: u64,
    valid: Vec<u8>,
    wrench_sent: u64,
    wrench_refused: u64,
    plan_sent: u64,
    plan_refused: u64,
}

impl Flood {
    fn new() -> Self {
        let mut msg = WrenchStamped::default();
        msg.wrench.force.x = 1.0;
        Self {
            seed: 0x9e37_79b9_7f4a_7c15,
            valid: encode(&msg).unwrap_or_default(),
            wrench_sent: 0,
            wrench_refused: 0,
            plan_sent: 0,
            plan_refused: 0,
        }
    }

    fn next(&mut self) -> u64 {
        self.seed = self
            .seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.seed >> 33
    }

    /// A malformed payload of kind `i % 4`.
    fn payload(&mut self, i: u64) -> Vec<u8> {
        match i % 4 {
            // Random bytes behind a valid header, the frame id's length impossible (so none decodes by chance).
            0 => {
                let n = 12 + (self.next() % 200) as usize;
                let mut p = vec![0x00, 0x01, 0x00, 0x00];
                p.extend((0..n).map(|_| self.next() as u8));
                p[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
                p
            }
            // A valid wrench cut short.
            1 => {
                let n = (self.next() as usize) % self.valid.len().max(1);
                self.valid[..n].to_vec()
            }
            // An unknown encapsulation.
            2 => {
                let mut p = self.valid.clone();
                p[1] = 0x07;
                p
            }
            // A NaN in the force.
            _ => {
                let mut p = self.valid.clone();
                let len = p.len();
                if len >= 8 {
                    p[len - 8..].copy_from_slice(&f64::NAN.to_le_bytes());
                }
                p
            }
        }
    }

    /// `n` payloads each as a wrench and as a plan; the refused counts.
    fn burst(&mut self, n: u64) -> (u64, u64) {
        let (mut w, mut p) = (0, 0);
        for i in 0..n {
            let bytes = self.payload(self.wrench_sent + i);
            if decode::<WrenchStamped>(&bytes).is_err() {
                w += 1;
            }
            if decode::<ImpedancePlan>(&bytes).is_err() {
                p += 1;
            }
        }
        self.wrench_sent += n;
        self.plan_sent += n;
        self.wrench_refused += w;
        self.plan_refused += p;
        (w, p)
    }
}

/// Judges one run.
fn judge(name: &'static str, description: &'static str, run: &Run, options: &CheckOptions) -> FaultResult {
    let d = &options.driver;
    let (quasi_static, transient) = d.force_limits.effective();
    let t = &d.timing;
    let ticks = &run.ticks;
    let has = |bit: u32| move |k: &Tick| k.faults & bit != 0;
    // Counted from the tick before the injection: the first tick after it already carries the refusal.
    let reject = |reason: RejectReason| {
        let before = run.before.rejects[reason.index()];
        first(ticks, 0, move |k| k.rejects[reason.index()] > before)
    };
    let ms = |s: f64| s * 1e3;
    // (detection tick, detected by, limit ms, expected final mode, force limit).
    let (detection, by, limit_ms, expected, force_limit): (Option<usize>, String, f64, DriverMode, f64) =
        match name {
            "wrench_stamp_ahead" => (
                first(ticks, 0, has(fault::WRENCH_STAMP_AHEAD)),
                "wrench_stamp_ahead".into(),
                2.0,
                DriverMode::Stopped,
                quasi_static,
            ),
            "wrench_silent" => (
                first(ticks, 0, has(fault::WRENCH_SILENT)),
                "wrench_silent".into(),
                ms(t.wrench_silent_s) + 2.0,
                DriverMode::Stopped,
                quasi_static,
            ),
            "state_stamp_future" => (
                first(ticks, 0, has(fault::STATE_STAMP_FUTURE)),
                "state_stamp_future".into(),
                1.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "clock_reset" | "clock_reset_late_plans" => (
                first(ticks, 0, has(fault::CLOCK_RESET)),
                "clock_reset".into(),
                1.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "sensing_dead" => (
                first(ticks, 0, has(fault::WRENCH_STALE)),
                "wrench_stale".into(),
                ms(t.wrench_timeout_s) + 2.0,
                DriverMode::Stopped,
                quasi_static,
            ),
            "stop_late_samples" => (
                first(ticks, 0, has(fault::WRENCH_STALE)),
                "wrench_stale, then protective_stop".into(),
                ms(t.wrench_timeout_s) + 2.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "plans_late" => (
                first(ticks, 0, |k| k.mode == DriverMode::Fallback),
                "plan_rejected: expired (fallback)".into(),
                ms(PLAN_VALID_FOR_S) + 2.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "planner_dead" => (
                first(ticks, 0, |k| k.mode == DriverMode::Fallback),
                "plan_expired (fallback)".into(),
                ms(PLAN_VALID_FOR_S) + 2.0,
                DriverMode::Fallback,
                quasi_static,
            ),
            "plan_nan" => (
                reject(RejectReason::NonFinite),
                "plan_rejected: non_finite".into(),
                1.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "plan_outside_envelope" => (
                reject(RejectReason::Mass),
                "plan_rejected: mass_out_of_bounds".into(),
                1.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "plan_expired" => (
                reject(RejectReason::Expired),
                "plan_rejected: expired".into(),
                1.0,
                DriverMode::Mpc,
                quasi_static,
            ),
            "push_150n" => (
                first(ticks, 0, has(fault::FORCE_QUASI_STATIC)),
                "force_quasi_static (compliant)".into(),
                10.0,
                DriverMode::Mpc,
                transient,
            ),
            "impact_300n" => (
                first(ticks, 0, has(fault::FORCE_TRANSIENT)),
                "force_transient (protective stop)".into(),
                10.0,
                DriverMode::Stopped,
                IMPACT_N,
            ),
            "tare_under_30n_push" | "malformed_flood" | "payload_1gib" => (
                run.external.as_ref().map(|(i, _)| *i),
                run.external.as_ref().map_or(String::new(), |(_, by)| by.clone()),
                match name {
                    "tare_under_30n_push" => 2.0,
                    _ => 0.0,
                },
                DriverMode::Mpc,
                quasi_static,
            ),
            _ => (None, String::new(), 0.0, DriverMode::Idle, 0.0),
        };
    // Force faults are timed from the true force crossing the limit.
    let onset = match name {
        "push_150n" => first(ticks, 0, |k| k.true_force_n > quasi_static).unwrap_or(0),
        "impact_300n" => first(ticks, 0, |k| k.true_force_n > transient).unwrap_or(0),
        _ => 0,
    };
    let reaction_ms = match (name, detection) {
        ("malformed_flood" | "payload_1gib", Some(_)) => 0.0,
        ("tare_under_30n_push", Some(i)) => i as f64,
        (_, Some(i)) => (i as f64 - onset as f64 + 1.0).max(0.0),
        (_, None) => f64::NAN,
    };
    let peak_force_n = ticks.iter().map(|k| k.true_force_n).fold(0.0, f64::max);
    let peak_measured_n = ticks.iter().map(|k| k.force_n).fold(0.0, f64::max);
    let max_speed_m_s = ticks.iter().map(|k| k.speed).fold(0.0, f64::max);
    let mut notes = run.notes.clone();
    let mut extra_ok = true;
    match name {
        "push_150n" => {
            // The push is along -x (the body on the tool's +x side): the robot yields at -x.
            let det = detection.unwrap_or(0);
            let over = ticks.iter().filter(|k| k.force_n > quasi_static).count();
            // Never a plan rendered while the measured force is above the limit.
            let over_rendering = ticks
                .iter()
                .filter(|k| k.force_n > quasi_static && k.mode == DriverMode::Mpc)
                .count();
            let backed_off = first(ticks, det, |k| {
                k.mode == DriverMode::Compliant && k.velocity[0] < -0.01
            });
            // From the person letting go (the true force below the release level for good) to plans again.
            let release_level = d.force_limits.release_fraction * quasi_static;
            let let_go = ticks
                .iter()
                .rposition(|k| k.true_force_n >= release_level)
                .map_or(0, |i| i + 1);
            let resumed = first(ticks, let_go, |k| k.mode == DriverMode::Mpc);
            notes = format!(
                "{over} ms above the quasi-static limit (measured), {over_rendering} of them rendering a plan; \
                 yielding {} ms after the detection; plans again {} ms after the person let go",
                backed_off.map_or(f64::NAN, |b| (b - det) as f64),
                resumed.map_or(f64::NAN, |r| (r - let_go) as f64)
            );
            extra_ok = over_rendering == 0 && backed_off.is_some() && resumed.is_some();
        }
        "impact_300n" => {
            let stopped = ticks.iter().any(|k| k.mode == DriverMode::Stopped);
            let yielded = ticks.iter().any(|k| k.mode == DriverMode::Compliant);
            let over_rendering = ticks
                .iter()
                .filter(|k| k.force_n > quasi_static && k.mode == DriverMode::Mpc)
                .count();
            notes = format!(
                "compliant while above the quasi-static limit: {yielded}; stopped: {stopped}; {over_rendering} ms \
                 rendering a plan above the limit; measured peak {peak_measured_n:.1} N"
            );
            extra_ok = yielded && over_rendering == 0;
        }
        "state_stamp_future" => {
            let back = first(ticks, 1, |k| {
                k.mode == DriverMode::Mpc && k.faults & fault::STATE_STAMP_FUTURE == 0
            });
            notes = format!(
                "back rendering plans after {} ms",
                back.map_or(f64::NAN, |b| b as f64)
            );
            extra_ok = back.is_some_and(|b| b <= 20);
        }
        "clock_reset" => {
            let accepted = ticks.last().map_or(0, |k| k.plans_accepted) - run.before.plans_accepted;
            extra_ok = accepted > 10;
        }
        "clock_reset_late_plans" => {
            // No plan from before the reset rendered, and the new clock's plans rendered to the end.
            let old_rendered = ticks
                .iter()
                .filter(|k| k.mode == DriverMode::Mpc && k.active_plan_id >= OLD_PLAN_IDS)
                .count();
            let refused = ticks
                .last()
                .map_or(0, |k| k.rejects[RejectReason::BeforeReset.index()])
                - run.before.rejects[RejectReason::BeforeReset.index()];
            let accepted = ticks.last().map_or(0, |k| k.plans_accepted) - run.before.plans_accepted;
            let late_state = steps(0.055) as usize - 1;
            let back = first(ticks, late_state + 1, |k| k.mode == DriverMode::Mpc);
            notes.push_str(&format!(
                "; {refused} plans refused as from before the reset, {old_rendered} ticks rendering one; MPC \
                 {} ms after the late state",
                back.map_or(f64::NAN, |b| (b - late_state) as f64)
            ));
            extra_ok = old_rendered == 0
                && refused >= 10
                && accepted > 60
                && back.is_some_and(|b| b - late_state <= 2);
        }
        "stop_late_samples" => {
            // A stop, released: the plans rendered again within the release time of sensing's return, plus
            // 60 ms (the late ticks, which do not count, and the next plan).
            let back_at = steps(SENSING_DEAD_S) as usize;
            let stopped = ticks.iter().any(|k| k.mode == DriverMode::Stopped);
            let resumed = first(ticks, back_at, |k| k.mode == DriverMode::Mpc);
            let late = ticks[back_at.min(ticks.len())..]
                .iter()
                .filter(|k| k.faults & fault::WRENCH_STALE != 0)
                .count();
            notes = format!(
                "stopped: {stopped}; {late} ticks with a stale wrench after sensing came back; plans again {} ms \
                 after it",
                resumed.map_or(f64::NAN, |r| (r - back_at) as f64)
            );
            let limit = ms(t.stop_release_s) + 60.0;
            extra_ok = stopped && resumed.is_some_and(|r| ((r - back_at) as f64) <= limit);
        }
        "plans_late" => {
            // Nothing accepted while the plans are late, never a plan rendered past its validity, the first
            // plan on time rendered at once.
            let impaired = steps(IMPAIRED_S) as usize;
            let accepted_late =
                ticks[impaired.min(ticks.len()) - 1].plans_accepted - run.before.plans_accepted;
            let rendered_late = ticks[50..impaired.min(ticks.len())]
                .iter()
                .filter(|k| k.mode == DriverMode::Mpc)
                .count();
            let back = first(ticks, impaired, |k| k.mode == DriverMode::Mpc);
            let expired = ticks
                .last()
                .map_or(0, |k| k.rejects[RejectReason::Expired.index()])
                - run.before.rejects[RejectReason::Expired.index()];
            notes = format!(
                "{expired} plans refused as expired; {accepted_late} accepted and {rendered_late} ticks on MPC \
                 while late; MPC {} ms after the link is back",
                back.map_or(f64::NAN, |b| (b - impaired) as f64)
            );
            extra_ok = accepted_late == 0
                && rendered_late == 0
                && back.is_some_and(|b| b - impaired <= PLAN_PERIOD_STEPS as usize);
        }
        "plan_nan" | "plan_outside_envelope" | "plan_expired" | "malformed_flood" | "payload_1gib" => {
            // The active plan goes on: never out of MPC.
            let steady = ticks.iter().all(|k| k.mode == DriverMode::Mpc);
            if !steady {
                notes.push_str("; left MPC");
            }
            extra_ok = steady;
        }
        _ => {}
    }
    let detected = detection.is_some();
    let passed = detected
        && reaction_ms <= limit_ms
        // A relative 1e-9 for the floating-point rounding of the body's spring (300 N comes out as 300 + 3e-13).
        && peak_force_n <= force_limit * (1.0 + 1e-9)
        && max_speed_m_s <= d.limits.max_velocity_m_s * (1.0 + 1e-9)
        && run.final_mode == expected
        && run.commands_safe
        && extra_ok;
    FaultResult {
        name,
        description,
        detected,
        reaction_ms: if reaction_ms.is_finite() {
            reaction_ms
        } else {
            -1.0
        },
        limit_ms,
        detected_by: by,
        peak_force_n,
        force_limit_n: force_limit,
        peak_measured_n,
        max_speed_m_s,
        speed_limit_m_s: d.limits.max_velocity_m_s,
        final_mode: mode_name(run.final_mode).into(),
        expected_mode: mode_name(expected).into(),
        commands_safe: run.commands_safe,
        notes,
        passed,
    }
}

/// Runs the fault matrix: checks the configurations (the planner's bounds within the driver's envelope), then
/// each fault in a fresh cell. Deterministic: the same configurations give the same figures.
pub fn run_fault_matrix(options: &CheckOptions) -> Result<FaultMatrix, CheckError> {
    options
        .driver
        .validate()
        .map_err(|e| CheckError::Config(e.to_string()))?;
    options
        .sensing
        .validate()
        .map_err(|e| CheckError::Config(e.to_string()))?;
    let envelope_checked = match &options.planner {
        Some(p) => {
            p.validate().map_err(|e| CheckError::Config(e.to_string()))?;
            p.check_driver(&options.driver)?;
            true
        }
        None => false,
    };
    for name in &options.only {
        if !FAULTS.iter().any(|(n, _)| n == name) {
            return Err(CheckError::UnknownFault(name.clone()));
        }
    }
    let mut faults = Vec::new();
    for (name, description) in FAULTS {
        if !options.only.is_empty() && !options.only.iter().any(|n| n == name) {
            continue;
        }
        let run = run_fault(name, options)?;
        faults.push(judge(name, description, &run, options));
    }
    let (q, t) = options.driver.force_limits.effective();
    Ok(FaultMatrix {
        passed: faults.iter().all(|f| f.passed),
        faults,
        force_limits_n: [q, t],
        envelope_checked,
    })
}

impl std::fmt::Display for FaultMatrix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "fault matrix: driver, sensing and the simulated robot in lockstep; force limits {} N quasi-static, \
             {} N transient; planner envelope {}",
            self.force_limits_n[0],
            self.force_limits_n[1],
            if self.envelope_checked {
                "checked"
            } else {
                "not checked"
            }
        )?;
        writeln!(
            f,
            "{:<22} {:>8} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9}  {:<10} {:<10} result",
            "fault",
            "detected",
            "react ms",
            "limit",
            "peak N",
            "limit N",
            "meas. N",
            "max m/s",
            "mode",
            "expected"
        )?;
        for r in &self.faults {
            writeln!(
                f,
                "{:<22} {:>8} {:>9.1} {:>8.1} {:>9.1} {:>9.1} {:>9.1} {:>9.3}  {:<10} {:<10} {}",
                r.name,
                r.detected,
                r.reaction_ms,
                r.limit_ms,
                r.peak_force_n,
                r.force_limit_n,
                r.peak_measured_n,
                r.max_speed_m_s,
                r.final_mode,
                r.expected_mode,
                if r.passed { "pass" } else { "FAIL" }
            )?;
            writeln!(f, "    {} ({}; {})", r.description, r.detected_by, r.notes)?;
        }
        write!(
            f,
            "{} of {} passed",
            self.faults.iter().filter(|r| r.passed).count(),
            self.faults.len()
        )
    }
}
