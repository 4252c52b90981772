//! The driver's settings: every field with its unit, default and allowed range, validated in one place.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use crate::force_limits::ForceLimits;

/// A bad configuration: unreadable, unparsable, or a value outside its range.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The TOML does not parse or has an unknown key.
    #[error("driver config: {0}")]
    Parse(String),
    /// A value is outside its allowed range.
    #[error("driver.{key} = {value}: must be {range}")]
    Invalid {
        /// Dotted key below `driver.`, such as `fallback.ramp_time_s`.
        key: String,
        /// The value found.
        value: String,
        /// The allowed range.
        range: String,
    },
}

/// How the rotational axes behave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationMode {
    /// The same admittance law (eq. 4) on the three rotational axes, torques about the control point.
    Admittance,
    /// Hold the orientation the driver started with; torques are ignored.
    Stiff,
}

/// How eq. 4 is discretised per tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Backward Euler on the velocity: `v+ = (M v + dt (f - f_r)) / (M + dt D)`; the steady-state velocity is
    /// exactly `(f - f_r) / D`.
    BackwardEuler,
    /// The authors' form (eq. 5 as their code has it): `v+ = M/(M + dt D) v + dt/M (f - f_r)`; its steady state
    /// is `(f - f_r)/D * (1 + dt D/M)`, 6 % fast at 1 kHz with 10 kg and 600 Ns/m.
    Authors,
}

/// The impedance the driver ramps to when it has no valid plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafeImpedance {
    /// Virtual mass of x, y, z, kg. Default 10; within the mass bounds.
    pub mass_kg: f64,
    /// Virtual damping of x, y, z, N s/m. Default 600; within the damping bounds.
    pub damping_ns_per_m: f64,
    /// Virtual inertia of rx, ry, rz, kg m^2. Default 0.5; within the rotational mass bounds.
    pub inertia_kg_m2: f64,
    /// Virtual rotational damping, N m s/rad. Default 10; within the rotational damping bounds.
    pub rot_damping_nms_per_rad: f64,
}

impl Default for SafeImpedance {
    fn default() -> Self {
        Self {
            mass_kg: 10.0,
            damping_ns_per_m: 600.0,
            inertia_kg_m2: 0.5,
            rot_damping_nms_per_rad: 10.0,
        }
    }
}

/// Fallback behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fallback {
    /// Duration of the smooth-step from the last applied impedance and force reference to the safe impedance and
    /// zero force reference, s. Default 0.5; in (0, 10].
    pub ramp_time_s: f64,
    /// Ramp the damping only up to the safe value, never down: a plan's higher damping is kept through the
    /// fallback. Default true.
    ///
    /// In contact with a stiff environment (stiffness `K_e`) the admittance is well damped only while
    /// `D >= 2 zeta sqrt(M K_e)` (eq. 20); the planner raises `D` for exactly that. If the planner then dies or
    /// is starved, ramping to the safe damping (600 Ns/m: zeta 0.27 with 10 kg on the 126 N/mm table) makes the
    /// contact chatter and lose touch (`tests/sim_loop.rs`), while keeping the higher damping only dissipates
    /// more: it is passive, so it cannot destabilise any contact. The price is a stiffer feel in free space
    /// until the planner is back.
    pub keep_plan_damping: bool,
}

impl Default for Fallback {
    fn default() -> Self {
        Self {
            ramp_time_s: 0.5,
            keep_plan_damping: true,
        }
    }
}

