//! comanip's own messages, ROS 2 package `comanip_msgs` (the `.msg` files are in `protocol/msg/comanip_msgs`).

use serde::{Deserialize, Serialize};
use serde_repr::{Deserialize_repr, Serialize_repr};

use crate::ros::{Header, Point, Pose, Twist, Vector3, Wrench, def};
use crate::validate::{all_finite, finite, in_range, length, string};
use crate::{Message, MsgDef, Validate, ValidationError};

def!(
    ROBOT_STATE,
    "comanip_msgs/msg/RobotState",
    "comanip_msgs/RobotState.msg",
    [HEADER, POSE, TWIST]
);
def!(
    ROBOT_COMMAND,
    "comanip_msgs/msg/RobotCommand",
    "comanip_msgs/RobotCommand.msg",
    [HEADER, POSE, TWIST]
);
def!(
    IMPEDANCE_STEP,
    "comanip_msgs/msg/ImpedanceStep",
    "comanip_msgs/ImpedanceStep.msg",
    [WRENCH]
);
def!(
    PLANNED_TRAJECTORY,
    "comanip_msgs/msg/PlannedTrajectory",
    "comanip_msgs/PlannedTrajectory.msg",
    [POINT, VECTOR3]
);
def!(
    IMPEDANCE_PLAN,
    "comanip_msgs/msg/ImpedancePlan",
    "comanip_msgs/ImpedancePlan.msg",
    [HEADER, IMPEDANCE_STEP, PLANNED_TRAJECTORY]
);
def!(
    BELIEF,
    "comanip_msgs/msg/Belief",
    "comanip_msgs/Belief.msg",
    [HEADER]
);
def!(
    ERGONOMICS,
    "comanip_msgs/msg/Ergonomics",
    "comanip_msgs/Ergonomics.msg",
    [HEADER, POINT]
);
def!(
    LOOP_TIMING,
    "comanip_msgs/msg/LoopTiming",
    "comanip_msgs/LoopTiming.msg",
    []
);
def!(
    DRIVER_STATUS,
    "comanip_msgs/msg/DriverStatus",
    "comanip_msgs/DriverStatus.msg",
    [HEADER, WRENCH, LOOP_TIMING]
);
def!(
    SIM_TRUTH,
    "comanip_msgs/msg/SimTruth",
    "comanip_msgs/SimTruth.msg",
    [HEADER, WRENCH, POINT]
);
def!(
    SENSING_STATUS,
    "comanip_msgs/msg/SensingStatus",
    "comanip_msgs/SensingStatus.msg",
    [HEADER, WRENCH]
);
def!(
    TARE_REQUEST,
    "comanip_msgs/msg/TareRequest",
    "comanip_msgs/TareRequest.msg",
    [HEADER]
);
def!(
    RECORDER_STATUS,
    "comanip_msgs/msg/RecorderStatus",
    "comanip_msgs/RecorderStatus.msg",
    [HEADER]
);

use crate::ros::{HEADER, POINT, POSE, TWIST, VECTOR3, WRENCH};

/// Most modes (human goals) a belief or plan may carry.
pub const MAX_MODES: usize = 16;
/// Most steps an impedance plan may carry.
pub const MAX_PLAN_STEPS: usize = 200;

fn header(h: &Header) -> Result<(), ValidationError> {
    h.validate().map_err(|e| e.within("header"))
}

/// `comanip_msgs/msg/RobotState`: the measured tool pose and twist in the robot base frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Time of measurement, base frame.
    pub header: Header,
    /// Tool centre point pose, m.
    pub pose: Pose,
    /// Tool centre point twist, m/s and rad/s.
    pub twist: Twist,
    /// Counts up by one per sample.
    pub sequence: u64,
}

impl Validate for RobotState {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        self.pose.validate().map_err(|e| e.within("pose"))?;
        self.twist.validate().map_err(|e| e.within("twist"))
    }
}

