//! The pure driver core: one [`Driver::tick`] per robot state renders the admittance of eq. 4 with the plan's
//! time-indexed force reference, mass and damping, and applies every safety rule. No I/O, no clock of its own
//! (`now` is the robot state's stamp), no allocation per tick.

use comanip_protocol::msgs::{CommandMode, DriverMode};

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

/// Fault bits of [`DriverSnapshot::faults`]; names in [`FAULT_NAMES`].
pub mod fault {
    /// No plan has been received.
    pub const NO_PLAN: u32 = 1 << 0;
    /// The last plan expired: fallback.
    pub const PLAN_EXPIRED: u32 = 1 << 1;
    /// The wrench is missing or older than the timeout: hold.
    pub const WRENCH_STALE: u32 = 1 << 2;
    /// The wrench is non-finite or beyond the plausible range: hold.
    pub const WRENCH_INVALID: u32 = 1 << 3;
    /// The robot state is stale (set by the node's watchdog): stopped.
    pub const STATE_STALE: u32 = 1 << 4;
    /// The robot state was invalid (non-finite, bad quaternion): hold.
    pub const STATE_INVALID: u32 = 1 << 5;
    /// A limit clipped this tick's command.
    pub const LIMIT: u32 = 1 << 6;
    /// The final check refused the computed command: hold.
    pub const INVALID_COMMAND: u32 = 1 << 7;
    /// The robot started outside the workspace box: only motion towards it is allowed.
    pub const OUTSIDE_WORKSPACE: u32 = 1 << 8;
}

/// Names of the fault bits, bit `i` at index `i`.
pub const FAULT_NAMES: [&str; 9] = [
    "no_plan",
    "plan_expired",
    "wrench_stale",
    "wrench_invalid",
    "state_stale",
    "state_invalid",
    "limit",
    "invalid_command",
    "outside_workspace",
];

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
        Self {
            config: config.clone(),
            safe_mass,
            safe_damping,
            initialised: false,
            resuming: false,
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

    /// Counts a rejected plan (for rejections found outside the core, such as decoding).
    pub fn count_reject(&mut self, reason: RejectReason, count: u64) {
        self.snapshot.reject_counts[reason.index()] += count;
        self.snapshot.plans_rejected += count;
    }

    /// Offers a plan loaded with [`PlanBuffer::load`]; checks it against the robot clock `now_ns` (not in the
    /// future beyond the tolerance, not expired, not older than the active plan). On acceptance the buffers are
    /// swapped: `plan` then holds the previous plan's storage, for reuse. Allocates nothing.
    pub fn offer_plan(&mut self, plan: &mut Box<PlanBuffer>, now_ns: u64) -> Result<(), RejectReason> {
        let tolerance_ns = (self.config.plan.future_tolerance_s * 1e9) as u64;
        let verdict = if plan.len == 0 {
            Err(RejectReason::NoSteps)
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
    fn restart(&mut self, state: &StateInput) {
        let now = state.stamp_ns;
        let short_gap = self.initialised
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

    /// One control tick for the robot state `state` and the latest wrench (if any). Allocates nothing.
    ///
    /// `None` only when the driver has never seen a valid state (nothing to hold): send nothing.
    pub fn tick(&mut self, state: &StateInput, wrench: Option<&WrenchInput>) -> Option<Command> {
        let now = state.stamp_ns;
        self.snapshot.ticks += 1;
        self.snapshot.stamp_ns = now;
        let mut faults = 0u32;
        let mut hits = [false; 5];

        if !state_is_valid(state) {
            self.snapshot.state_invalid += 1;
            faults |= fault::STATE_INVALID;
            if !self.initialised {
                self.snapshot.faults = faults;
                return None;
            }
        }
        if (!self.initialised || self.resuming) && faults & fault::STATE_INVALID == 0 {
            self.restart(state);
        }
        let dt = if now > self.last_now_ns {
            ((now - self.last_now_ns) as f64 * 1e-9).min(self.config.timing.max_dt_s)
        } else {
            0.0
        };
        self.last_now_ns = self.last_now_ns.max(now);

        // The acceleration limits bound the change of the *commanded* velocity: take it before a mass change
        // rescales the admittance's velocity below, so that rescaling counts against the same `a dt` budget.
        let v_prev: V3 = [self.velocity[0], self.velocity[1], self.velocity[2]];
        let w_prev: V3 = [self.velocity[3], self.velocity[4], self.velocity[5]];

        // Gains: towards the plan's step, or along the fallback ramp; rate-limited either way (d).
        let (target_m, target_d, target_f, mut mode) = self.targets(now, &mut faults);
        let b = &self.config.bounds;
        let rates = [
            (b.mass_rate_kg_per_s, b.damping_rate_ns_per_m_per_s),
            (b.inertia_rate_kg_m2_per_s, b.rot_damping_rate_per_s),
        ];
        let mut gain_limited = false;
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
        if gain_limited && dt > 0.0 {
            // Only a plan's step change is a limit hit; the fallback ramp is designed to stay below the rates.
            if mode == DriverMode::Mpc {
                hit(&mut faults, &mut hits, Limit::GainRate);
            }
        }

        // Wrench: stale or invalid means hold (b).
        let l = self.config.limits.clone();
        let timeout_ns = (self.config.timing.wrench_timeout_s * 1e9) as u64;
        let usable = match wrench {
            None => {
                faults |= fault::WRENCH_STALE;
                None
            }
            Some(w) if now.saturating_sub(w.stamp_ns) > timeout_ns => {
                faults |= fault::WRENCH_STALE;
                None
            }
            Some(w) => {
                let f = [w.wrench[0], w.wrench[1], w.wrench[2]];
                let t = [w.wrench[3], w.wrench[4], w.wrench[5]];
                if finite(&w.wrench) && norm(f) <= l.max_wrench_force_n && norm(t) <= l.max_wrench_torque_nm {
                    Some(w.wrench)
                } else {
                    faults |= fault::WRENCH_INVALID;
                    None
                }
            }
        };
        if faults & fault::WRENCH_STALE != 0 {
            self.snapshot.wrench_stale += 1;
        }
        if faults & fault::WRENCH_INVALID != 0 {
            self.snapshot.wrench_invalid += 1;
        }
        let holding = usable.is_none() || faults & fault::STATE_INVALID != 0;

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
                mode = DriverMode::Hold;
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
            stamp_ns: now,
            position,
            orientation,
            linear_velocity: v,
            angular_velocity: w,
            mode: if mode == DriverMode::Hold && at_rest {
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
                        stamp_ns: now,
                        position: add(good.position, scale(v, dt)),
                        linear_velocity: v,
                        angular_velocity: w,
                        mode: CommandMode::Follow,
                        ..good
                    }
                }
                None => Command {
                    stamp_ns: now,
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
        Some(command)
    }
}
