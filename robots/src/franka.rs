//! The Franka backend: a Franka FR3 (FCI v10) or Panda (FCI v5) through franka-rs, serving the robot contract.
//!
//! One thread (the caller's; with `realtime = "enforce"` franka-rs raises it to `SCHED_FIFO`) runs franka-rs's
//! Cartesian pose motion generator with the arm's internal Cartesian impedance controller. Per 1 ms robot state
//! it publishes `ft/raw` (Franka's external wrench estimate, when that is the wrench source) and `robot/state`,
//! waits at most `command_wait_us` for the driver's `robot/command` stamped with that state's instant (the driver
//! runs in the same process: `comanip run robot sensing driver`), smooths it ([`Smoother`]) and answers the
//! cycle. A cycle whose command is late is answered with the last motion braked and counted.
//!
//! A reflex or a communication-constraints violation ends the motion (franka-rs returns the control exception):
//! the error is logged with Franka's names for it, `robot/state` pauses, so the driver goes to its stopped mode
//! within its `timing.state_timeout_s`, and nothing moves until an operator asks for recovery
//! ([`Operator::request_recovery`]; `comanip run robot` reads `recover` on its standard input). Recovery runs
//! franka-rs's `automatic_error_recovery`, is logged, and starts a new motion from where the arm stands.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown};
use comanip_protocol::msgs::RobotState;
use comanip_protocol::ros::{Header, Point, Pose, Quaternion, Time, Twist, Vector3, Wrench, WrenchStamped};
use comanip_protocol::streams;
use franka::{CartesianPose, ControllerMode, FciVersion, Frame, FrankaError, Model, RealtimeConfig, Robot};
use serde::Serialize;
use thiserror::Error;

use crate::config::{FrankaConfig, Realtime, WrenchSource};
use crate::convert::{
    joint_gains, largest_joint_rate, matrix_from_pose, pose_from_matrix, pseudo_inverse, twist, wrench_in_ee,
};
use crate::smoother::Smoother;
use crate::stats::Histogram;
use crate::trace::{Trace, TraceRow};

/// Cycles the flight recorder keeps (`franka.trace_path`): 60 s at 1 kHz.
pub const TRACE_CYCLES: usize = 60_000;

/// A driver whose newest command is this much older than the robot state is not answering (killed, not started,
/// stopped on a fault): the cycle stops waiting `command_wait_us` for it and brakes at once. The driver's own
/// `timing.state_timeout_s` default.
pub const DRIVER_SILENT_NS: u64 = 20_000_000;

/// Frame of `robot/state` and `robot/command` (Franka's base frame O).
pub const BASE_FRAME: &str = "base";
/// Frame of the `ft/raw` this backend publishes: Franka's end-effector frame EE.
pub const EE_FRAME: &str = "franka_ee";

/// Why the Franka backend stopped.
#[derive(Debug, Error)]
pub enum FrankaBackendError {
    /// The settings are invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The control box could not be reached, refused the connection or the realtime requirements are not met.
    #[error("cannot connect to the Franka at {host}: {reason}")]
    Connect {
        /// The address.
        host: String,
        /// franka-rs's error.
        reason: String,
    },
    /// A command to the control box (settings, recovery) failed, or the connection was lost.
    #[error("Franka: {0}")]
    Franka(String),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// Operator requests to the running backend, from any thread.
#[derive(Debug, Default)]
pub struct Operator {
    recover: AtomicBool,
}

impl Operator {
    /// No request yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks for `automatic_error_recovery` once the arm is stopped by an error (ignored while it moves).
    pub fn request_recovery(&self) {
        self.recover.store(true, Ordering::SeqCst);
    }

