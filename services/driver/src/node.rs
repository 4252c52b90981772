//! The driver on the bus.
//!
//! Threads and hand-offs (the tick never waits on a lock held by I/O, and allocates nothing):
//! - zenoh's thread, `robot/state`: copies the state into a one-slot mailbox and wakes the driver thread (the
//!   lock guards a 100-byte copy).
//! - zenoh's thread, `sensing/wrench`: copies the wrench into a slot; the driver thread reads it with
//!   `try_lock`, keeping its previous copy when the slot is busy.
//! - zenoh's thread, `planner/plan`: checks and converts the plan into a preallocated [`PlanBuffer`], then swaps
//!   it into a mailbox (a pointer swap under the lock); the driver thread `try_lock`s the mailbox and swaps the
//!   buffer into the core ([`Driver::offer_plan`]). Buffers circulate; none is allocated after start-up.
//! - the driver thread: waits for a state (a silent stream for `timing.state_timeout_s` stops the driver),
//!   ticks, publishes `robot/command` (validated, encoded into the publisher's reused buffer, drop-when-congested
//!   QoS, so `put` never blocks; zenoh's `put` itself makes about 3 small allocations per call, measured in
//!   `tests/put_alloc.rs`, so `timing.command_thread = true` hands the command to a publisher thread through a
//!   one-slot mailbox instead, at the price of a thread wake-up per command), and every `1/status_rate_hz` copies its snapshot and timing into the status
//!   slot.
//! - the status thread: builds `DriverStatus` (strings, vectors: allocation is fine here) and publishes it.

use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown, SubscriberStats};
use comanip_protocol::msgs::{DriverMode, DriverStatus, LoopTiming, RobotCommand, RobotState};
use comanip_protocol::ros::{Header, Point, Pose, Quaternion, Time, Twist, Vector3, Wrench};
use comanip_protocol::streams;
use thiserror::Error;

use crate::config::{Config, ConfigError};
use crate::driver::{Command, Driver, DriverSnapshot, FAULT_NAMES, StateInput, WrenchInput};
use crate::plan::{PlanBuffer, RejectReason};
use crate::timing::LoopStats;

/// Frame of the commands and status.
pub const BASE_FRAME: &str = "base";

/// Why the driver node could not run.
#[derive(Debug, Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The bus failed (declaring, publishing).
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A thread could not be started.
    #[error("cannot start the {0} thread")]
    Thread(&'static str),
}

struct StateMailbox {
    slot: Mutex<Option<StateInput>>,
    ready: Condvar,
}

/// One-slot hand-off of commands to the publisher thread (`timing.command_thread = true`): the newest
/// command wins, and both sides hold the lock only to copy a `Command`.
struct CommandMailbox {
    slot: Mutex<Option<Command>>,
    ready: Condvar,
}

/// Where the driver thread sends its commands.
enum CommandSink<'a> {
    /// `Publisher::put` on the driver thread (about 3 small allocations per call inside zenoh, measured).
    Direct(&'a mut comanip_bus::Publisher<RobotCommand>, RobotCommand),
    /// Copy into the mailbox; the publisher thread puts.
    Thread(&'a CommandMailbox),
}

impl CommandSink<'_> {
    fn send(&mut self, command: &Command) {
        match self {
            Self::Direct(publisher, message) => {
                fill(message, command);
                // `put` fails only on a closed session or an invalid message; the final check in the core
                // has ruled out the latter, and the next tick retries the former.
                let _ = publisher.put(message);
            }
            Self::Thread(mailbox) => {
                *lock(&mailbox.slot) = Some(*command);
                mailbox.ready.notify_one();
            }
        }
    }
}

fn command_message() -> RobotCommand {
    RobotCommand {
        header: Header::new(Time::default(), BASE_FRAME),
        ..RobotCommand::default()
    }
}

struct PlanMailbox {
    fresh: bool,
    buffer: Box<PlanBuffer>,
    rejects: [u64; RejectReason::COUNT],
}