/// What a plan may ask for, and how fast the rendered gains may change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bounds {
    /// Translational mass bounds `[min, max]`, kg. Default [1, 50]; 0 < min < max <= 1000.
    pub mass_kg: [f64; 2],
    /// Translational damping bounds, N s/m. Default [50, 5000]; 0 < min < max <= 1e5.
    pub damping_ns_per_m: [f64; 2],
    /// Rotational inertia bounds, kg m^2. Default [0.05, 5]; 0 < min < max <= 100.
    pub inertia_kg_m2: [f64; 2],
    /// Rotational damping bounds, N m s/rad. Default [1, 500]; 0 < min < max <= 1e4.
    pub rot_damping_nms_per_rad: [f64; 2],
    /// Fastest change of a translational mass, kg/s. Default 40; in (0, 1e4].
    pub mass_rate_kg_per_s: f64,
    /// Fastest change of a translational damping, N s/m per s. Default 4000; in (0, 1e6].
    pub damping_rate_ns_per_m_per_s: f64,
    /// Fastest change of a rotational inertia, kg m^2/s. Default 2; in (0, 1e3].
    pub inertia_rate_kg_m2_per_s: f64,
    /// Fastest change of a rotational damping, N m s/rad per s. Default 100; in (0, 1e5].
    pub rot_damping_rate_per_s: f64,
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            mass_kg: [1.0, 50.0],
            damping_ns_per_m: [50.0, 5000.0],
            inertia_kg_m2: [0.05, 5.0],
            rot_damping_nms_per_rad: [1.0, 500.0],
            mass_rate_kg_per_s: 40.0,
            damping_rate_ns_per_m_per_s: 4000.0,
            inertia_rate_kg_m2_per_s: 2.0,
            rot_damping_rate_per_s: 100.0,
        }
    }
}

/// Motion and force limits applied to every command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Largest commanded linear speed (norm), m/s. Default 0.25; in (0, 2].
    pub max_velocity_m_s: f64,
    /// Largest change of the commanded linear velocity (norm), m/s^2. Default 2; in (0, 50].
    pub max_acceleration_m_s2: f64,
    /// Largest commanded angular speed, rad/s. Default 0.5; in (0, 5].
    pub max_angular_velocity_rad_s: f64,
    /// Largest angular acceleration, rad/s^2. Default 5; in (0, 100].
    pub max_angular_acceleration_rad_s2: f64,
    /// Largest force reference per axis, N (plans beyond are clipped and counted). Default 20; in [0, 200].
    pub max_force_reference_n: f64,
    /// Largest torque reference per axis, N m. Default 6; in [0, 50].
    pub max_torque_reference_nm: f64,
    /// A wrench whose force norm exceeds this is invalid (hold), N. Default 500; in (0, 5000].
    pub max_wrench_force_n: f64,
    /// A wrench whose torque norm exceeds this is invalid (hold), N m. Default 50; in (0, 500].
    pub max_wrench_torque_nm: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_velocity_m_s: 0.25,
            max_acceleration_m_s2: 2.0,
            max_angular_velocity_rad_s: 0.5,
            max_angular_acceleration_rad_s2: 5.0,
            max_force_reference_n: 20.0,
            max_torque_reference_nm: 6.0,
            max_wrench_force_n: 500.0,
            max_wrench_torque_nm: 50.0,
        }
    }
}

/// The box the commanded position never leaves (robot base frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Workspace {
    /// Lower corner, m. Default [-1, -1, -0.5]; each below `max_m`, within +-10.
    pub min_m: [f64; 3],
    /// Upper corner, m. Default [1, 1, 1.5] (contains every bundled scenario's start and goals).
    pub max_m: [f64; 3],
}

impl Default for Workspace {
    fn default() -> Self {
        Self {
            min_m: [-1.0, -1.0, -0.5],
            max_m: [1.0, 1.0, 1.5],
        }
    }
}

/// Which plans are accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanRules {
    /// Most steps a plan may have. Default 200; in [1, 200] (the protocol's `MAX_PLAN_STEPS`).
    pub max_steps: usize,
    /// How far a plan's stamp may lie ahead of the robot clock, s. Default 0.1 (the planner's `max_lookahead_s`:
    /// it stamps plans for the time it predicts they will be applied, up to that far ahead, so a loaded or
    /// remote planner's plans are not refused); in [0, 1]. Until its stamp, a plan's first step applies.
    pub future_tolerance_s: f64,
    /// Longest `valid_for` accepted, s. Default 2; in (0, 60].
    pub max_valid_for_s: f64,
}

impl Default for PlanRules {
    fn default() -> Self {
        Self {
            max_steps: comanip_protocol::msgs::MAX_PLAN_STEPS,
            future_tolerance_s: 0.1,
            max_valid_for_s: 2.0,
        }
    }
}