impl Message for RobotState {
    const DEF: &'static MsgDef = &ROBOT_STATE;
}

/// What a [`RobotCommand`] asks of the robot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum CommandMode {
    /// Track the commanded pose and twist.
    #[default]
    Follow = 0,
    /// Stay where the robot is.
    Hold = 1,
}

/// `comanip_msgs/msg/RobotCommand`: the pose and twist a position-controlled robot follows.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotCommand {
    /// Time the command is for, base frame.
    pub header: Header,
    /// Commanded tool pose.
    pub pose: Pose,
    /// Commanded tool twist (feed-forward).
    pub twist: Twist,
    /// Follow or hold.
    pub mode: CommandMode,
    /// Counts up by one per command.
    pub sequence: u64,
}

impl Validate for RobotCommand {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        self.pose.validate().map_err(|e| e.within("pose"))?;
        self.twist.validate().map_err(|e| e.within("twist"))
    }
}

impl Message for RobotCommand {
    const DEF: &'static MsgDef = &ROBOT_COMMAND;
}

/// `comanip_msgs/msg/ImpedanceStep`: the admittance rendered during one plan step (eq. 4).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ImpedanceStep {
    /// Force reference `f_r`, N and N m, control frame.
    pub force_reference: Wrench,
    /// Virtual mass per axis (x, y, z, rx, ry, rz), kg and kg m^2.
    pub mass: [f64; 6],
    /// Virtual damping per axis, N s/m and N m s/rad.
    pub damping: [f64; 6],
}

impl Validate for ImpedanceStep {
    fn validate(&self) -> Result<(), ValidationError> {
        self.force_reference
            .validate()
            .map_err(|e| e.within("force_reference"))?;
        for (i, &m) in self.mass.iter().enumerate() {
            finite(&format!("mass[{i}]"), m)?;
            if m <= 0.0 {
                return Err(ValidationError::new(
                    format!("mass[{i}]"),
                    format!("{m} is not positive"),
                ));
            }
        }
        for (i, &d) in self.damping.iter().enumerate() {
            finite(&format!("damping[{i}]"), d)?;
            if d < 0.0 {
                return Err(ValidationError::new(
                    format!("damping[{i}]"),
                    format!("{d} is negative"),
                ));
            }
        }
        Ok(())
    }
}

/// `comanip_msgs/msg/PlannedTrajectory`: the planner's mean trajectory for one mode, with its variance.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlannedTrajectory {
    /// Name of the mode (human goal).
    pub mode: String,
    /// Belief in this mode when the plan was made.
    pub belief: f64,
    /// Mean position per step, m.
    pub position: Vec<Point>,
    /// Variance of x, y, z per step, m^2.
    pub position_variance: Vec<Vector3>,
}

impl Validate for PlannedTrajectory {
    fn validate(&self) -> Result<(), ValidationError> {
        string("mode", &self.mode)?;
        in_range("belief", self.belief, 0.0, 1.0)?;
        length("position", self.position.len(), MAX_PLAN_STEPS + 1)?;
        if self.position_variance.len() != self.position.len() {
            return Err(ValidationError::new(
                "position_variance",
                format!(
                    "{} entries for {} positions",
                    self.position_variance.len(),
                    self.position.len()
                ),
            ));
        }
        for (i, p) in self.position.iter().enumerate() {
            p.validate().map_err(|e| e.within(&format!("position[{i}]")))?;
        }
        for (i, v) in self.position_variance.iter().enumerate() {
            v.validate()
                .map_err(|e| e.within(&format!("position_variance[{i}]")))?;
            if v.x < 0.0 || v.y < 0.0 || v.z < 0.0 {
                return Err(ValidationError::new(
                    format!("position_variance[{i}]"),
                    "negative variance",
                ));
            }
        }
        Ok(())
    }
}

