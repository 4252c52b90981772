//! The [`ImpedancePlan`] message of a [`Plan`], built into reused storage.

use comanip_mpc::{Plan, SolveStatus};
use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep, PlannedTrajectory, SolverStatus};
use comanip_protocol::ros::{Header, Point, Time, Vector3, Wrench};

/// The protocol's status of a library status (the same four outcomes).
pub fn solver_status(status: SolveStatus) -> SolverStatus {
    match status {
        SolveStatus::Converged => SolverStatus::Converged,
        SolveStatus::IterationLimit => SolverStatus::IterationLimit,
        SolveStatus::Softened => SolverStatus::Softened,
        SolveStatus::Failed => SolverStatus::Failed,
    }
}

/// An [`ImpedancePlan`] kept between solves: after the first fill its vectors have their sizes and are only
/// overwritten.
#[derive(Debug, Clone)]
pub struct PlanMessage {
    msg: ImpedancePlan,
}

/// The values of a plan message that do not come from the [`Plan`] itself.
#[derive(Debug, Clone, Copy)]
pub struct PlanContext<'a> {
    /// The time step 0 applies (the predicted state's time).
    pub stamp: Time,
    /// Plan counter.
    pub plan_id: u64,
    /// MPC step, s.
    pub step_dt: f64,
    /// Validity after the stamp, s.
    pub valid_for: f64,
    /// The belief the plan was made with, per mode (sums to 1).
    pub belief: &'a [f64],
    /// Rotational mass per step, kg m^2.
    pub rotational_mass: [f64; 3],
    /// Rotational damping per step, N m s/rad.
    pub rotational_damping: [f64; 3],
}

impl PlanMessage {
    /// Storage for plans over `modes` (their names) in frame `frame_id`.
    pub fn new(modes: &[String], frame_id: &str) -> Self {
        Self {
            msg: ImpedancePlan {
                header: Header::new(Time::default(), frame_id),
                trajectories: modes
                    .iter()
                    .map(|m| PlannedTrajectory {
                        mode: m.clone(),
                        ..PlannedTrajectory::default()
                    })
                    .collect(),
                ..ImpedancePlan::default()
            },
        }
    }

    /// The message as last filled.
    pub fn message(&self) -> &ImpedancePlan {
        &self.msg
    }

    /// Writes `plan` (3 translational axes) and `ctx` into the message: force reference, mass and damping per
    /// step (rotations from `ctx`, zero rotational force reference) and every mode's predicted mean position and
    /// position variance over steps `0..=H`.
    pub fn fill(&mut self, plan: &Plan, ctx: &PlanContext) -> &ImpedancePlan {
        let m = &mut self.msg;
        m.header.stamp = ctx.stamp;
        m.plan_id = ctx.plan_id;
        m.step_dt = ctx.step_dt;
        m.valid_for = ctx.valid_for;
        m.solver_status = solver_status(plan.status);
        m.solve_time = plan.solve_time_s;
        m.sqp_iterations = plan.sqp_iterations.min(u32::MAX as usize) as u32;
        m.qp_iterations = plan.qp_iterations.min(u32::MAX as usize) as u32;
        m.objective = plan.objective;
        let h = plan.horizon;
        m.steps.resize(h, ImpedanceStep::default());
        let axes = plan.dim.min(3);
        for (k, step) in m.steps.iter_mut().enumerate() {
            let (fr, mass, damping) = (plan.force_reference_at(k), plan.mass_at(k), plan.damping_at(k));
            let mut w = [0.0; 6];
            w[..axes].copy_from_slice(&fr[..axes]);
            step.force_reference = Wrench::from_array(w);
            step.mass[..axes].copy_from_slice(&mass[..axes]);
            step.damping[..axes].copy_from_slice(&damping[..axes]);
            step.mass[3..].copy_from_slice(&ctx.rotational_mass);
            step.damping[3..].copy_from_slice(&ctx.rotational_damping);
        }
        for (n, t) in m.trajectories.iter_mut().enumerate().take(plan.modes) {
            t.belief = ctx.belief.get(n).copied().unwrap_or(0.0).clamp(0.0, 1.0);
            t.position.resize(h + 1, Point::default());
            t.position_variance.resize(h + 1, Vector3::default());
            for k in 0..=h {
                let s = plan.predicted_state(n, k);
                let p = |i: usize| if i < axes { s.pose[i] } else { 0.0 };
                let var = |i: usize| {
                    if i < axes {
                        s.covariance[i].pos.max(0.0)
                    } else {
                        0.0
                    }
                };
                t.position[k] = Point::new(p(0), p(1), p(2));
                t.position_variance[k] = Vector3::new(var(0), var(1), var(2));
            }
        }
        &self.msg
    }
}