/// Watchdogs and reporting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// A wrench older than this (robot clock) makes the driver hold, s. Default 0.005; in (0, 1].
    pub wrench_timeout_s: f64,
    /// No robot state for this long (wall clock) stops the driver, s. Default 0.02; in (0, 5].
    pub state_timeout_s: f64,
    /// Longest tick interval integrated at once; a longer gap (a robot clock jump) integrates this, s.
    /// Default 0.02; in (0, 0.1].
    pub max_dt_s: f64,
    /// Status publication rate, Hz. Default 50; in (0, 1000].
    pub status_rate_hz: f64,
    /// A tick computing longer than this counts as an overrun, us. Default 500 (Franka's budget); in (0, 1e5].
    pub compute_budget_us: f64,
    /// Publish commands from a separate thread (a one-slot mailbox), keeping zenoh's allocations off the
    /// driver thread at the cost of a wake-up per command. Default false (put on the driver thread).
    pub command_thread: bool,
    /// Longest wall time a tick waits, after its robot state arrived, for the wrench of the same instant (stamp
    /// at least the state's), s; 0 ticks at once with the latest wrench. The F/T path (sensor -> sensing ->
    /// driver) is a hop longer than the state's, so without the wait a tick usually renders the previous
    /// sample: one period (1 ms) of extra sensor-to-command latency. A wait that ends without the wrench ticks
    /// with the latest one and is reported (`wrench_late`). Needs wrench and state stamped on the same clock,
    /// as the sim does; set 0 for a sensor on its own clock. Default 0.0003; in [0, 0.0009].
    pub wrench_sync_s: f64,
    /// A wrench stamped further ahead of the robot clock (the state's stamp) than this is a clock fault: hold, s.
    /// Default 0.005; in (0, 1].
    pub max_clock_ahead_s: f64,
    /// The wall-clock watchdog of the wrench: no new wrench for this long while robot states keep arriving (two
    /// or more since the last wrench) holds, whatever the stamps say, s. Default 0.02; in (0, 5].
    pub wrench_silent_s: f64,
    /// The wall-clock watchdog of the plan: no accepted plan for this long drops the plan being rendered
    /// (fallback), whatever its validity on the robot clock says (refused plans do not renew it), s. Default 0.5;
    /// in (0, 60].
    pub plan_silent_s: f64,
    /// A robot state stamped further ahead of the previous one than this plus the wall time between them is a
    /// clock fault: it does not advance the driver's clock (hold) unless `clock_confirm_ticks` states in a row
    /// confirm the new clock (a reset forward), s. Default 0.5; in (0, 60].
    pub max_clock_jump_s: f64,
    /// Consecutive states on a jumped-ahead clock that make it the new robot clock (a reset). Default 3; in
    /// [1, 1000].
    pub clock_confirm_ticks: u32,
    /// After a robot clock reset, how late in transport a plan or state from before it may still arrive, s: for
    /// this long on the new clock a plan stamped from this long before the old clock's newest stamp to
    /// `plan.future_tolerance_s` after it is refused (`before_clock_reset`), and a state stamped within this long
    /// before it does not move the clock (a late state of the old clock, never the start of a new one). After a
    /// jump ahead, plans stamped at or before the old clock's newest stamp plus the tolerance are refused for
    /// good. A jump back of less than twice this plus the tolerance refuses the new clock's first plans too (at
    /// most this long of fallback). Default 0.5; in [0, 60].
    pub reset_window_s: f64,
    /// A hold for an input fault (wrench stale, silent, invalid or stamped ahead; a state invalid or stamped in
    /// the future) that lasts this long becomes a protective stop, s (robot clock; wall clock while the robot
    /// clock stands still). Default 0.2; in (0, 60].
    pub fault_stop_s: f64,
    /// A protective stop is released once the inputs have been healthy and the force below the quasi-static
    /// limit for this long (timed as `fault_stop_s`, counted over healthy ticks); the driver then restarts in
    /// fallback, every earlier plan dropped, s. An input fault shorter than `fault_stop_s` (a late sample on a
    /// loaded machine, which would only hold a running driver) pauses the count; one as long as `fault_stop_s`
    /// (which would stop a running driver), or a force above a limit, starts it again. Default 1; in (0, 600].
    pub stop_release_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            wrench_timeout_s: 0.005,
            state_timeout_s: 0.02,
            max_dt_s: 0.02,
            status_rate_hz: 50.0,
            compute_budget_us: 500.0,
            command_thread: false,
            wrench_sync_s: 0.0003,
            max_clock_ahead_s: 0.005,
            wrench_silent_s: 0.02,
            plan_silent_s: 0.5,
            max_clock_jump_s: 0.5,
            clock_confirm_ticks: 3,
            reset_window_s: 0.5,
            fault_stop_s: 0.2,
            stop_release_s: 1.0,
        }
    }
}