/// Outcome of a planner solve, as in clarabel: a status, not an error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum SolverStatus {
    /// Converged to the tolerance.
    #[default]
    Converged = 0,
    /// Stopped at the iteration limit (real-time iteration always ends here or converged).
    IterationLimit = 1,
    /// A constraint could not be met and was softened (its slack is non-zero).
    Softened = 2,
    /// The solve failed; the plan is the previous one shifted and clamped into the bounds.
    Failed = 3,
}

/// `comanip_msgs/msg/ImpedancePlan`: force reference and admittance over the horizon (eqs. 13-20).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImpedancePlan {
    /// Stamp: the time of the state the plan was computed for; step k applies from stamp + k * step_dt.
    pub header: Header,
    /// Increases by one per plan from one planner.
    pub plan_id: u64,
    /// Duration of each step, s.
    pub step_dt: f64,
    /// The plan may be applied until stamp + valid_for, s.
    pub valid_for: f64,
    /// Outcome of the solve.
    pub solver_status: SolverStatus,
    /// Wall time of the solve, s.
    pub solve_time: f64,
    /// SQP iterations of the solve.
    pub sqp_iterations: u32,
    /// QP iterations summed over the SQP iterations.
    pub qp_iterations: u32,
    /// Final objective value.
    pub objective: f64,
    /// The steps, at least one.
    pub steps: Vec<ImpedanceStep>,
    /// The predicted mean trajectory per mode (may be empty).
    pub trajectories: Vec<PlannedTrajectory>,
}

impl Validate for ImpedancePlan {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        in_range("step_dt", self.step_dt, 1e-4, 10.0)?;
        in_range("valid_for", self.valid_for, 0.0, 60.0)?;
        in_range("solve_time", self.solve_time, 0.0, 3600.0)?;
        finite("objective", self.objective)?;
        if self.steps.is_empty() {
            return Err(ValidationError::new("steps", "a plan needs at least one step"));
        }
        length("steps", self.steps.len(), MAX_PLAN_STEPS)?;
        for (i, s) in self.steps.iter().enumerate() {
            s.validate().map_err(|e| e.within(&format!("steps[{i}]")))?;
        }
        length("trajectories", self.trajectories.len(), MAX_MODES)?;
        for (i, t) in self.trajectories.iter().enumerate() {
            t.validate()
                .map_err(|e| e.within(&format!("trajectories[{i}]")))?;
        }
        Ok(())
    }
}

impl Message for ImpedancePlan {
    const DEF: &'static MsgDef = &IMPEDANCE_PLAN;
}

/// `comanip_msgs/msg/Belief`: the belief over the human's goals (eq. 12, corrected).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Belief {
    /// Time of the force sample the belief includes.
    pub header: Header,
    /// Mode (goal) names.
    pub modes: Vec<String>,
    /// Posterior probability per mode, summing to 1.
    pub probabilities: Vec<f64>,
    /// Log-likelihood of the latest force sample per mode.
    pub log_likelihoods: Vec<f64>,
    /// False when the force was below the gate and the belief was carried over.
    pub updated: bool,
}

impl Validate for Belief {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        length("modes", self.modes.len(), MAX_MODES)?;
        for (i, m) in self.modes.iter().enumerate() {
            string(&format!("modes[{i}]"), m)?;
        }
        let n = self.modes.len();
        for (field, len) in [
            ("probabilities", self.probabilities.len()),
            ("log_likelihoods", self.log_likelihoods.len()),
        ] {
            if len != n {
                return Err(ValidationError::new(
                    field,
                    format!("{len} entries for {n} modes"),
                ));
            }
        }
        for (i, &p) in self.probabilities.iter().enumerate() {
            in_range(&format!("probabilities[{i}]"), p, 0.0, 1.0)?;
        }
        if n > 0 {
            let sum: f64 = self.probabilities.iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(ValidationError::new(
                    "probabilities",
                    format!("sum {sum} is not 1"),
                ));
            }
        }
        // Log-likelihoods may be -inf for an impossible sample, never NaN or +inf.
        for (i, &l) in self.log_likelihoods.iter().enumerate() {
            if l.is_nan() || l == f64::INFINITY {
                return Err(ValidationError::new(
                    format!("log_likelihoods[{i}]"),
                    format!("{l} is not allowed"),
                ));
            }
        }
        Ok(())
    }
}