    fn take_recovery(&self) -> bool {
        self.recover.swap(false, Ordering::SeqCst)
    }
}

/// What a run of the Franka backend did (printed by `comanip run robot` at the end).
#[derive(Debug, Clone, Serialize)]
pub struct FrankaReport {
    /// The control box's FCI version.
    pub server_version: u16,
    /// Robot states answered.
    pub cycles: u64,
    /// Motions started (one, plus one per recovery).
    pub motions: u64,
    /// Cycles whose driver command did not come within `command_wait_us` (answered by braking).
    pub late_commands: u64,
    /// Robot states this client never saw (gaps in the robot clock beyond one cycle).
    pub missed_cycles: u64,
    /// Command cycles the robot reported lost (from its `control_command_success_rate`, over the last 100).
    pub lost_cycles: u64,
    /// Lowest `control_command_success_rate` the robot reported during a motion (1 when it lost none).
    pub min_success_rate: f64,
    /// Cycles on which the smoothing changed the driver's command.
    pub smoothed_cycles: u64,
    /// Answers the robot reported dropped (late for their cycle), after which the smoother went back and
    /// coasted that cycle as the robot extrapolated it.
    pub reanchored_cycles: u64,
    /// Motions ended by the robot (reflexes, communication constraints), with Franka's error names.
    pub errors: Vec<String>,
    /// Recoveries run on operator request.
    pub recoveries: u64,
    /// State-to-command time (robot state in, command out of the callback), median, us.
    pub latency_p50_us: f64,
    /// 99th percentile, us.
    pub latency_p99_us: f64,
    /// Longest, us.
    pub latency_max_us: f64,
    /// Wall time between consecutive robot states, median, us: 1000 when the robot keeps its 1 kHz cycle (a
    /// simulator that cannot keep up stretches it; its own clock then runs slower than the wall).
    pub state_gap_p50_us: f64,
    /// 99th percentile, us.
    pub state_gap_p99_us: f64,
    /// Longest, us.
    pub state_gap_max_us: f64,
    /// Robot states per second of wall time during the motions, Hz.
    pub state_rate_hz: f64,
    /// Peak commanded translational speed, m/s.
    pub peak_velocity_m_s: f64,
    /// Peak commanded translational acceleration, m/s^2.
    pub peak_acceleration_m_s2: f64,
    /// Peak commanded translational jerk, m/s^3.
    pub peak_jerk_m_s3: f64,
    /// The smoothing kept the implied joint acceleration and jerk within the joint limits (the kinematic model
    /// was loaded); false: Cartesian limits only.
    pub joint_aware: bool,
    /// Peak joint acceleration the commands implied (`|J^+ a|` at the measured configuration), rad/s^2 (0
    /// without the model).
    pub peak_joint_acceleration_rad_s2: f64,
    /// Peak joint jerk the commands implied (`|J^+ j|`), rad/s^3 (0 without the model).
    pub peak_joint_jerk_rad_s3: f64,
    /// The arm was at rest when the last motion finished.
    pub finished_at_rest: bool,
}

#[derive(Clone, Copy)]
struct PoseCommand {
    stamp_ns: u64,
    pose: [f64; 16],
    twist: [f64; 6],
}

/// The driver's newest command, handed from zenoh's thread to the FCI thread (each side holds the lock only to
/// copy 184 bytes).
struct CommandSlot {
    slot: Mutex<Option<PoseCommand>>,
    ready: Condvar,
}

impl CommandSlot {
    fn post(&self, c: PoseCommand) {
        *self.slot.lock().unwrap_or_else(PoisonError::into_inner) = Some(c);
        self.ready.notify_one();
    }