/// Everything the driver reads from its TOML file (`services/driver/driver.toml` holds the defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Rotational axes: `"stiff"` (default, hold the start orientation) or `"admittance"`.
    pub rotation: RotationMode,
    /// Discretisation of eq. 4: `"backward_euler"` (default) or `"authors"`.
    pub integrator: Integrator,
    /// The fallback impedance.
    pub safe: SafeImpedance,
    /// Fallback ramp.
    pub fallback: Fallback,
    /// Gain bounds and rates.
    pub bounds: Bounds,
    /// Motion and force limits.
    pub limits: Limits,
    /// Workspace box.
    pub workspace: Workspace,
    /// Plan acceptance.
    pub plan: PlanRules,
    /// Watchdogs and reporting.
    pub timing: Timing,
    /// Force limits by body region (ISO/TS 15066 Annex A) and the compliant reaction.
    pub force_limits: ForceLimits,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            rotation: RotationMode::Stiff,
            integrator: Integrator::BackwardEuler,
            safe: SafeImpedance::default(),
            fallback: Fallback::default(),
            bounds: Bounds::default(),
            limits: Limits::default(),
            workspace: Workspace::default(),
            plan: PlanRules::default(),
            timing: Timing::default(),
            force_limits: ForceLimits::default(),
        }
    }
}

fn check(key: &str, value: f64, ok: bool, range: &str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.to_owned(),
            value: value.to_string(),
            range: range.to_owned(),
        })
    }
}

fn open_closed(key: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    check(key, v, v > 0.0 && v <= hi, &format!("in (0, {hi}]"))
}

fn closed(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    check(key, v, (lo..=hi).contains(&v), &format!("in [{lo}, {hi}]"))
}

fn pair(key: &str, b: [f64; 2], hi: f64) -> Result<(), ConfigError> {
    let ok = b[0] > 0.0 && b[0] < b[1] && b[1] <= hi;
    if ok && b[0].is_finite() && b[1].is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.to_owned(),
            value: format!("{b:?}"),
            range: format!("[min, max] with 0 < min < max <= {hi}"),
        })
    }
}

fn within(key: &str, v: f64, b: [f64; 2]) -> Result<(), ConfigError> {
    check(
        key,
        v,
        v >= b[0] && v <= b[1],
        &format!("within the bounds [{}, {}]", b[0], b[1]),
    )
}