impl Message for Belief {
    const DEF: &'static MsgDef = &BELIEF;
}

/// `comanip_msgs/msg/Ergonomics`: the human arm model at the tool (eqs. 10-11, 15).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Ergonomics {
    /// Time of the robot state it was computed from.
    pub header: Header,
    /// Shoulder rotations q1..q3 and elbow q4, rad.
    pub joint_angles: [f64; 4],
    /// Joint torques, N m.
    pub joint_torques: [f64; 4],
    /// sqrt(det(J J^T)), m^3.
    pub manipulability: f64,
    /// Ergonomic cost tau^T Q tau.
    pub cost: f64,
    /// Shoulder position, m.
    pub shoulder: Point,
    /// Elbow position, m.
    pub elbow: Point,
    /// Hand position, m.
    pub hand: Point,
    /// False when the tool is out of reach.
    pub reachable: bool,
}

impl Validate for Ergonomics {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        all_finite("joint_angles", &self.joint_angles)?;
        all_finite("joint_torques", &self.joint_torques)?;
        finite("manipulability", self.manipulability)?;
        finite("cost", self.cost)?;
        self.shoulder.validate().map_err(|e| e.within("shoulder"))?;
        self.elbow.validate().map_err(|e| e.within("elbow"))?;
        self.hand.validate().map_err(|e| e.within("hand"))
    }
}

impl Message for Ergonomics {
    const DEF: &'static MsgDef = &ERGONOMICS;
}

/// `comanip_msgs/msg/LoopTiming`: statistics of a periodic loop over the last reporting window.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    /// Median period, us.
    pub period_p50_us: f64,
    /// 99th percentile of the period, us.
    pub period_p99_us: f64,
    /// Longest period, us.
    pub period_max_us: f64,
    /// Ticks that started later than the tolerance allows.
    pub overruns: u64,
    /// Median compute time per tick, us.
    pub compute_p50_us: f64,
    /// 99th percentile of the compute time, us.
    pub compute_p99_us: f64,
}

impl Validate for LoopTiming {
    fn validate(&self) -> Result<(), ValidationError> {
        all_finite(
            "",
            &[
                self.period_p50_us,
                self.period_p99_us,
                self.period_max_us,
                self.compute_p50_us,
                self.compute_p99_us,
            ],
        )
    }
}

/// The driver's operating mode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum DriverMode {
    /// Not commanding yet (waiting for robot state and wrench).
    #[default]
    Idle = 0,
    /// Rendering the planner's impedance plan.
    Mpc = 1,
    /// No valid plan: ramping to the safe impedance and zero force reference.
    Fallback = 2,
    /// The wrench is stale or invalid: holding position.
    Hold = 3,
    /// The robot state is stale (not commanding), or a protective stop: braked to rest and holding, latched until
    /// the inputs are healthy again for `timing.stop_release_s`.
    Stopped = 4,
    /// A measured force above the quasi-static limit: zero force reference and the lowest safe impedance, so the
    /// robot yields to the force and backs off rather than holding a clamp.
    Compliant = 5,
}

