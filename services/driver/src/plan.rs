//! Impedance plans as the driver holds them: a fixed-size buffer filled off the real-time thread, and why a plan
//! is refused.

use comanip_protocol::msgs::{ImpedancePlan, MAX_PLAN_STEPS};

use crate::config::Config;

/// One plan step in the driver's terms: force reference `f_r`, mass `M` and damping `D` per axis (eq. 4).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanStep {
    /// Force reference, N and N m, control frame.
    pub force_reference: [f64; 6],
    /// Mass per axis, kg and kg m^2.
    pub mass: [f64; 6],
    /// Damping per axis, N s/m and N m s/rad.
    pub damping: [f64; 6],
}

/// Why a plan was refused as a whole. The `as usize` index is the slot in [`RejectReason::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// The bus could not decode it or protocol validation failed (NaN, bad length): counted by the subscriber.
    Decode,
    /// A value is NaN or infinite.
    NonFinite,
    /// No steps.
    NoSteps,
    /// More steps than `plan.max_steps`.
    TooManySteps,
    /// `step_dt` is not positive.
    StepDt,
    /// `valid_for` is not positive or above `plan.max_valid_for_s`.
    ValidFor,
    /// A mass is outside the configured bounds.
    Mass,
    /// A damping is outside the configured bounds.
    Damping,
    /// The stamp lies ahead of the robot clock by more than `plan.future_tolerance_s`.
    Future,
    /// It had expired when it arrived.
    Expired,
    /// Its stamp is older than the active plan's.
    Older,
    /// Its stamp lies on the robot clock from before the last reset (`timing.reset_window_s`): made before the
    /// reset, late in transport.
    BeforeReset,
}

impl RejectReason {
    /// Every reason, in slot order.
    pub const ALL: [RejectReason; 12] = [
        Self::Decode,
        Self::NonFinite,
        Self::NoSteps,
        Self::TooManySteps,
        Self::StepDt,
        Self::ValidFor,
        Self::Mass,
        Self::Damping,
        Self::Future,
        Self::Expired,
        Self::Older,
        Self::BeforeReset,
    ];
    /// Number of reasons.
    pub const COUNT: usize = Self::ALL.len();

    /// Short name, as reported in `DriverStatus.reject_reasons`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Decode => "decode",
            Self::NonFinite => "non_finite",
            Self::NoSteps => "no_steps",
            Self::TooManySteps => "too_many_steps",
            Self::StepDt => "step_dt",
            Self::ValidFor => "valid_for",
            Self::Mass => "mass_out_of_bounds",
            Self::Damping => "damping_out_of_bounds",
            Self::Future => "stamp_in_future",
            Self::Expired => "expired",
            Self::Older => "older_than_active",
            Self::BeforeReset => "before_clock_reset",
        }
    }

    /// Slot of this reason in [`RejectReason::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// A plan in a preallocated buffer: step `k` applies from `t0 + k * step_dt` until `t0 + valid_for`.
#[derive(Debug, Clone)]
pub struct PlanBuffer {
    /// The planner's plan id.
    pub id: u64,
    /// Stamp of the plan (robot clock), ns.
    pub t0_ns: u64,
    /// Step duration, s.
    pub step_dt: f64,
    /// Validity from `t0`, s.
    pub valid_for: f64,
    /// `step_dt` in whole nanoseconds (rounded), so step boundaries are exact.
    pub step_ns: u64,
    /// `valid_for` in whole nanoseconds.
    pub valid_ns: u64,
    /// Steps in use.
    pub len: usize,
    /// Storage for up to `MAX_PLAN_STEPS` steps.
    pub steps: [PlanStep; MAX_PLAN_STEPS],
}

impl Default for PlanBuffer {
    fn default() -> Self {
        Self {
            id: 0,
            t0_ns: 0,
            step_dt: 0.0,
            valid_for: 0.0,
            step_ns: 1,
            valid_ns: 0,
            len: 0,
            steps: [PlanStep::default(); MAX_PLAN_STEPS],
        }
    }
}

impl PlanBuffer {
    /// A boxed empty buffer (the one allocation, made at start-up).
    pub fn boxed() -> Box<Self> {
        Box::default()
    }

    /// Fills the buffer from `plan`, checking everything that does not depend on the clock: finite values,
    /// step count, `step_dt`, `valid_for`, mass and damping within the configured bounds. On error the buffer's
    /// contents are unspecified. Allocates nothing.
    pub fn load(&mut self, plan: &ImpedancePlan, config: &Config) -> Result<(), RejectReason> {
        if !plan.step_dt.is_finite() || !plan.valid_for.is_finite() {
            return Err(RejectReason::NonFinite);
        }
        if plan.steps.is_empty() {
            return Err(RejectReason::NoSteps);
        }
        if plan.steps.len() > config.plan.max_steps.min(MAX_PLAN_STEPS) {
            return Err(RejectReason::TooManySteps);
        }
        if plan.step_dt <= 0.0 {
            return Err(RejectReason::StepDt);
        }
        if plan.valid_for <= 0.0 || plan.valid_for > config.plan.max_valid_for_s {
            return Err(RejectReason::ValidFor);
        }
        let b = &config.bounds;
        for (slot, step) in self.steps.iter_mut().zip(&plan.steps) {
            let f = step.force_reference.to_array();
            if f.iter()
                .chain(&step.mass)
                .chain(&step.damping)
                .any(|v| !v.is_finite())
            {
                return Err(RejectReason::NonFinite);
            }
            for axis in 0..6 {
                let (m, d) = if axis < 3 {
                    (b.mass_kg, b.damping_ns_per_m)
                } else {
                    (b.inertia_kg_m2, b.rot_damping_nms_per_rad)
                };
                if !(m[0]..=m[1]).contains(&step.mass[axis]) {
                    return Err(RejectReason::Mass);
                }
                if !(d[0]..=d[1]).contains(&step.damping[axis]) {
                    return Err(RejectReason::Damping);
                }
            }
            *slot = PlanStep {
                force_reference: f,
                mass: step.mass,
                damping: step.damping,
            };
        }
        self.id = plan.plan_id;
        self.t0_ns = plan.header.stamp.as_nanos();
        self.step_dt = plan.step_dt;
        self.valid_for = plan.valid_for;
        self.step_ns = ((plan.step_dt * 1e9).round() as u64).max(1);
        self.valid_ns = (plan.valid_for * 1e9).round() as u64;
        self.len = plan.steps.len();
        Ok(())
    }

    /// Whether the plan may still be applied at `now_ns` (`now <= t0 + valid_for`).
    pub fn valid_at(&self, now_ns: u64) -> bool {
        self.len > 0 && now_ns <= self.t0_ns.saturating_add(self.valid_ns)
    }

    /// The time the plan expires, ns.
    pub fn expiry_ns(&self) -> u64 {
        self.t0_ns.saturating_add(self.valid_ns)
    }

    /// The step applying at `now_ns`: `k = floor((now - t0) / step_dt)`, clamped to `[0, len - 1]`.
    pub fn step_at(&self, now_ns: u64) -> &PlanStep {
        let elapsed = now_ns.saturating_sub(self.t0_ns);
        let k = usize::try_from(elapsed / self.step_ns.max(1)).unwrap_or(usize::MAX);
        &self.steps[k.min(self.len.saturating_sub(1))]
    }
}