impl Config {
    /// Parses and validates a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every value against its range; the error names the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let b = &self.bounds;
        pair("bounds.mass_kg", b.mass_kg, 1000.0)?;
        pair("bounds.damping_ns_per_m", b.damping_ns_per_m, 1e5)?;
        pair("bounds.inertia_kg_m2", b.inertia_kg_m2, 100.0)?;
        pair("bounds.rot_damping_nms_per_rad", b.rot_damping_nms_per_rad, 1e4)?;
        open_closed("bounds.mass_rate_kg_per_s", b.mass_rate_kg_per_s, 1e4)?;
        open_closed(
            "bounds.damping_rate_ns_per_m_per_s",
            b.damping_rate_ns_per_m_per_s,
            1e6,
        )?;
        open_closed("bounds.inertia_rate_kg_m2_per_s", b.inertia_rate_kg_m2_per_s, 1e3)?;
        open_closed("bounds.rot_damping_rate_per_s", b.rot_damping_rate_per_s, 1e5)?;
        let s = &self.safe;
        within("safe.mass_kg", s.mass_kg, b.mass_kg)?;
        within("safe.damping_ns_per_m", s.damping_ns_per_m, b.damping_ns_per_m)?;
        within("safe.inertia_kg_m2", s.inertia_kg_m2, b.inertia_kg_m2)?;
        within(
            "safe.rot_damping_nms_per_rad",
            s.rot_damping_nms_per_rad,
            b.rot_damping_nms_per_rad,
        )?;
        open_closed("fallback.ramp_time_s", self.fallback.ramp_time_s, 10.0)?;
        let l = &self.limits;
        open_closed("limits.max_velocity_m_s", l.max_velocity_m_s, 2.0)?;
        open_closed("limits.max_acceleration_m_s2", l.max_acceleration_m_s2, 50.0)?;
        open_closed(
            "limits.max_angular_velocity_rad_s",
            l.max_angular_velocity_rad_s,
            5.0,
        )?;
        open_closed(
            "limits.max_angular_acceleration_rad_s2",
            l.max_angular_acceleration_rad_s2,
            100.0,
        )?;
        closed(
            "limits.max_force_reference_n",
            l.max_force_reference_n,
            0.0,
            200.0,
        )?;
        closed(
            "limits.max_torque_reference_nm",
            l.max_torque_reference_nm,
            0.0,
            50.0,
        )?;
        open_closed("limits.max_wrench_force_n", l.max_wrench_force_n, 5000.0)?;
        open_closed("limits.max_wrench_torque_nm", l.max_wrench_torque_nm, 500.0)?;
        let w = &self.workspace;
        for i in 0..3 {
            closed(&format!("workspace.min_m[{i}]"), w.min_m[i], -10.0, 10.0)?;
            closed(&format!("workspace.max_m[{i}]"), w.max_m[i], -10.0, 10.0)?;
            check(
                &format!("workspace.max_m[{i}]"),
                w.max_m[i],
                w.max_m[i] > w.min_m[i],
                &format!("above workspace.min_m[{i}] = {}", w.min_m[i]),
            )?;
        }
        let p = &self.plan;
        let max_steps = comanip_protocol::msgs::MAX_PLAN_STEPS;
        if p.max_steps == 0 || p.max_steps > max_steps {
            return Err(ConfigError::Invalid {
                key: "plan.max_steps".into(),
                value: p.max_steps.to_string(),
                range: format!("in [1, {max_steps}]"),
            });
        }
        closed("plan.future_tolerance_s", p.future_tolerance_s, 0.0, 1.0)?;
        open_closed("plan.max_valid_for_s", p.max_valid_for_s, 60.0)?;
        let t = &self.timing;
        open_closed("timing.wrench_timeout_s", t.wrench_timeout_s, 1.0)?;
        open_closed("timing.state_timeout_s", t.state_timeout_s, 5.0)?;
        open_closed("timing.max_dt_s", t.max_dt_s, 0.1)?;
        open_closed("timing.status_rate_hz", t.status_rate_hz, 1000.0)?;
        open_closed("timing.compute_budget_us", t.compute_budget_us, 1e5)?;
        closed("timing.wrench_sync_s", t.wrench_sync_s, 0.0, 0.0009)?;
        open_closed("timing.max_clock_ahead_s", t.max_clock_ahead_s, 1.0)?;
        open_closed("timing.wrench_silent_s", t.wrench_silent_s, 5.0)?;
        open_closed("timing.plan_silent_s", t.plan_silent_s, 60.0)?;
        open_closed("timing.max_clock_jump_s", t.max_clock_jump_s, 60.0)?;
        if !(1..=1000).contains(&t.clock_confirm_ticks) {
            return Err(ConfigError::Invalid {
                key: "timing.clock_confirm_ticks".into(),
                value: t.clock_confirm_ticks.to_string(),
                range: "in [1, 1000]".into(),
            });
        }
        closed("timing.reset_window_s", t.reset_window_s, 0.0, 60.0)?;
        open_closed("timing.fault_stop_s", t.fault_stop_s, 60.0)?;
        open_closed("timing.stop_release_s", t.stop_release_s, 600.0)?;
        self.force_limits.validate(&self.bounds, &self.limits)?;
        Ok(())
    }

    /// The safe impedance per axis (mass, damping).
    pub(crate) fn safe_gains(&self) -> ([f64; 6], [f64; 6]) {
        let s = &self.safe;
        (
            [
                s.mass_kg,
                s.mass_kg,
                s.mass_kg,
                s.inertia_kg_m2,
                s.inertia_kg_m2,
                s.inertia_kg_m2,
            ],
            [
                s.damping_ns_per_m,
                s.damping_ns_per_m,
                s.damping_ns_per_m,
                s.rot_damping_nms_per_rad,
                s.rot_damping_nms_per_rad,
                s.rot_damping_nms_per_rad,
            ],
        )
    }
}