/// A fault the driver reports in `DriverStatus.faults` (by [`DriverFault::name`]) and `DriverStatus.fault_flags`
/// (bit [`DriverFault::bit`]). Match on this enum, never on the strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum DriverFault {
    /// No plan has been received (fallback).
    NoPlan = 0,
    /// The last plan expired (fallback).
    PlanExpired = 1,
    /// The wrench is missing or older than `timing.wrench_timeout_s` on the robot clock (hold).
    WrenchStale = 2,
    /// The wrench is non-finite or beyond the plausible range (hold).
    WrenchInvalid = 3,
    /// No robot state for `timing.state_timeout_s` of wall time (stopped, not commanding).
    StateStale = 4,
    /// The robot state was invalid (hold).
    StateInvalid = 5,
    /// A limit clipped a command.
    Limit = 6,
    /// The final check refused the computed command (hold).
    InvalidCommand = 7,
    /// The robot started outside the workspace box: only motion towards it is allowed.
    OutsideWorkspace = 8,
    /// The bus refused wrench payloads it could not decode or validate.
    WrenchDecodeRejected = 9,
    /// A tick's bounded wait for the wrench of its state's instant ran out.
    WrenchLate = 10,
    /// The wrench is stamped ahead of the robot clock by more than `timing.max_clock_ahead_s` (hold).
    WrenchStampAhead = 11,
    /// No new wrench arrived for `timing.wrench_silent_s` of wall time while robot states kept coming: the
    /// wall-clock watchdog, which holds whatever the stamps say (hold).
    WrenchSilent = 12,
    /// A robot state stamped further ahead of the robot clock than `timing.max_clock_jump_s` (plus the wall
    /// time since the previous state): not used to advance the clock (hold) until the following states confirm
    /// the new clock.
    StateStampFuture = 13,
    /// The robot clock jumped back (or a forward jump was confirmed): every plan was dropped, the admittance
    /// restarted on the new clock.
    ClockReset = 14,
    /// No plan arrived for `timing.plan_silent_s` of wall time while one was being rendered: the plan is
    /// dropped whatever its validity on the robot clock says (fallback).
    PlanSilent = 15,
    /// The measured force exceeded the quasi-static limit of the cell's body regions (compliant).
    ForceQuasiStatic = 16,
    /// The measured force exceeded the transient limit (protective stop).
    ForceTransient = 17,
    /// A protective stop is latched (a transient force, or a hold that lasted `timing.fault_stop_s`).
    ProtectiveStop = 18,
    /// A plan was refused (outside the envelope, expired, ...; counted per reason in `reject_counts`).
    PlanRejected = 19,
}

impl DriverFault {
    /// Every fault, bit `i` at index `i`.
    pub const ALL: [DriverFault; 20] = [
        Self::NoPlan,
        Self::PlanExpired,
        Self::WrenchStale,
        Self::WrenchInvalid,
        Self::StateStale,
        Self::StateInvalid,
        Self::Limit,
        Self::InvalidCommand,
        Self::OutsideWorkspace,
        Self::WrenchDecodeRejected,
        Self::WrenchLate,
        Self::WrenchStampAhead,
        Self::WrenchSilent,
        Self::StateStampFuture,
        Self::ClockReset,
        Self::PlanSilent,
        Self::ForceQuasiStatic,
        Self::ForceTransient,
        Self::ProtectiveStop,
        Self::PlanRejected,
    ];

    /// The bit of this fault in `DriverStatus.fault_flags`.
    pub const fn bit(self) -> u64 {
        1 << self as u8
    }

    /// The name reported in `DriverStatus.faults`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::NoPlan => "no_plan",
            Self::PlanExpired => "plan_expired",
            Self::WrenchStale => "wrench_stale",
            Self::WrenchInvalid => "wrench_invalid",
            Self::StateStale => "state_stale",
            Self::StateInvalid => "state_invalid",
            Self::Limit => "limit",
            Self::InvalidCommand => "invalid_command",
            Self::OutsideWorkspace => "outside_workspace",
            Self::WrenchDecodeRejected => "wrench_decode_rejected",
            Self::WrenchLate => "wrench_late",
            Self::WrenchStampAhead => "wrench_stamp_ahead",
            Self::WrenchSilent => "wrench_silent",
            Self::StateStampFuture => "state_stamp_future",
            Self::ClockReset => "clock_reset",
            Self::PlanSilent => "plan_silent",
            Self::ForceQuasiStatic => "force_quasi_static",
            Self::ForceTransient => "force_transient",
            Self::ProtectiveStop => "protective_stop",
            Self::PlanRejected => "plan_rejected",
        }
    }

    /// The fault named `name`, if there is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|f| f.name() == name)
    }

    /// The faults whose bits are set in `flags`, in bit order.
    pub fn in_flags(flags: u64) -> impl Iterator<Item = DriverFault> {
        Self::ALL.into_iter().filter(move |f| flags & f.bit() != 0)
    }
}

