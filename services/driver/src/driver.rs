//! The pure driver core: one [`Driver::tick`] per robot state renders the admittance of eq. 4 with the plan's
//! time-indexed force reference, mass and damping, and applies every safety rule. No I/O, no clock of its own
//! (`now` is the robot state's stamp), no allocation per tick.

use comanip_protocol::msgs::{CommandMode, DriverFault, DriverMode};

use crate::admittance::{
    admittance_velocity, rate_limit, smooth_step, velocity_after_mass_change, wall_speed_limit,
};
use crate::config::{Config, RotationMode};
use crate::math::{Quat, V3, add, clamp_norm, norm, q_exp, q_mul, q_normalize, scale, sub};
use crate::plan::{PlanBuffer, RejectReason};

/// After a stall of the robot state the driver carries on with its commanded pose if the robot is within this
/// distance of it (tracking lag and the servo's give under load are millimetres), m; farther, it restarts from
/// the measured pose.
pub const RESUME_TOLERANCE_M: f64 = 0.01;

/// A measured robot state, as the driver needs it (robot base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateInput {
    /// Time of measurement (robot clock), ns: the driver's "now".
    pub stamp_ns: u64,
    /// Control point position, m.
    pub position: [f64; 3],
    /// Orientation `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Linear velocity, m/s.
    pub linear_velocity: [f64; 3],
    /// Angular velocity, rad/s.
    pub angular_velocity: [f64; 3],
}

/// The latest compensated wrench from sensing (control frame, torque about the control point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchInput {
    /// Stamp of the raw sample it came from (robot clock), ns.
    pub stamp_ns: u64,
    /// `[fx, fy, fz, tx, ty, tz]`, N and N m.
    pub wrench: [f64; 6],
}

/// What the driver tells the robot this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The time the command is for (the state's stamp), ns.
    pub stamp_ns: u64,
    /// Commanded position, m.
    pub position: [f64; 3],
    /// Commanded orientation `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Commanded linear velocity (feed-forward), m/s.
    pub linear_velocity: [f64; 3],
    /// Commanded angular velocity, rad/s.
    pub angular_velocity: [f64; 3],
    /// Follow, or hold (sent once a hold has braked to rest).
    pub mode: CommandMode,
}

/// Fault bits of [`DriverSnapshot::faults`]: bit `i` is [`DriverFault`] `i` of the protocol (names in
/// [`FAULT_NAMES`], the same as `DriverStatus.faults` reports).
pub mod fault {
    use comanip_protocol::msgs::DriverFault;

    const fn bit(f: DriverFault) -> u32 {
        1 << f as u8
    }
    /// No plan has been received.
    pub const NO_PLAN: u32 = bit(DriverFault::NoPlan);
    /// The last plan expired: fallback.
    pub const PLAN_EXPIRED: u32 = bit(DriverFault::PlanExpired);
    /// The wrench is missing or older than the timeout: hold.
    pub const WRENCH_STALE: u32 = bit(DriverFault::WrenchStale);
    /// The wrench is non-finite or beyond the plausible range: hold.
    pub const WRENCH_INVALID: u32 = bit(DriverFault::WrenchInvalid);
    /// The robot state is stale (set by the node's watchdog): stopped.
    pub const STATE_STALE: u32 = bit(DriverFault::StateStale);
    /// The robot state was invalid (non-finite, bad quaternion): hold.
    pub const STATE_INVALID: u32 = bit(DriverFault::StateInvalid);
    /// A limit clipped this tick's command.
    pub const LIMIT: u32 = bit(DriverFault::Limit);
    /// The final check refused the computed command: hold.
    pub const INVALID_COMMAND: u32 = bit(DriverFault::InvalidCommand);
    /// The robot started outside the workspace box: only motion towards it is allowed.
    pub const OUTSIDE_WORKSPACE: u32 = bit(DriverFault::OutsideWorkspace);
    /// The bus refused undecodable wrench payloads (set by the node).
    pub const WRENCH_DECODE_REJECTED: u32 = bit(DriverFault::WrenchDecodeRejected);
    /// A wait for the wrench of the state's instant ran out (set by the node).
    pub const WRENCH_LATE: u32 = bit(DriverFault::WrenchLate);
    /// The wrench is stamped ahead of the robot clock beyond `timing.max_clock_ahead_s`: hold.
    pub const WRENCH_STAMP_AHEAD: u32 = bit(DriverFault::WrenchStampAhead);
    /// No new wrench for `timing.wrench_silent_s` of wall time while states keep coming: hold.
    pub const WRENCH_SILENT: u32 = bit(DriverFault::WrenchSilent);
    /// The state is stamped too far ahead of the robot clock: it does not advance the clock; hold.
    pub const STATE_STAMP_FUTURE: u32 = bit(DriverFault::StateStampFuture);
    /// The robot clock was reset: every plan dropped.
    pub const CLOCK_RESET: u32 = bit(DriverFault::ClockReset);
    /// No accepted plan for `timing.plan_silent_s` of wall time: the plan was dropped.
    pub const PLAN_SILENT: u32 = bit(DriverFault::PlanSilent);
    /// The measured force is above the quasi-static limit: compliant.
    pub const FORCE_QUASI_STATIC: u32 = bit(DriverFault::ForceQuasiStatic);
    /// The measured force is above the transient limit: protective stop.
    pub const FORCE_TRANSIENT: u32 = bit(DriverFault::ForceTransient);
    /// A protective stop is latched.
    pub const PROTECTIVE_STOP: u32 = bit(DriverFault::ProtectiveStop);
    /// A plan was refused.
    pub const PLAN_REJECTED: u32 = bit(DriverFault::PlanRejected);
}

/// Names of the fault bits, bit `i` at index `i` ([`DriverFault::name`]).
pub const FAULT_NAMES: [&str; DriverFault::ALL.len()] = {
    let mut names = [""; DriverFault::ALL.len()];
    let mut i = 0;
    while i < names.len() {
        names[i] = DriverFault::ALL[i].name();
        i += 1;
    }
    names
};