struct StatusReport {
    snapshot: DriverSnapshot,
    timing: LoopTiming,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn state_input(s: &RobotState) -> StateInput {
    StateInput {
        stamp_ns: s.header.stamp.as_nanos(),
        position: s.pose.position.to_array(),
        orientation: s.pose.orientation.to_array(),
        linear_velocity: s.twist.linear.to_array(),
        angular_velocity: s.twist.angular.to_array(),
    }
}

/// Writes `command` into the reused message (no allocation: the frame id string is set once).
fn fill(msg: &mut RobotCommand, command: &Command) {
    msg.header.stamp = Time::from_nanos(command.stamp_ns);
    msg.pose = Pose {
        position: Point::from_array(command.position),
        orientation: Quaternion::from_array(command.orientation),
    };
    msg.twist = Twist {
        linear: Vector3::from_array(command.linear_velocity),
        angular: Vector3::from_array(command.angular_velocity),
    };
    msg.mode = command.mode;
    msg.sequence += 1;
}

/// The `DriverStatus` message for a snapshot (allocates: status thread only).
pub fn status_message(
    snapshot: &DriverSnapshot,
    timing: LoopTiming,
    plan_decode_rejects: u64,
    wrench_decode_rejects_in_window: bool,
) -> DriverStatus {
    let mut faults: Vec<String> = FAULT_NAMES
        .iter()
        .enumerate()
        .filter(|(i, _)| snapshot.faults & (1 << i) != 0)
        .map(|(_, n)| (*n).to_owned())
        .collect();
    if wrench_decode_rejects_in_window {
        faults.push("wrench_decode_rejected".to_owned());
    }
    let mut reject_counts = snapshot.reject_counts;
    reject_counts[RejectReason::Decode.index()] += plan_decode_rejects;
    DriverStatus {
        header: Header::new(Time::from_nanos(snapshot.stamp_ns), BASE_FRAME),
        mode: snapshot.mode,
        active_plan_id: snapshot.active_plan_id,
        mass: snapshot.mass,
        damping: snapshot.damping,
        force_reference: Wrench::from_array(snapshot.force_reference),
        faults,
        ticks: snapshot.ticks,
        plans_accepted: snapshot.plans_accepted,
        plans_rejected: snapshot.plans_rejected + plan_decode_rejects,
        reject_reasons: RejectReason::ALL.iter().map(|r| r.name().to_owned()).collect(),
        reject_counts: reject_counts.to_vec(),
        wrench_stale: snapshot.wrench_stale + snapshot.wrench_invalid,
        state_stale: snapshot.state_stale,
        limit_hits: snapshot.limit_hits,
        timing,
    }
}

/// Runs the driver until `shutdown` is triggered: declares the liveliness token `driver`, subscribes
/// `robot/state`, `sensing/wrench` and `planner/plan`, publishes `robot/command` and `driver/status`.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    config.validate()?;
    let _alive = bus.declare_alive("driver")?;

    let states = Arc::new(StateMailbox {
        slot: Mutex::new(None),
        ready: Condvar::new(),
    });
    let wrench_slot: Arc<Mutex<Option<WrenchInput>>> = Arc::new(Mutex::new(None));
    let plans = Arc::new(Mutex::new(PlanMailbox {
        fresh: false,
        buffer: PlanBuffer::boxed(),
        rejects: [0; RejectReason::COUNT],
    }));
    let status_slot: Arc<Mutex<Option<StatusReport>>> = Arc::new(Mutex::new(None));

    let s = Arc::clone(&states);
    let _state_sub = bus.subscribe(&streams::ROBOT_STATE, move |received| {
        *lock(&s.slot) = Some(state_input(&received.message));
        s.ready.notify_one();
    })?;

    let w = Arc::clone(&wrench_slot);
    let wrench_stats = Arc::new(SubscriberStats::default());
    let _wrench_sub =
        bus.subscribe_with_stats(&streams::SENSING_WRENCH, Arc::clone(&wrench_stats), move |r| {
            *lock(&w) = Some(WrenchInput {
                stamp_ns: r.message.header.stamp.as_nanos(),
                wrench: r.message.wrench.to_array(),
            });
        })?;

    let p = Arc::clone(&plans);
    let plan_config = config.clone();
    let staging = Mutex::new(PlanBuffer::boxed());
    let plan_stats = Arc::new(SubscriberStats::default());
    let _plan_sub = bus.subscribe_with_stats(&streams::PLANNER_PLAN, Arc::clone(&plan_stats), move |r| {
        let mut stage = lock(&staging);
        let loaded = stage.load(&r.message, &plan_config);
        let mut mail = lock(&p);
        match loaded {
            Ok(()) => {
                std::mem::swap(&mut mail.buffer, &mut *stage);
                mail.fresh = true;
            }
            Err(reason) => mail.rejects[reason.index()] += 1,
        }
    })?;

    let mut publisher = bus.publisher(&streams::ROBOT_COMMAND)?;
    let mut status_publisher = bus.publisher(&streams::DRIVER_STATUS)?;