/// `comanip_msgs/msg/DriverStatus`: what the 1 kHz admittance driver is doing and why.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DriverStatus {
    /// Time of the report.
    pub header: Header,
    /// Operating mode.
    pub mode: DriverMode,
    /// Plan being rendered (0 when none).
    pub active_plan_id: u64,
    /// Mass rendered now per axis.
    pub mass: [f64; 6],
    /// Damping rendered now per axis.
    pub damping: [f64; 6],
    /// Force reference rendered now.
    pub force_reference: Wrench,
    /// Faults active now.
    pub faults: Vec<String>,
    /// Loop ticks since start.
    pub ticks: u64,
    /// Plans accepted.
    pub plans_accepted: u64,
    /// Plans rejected.
    pub plans_rejected: u64,
    /// Why plans were rejected.
    pub reject_reasons: Vec<String>,
    /// How often, per reason.
    pub reject_counts: Vec<u64>,
    /// Ticks with a stale wrench.
    pub wrench_stale: u64,
    /// Ticks with a stale robot state.
    pub state_stale: u64,
    /// Ticks on which a limit (force, velocity, workspace, rate) clipped the command.
    pub limit_hits: u64,
    /// Ticks whose bounded wait for the wrench of their state's instant (`timing.wrench_sync_s`) ran out, so
    /// they used an older wrench (or none yet); the fault `wrench_late` says it happened in the last status
    /// period.
    pub wrench_late: u64,
    /// Loop period statistics.
    pub timing: LoopTiming,
    /// The faults of `faults` as bits: bit `i` is [`DriverFault`] `i` ([`DriverStatus::has_fault`]).
    pub fault_flags: u64,
    /// Largest measured force (norm) in the report's window, N.
    pub peak_force_n: f64,
    /// The quasi-static force limit in force (the lowest of the cell's body regions), N.
    pub quasi_static_limit_n: f64,
    /// The transient force limit in force, N.
    pub transient_limit_n: f64,
    /// Times the measured force crossed a limit (compliant or stop) since start.
    pub force_limit_events: u64,
    /// Ticks with a clock fault (a stamp ahead of the robot clock, a jump, a reset) since start.
    pub clock_faults: u64,
    /// Robot clock resets since start (each dropped every plan).
    pub clock_resets: u64,
    /// Protective stops since start.
    pub stops: u64,
}

impl DriverStatus {
    /// Whether `fault` is among this report's faults.
    pub fn has_fault(&self, fault: DriverFault) -> bool {
        self.fault_flags & fault.bit() != 0
    }
}

impl Validate for DriverStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        all_finite("mass", &self.mass)?;
        all_finite("damping", &self.damping)?;
        self.force_reference
            .validate()
            .map_err(|e| e.within("force_reference"))?;
        length("faults", self.faults.len(), 64)?;
        for (i, f) in self.faults.iter().enumerate() {
            string(&format!("faults[{i}]"), f)?;
        }
        length("reject_reasons", self.reject_reasons.len(), 64)?;
        if self.reject_counts.len() != self.reject_reasons.len() {
            return Err(ValidationError::new(
                "reject_counts",
                "length differs from reject_reasons",
            ));
        }
        for (i, r) in self.reject_reasons.iter().enumerate() {
            string(&format!("reject_reasons[{i}]"), r)?;
        }
        finite("peak_force_n", self.peak_force_n)?;
        finite("quasi_static_limit_n", self.quasi_static_limit_n)?;
        finite("transient_limit_n", self.transient_limit_n)?;
        self.timing.validate().map_err(|e| e.within("timing"))
    }
}