    /// The command answering `stamp_ns`, waiting at most `timeout`, and only while a driver is answering: when
    /// the newest command is older than `silent_ns` before this state (or none came yet) there is nothing to
    /// wait for, and the cycle is answered at once.
    fn wait_for(&self, stamp_ns: u64, timeout: Duration, silent_ns: u64) -> Option<PoseCommand> {
        let guard = self.slot.lock().unwrap_or_else(PoisonError::into_inner);
        let answering = guard.is_some_and(|c| c.stamp_ns.saturating_add(silent_ns) >= stamp_ns);
        let timeout = if answering { timeout } else { Duration::ZERO };
        let (guard, _) = self
            .ready
            .wait_timeout_while(guard, timeout, |c| !c.is_some_and(|c| c.stamp_ns >= stamp_ns))
            .unwrap_or_else(PoisonError::into_inner);
        guard.filter(|c| c.stamp_ns >= stamp_ns)
    }
}

fn franka_error(e: FrankaError) -> FrankaBackendError {
    FrankaBackendError::Franka(e.to_string())
}

/// Everything one motion's callback needs, reused across motions.
struct Cycle<'a> {
    config: &'a FrankaConfig,
    version: FciVersion,
    model: Option<&'a Model>,
    shutdown: &'a Shutdown,
    commands: &'a CommandSlot,
    state_pub: comanip_bus::Publisher<RobotState>,
    ft_pub: Option<comanip_bus::Publisher<WrenchStamped>>,
    state_msg: RobotState,
    ft_msg: WrenchStamped,
    smoother: Smoother,
    /// The smoother before this cycle's answer, for a cycle the robot reports it dropped.
    previous: Smoother,
    latency: Box<Histogram<2000>>,
    gaps: Box<Histogram<20000>>,
    /// Wall time spent in motions, s (for the state rate).
    motion_wall_s: f64,
    trace: Option<Trace>,
    wait: Duration,
    motion_cycles: u64,
    last_lost_in_window: u64,
    run_start: Option<u64>,
    /// When the previous state came in (wall clock).
    last_arrival: Option<Instant>,
    finishing: bool,
    report: FrankaReport,
}