/// What the node knows of its inputs on the wall clock, for the watchdogs that hold whatever the stamps say.
/// [`InputWatch::NONE`] (what [`Driver::tick`] uses) turns them off and times the stop timers on the robot
/// clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputWatch {
    /// Wall time since the previous robot state arrived, s (`None`: unknown).
    pub state_gap_s: Option<f64>,
    /// Wall time since the newest wrench arrived, s (`None`: none yet, or unknown).
    pub wrench_age_s: Option<f64>,
    /// Robot states that arrived since the newest wrench, this one included.
    pub states_since_wrench: u32,
    /// Wall time since the newest plan was accepted ([`Driver::offer_plan`]), s (`None`: none yet, or unknown).
    pub plan_age_s: Option<f64>,
}

impl InputWatch {
    /// No wall-clock information.
    pub const NONE: Self = Self {
        state_gap_s: None,
        wrench_age_s: None,
        states_since_wrench: 0,
        plan_age_s: None,
    };
}

/// Which limit clipped a command; index into [`DriverSnapshot::limit_counts`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// Force reference beyond `limits.max_force_reference_n` / `max_torque_reference_nm`.
    ForceReference = 0,
    /// Speed beyond the velocity limit.
    Velocity = 1,
    /// Velocity change beyond the acceleration limit.
    Acceleration = 2,
    /// Motion towards a workspace wall slowed or stopped.
    Workspace = 3,
    /// Mass or damping moved at its rate limit.
    GainRate = 4,
}

/// Names of [`Limit`], by index.
pub const LIMIT_NAMES: [&str; 5] = [
    "force_reference",
    "velocity",
    "acceleration",
    "workspace",
    "gain_rate",
];

/// Everything the driver reports, copied out of the core without allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverSnapshot {
    /// Stamp of the last tick, ns.
    pub stamp_ns: u64,
    /// Mode of the last tick.
    pub mode: DriverMode,
    /// Plan rendered (0 when none).
    pub active_plan_id: u64,
    /// Rendered mass per axis.
    pub mass: [f64; 6],
    /// Rendered damping per axis.
    pub damping: [f64; 6],
    /// Rendered force reference.
    pub force_reference: [f64; 6],
    /// Fault bits of the last tick ([`fault`]).
    pub faults: u32,
    /// Ticks since start.
    pub ticks: u64,
    /// Plans accepted.
    pub plans_accepted: u64,
    /// Plans rejected, any reason.
    pub plans_rejected: u64,
    /// Rejections per [`RejectReason`] slot.
    pub reject_counts: [u64; RejectReason::COUNT],
    /// Ticks with a missing or stale wrench.
    pub wrench_stale: u64,
    /// Ticks with an invalid wrench.
    pub wrench_invalid: u64,
    /// Watchdog expiries of the robot state.
    pub state_stale: u64,
    /// Ticks with an invalid robot state.
    pub state_invalid: u64,
    /// Ticks on which any limit clipped the command.
    pub limit_hits: u64,
    /// Ticks per [`Limit`].
    pub limit_counts: [u64; 5],
    /// Commands refused by the final check.
    pub invalid_commands: u64,
    /// Fault bits of every tick since the last [`Driver::take_window`] (a status window): a fault of one tick
    /// is reported even when the status is sent ticks later.
    pub window_faults: u32,
    /// Largest measured force (norm) since the last [`Driver::take_window`], N.
    pub peak_force_n: f64,
    /// Measured force (norm) of the last tick with a fresh wrench, N.
    pub force_n: f64,
    /// The quasi-static force limit in force, N.
    pub quasi_static_limit_n: f64,
    /// The transient force limit in force, N.
    pub transient_limit_n: f64,
    /// Times the force crossed a limit (entering compliance, or a transient stop).
    pub force_limit_events: u64,
    /// Ticks with a clock fault (wrench stamped ahead, state stamped in the future, clock reset).
    pub clock_faults: u64,
    /// Robot clock resets.
    pub clock_resets: u64,
    /// Protective stops latched.
    pub stops: u64,
    /// Plans dropped before their expiry (clock reset, wall-clock plan watchdog, force event, stop release).
    pub plans_invalidated: u64,
}

/// A clock that jumped ahead, waiting for confirmation: the last stamp on it and how many states in a row.
#[derive(Debug, Clone, Copy)]
struct PendingClock {
    last_ns: u64,
    count: u32,
}

/// How a state's stamp relates to the driver's robot clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ClockVerdict {
    /// On the clock (or a small step back: dt 0).
    Normal,
    /// Too far ahead, not (yet) confirmed, or a late state of the clock before the last reset: the clock does
    /// not advance.
    Future,
    /// A jump back, or a confirmed jump ahead: the clock restarts at this stamp.
    Reset,
}