    let mailbox = CommandMailbox {
        slot: Mutex::new(None),
        ready: Condvar::new(),
    };
    std::thread::scope(|scope| -> Result<(), Error> {
        let status_thread = std::thread::Builder::new()
            .name("driver-status".into())
            .spawn_scoped(scope, || {
                let period = Duration::from_secs_f64(1.0 / config.timing.status_rate_hz);
                let mut last_wrench_rejects = 0;
                while !shutdown.wait_timeout(period) {
                    let report = lock(&status_slot).take();
                    let Some(report) = report else { continue };
                    let wrench_rejects = wrench_stats.snapshot().rejected;
                    let msg = status_message(
                        &report.snapshot,
                        report.timing,
                        plan_stats.snapshot().rejected,
                        wrench_rejects > last_wrench_rejects,
                    );
                    last_wrench_rejects = wrench_rejects;
                    // A failed status put is not worth stopping the driver for; the next one may pass.
                    let _ = status_publisher.put(&msg);
                }
            })
            .map_err(|_| Error::Thread("status"))?;

        let mut publisher_thread = None;
        let sink = if config.timing.command_thread {
            let mailbox = &mailbox;
            let publisher = &mut publisher;
            publisher_thread = Some(
                std::thread::Builder::new()
                    .name("driver-command".into())
                    .spawn_scoped(scope, move || {
                        let mut message = command_message();
                        while !shutdown.is_triggered() {
                            let command = {
                                let guard = lock(&mailbox.slot);
                                let (mut guard, _) = mailbox
                                    .ready
                                    .wait_timeout_while(guard, Duration::from_millis(10), |c| c.is_none())
                                    .unwrap_or_else(PoisonError::into_inner);
                                guard.take()
                            };
                            if let Some(command) = command {
                                fill(&mut message, &command);
                                let _ = publisher.put(&message);
                            }
                        }
                    })
                    .map_err(|_| Error::Thread("command"))?,
            );
            CommandSink::Thread(mailbox)
        } else {
            CommandSink::Direct(&mut publisher, command_message())
        };
        let result = control_loop(
            config,
            shutdown,
            &states,
            &wrench_slot,
            &plans,
            &status_slot,
            sink,
        );
        // The loop ends only once `shutdown` is set, which also ends the other threads.
        let _ = status_thread.join();
        if let Some(t) = publisher_thread {
            let _ = t.join();
        }
        result
    })
}

/// The driver thread's loop (the caller's thread).
fn control_loop(
    config: &Config,
    shutdown: &Shutdown,
    states: &StateMailbox,
    wrench_slot: &Mutex<Option<WrenchInput>>,
    plans: &Mutex<PlanMailbox>,
    status_slot: &Mutex<Option<StatusReport>>,
    mut sink: CommandSink<'_>,
) -> Result<(), Error> {
    let mut driver = Driver::new(config);
    let mut stats = LoopStats::default();
    let mut wrench: Option<WrenchInput> = None;
    let state_timeout = Duration::from_secs_f64(config.timing.state_timeout_s);
    let status_period = Duration::from_secs_f64(1.0 / config.timing.status_rate_hz);
    let budget_ns = (config.timing.compute_budget_us * 1e3) as u64;
    let mut seen_state = false;
    let mut last_start: Option<Instant> = None;
    let mut last_status = Instant::now();

    while !shutdown.is_triggered() {
        let state = {
            let guard = lock(&states.slot);
            let (mut guard, _) = states
                .ready
                .wait_timeout_while(guard, state_timeout, |s| s.is_none())
                .unwrap_or_else(PoisonError::into_inner);
            guard.take()
        };
        let Some(state) = state else {
            if seen_state && driver.snapshot().mode != DriverMode::Stopped {
                driver.state_stale();
                last_start = None;
            }
            if last_status.elapsed() >= status_period {
                last_status = Instant::now();
                *lock(status_slot) = Some(StatusReport {
                    snapshot: driver.snapshot(),
                    timing: stats.report(),
                });
            }
            continue;
        };
        seen_state = true;
        let start = Instant::now();
        if let Some(previous) = last_start {
            stats
                .period
                .record(start.duration_since(previous).as_nanos() as u64);
        }
        last_start = Some(start);

        if let Ok(mut mail) = plans.try_lock() {
            if mail.fresh {
                mail.fresh = false;
                // A refused plan is counted inside the core.
                let _ = driver.offer_plan(&mut mail.buffer, state.stamp_ns);
            }
            for (reason, count) in RejectReason::ALL.iter().zip(mail.rejects.iter_mut()) {
                if *count > 0 {
                    driver.count_reject(*reason, *count);
                    *count = 0;
                }
            }
        }
        if let Ok(slot) = wrench_slot.try_lock() {
            wrench = *slot;
        }
        let command = driver.tick(&state, wrench.as_ref());
        if let Some(command) = command {
            sink.send(&command);
        }
        let compute = start.elapsed().as_nanos() as u64;
        stats.compute.record(compute);
        if compute > budget_ns {
            stats.overruns += 1;
        }

        if last_status.elapsed() >= status_period {
            last_status = Instant::now();
            if let Ok(mut slot) = status_slot.try_lock() {
                *slot = Some(StatusReport {
                    snapshot: driver.snapshot(),
                    timing: stats.report(),
                });
                stats.reset_window();
            }
        }
    }
    Ok(())
}