impl Cycle<'_> {
    /// One robot state in, one pose out.
    fn step(&mut self, state: &franka::RobotState, period: franka::Duration) -> CartesianPose {
        let start = Instant::now();
        let stamp_ns = state.time.as_millis().saturating_mul(1_000_000);
        // Robot cycles this client never saw: the robot extrapolated its reference through them at constant
        // acceleration, so the smoother coasts through them the same way before this cycle's step (at most 20:
        // the FCI aborts the motion after 20 lost in a row anyway).
        let mut skipped = 0;
        let gap = self
            .last_arrival
            .replace(start)
            .filter(|_| self.motion_cycles > 0);
        if let Some(g) = gap {
            let ns = start.duration_since(g).as_nanos() as u64;
            self.gaps.record(ns);
            self.motion_wall_s += ns as f64 * 1e-9;
        }
        if self.motion_cycles == 0 {
            // The motion's own reference: FCI v10 takes the measured pose, v5 the last commanded one.
            let seed = match self.version {
                FciVersion::V5 => state.O_T_EE_c,
                FciVersion::V10 => state.O_T_EE,
            };
            self.smoother.reset(&seed);
            self.last_lost_in_window = 0;
        } else {
            let missed = period.as_millis().saturating_sub(1);
            self.report.missed_cycles += missed;
            skipped = missed.min(20);
        }
        self.motion_cycles += 1;
        self.report.cycles += 1;
        let run_start = *self.run_start.get_or_insert(stamp_ns);

        // What the robot reports of our answers: the success rate over the last (up to) 100 cycles.
        let rate = state.control_command_success_rate;
        if rate > 0.0 {
            self.report.min_success_rate = self.report.min_success_rate.min(rate);
            let window = self.motion_cycles.min(100) as f64;
            let lost = ((1.0 - rate) * window).round().max(0.0) as u64;
            let newly_lost = lost.saturating_sub(self.last_lost_in_window);
            self.report.lost_cycles += newly_lost;
            self.last_lost_in_window = lost;
            // More lost than the states this client never saw: the robot also dropped the answer to the previous
            // one (it came too late for it) and extrapolated that cycle instead, from the command before. The
            // smoother goes back to where it stood before that answer and coasts the cycle as the robot did, so
            // this cycle's command continues the robot's reference, not the one it dropped.
            if newly_lost > skipped && self.motion_cycles > 2 {
                self.smoother.clone_from(&self.previous);
                skipped += 1;
                self.report.reanchored_cycles += 1;
            }
        }

        // The contract: ft/raw first, robot/state last (the driver ticks on the state).
        let (position, orientation) = pose_from_matrix(&state.O_T_EE);
        let (t, pinv) = match self.model {
            Some(model) => {
                let jacobian = model.zero_jacobian(Frame::EndEffector, state);
                (twist(&jacobian, &state.dq), pseudo_inverse(&jacobian))
            }
            None => (state.O_dP_EE_c, None),
        };
        if let Some(pinv) = pinv.as_ref() {
            let (linear, angular) = joint_gains(pinv);
            self.smoother.set_joint_gains(linear, angular);
        }
        let stamp = Time::from_nanos(stamp_ns);
        if let Some(ft_pub) = self.ft_pub.as_mut() {
            let w = wrench_in_ee(
                &state.O_F_ext_hat_K,
                &state.O_T_EE,
                &state.EE_T_K,
                self.config.external_wrench_sign,
            );
            self.ft_msg.header.stamp = stamp;
            self.ft_msg.wrench = Wrench::from_array(w);
            // A failed put (closed session) shows as a stale wrench in the driver, which then holds.
            let _ = ft_pub.put(&self.ft_msg);
        }
        self.state_msg.header.stamp = stamp;
        self.state_msg.pose = Pose {
            position: Point::from_array(position),
            orientation: Quaternion::from_array(orientation),
        };
        self.state_msg.twist = Twist {
            linear: Vector3::from_array([t[0], t[1], t[2]]),
            angular: Vector3::from_array([t[3], t[4], t[5]]),
        };
        self.state_msg.sequence += 1;
        let _ = self.state_pub.put(&self.state_msg);

        if !self.finishing {
            let elapsed_s = stamp_ns.saturating_sub(run_start) as f64 * 1e-9;
            self.finishing =
                self.shutdown.is_triggered() || self.config.duration_s.is_some_and(|d| elapsed_s >= d);
        }
        let mut asked = None;
        let mut late = false;
        let mut wait_ns = 0u64;
        let step = if self.finishing {
            // Bring the arm to rest along its motion, then finish.
            for _ in 0..skipped {
                self.smoother.coast();
            }
            self.previous.clone_from(&self.smoother);
            self.smoother.step(None)
        } else {
            let waited = Instant::now();
            let command = self.commands.wait_for(stamp_ns, self.wait, DRIVER_SILENT_NS);
            wait_ns = waited.elapsed().as_nanos() as u64;
            if command.is_none() {
                self.report.late_commands += 1;
                late = true;
            }
            asked = command.as_ref().map(|c| [c.pose[12], c.pose[13], c.pose[14]]);
            let target = command.as_ref().map(|c| (&c.pose, &c.twist));
            for _ in 0..skipped {
                self.smoother.coast();
            }
            self.previous.clone_from(&self.smoother);
            self.smoother.step(target)
        };
        self.report.smoothed_cycles += u64::from(step.limited);
        let (accel, jerk) = (self.smoother.acceleration(), self.smoother.jerk());
        let (joint_acceleration, joint_jerk) = match pinv.as_ref() {
            Some(pinv) => (largest_joint_rate(pinv, &accel), largest_joint_rate(pinv, &jerk)),
            None => ((0.0, 0), (0.0, 0)),
        };
        let r = &mut self.report;
        r.peak_joint_acceleration_rad_s2 = r.peak_joint_acceleration_rad_s2.max(joint_acceleration.0);
        r.peak_joint_jerk_rad_s3 = r.peak_joint_jerk_rad_s3.max(joint_jerk.0);
        let mut output = CartesianPose::new(step.pose);
        if self.finishing && self.smoother.at_rest() {
            output.motion_finished = true;
            self.report.finished_at_rest = true;
        }
        let latency_ns = start.elapsed().as_nanos() as u64;
        self.latency.record(latency_ns);
        if let Some(trace) = self.trace.as_mut() {
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let twist = self.smoother.twist();
            let limits = self.smoother.effective();
            trace.push(TraceRow {
                motion: u32::try_from(self.report.motions).unwrap_or(u32::MAX),
                time_ms: state.time.as_millis(),
                period_ms: period.as_millis(),
                late,
                latency_us: latency_ns as f32 * 1e-3,
                wait_us: wait_ns as f32 * 1e-3,
                gap_us: gap.map_or(0.0, |g| start.duration_since(g).as_nanos() as f32 * 1e-3),
                asked: asked.unwrap_or([step.pose[12], step.pose[13], step.pose[14]]),
                commanded: [step.pose[12], step.pose[13], step.pose[14]],
                velocity: [twist[0], twist[1], twist[2]],
                acceleration: [accel[0], accel[1], accel[2]],
                jerk: [jerk[0], jerk[1], jerk[2]],
                angular: [norm(&twist[3..]), norm(&accel[3..]), norm(&jerk[3..])],
                limits: [limits.acceleration, limits.jerk],
                joint_acceleration,
                joint_jerk,
                joint_speed: state.dq.iter().fold(0.0, |m, v| m.max(v.abs())),
                success_rate: state.control_command_success_rate,
            });
        }
        output
    }
}