/// The last robot clock reset, for what is still in transport from before it (`timing.reset_window_s`).
#[derive(Debug, Clone, Copy)]
struct LastReset {
    /// The newest stamp of the old clock, ns.
    old_ns: u64,
    /// The first stamp of the new clock, ns.
    new_ns: u64,
    /// Plans stamped in `[plans_from_ns, plans_to_ns]` are from the old clock while the new one is at most at
    /// `until_ns`.
    plans_from_ns: u64,
    plans_to_ns: u64,
    until_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct Ramp {
    start_ns: u64,
    mass: [f64; 6],
    damping: [f64; 6],
    force_reference: [f64; 6],
}

/// The driver core. Build once with [`Driver::new`] (the one allocation: the plan buffer), then call
/// [`Driver::tick`] once per robot state.
#[derive(Debug)]
pub struct Driver {
    config: Config,
    safe_mass: [f64; 6],
    safe_damping: [f64; 6],
    initialised: bool,
    /// A stale robot state stopped the driver; the next valid state restarts it.
    resuming: bool,
    /// The robot clock was reset: the restart takes the measured pose and velocity, whatever the gap.
    restart_measured: bool,
    last_now_ns: u64,
    position: V3,
    orientation: Quat,
    /// Linear then angular velocity of the admittance (= the last commanded velocity).
    velocity: [f64; 6],
    mass: [f64; 6],
    damping: [f64; 6],
    force_reference: [f64; 6],
    plan: Box<PlanBuffer>,
    ramp: Option<Ramp>,
    last_good: Option<Command>,
    snapshot: DriverSnapshot,
    /// Interval of the last tick that advanced the clock, s (a state stamped in the future integrates this).
    last_dt: f64,
    pending_clock: Option<PendingClock>,
    last_reset: Option<LastReset>,
    compliant_mass: [f64; 6],
    compliant_damping: [f64; 6],
    /// Above the quasi-static limit: compliant until the force has stayed low for `force_limits.release_s`.
    compliant: bool,
    /// Time the force has stayed below the release level while compliant, s.
    release_timer_s: f64,
    /// A latched protective stop.
    stopped: bool,
    /// Time the inputs have been healthy during a stop, s.
    stop_healthy_s: f64,
    /// Time of the current hold for an input fault, s.
    hold_time_s: f64,
    /// A usable wrench has been seen (input-fault holds before the first one do not become stops).
    seen_wrench: bool,
}

fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn state_is_valid(s: &StateInput) -> bool {
    let q = s.orientation;
    let n2 = q.iter().map(|v| v * v).sum::<f64>();
    finite(&s.position)
        && finite(&q)
        && finite(&s.linear_velocity)
        && finite(&s.angular_velocity)
        && (0.81..=1.21).contains(&n2)
}

/// Whether `command` may leave the driver: every value finite, a unit quaternion, speeds within the limits
/// (with a 1e-9 relative margin) and, when `inside` says the robot was inside the workspace box, the position
/// within it.
pub fn command_is_safe(command: &Command, config: &Config, inside: bool) -> bool {
    let q = command.orientation;
    let n2 = q.iter().map(|v| v * v).sum::<f64>();
    let l = &config.limits;
    let w = &config.workspace;
    let in_box =
        (0..3).all(|i| command.position[i] >= w.min_m[i] - 1e-9 && command.position[i] <= w.max_m[i] + 1e-9);
    finite(&command.position)
        && finite(&q)
        && finite(&command.linear_velocity)
        && finite(&command.angular_velocity)
        && (n2 - 1.0).abs() < 1e-6
        && norm(command.linear_velocity) <= l.max_velocity_m_s * (1.0 + 1e-9)
        && norm(command.angular_velocity) <= l.max_angular_velocity_rad_s * (1.0 + 1e-9)
        && (!inside || in_box)
}

fn hit(faults: &mut u32, hits: &mut [bool; 5], which: Limit) {
    *faults |= fault::LIMIT;
    hits[which as usize] = true;
}

/// `v` reduced in norm by `step` towards zero.
fn brake(v: V3, step: f64) -> V3 {
    let n = norm(v);
    if n <= step || n == 0.0 {
        [0.0; 3]
    } else {
        scale(v, (n - step) / n)
    }
}

impl Driver {
    /// A driver with `config` (validate it first: [`Config::validate`]).
    pub fn new(config: &Config) -> Self {
        let (safe_mass, safe_damping) = config.safe_gains();
        let (quasi_static_limit_n, transient_limit_n) = config.force_limits.effective();
        Self {
            config: config.clone(),
            safe_mass,
            safe_damping,
            initialised: false,
            resuming: false,
            restart_measured: false,
            last_now_ns: 0,
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            velocity: [0.0; 6],
            mass: safe_mass,
            damping: safe_damping,
            force_reference: [0.0; 6],
            plan: PlanBuffer::boxed(),
            ramp: None,
            last_good: None,
            last_dt: 0.001,
            pending_clock: None,
            last_reset: None,
            compliant_mass: [
                config.force_limits.compliant_mass_kg,
                config.force_limits.compliant_mass_kg,
                config.force_limits.compliant_mass_kg,
                safe_mass[3],
                safe_mass[4],
                safe_mass[5],
            ],
            compliant_damping: [
                config.force_limits.compliant_damping_ns_per_m,
                config.force_limits.compliant_damping_ns_per_m,
                config.force_limits.compliant_damping_ns_per_m,
                safe_damping[3],
                safe_damping[4],
                safe_damping[5],
            ],
            compliant: false,
            release_timer_s: 0.0,
            stopped: false,
            stop_healthy_s: 0.0,
            hold_time_s: 0.0,
            seen_wrench: false,
            snapshot: DriverSnapshot {
                stamp_ns: 0,
                mode: DriverMode::Idle,
                active_plan_id: 0,
                mass: safe_mass,
                damping: safe_damping,
                force_reference: [0.0; 6],
                faults: fault::NO_PLAN,
                ticks: 0,
                plans_accepted: 0,
                plans_rejected: 0,
                reject_counts: [0; RejectReason::COUNT],
                wrench_stale: 0,
                wrench_invalid: 0,
                state_stale: 0,
                state_invalid: 0,
                limit_hits: 0,
                limit_counts: [0; 5],
                invalid_commands: 0,
                window_faults: fault::NO_PLAN,
                peak_force_n: 0.0,
                force_n: 0.0,
                quasi_static_limit_n,
                transient_limit_n,
                force_limit_events: 0,
                clock_faults: 0,
                clock_resets: 0,
                stops: 0,
                plans_invalidated: 0,
            },
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The counters and rendered impedance now.
    pub fn snapshot(&self) -> DriverSnapshot {
        self.snapshot
    }

    /// Mode of the last tick.
    pub fn mode(&self) -> DriverMode {
        self.snapshot.mode
    }

    /// The snapshot, then starts a new status window: the window's faults and peak force start again from
    /// this tick's. Allocates nothing.
    pub fn take_window(&mut self) -> DriverSnapshot {
        let s = self.snapshot;
        self.snapshot.window_faults = self.snapshot.faults;
        self.snapshot.peak_force_n = self.snapshot.force_n;
        s
    }

    /// Adds fault bits found outside the core (the node's `wrench_late`, `wrench_decode_rejected`) to this
    /// tick and window.
    pub fn add_faults(&mut self, bits: u32) {
        self.snapshot.faults |= bits;
        self.snapshot.window_faults |= bits;
    }

    /// Drops the plan being rendered (counted in `plans_invalidated`); the next tick falls back.
    fn drop_plan(&mut self) {
        if self.plan.len > 0 {
            self.plan.len = 0;
            self.snapshot.plans_invalidated += 1;
        }
        self.ramp = None;
    }

    /// Counts a rejected plan (for rejections found outside the core, such as decoding).
    pub fn count_reject(&mut self, reason: RejectReason, count: u64) {
        self.snapshot.reject_counts[reason.index()] += count;
        self.snapshot.plans_rejected += count;
        if count > 0 {
            self.snapshot.window_faults |= fault::PLAN_REJECTED;
        }
    }

    /// The robot clock a plan offered with the state stamped `stamp_ns` is judged by: that stamp while it lies
    /// on the driver's clock (not behind it, at most `timing.max_dt_s` ahead: the state the next tick takes),
    /// else the driver's clock itself. A state stamped in the future, a late one from before a reset, or the
    /// first of a new clock (which the next tick classifies) must not let in a plan on its clock.
    fn plan_clock_ns(&self, stamp_ns: u64) -> u64 {
        if !self.initialised {
            return stamp_ns;
        }
        let last = self.last_now_ns;
        let max_dt_ns = (self.config.timing.max_dt_s * 1e9) as u64;
        if stamp_ns >= last && stamp_ns - last <= max_dt_ns {
            stamp_ns
        } else {
            last
        }
    }

    /// Offers a plan loaded with [`PlanBuffer::load`], with the stamp of the robot state the next tick takes
    /// (`now_ns`); checks it against the driver's robot clock ([`Driver::tick`]: a stamp that is not on it does
    /// not count): not in the future beyond the tolerance, not expired, not from before the last clock reset
    /// (`timing.reset_window_s`), not older than the active plan. On acceptance the buffers are swapped: `plan`
    /// then holds the previous plan's storage, for reuse. Allocates nothing.
    pub fn offer_plan(&mut self, plan: &mut Box<PlanBuffer>, now_ns: u64) -> Result<(), RejectReason> {
        let tolerance_ns = (self.config.plan.future_tolerance_s * 1e9) as u64;
        let now_ns = self.plan_clock_ns(now_ns);
        let before_reset = self
            .last_reset
            .is_some_and(|r| now_ns <= r.until_ns && (r.plans_from_ns..=r.plans_to_ns).contains(&plan.t0_ns));
        let verdict = if plan.len == 0 {
            Err(RejectReason::NoSteps)
        } else if before_reset {
            Err(RejectReason::BeforeReset)
        } else if plan.t0_ns > now_ns.saturating_add(tolerance_ns) {
            Err(RejectReason::Future)
        } else if !plan.valid_at(now_ns) {
            Err(RejectReason::Expired)
        } else if self.plan.len > 0 && plan.t0_ns < self.plan.t0_ns {
            Err(RejectReason::Older)
        } else {
            Ok(())
        };
        match verdict {
            Ok(()) => {
                std::mem::swap(&mut self.plan, plan);
                self.snapshot.plans_accepted += 1;
                Ok(())
            }
            Err(reason) => {
                self.count_reject(reason, 1);
                Err(reason)
            }
        }
    }

    /// Called by the node's watchdog when no robot state arrived for `timing.state_timeout_s` (wall clock):
    /// the driver stops commanding. The next state restarts it from the measured pose; the velocity it resumes
    /// with depends on how far the robot clock moved meanwhile (see [`Driver::tick`]).
    pub fn state_stale(&mut self) {
        if self.snapshot.mode != DriverMode::Stopped {
            self.snapshot.state_stale += 1;
        }
        self.snapshot.mode = DriverMode::Stopped;
        self.snapshot.faults |= fault::STATE_STALE;
        self.snapshot.window_faults |= fault::STATE_STALE;
        self.resuming = true;
    }

    /// The mass, damping and force reference to move towards now, and the mode they belong to.
    fn targets(&mut self, now_ns: u64, faults: &mut u32) -> ([f64; 6], [f64; 6], [f64; 6], DriverMode) {
        if self.plan.len > 0 && self.plan.valid_at(now_ns) {
            self.ramp = None;
            let step = self.plan.step_at(now_ns);
            return (step.mass, step.damping, step.force_reference, DriverMode::Mpc);
        }
        *faults |= if self.plan.len > 0 {
            fault::PLAN_EXPIRED
        } else {
            fault::NO_PLAN
        };
        let ramp = *self.ramp.get_or_insert(Ramp {
            start_ns: now_ns,
            mass: self.mass,
            damping: self.damping,
            force_reference: self.force_reference,
        });
        let s = smooth_step(
            now_ns.saturating_sub(ramp.start_ns) as f64 * 1e-9 / self.config.fallback.ramp_time_s,
        );
        let mut mass = [0.0; 6];
        let mut damping = [0.0; 6];
        let mut force = [0.0; 6];
        for i in 0..6 {
            let safe_damping = if self.config.fallback.keep_plan_damping {
                self.safe_damping[i].max(ramp.damping[i])
            } else {
                self.safe_damping[i]
            };
            mass[i] = ramp.mass[i] + s * (self.safe_mass[i] - ramp.mass[i]);
            damping[i] = ramp.damping[i] + s * (safe_damping - ramp.damping[i]);
            force[i] = (1.0 - s) * ramp.force_reference[i];
        }
        (mass, damping, force, DriverMode::Fallback)
    }

    /// (Re)starts the admittance from the measured state: on the first state, and on the first one after the
    /// robot state went stale.
    ///
    /// If the robot clock moved at most `timing.max_dt_s` and the robot is within [`RESUME_TOLERANCE_M`] of the
    /// commanded position, nothing restarts: the command carries on. Otherwise the pose is the measured one, so
    /// the command never points away from where the robot is. The velocity: after a stall of the driver's inputs that the robot clock did not see (at most
    /// `timing.max_dt_s` of robot time passed: a lockstep sim waiting, or states queued in transport), the robot
    /// has kept tracking the last command, so the last commanded velocity is kept and the command stays
    /// continuous (no step beyond the acceleration limit). After a longer gap, or on the first state, the
    /// measured velocity within the speed limits: the robot's own motion, whatever it did without commands.
    ///
    /// After a clock reset it always restarts from the measured pose and velocity: the robot restarted, whatever
    /// it was commanded before.
    fn restart(&mut self, state: &StateInput) {
        let now = state.stamp_ns;
        let after_reset = std::mem::take(&mut self.restart_measured);
        let short_gap = self.initialised
            && !after_reset
            && now >= self.last_now_ns
            && (now - self.last_now_ns) as f64 * 1e-9 <= self.config.timing.max_dt_s;
        if short_gap && norm(sub(state.position, self.position)) <= RESUME_TOLERANCE_M {
            // The robot is where it was told to be: carry on with the commanded pose and velocity, so a hold
            // keeps holding its pose exactly and a motion continues without a step.
            self.resuming = false;
            return;
        }
        self.position = state.position;
        self.orientation = q_normalize(state.orientation);
        if !short_gap {
            let l = &self.config.limits;
            let (v, _) = clamp_norm(state.linear_velocity, l.max_velocity_m_s);
            let (w, _) = if self.config.rotation == RotationMode::Stiff {
                ([0.0; 3], false)
            } else {
                clamp_norm(state.angular_velocity, l.max_angular_velocity_rad_s)
            };
            self.velocity = [v[0], v[1], v[2], w[0], w[1], w[2]];
            self.last_now_ns = now;
        }
        self.initialised = true;
        self.resuming = false;
    }

    fn inside_box(&self, p: V3) -> bool {
        let w = &self.config.workspace;
        (0..3).all(|i| p[i] >= w.min_m[i] && p[i] <= w.max_m[i])
    }

    /// One control tick for the robot state `state` and the latest wrench (if any), without wall-clock
    /// information ([`InputWatch::NONE`]: no wall-clock watchdogs, stop timers on the robot clock). Allocates
    /// nothing.
    ///
    /// `None` only when the driver has never seen a valid state (nothing to hold): send nothing.
    pub fn tick(&mut self, state: &StateInput, wrench: Option<&WrenchInput>) -> Option<Command> {
        self.tick_watched(state, wrench, &InputWatch::NONE)
    }

    /// What a reset from the old clock's newest stamp `old_ns` to the new clock's first `new_ns` leaves in
    /// transport. After a jump back, the old clock's plans of the last `timing.reset_window_s` (and up to the
    /// future tolerance after it) for that long on the new clock; a plan delayed longer than that would have
    /// to be valid on the new clock's stamps to pass. After a jump ahead, every plan up to the old clock's end
    /// (the new clock's own plans lie after it).
    fn reset_record(&self, old_ns: u64, new_ns: u64) -> LastReset {
        let window_ns = (self.config.timing.reset_window_s * 1e9) as u64;
        let tolerance_ns = (self.config.plan.future_tolerance_s * 1e9) as u64;
        let plans_to_ns = old_ns.saturating_add(tolerance_ns);
        if new_ns < old_ns {
            LastReset {
                old_ns,
                new_ns,
                plans_from_ns: old_ns.saturating_sub(window_ns),
                plans_to_ns,
                until_ns: new_ns.saturating_add(window_ns),
            }
        } else {
            LastReset {
                old_ns,
                new_ns,
                plans_from_ns: 0,
                plans_to_ns,
                until_ns: u64::MAX,
            }
        }
    }

    /// How `stamp` relates to the robot clock (the newest stamp that advanced it); keeps track of a clock that
    /// jumped ahead until the following states confirm or refute it.
    fn classify_clock(&mut self, stamp: u64, watch: &InputWatch) -> ClockVerdict {
        if !self.initialised {
            return ClockVerdict::Normal;
        }
        let t = &self.config.timing;
        let last = self.last_now_ns;
        let back_ns = (t.max_dt_s * 1e9) as u64;
        let gap = watch.state_gap_s.unwrap_or(0.0).max(0.0);
        let allowance = ((t.max_clock_jump_s + gap) * 1e9) as u64;
        let off_clock = stamp.saturating_add(back_ns) < last || stamp > last.saturating_add(allowance);
        // A state from before the last reset, late in transport: on neither side is it a new clock (one late
        // state would otherwise reset a clock that jumped ahead back to the old one, and a few in a row confirm
        // the old clock as "jumped ahead" of one that jumped back).
        let window_ns = (t.reset_window_s * 1e9) as u64;
        if off_clock
            && let Some(r) = self.last_reset
            && last <= r.new_ns.saturating_add(window_ns)
            && stamp <= r.old_ns
            && stamp.saturating_add(window_ns) >= r.old_ns
        {
            return ClockVerdict::Future;
        }
        if stamp.saturating_add(back_ns) < last {
            self.pending_clock = None;
            return ClockVerdict::Reset;
        }
        // After the robot state went stale the robot may have run on for any time: the restart takes its clock.
        if self.resuming || stamp <= last.saturating_add(allowance) {
            self.pending_clock = None;
            return ClockVerdict::Normal;
        }
        // Too far ahead: one outlier, or a new clock that the next states will confirm.
        let count = match self.pending_clock {
            Some(p) if stamp >= p.last_ns && stamp <= p.last_ns.saturating_add(allowance) => p.count + 1,
            _ => 1,
        };
        if count >= t.clock_confirm_ticks {
            self.pending_clock = None;
            ClockVerdict::Reset
        } else {
            self.pending_clock = Some(PendingClock {
                last_ns: stamp,
                count,
            });
            ClockVerdict::Future
        }
    }

    /// One control tick, with what the node knows of its inputs on the wall clock (`watch`: the watchdogs
    /// that hold whatever the stamps say, and the wall time the stop and release timers run on). Allocates
    /// nothing.
    ///
    /// Order of precedence: a measured force above the quasi-static limit makes the driver compliant (zero
    /// force reference, the compliant impedance at once) whenever it has a wrench to render; a protective stop
    /// (latched by a force above the transient limit, or by an input-fault hold lasting `timing.fault_stop_s`)
    /// brakes and holds; an input fault (wrench stale, silent, stamped ahead or invalid, state invalid, stamped
    /// in the future or late from before a clock reset) holds; otherwise the plan's step, or the fallback ramp.
    ///
    /// A stop is released after `timing.stop_release_s` of healthy inputs: input faults shorter than
    /// `timing.fault_stop_s` pause that count, longer ones and force events start it again. Nothing else
    /// latches: once the inputs are healthy, the first plan valid on the driver's clock is rendered.
    ///
    /// `None` only when the driver has never seen a valid state (nothing to hold): send nothing.
    pub fn tick_watched(
        &mut self,
        state: &StateInput,
        wrench: Option<&WrenchInput>,
        watch: &InputWatch,
    ) -> Option<Command> {
        let stamp = state.stamp_ns;
        self.snapshot.ticks += 1;
        self.snapshot.stamp_ns = stamp;
        let mut faults = 0u32;
        let mut hits = [false; 5];

        if !state_is_valid(state) {
            self.snapshot.state_invalid += 1;
            faults |= fault::STATE_INVALID;
            if !self.initialised {
                self.snapshot.faults = faults;
                self.snapshot.window_faults |= faults;
                return None;
            }
        }

        // The robot clock: a stamp far ahead does not move it until the next states confirm it; a jump back (a
        // controller reboot, a restarted sim) drops every plan and restarts the admittance on the new clock.
        let verdict = self.classify_clock(stamp, watch);
        match verdict {
            ClockVerdict::Normal => {}
            ClockVerdict::Future => {
                faults |= fault::STATE_STAMP_FUTURE;
                self.snapshot.clock_faults += 1;
            }
            ClockVerdict::Reset => {
                faults |= fault::CLOCK_RESET;
                self.snapshot.clock_faults += 1;
                self.snapshot.clock_resets += 1;
                self.drop_plan();
                self.pending_clock = None;
                self.last_reset = Some(self.reset_record(self.last_now_ns, stamp));
                self.last_now_ns = stamp;
                self.resuming = true;
                self.restart_measured = true;
            }
        }
        let future = verdict == ClockVerdict::Future;
        if (!self.initialised || self.resuming) && faults & fault::STATE_INVALID == 0 && !future {
            self.restart(state);
        }
        // The driver's now: the state's stamp, or the clock as it was for a state stamped in the future (which
        // then integrates one tick of the last interval).
        let now = if future { self.last_now_ns } else { stamp };
        let dt = if future {
            self.last_dt
        } else if now > self.last_now_ns {
            ((now - self.last_now_ns) as f64 * 1e-9).min(self.config.timing.max_dt_s)
        } else {
            0.0
        };
        if !future && dt > 0.0 {
            self.last_dt = dt;
        }
        self.last_now_ns = self.last_now_ns.max(now);
        // The stop and release timers run on the robot clock, and on the wall clock (when the node gives it)
        // while the robot clock stands still, each tick counting at most `max_dt_s`, so a stall of the inputs
        // neither releases nor trips them at once.
        let wall_dt = watch
            .state_gap_s
            .map_or(dt, |g| g.clamp(0.0, self.config.timing.max_dt_s));
        let timer_dt = if dt > 0.0 && !future { dt } else { wall_dt };

        // The plan's wall-clock watchdog: robot-clock validity cannot be trusted when the clock lies.
        if let Some(age) = watch.plan_age_s
            && self.plan.len > 0
            && age > self.config.timing.plan_silent_s
        {
            self.drop_plan();
            faults |= fault::PLAN_SILENT;
        }

        // The acceleration limits bound the change of the *commanded* velocity: take it before a mass change
        // rescales the admittance's velocity below, so that rescaling counts against the same `a dt` budget.
        let v_prev: V3 = [self.velocity[0], self.velocity[1], self.velocity[2]];
        let w_prev: V3 = [self.velocity[3], self.velocity[4], self.velocity[5]];

        // Wrench: stale (robot clock), stamped ahead of the robot clock, silent (wall clock) or invalid means
        // hold (b).
        let l = self.config.limits.clone();
        let t = &self.config.timing;
        let timeout_ns = (t.wrench_timeout_s * 1e9) as u64;
        let ahead_ns = (t.max_clock_ahead_s * 1e9) as u64;
        let (wrench_silent_s, fault_stop_s, stop_release_s) =
            (t.wrench_silent_s, t.fault_stop_s, t.stop_release_s);
        let mut measured_force = None;
        let mut usable = match wrench {
            None => {
                faults |= fault::WRENCH_STALE;
                None
            }
            Some(w) if w.stamp_ns > now.saturating_add(ahead_ns) => {
                faults |= fault::WRENCH_STAMP_AHEAD;
                self.snapshot.clock_faults += 1;
                None
            }
            Some(w) if now.saturating_sub(w.stamp_ns) > timeout_ns => {
                faults |= fault::WRENCH_STALE;
                None
            }
            Some(w) => {
                let f = [w.wrench[0], w.wrench[1], w.wrench[2]];
                let t = [w.wrench[3], w.wrench[4], w.wrench[5]];
                // Beyond the plausible range it is no measurement (a sensor fault: hold), so no force limit
                // reacts to it; validation keeps the transient limit below that range.
                if finite(&w.wrench) && norm(f) <= l.max_wrench_force_n && norm(t) <= l.max_wrench_torque_nm {
                    measured_force = Some(norm(f));
                    Some(w.wrench)
                } else {
                    faults |= fault::WRENCH_INVALID;
                    None
                }
            }
        };
        if watch.wrench_age_s.is_some_and(|a| a > wrench_silent_s) && watch.states_since_wrench >= 2 {
            faults |= fault::WRENCH_SILENT;
            usable = None;
            measured_force = None;
        }
        if faults & (fault::WRENCH_STALE | fault::WRENCH_STAMP_AHEAD | fault::WRENCH_SILENT) != 0 {
            self.snapshot.wrench_stale += 1;
        }
        if faults & fault::WRENCH_INVALID != 0 {
            self.snapshot.wrench_invalid += 1;
        }
        if usable.is_some() {
            self.seen_wrench = true;
        }

        // Force limits (ISO/TS 15066 Annex A by body region) on the measured force.
        let (quasi_static, transient) = (
            self.snapshot.quasi_static_limit_n,
            self.snapshot.transient_limit_n,
        );
        let (release_fraction, release_s) = (
            self.config.force_limits.release_fraction,
            self.config.force_limits.release_s,
        );
        if let Some(f) = measured_force {
            self.snapshot.force_n = f;
            self.snapshot.peak_force_n = self.snapshot.peak_force_n.max(f);
            if f > transient {
                faults |= fault::FORCE_TRANSIENT;
                if !self.stopped {
                    self.stopped = true;
                    self.snapshot.stops += 1;
                    self.snapshot.force_limit_events += 1;
                }
                self.stop_healthy_s = 0.0;
            }
            if f > quasi_static {
                faults |= fault::FORCE_QUASI_STATIC;
                if !self.compliant {
                    self.compliant = true;
                    self.snapshot.force_limit_events += 1;
                }
                self.release_timer_s = 0.0;
            } else if self.compliant {
                if f < release_fraction * quasi_static {
                    self.release_timer_s += timer_dt;
                    if self.release_timer_s >= release_s {
                        // Back to the safe impedance (fallback ramp from the compliant one); the plan that led
                        // into the force is not resumed.
                        self.compliant = false;
                        self.release_timer_s = 0.0;
                        self.drop_plan();
                    }
                } else {
                    self.release_timer_s = 0.0;
                }
            }
        }

        // An input-fault hold that lasts becomes a protective stop (once the driver has had a wrench: before
        // the first one, as while sensing tares at start-up, it has never moved).
        let input_fault = usable.is_none() || future || faults & fault::STATE_INVALID != 0;
        if input_fault && self.seen_wrench {
            self.hold_time_s += timer_dt;
            if self.hold_time_s >= fault_stop_s && !self.stopped {
                self.stopped = true;
                self.snapshot.stops += 1;
                self.stop_healthy_s = 0.0;
            }
        } else {
            self.hold_time_s = 0.0;
        }
        if self.stopped {
            // The release counts healthy time. A force above a limit, or an input fault as long as one that
            // stops a running driver, starts it again; a shorter input fault (a late sample on a loaded
            // machine, which would only hold a running driver for as long) pauses it, so faults too brief to
            // stop the driver cannot keep it stopped for good.
            if self.compliant || faults & fault::FORCE_TRANSIENT != 0 || self.hold_time_s >= fault_stop_s {
                self.stop_healthy_s = 0.0;
            } else if !input_fault {
                self.stop_healthy_s += timer_dt;
                if self.stop_healthy_s >= stop_release_s {
                    self.stopped = false;
                    self.stop_healthy_s = 0.0;
                    self.drop_plan();
                }
            }
        }
        if self.stopped {
            faults |= fault::PROTECTIVE_STOP;
        }

        // Gains: towards the plan's step, or along the fallback ramp; rate-limited either way (d). Compliant:
        // the compliant impedance and zero force reference at once (a lower mass keeps the velocity, a larger
        // one the momentum, and less damping only lets the robot yield: no energy is added).
        let (target_m, target_d, target_f, mut mode) = self.targets(now, &mut faults);
        let b = &self.config.bounds;
        let rates = [
            (b.mass_rate_kg_per_s, b.damping_rate_ns_per_m_per_s),
            (b.inertia_rate_kg_m2_per_s, b.rot_damping_rate_per_s),
        ];
        let mut gain_limited = false;
        // During a protective stop the driver yields only while the force is above the quasi-static limit.
        let yielding = self.compliant && (!self.stopped || faults & fault::FORCE_QUASI_STATIC != 0);
        if yielding {
            for i in 0..6 {
                self.velocity[i] =
                    velocity_after_mass_change(self.velocity[i], self.mass[i], self.compliant_mass[i]);
                self.mass[i] = self.compliant_mass[i];
                self.damping[i] = self.compliant_damping[i];
                self.force_reference[i] = 0.0;
            }
            mode = DriverMode::Compliant;
        } else {
            for i in 0..6 {
                let (mr, dr) = rates[i / 3];
                let m_new = rate_limit(self.mass[i], target_m[i], mr * dt);
                let d_new = rate_limit(self.damping[i], target_d[i], dr * dt);
                gain_limited |= m_new != target_m[i] || d_new != target_d[i];
                self.velocity[i] = velocity_after_mass_change(self.velocity[i], self.mass[i], m_new);
                self.mass[i] = m_new;
                self.damping[i] = d_new;
                let fmax = if i < 3 {
                    self.config.limits.max_force_reference_n
                } else {
                    self.config.limits.max_torque_reference_nm
                };
                let f = target_f[i].clamp(-fmax, fmax);
                if f != target_f[i] {
                    hit(&mut faults, &mut hits, Limit::ForceReference);
                }
                self.force_reference[i] = f;
            }
        }
        if gain_limited && dt > 0.0 {
            // Only a plan's step change is a limit hit; the fallback ramp is designed to stay below the rates.
            if mode == DriverMode::Mpc {
                hit(&mut faults, &mut hits, Limit::GainRate);
            }
        }

        let holding = usable.is_none() || input_fault || (self.stopped && !yielding);
        // A hold on a robot clock that does not move (stamps repeated: a stalled or lying clock) still brakes,
        // on the wall clock.
        let dt = if holding && dt == 0.0 { wall_dt } else { dt };

        let (mut v, mut w) = match usable {
            Some(f) if !holding => {
                let mut out = [0.0; 6];
                for (i, o) in out.iter_mut().enumerate() {
                    // Eq. 4 (K = 0) per axis, eq. 5 discretisation as configured.
                    *o = admittance_velocity(
                        self.config.integrator,
                        self.mass[i],
                        self.damping[i],
                        self.velocity[i],
                        f[i] - self.force_reference[i],
                        dt,
                    );
                }
                ([out[0], out[1], out[2]], [out[3], out[4], out[5]])
            }
            _ => {
                mode = if self.stopped {
                    DriverMode::Stopped
                } else {
                    DriverMode::Hold
                };
                (
                    brake(v_prev, l.max_acceleration_m_s2 * dt),
                    brake(w_prev, l.max_angular_acceleration_rad_s2 * dt),
                )
            }
        };
        if self.config.rotation == RotationMode::Stiff {
            w = [0.0; 3];
        }

        // Velocity limit, workspace walls, acceleration limit (d). The walls bound each axis's velocity to a
        // box that contains zero; the previous velocity is first pulled into it (braking the walls force, at most
        // `a dt` on an axis approaching one wall), then moved towards the desired velocity within what is left of
        // the `a dt` budget. The result is a convex combination of two points of the box, so it stays in it
        // and below the speed limit.
        let (c, clipped) = clamp_norm(v, l.max_velocity_m_s);
        v = c;
        if clipped {
            hit(&mut faults, &mut hits, Limit::Velocity);
        }
        let inside = self.inside_box(self.position);
        if !inside {
            faults |= fault::OUTSIDE_WORKSPACE;
        }
        let ws = self.config.workspace.clone();
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for i in 0..3 {
            hi[i] = wall_speed_limit(ws.max_m[i] - self.position[i], l.max_acceleration_m_s2, dt);
            lo[i] = -wall_speed_limit(self.position[i] - ws.min_m[i], l.max_acceleration_m_s2, dt);
        }
        let clip = |u: V3| -> V3 { std::array::from_fn(|i| u[i].clamp(lo[i], hi[i])) };
        let target = clip(v);
        let braked = clip(v_prev);
        if target != v || braked != v_prev {
            hit(&mut faults, &mut hits, Limit::Workspace);
        }
        let budget = (l.max_acceleration_m_s2 * dt - norm(sub(braked, v_prev))).max(0.0);
        let (dv, clipped) = clamp_norm(sub(target, braked), budget);
        v = add(braked, dv);
        if clipped {
            hit(&mut faults, &mut hits, Limit::Acceleration);
        }
        let (c, clipped) = clamp_norm(w, l.max_angular_velocity_rad_s);
        w = c;
        if clipped {
            hit(&mut faults, &mut hits, Limit::Velocity);
        }
        let (dw, clipped) = clamp_norm(sub(w, w_prev), l.max_angular_acceleration_rad_s2 * dt);
        w = add(w_prev, dw);
        if clipped {
            hit(&mut faults, &mut hits, Limit::Acceleration);
        }
        // A rounding residue of the braking must not keep a stiff rotation alive.
        if self.config.rotation == RotationMode::Stiff {
            w = [0.0; 3];
        }
        // Outside the box the far wall's limit is 0, which leaves only motion towards the box.

        let mut position = add(self.position, scale(v, dt));
        if inside {
            for ((p, lo), hi) in position.iter_mut().zip(ws.min_m).zip(ws.max_m) {
                *p = p.clamp(lo, hi);
            }
        }
        let orientation = q_normalize(q_mul(q_exp(scale(w, dt)), self.orientation));
        let at_rest = norm(v) == 0.0 && norm(w) == 0.0;
        let mut command = Command {
            stamp_ns: stamp,
            position,
            orientation,
            linear_velocity: v,
            angular_velocity: w,
            mode: if matches!(mode, DriverMode::Hold | DriverMode::Stopped) && at_rest {
                CommandMode::Hold
            } else {
                CommandMode::Follow
            },
        };

        // The final check (e): nothing non-finite or out of range leaves the driver.
        if !command_is_safe(&command, &self.config, inside) {
            self.snapshot.invalid_commands += 1;
            faults |= fault::INVALID_COMMAND;
            mode = DriverMode::Hold;
            command = match self.last_good {
                Some(good) => {
                    let v = brake(good.linear_velocity, l.max_acceleration_m_s2 * dt);
                    let w = brake(good.angular_velocity, l.max_angular_acceleration_rad_s2 * dt);
                    Command {
                        stamp_ns: stamp,
                        position: add(good.position, scale(v, dt)),
                        linear_velocity: v,
                        angular_velocity: w,
                        mode: CommandMode::Follow,
                        ..good
                    }
                }
                None => Command {
                    stamp_ns: stamp,
                    position: state.position,
                    orientation: q_normalize(state.orientation),
                    linear_velocity: [0.0; 3],
                    angular_velocity: [0.0; 3],
                    mode: CommandMode::Hold,
                },
            };
            if !command_is_safe(&command, &self.config, false) {
                command.linear_velocity = [0.0; 3];
                command.angular_velocity = [0.0; 3];
                command.mode = CommandMode::Hold;
            }
        }

        self.position = command.position;
        self.orientation = command.orientation;
        self.velocity = [
            command.linear_velocity[0],
            command.linear_velocity[1],
            command.linear_velocity[2],
            command.angular_velocity[0],
            command.angular_velocity[1],
            command.angular_velocity[2],
        ];
        self.last_good = Some(command);

        let s = &mut self.snapshot;
        if hits.iter().any(|&h| h) {
            s.limit_hits += 1;
        }
        for (count, hit) in s.limit_counts.iter_mut().zip(hits) {
            *count += u64::from(hit);
        }
        s.mode = mode;
        s.active_plan_id = if mode == DriverMode::Mpc || (mode == DriverMode::Hold && self.ramp.is_none()) {
            self.plan.id
        } else {
            0
        };
        s.mass = self.mass;
        s.damping = self.damping;
        s.force_reference = self.force_reference;
        s.faults = faults;
        s.window_faults |= faults;
        Some(command)
    }
}