impl Message for DriverStatus {
    const DEF: &'static MsgDef = &DRIVER_STATUS;
}

/// `comanip_msgs/msg/SimTruth`: what the simulator knows and a real cell would not.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SimTruth {
    /// Simulated time.
    pub header: Header,
    /// Force the person applies on the tool.
    pub human_force: Wrench,
    /// Force the environment applies on the tool.
    pub contact_force: Wrench,
    /// Disturbance (for example polishing vibration) on the tool.
    pub disturbance_force: Wrench,
    /// Name of the person's current goal.
    pub goal: String,
    /// Index of the person's current goal.
    pub goal_index: u32,
    /// Whether the tool touches the environment.
    pub in_contact: bool,
    /// Penetration depth, m.
    pub penetration: f64,
    /// The person's shoulder position, m.
    pub shoulder: Point,
}

impl Validate for SimTruth {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        self.human_force.validate().map_err(|e| e.within("human_force"))?;
        self.contact_force
            .validate()
            .map_err(|e| e.within("contact_force"))?;
        self.disturbance_force
            .validate()
            .map_err(|e| e.within("disturbance_force"))?;
        string("goal", &self.goal)?;
        finite("penetration", self.penetration)?;
        self.shoulder.validate().map_err(|e| e.within("shoulder"))
    }
}

impl Message for SimTruth {
    const DEF: &'static MsgDef = &SIM_TRUTH;
}

/// `comanip_msgs/msg/SensingStatus`: health of the F/T sensing chain.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SensingStatus {
    /// Time of the report.
    pub header: Header,
    /// Bias removed by the last tare, sensor frame.
    pub bias: Wrench,
    /// Samples processed.
    pub samples: u64,
    /// Samples rejected.
    pub rejected: u64,
    /// Faults active now.
    pub faults: Vec<String>,
    /// The faults of `faults` as bits: bit `i` is [`SensingFault`] `i` ([`SensingStatus::has_fault`]).
    pub fault_flags: u64,
    /// The bias before the last tare, sensor frame (with `bias`, the old and the new bias).
    pub previous_bias: Wrench,
    /// Tares completed since start (the start-up tare included).
    pub tares: u64,
    /// Tares refused since start (force above `tare_max_force_n`, or the tool moving).
    pub tares_refused: u64,
}

impl SensingStatus {
    /// Whether `fault` is among this report's faults.
    pub fn has_fault(&self, fault: SensingFault) -> bool {
        self.fault_flags & fault.bit() != 0
    }
}

/// A fault sensing reports in `SensingStatus.faults` (by [`SensingFault::name`]) and `fault_flags`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum SensingFault {
    /// No raw sample within the stale timeout (wall clock).
    Stale = 0,
    /// The start-up tare has not completed.
    NotTared = 1,
    /// No robot state seen (no orientation for gravity compensation).
    NoRobotState = 2,
    /// A non-finite sample was seen in the window.
    ImplausibleNonFinite = 3,
    /// An out-of-range sample was seen in the window.
    ImplausibleOutOfRange = 4,
    /// A saturated sample was seen in the window.
    ImplausibleSaturated = 5,
    /// A jump was seen in the window.
    ImplausibleJump = 6,
    /// The bus rejected samples it could not decode or validate in the window.
    DecodeRejected = 7,
    /// A tare was refused in the window: the force was above `tare_max_force_n`.
    TareRefusedForce = 8,
    /// A tare was refused in the window: the tool moved faster than `tare_max_speed_m_s`.
    TareRefusedMotion = 9,
}