/// Runs the Franka backend until `shutdown` (or `duration_s`), then brings the arm to rest and finishes the
/// motion. See the module docs for errors and recovery.
pub fn run(
    bus: &Bus,
    config: &FrankaConfig,
    shutdown: &Shutdown,
    operator: &Operator,
) -> Result<FrankaReport, FrankaBackendError> {
    config.validate()?;
    let realtime = match config.realtime {
        Realtime::Enforce => RealtimeConfig::Enforce,
        Realtime::Ignore => RealtimeConfig::Ignore,
    };
    let robot = Robot::new(&config.host, realtime).map_err(|e| FrankaBackendError::Connect {
        host: config.host.clone(),
        reason: e.to_string(),
    })?;
    // franka-rs raised this thread to 99 under `enforce`; a configured priority replaces that.
    if let Some(priority) = config.fci_priority
        && let Err(e) = franka::realtime::set_current_thread_scheduler_priority(priority)
    {
        match config.realtime {
            Realtime::Enforce => {
                return Err(FrankaBackendError::Franka(format!(
                    "cannot run the FCI thread at SCHED_FIFO {priority}: {e}"
                )));
            }
            Realtime::Ignore => {
                eprintln!("robot: the FCI thread stays at its priority: SCHED_FIFO {priority}: {e}")
            }
        }
    }
    eprintln!(
        "robot: connected to the Franka at {} (FCI server version {}, realtime {:?}, FCI thread {})",
        config.host,
        robot.server_version(),
        config.realtime,
        match (config.fci_priority, config.realtime) {
            (Some(p), _) => format!("SCHED_FIFO {p}"),
            (None, Realtime::Enforce) => "SCHED_FIFO 99".into(),
            (None, Realtime::Ignore) => "inherited priority".into(),
        }
    );
    let c = &config.collision;
    robot
        .set_collision_behavior(
            c.joint_torque_nm[0],
            c.joint_torque_nm[1],
            c.joint_torque_nm[0],
            c.joint_torque_nm[1],
            c.cartesian_wrench[0],
            c.cartesian_wrench[1],
            c.cartesian_wrench[0],
            c.cartesian_wrench[1],
        )
        .map_err(franka_error)?;
    robot
        .set_cartesian_impedance(config.cartesian_stiffness)
        .map_err(franka_error)?;
    let model = match robot.load_model() {
        Ok(m) => Some(m),
        Err(e) => {
            eprintln!("robot: no kinematic model ({e}); robot/state carries the commanded twist O_dP_EE_c");
            None
        }
    };

    let _alive = bus.declare_alive("robot")?;
    let commands = Arc::new(CommandSlot {
        slot: Mutex::new(None),
        ready: Condvar::new(),
    });
    let slot = Arc::clone(&commands);
    // Decoded and validated by the bus (NaN never gets here); converted off the FCI thread.
    let _command_sub = bus.subscribe(&streams::ROBOT_COMMAND, move |r| {
        let c = &r.message;
        slot.post(PoseCommand {
            stamp_ns: c.header.stamp.as_nanos(),
            pose: matrix_from_pose(c.pose.position.to_array(), c.pose.orientation.to_array()),
            twist: {
                let (v, w) = (c.twist.linear.to_array(), c.twist.angular.to_array());
                [v[0], v[1], v[2], w[0], w[1], w[2]]
            },
        });
    })?;
    let ft_pub = match config.wrench_source {
        WrenchSource::ExternalWrenchEstimate => Some(bus.publisher(&streams::FT_RAW)?),
        WrenchSource::None => None,
    };
    let mut cycle = Cycle {
        config,
        version: robot.fci_version(),
        model: model.as_ref(),
        shutdown,
        commands: &commands,
        state_pub: bus.publisher(&streams::ROBOT_STATE)?,
        ft_pub,
        state_msg: RobotState {
            header: Header::new(Time::default(), BASE_FRAME),
            ..RobotState::default()
        },
        ft_msg: WrenchStamped {
            header: Header::new(Time::default(), EE_FRAME),
            wrench: Wrench::default(),
        },
        smoother: Smoother::new(&config.smoothing),
        previous: Smoother::new(&config.smoothing),
        latency: Box::default(),
        gaps: Box::default(),
        motion_wall_s: 0.0,
        trace: config.trace_path.as_ref().map(|_| Trace::new(TRACE_CYCLES)),
        wait: Duration::from_secs_f64(config.command_wait_us * 1e-6),
        motion_cycles: 0,
        last_lost_in_window: 0,
        run_start: None,
        last_arrival: None,
        finishing: false,
        report: FrankaReport {
            server_version: robot.server_version(),
            cycles: 0,
            motions: 0,
            late_commands: 0,
            missed_cycles: 0,
            lost_cycles: 0,
            min_success_rate: 1.0,
            smoothed_cycles: 0,
            reanchored_cycles: 0,
            errors: Vec::new(),
            recoveries: 0,
            latency_p50_us: 0.0,
            latency_p99_us: 0.0,
            latency_max_us: 0.0,
            state_gap_p50_us: 0.0,
            state_gap_p99_us: 0.0,
            state_gap_max_us: 0.0,
            state_rate_hz: 0.0,
            peak_velocity_m_s: 0.0,
            peak_acceleration_m_s2: 0.0,
            peak_jerk_m_s3: 0.0,
            joint_aware: model.is_some(),
            peak_joint_acceleration_rad_s2: 0.0,
            peak_joint_jerk_rad_s3: 0.0,
            finished_at_rest: false,
        },
    };

    while !shutdown.is_triggered() && !cycle.finishing {
        cycle.motion_cycles = 0;
        cycle.report.motions += 1;
        let result = robot.control_cartesian_pose(
            |state, period| cycle.step(state, period),
            ControllerMode::CartesianImpedance,
            config.franka_rate_limiting,
            config.cutoff_frequency_hz,
        );
        if let (Some(trace), Some(path)) = (cycle.trace.as_ref(), config.trace_path.as_ref()) {
            match trace.write_csv(path) {
                Ok(()) => eprintln!(
                    "robot: flight recorder: the last {} cycles written to {}",
                    trace.len(),
                    path.display()
                ),
                Err(e) => eprintln!("robot: flight recorder: cannot write {}: {e}", path.display()),
            }
        }
        match result {
            Ok(()) => break,
            Err(FrankaError::Control(exception)) => {
                let names = exception.last_motion_errors.names().join(", ");
                eprintln!(
                    "robot: the Franka ended the motion: {} [{names}]; robot/state paused, the driver is stopped. \
                     Clear the cause, then type `recover` and Enter to run automatic_error_recovery.",
                    exception.message.lines().next().unwrap_or("")
                );
                cycle.report.errors.push(if names.is_empty() {
                    exception.message.clone()
                } else {
                    names
                });
                cycle.finishing = false;
                if !wait_for_recovery(&robot, shutdown, operator, &mut cycle.report)? {
                    break;
                }
            }
            Err(e) => return Err(franka_error(e)),
        }
    }
    let [v, a, j] = cycle.smoother.peaks();
    let mut report = cycle.report;
    report.latency_p50_us = cycle.latency.quantile_us(0.5);
    report.latency_p99_us = cycle.latency.quantile_us(0.99);
    report.latency_max_us = cycle.latency.max_us();
    report.state_gap_p50_us = cycle.gaps.quantile_us(0.5);
    report.state_gap_p99_us = cycle.gaps.quantile_us(0.99);
    report.state_gap_max_us = cycle.gaps.max_us();
    if cycle.motion_wall_s > 0.0 {
        report.state_rate_hz = cycle.gaps.count() as f64 / cycle.motion_wall_s;
    }
    report.peak_velocity_m_s = v;
    report.peak_acceleration_m_s2 = a;
    report.peak_jerk_m_s3 = j;
    Ok(report)
}