impl SensingFault {
    /// Every fault, bit `i` at index `i`.
    pub const ALL: [SensingFault; 10] = [
        Self::Stale,
        Self::NotTared,
        Self::NoRobotState,
        Self::ImplausibleNonFinite,
        Self::ImplausibleOutOfRange,
        Self::ImplausibleSaturated,
        Self::ImplausibleJump,
        Self::DecodeRejected,
        Self::TareRefusedForce,
        Self::TareRefusedMotion,
    ];

    /// The bit of this fault in `SensingStatus.fault_flags`.
    pub const fn bit(self) -> u64 {
        1 << self as u8
    }

    /// The name reported in `SensingStatus.faults`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Stale => "stale",
            Self::NotTared => "not_tared",
            Self::NoRobotState => "no_robot_state",
            Self::ImplausibleNonFinite => "implausible_non_finite",
            Self::ImplausibleOutOfRange => "implausible_out_of_range",
            Self::ImplausibleSaturated => "implausible_saturated",
            Self::ImplausibleJump => "implausible_jump",
            Self::DecodeRejected => "decode_rejected",
            Self::TareRefusedForce => "tare_refused_force",
            Self::TareRefusedMotion => "tare_refused_motion",
        }
    }

    /// The fault named `name`, if there is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|f| f.name() == name)
    }

    /// The faults whose bits are set in `flags`, in bit order.
    pub fn in_flags(flags: u64) -> impl Iterator<Item = SensingFault> {
        Self::ALL.into_iter().filter(move |f| flags & f.bit() != 0)
    }
}

impl Validate for SensingStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        self.bias.validate().map_err(|e| e.within("bias"))?;
        self.previous_bias
            .validate()
            .map_err(|e| e.within("previous_bias"))?;
        length("faults", self.faults.len(), 64)?;
        for (i, f) in self.faults.iter().enumerate() {
            string(&format!("faults[{i}]"), f)?;
        }
        Ok(())
    }
}

impl Message for SensingStatus {
    const DEF: &'static MsgDef = &SENSING_STATUS;
}

/// `comanip_msgs/msg/TareRequest`: asks sensing to take the next samples' mean as the new bias.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TareRequest {
    /// Time of the request.
    pub header: Header,
    /// Number of samples to average (1..=10000).
    pub samples: u32,
}

impl Validate for TareRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        if !(1..=10_000).contains(&self.samples) {
            return Err(ValidationError::new(
                "samples",
                format!("{} is outside [1, 10000]", self.samples),
            ));
        }
        Ok(())
    }
}

impl Message for TareRequest {
    const DEF: &'static MsgDef = &TARE_REQUEST;
}

/// The recorder's state (`RecorderStatus.state`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum RecorderState {
    /// Writing.
    #[default]
    Recording = 0,
    /// A write failed: nothing more is written, the recorder is unhealthy and exits non-zero when stopped.
    Error = 1,
}

/// `comanip_msgs/msg/RecorderStatus`: the recorder's health, 1 Hz and at once on a write error.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecorderStatus {
    /// Wall-clock time of the report.
    pub header: Header,
    /// Recording, or stopped by a write error.
    pub state: RecorderState,
    /// The file being written (the last one, after an error).
    pub file: String,
    /// Files written so far (more than one when splitting).
    pub files: u32,
    /// Samples that arrived.
    pub received: u64,
    /// Messages written.
    pub written: u64,
    /// Samples dropped: the writer's queue was full, or a write had failed.
    pub dropped: u64,
    /// Messages lost before they arrived: gaps in each publisher's sequence number.
    pub lost: u64,
    /// Bytes in the current file.
    pub file_bytes: u64,
    /// The write error, empty while recording.
    pub error: String,
}

impl Validate for RecorderStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        header(&self.header)?;
        string("file", &self.file)?;
        string("error", &self.error)
    }
}

impl Message for RecorderStatus {
    const DEF: &'static MsgDef = &RECORDER_STATUS;
}