/// Waits for the operator's recovery request (true once recovered) or shutdown (false).
fn wait_for_recovery(
    robot: &Robot,
    shutdown: &Shutdown,
    operator: &Operator,
    report: &mut FrankaReport,
) -> Result<bool, FrankaBackendError> {
    // A request made while the arm was still moving does not count: recovery is a decision about this error.
    let _ = operator.take_recovery();
    while !shutdown.is_triggered() {
        if operator.take_recovery() {
            eprintln!("robot: operator requested recovery: running automatic_error_recovery");
            match robot.automatic_error_recovery() {
                Ok(()) => {
                    report.recoveries += 1;
                    eprintln!("robot: recovered; starting a new motion from the arm's pose");
                    return Ok(true);
                }
                Err(e) => eprintln!("robot: recovery failed: {e}; type `recover` to try again"),
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(false)
}

/// What the control box reports right now, read without commanding (a probe for tests and `comanip` tools).
#[derive(Debug, Clone, Serialize)]
pub struct Probe {
    /// Franka's robot mode (`Idle`, `Move`, `Reflex`, ...).
    pub robot_mode: String,
    /// Largest joint speed over the states read, rad/s.
    pub max_joint_speed_rad_s: f64,
    /// Each joint's largest speed over the states read, rad/s.
    pub joint_speeds_rad_s: [f64; 7],
    /// Errors of the last motion, Franka's names.
    pub last_motion_errors: Vec<String>,
    /// End-effector position, m.
    pub position: [f64; 3],
    /// End-effector x axis in the base frame (the flange's turn about joint 7 shows here, not in the position).
    pub x_axis: [f64; 3],
}

/// Connects (realtime ignored: no motion is started), reads `states` states and disconnects.
pub fn probe(host: &str, states: usize) -> Result<Probe, FrankaBackendError> {
    let robot = Robot::new(host, RealtimeConfig::Ignore).map_err(|e| FrankaBackendError::Connect {
        host: host.to_owned(),
        reason: e.to_string(),
    })?;
    let mut last = robot.read_once().map_err(franka_error)?;
    let mut speeds = [0.0f64; 7];
    for _ in 0..states.max(1) {
        last = robot.read_once().map_err(franka_error)?;
        for (s, v) in speeds.iter_mut().zip(&last.dq) {
            *s = s.max(v.abs());
        }
    }
    let max_speed = speeds.iter().fold(0.0f64, |m, v| m.max(*v));
    Ok(Probe {
        robot_mode: format!("{:?}", last.robot_mode),
        max_joint_speed_rad_s: max_speed,
        joint_speeds_rad_s: speeds,
        last_motion_errors: last
            .last_motion_errors
            .names()
            .iter()
            .map(|s| (*s).to_owned())
            .collect(),
        position: [last.O_T_EE[12], last.O_T_EE[13], last.O_T_EE[14]],
        x_axis: [last.O_T_EE[0], last.O_T_EE[1], last.O_T_EE[2]],
    })
}
