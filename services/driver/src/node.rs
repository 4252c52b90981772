//! The driver on the bus.
//!
//! Threads and hand-offs (the tick never waits on a lock held by I/O, and allocates nothing):
//! - zenoh's thread, `robot/state`: copies the state into a one-slot mailbox and wakes the driver thread (the
//!   lock guards a 100-byte copy).
//! - zenoh's thread, `sensing/wrench`: copies the wrench into a slot and wakes the driver thread. With
//!   `timing.wrench_sync_s > 0` a tick waits at most that long (wall clock) for the wrench stamped with its state's
//!   instant, so the command answers the sensor sample of the same instant rather than the one before (the F/T
//!   path is a hop longer than the state's); with 0 it reads the slot with `try_lock`, keeping its previous copy
//!   when the slot is busy.
//! - zenoh's thread, `planner/plan`: checks and converts the plan into a preallocated [`PlanBuffer`], then swaps
//!   it into a mailbox (a pointer swap under the lock); the driver thread `try_lock`s the mailbox and swaps the
//!   buffer into the core ([`Driver::offer_plan`]). Buffers circulate; none is allocated after start-up.
//! - the driver thread: waits for a state (a silent stream for `timing.state_timeout_s` stops the driver),
//!   ticks, publishes `robot/command` (validated, encoded into the publisher's reused buffer, drop-when-congested
//!   QoS, so `put` never blocks; zenoh's `put` itself makes about 3 small allocations per call, measured in
//!   `tests/put_alloc.rs`, so `timing.command_thread = true` hands the command to a publisher thread through a
//!   one-slot mailbox instead, at the price of a thread wake-up per command), and every `1/status_rate_hz`, and
//!   at once on a change of mode, copies its snapshot and timing into the status queue (`try_lock`; a busy
//!   queue is tried again on the next tick) and wakes the status thread. So a mode change (MPC -> fallback)
//!   is on `driver/status` with the stamp of the tick it happened in, not up to a status period later, and two
//!   changes before the status thread wakes (fallback, then hold a tick later) are both published.
//! - the status thread: takes the reports oldest first, builds `DriverStatus` (strings, vectors: allocation is
//!   fine here) and publishes each.

use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown, SubscriberStats};
use comanip_protocol::msgs::{DriverFault, DriverMode, DriverStatus, LoopTiming, RobotCommand, RobotState};
use comanip_protocol::ros::{Header, Point, Pose, Quaternion, Time, Twist, Vector3, Wrench};
use comanip_protocol::streams;
use thiserror::Error;

use crate::config::{Config, ConfigError};
use crate::driver::{Command, Driver, DriverSnapshot, InputWatch, StateInput, WrenchInput};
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

/// A one-slot hand-off between two threads: the newest value wins, and each side holds the lock only to copy
/// it. Used for the robot state and the wrench (zenoh's threads -> the driver thread) and the command (driver
/// thread -> publisher thread, `timing.command_thread = true`); status reports go through a [`ReportQueue`].
struct Mailbox<T> {
    slot: Mutex<Option<T>>,
    ready: Condvar,
}

impl<T: Copy> Mailbox<T> {
    fn new() -> Self {
        Self {
            slot: Mutex::new(None),
            ready: Condvar::new(),
        }
    }

    /// Replaces the value and wakes the waiting thread.
    fn post(&self, value: T) {
        *lock(&self.slot) = Some(value);
        self.ready.notify_one();
    }

    /// A copy of the value (`None` inside when there is none yet), unless the other side holds the lock.
    fn try_copy(&self) -> Option<Option<T>> {
        self.slot.try_lock().ok().map(|slot| *slot)
    }

    /// Takes the value, waiting at most `timeout` for one.
    fn take_within(&self, timeout: Duration) -> Option<T> {
        let guard = lock(&self.slot);
        let (mut guard, _) = self
            .ready
            .wait_timeout_while(guard, timeout, |v| v.is_none())
            .unwrap_or_else(PoisonError::into_inner);
        guard.take()
    }

    /// A copy of the value once `ready` accepts it, waiting at most `timeout`; true when the wait ran out.
    fn copy_when(&self, timeout: Duration, ready: impl Fn(&T) -> bool) -> (Option<T>, bool) {
        let guard = lock(&self.slot);
        let (guard, waited) = self
            .ready
            .wait_timeout_while(guard, timeout, |v| !v.as_ref().is_some_and(&ready))
            .unwrap_or_else(PoisonError::into_inner);
        (*guard, waited.timed_out())
    }
}

/// The driver thread's status reports waiting for the status thread, oldest first, in fixed storage: up to `N`,
/// so no change of mode is lost to a later one while the status thread sleeps. When it is full (the status
/// thread far behind), a new report replaces the oldest.
struct ReportQueue<T, const N: usize> {
    ring: Mutex<Ring<T, N>>,
    ready: Condvar,
}

/// The storage of a [`ReportQueue`].
struct Ring<T, const N: usize> {
    items: [Option<T>; N],
    head: usize,
    len: usize,
}

impl<T, const N: usize> Ring<T, N> {
    /// Appends `value`, replacing the oldest item when full.
    fn push(&mut self, value: T) {
        if self.len == N {
            self.head = (self.head + 1) % N;
            self.len -= 1;
        }
        let tail = (self.head + self.len) % N;
        self.items[tail] = Some(value);
        self.len += 1;
    }
}

/// Status reports the driver thread may queue before the status thread takes them.
const STATUS_QUEUE: usize = 8;

impl<T: Copy, const N: usize> ReportQueue<T, N> {
    fn new() -> Self {
        Self {
            ring: Mutex::new(Ring {
                items: [None; N],
                head: 0,
                len: 0,
            }),
            ready: Condvar::new(),
        }
    }

    /// Appends `value` and wakes the status thread, unless it holds the lock: then nothing, and false (the
    /// real-time side tries again on its next tick rather than wait).
    fn try_post(&self, value: T) -> bool {
        let Ok(mut ring) = self.ring.try_lock() else {
            return false;
        };
        ring.push(value);
        drop(ring);
        self.ready.notify_one();
        true
    }

    /// Appends `value` and wakes the status thread, waiting for the lock (off the real-time path).
    fn post(&self, value: T) {
        lock(&self.ring).push(value);
        self.ready.notify_one();
    }

    /// The oldest report, waiting at most `timeout` for one.
    fn take_within(&self, timeout: Duration) -> Option<T> {
        let guard = lock(&self.ring);
        let (mut ring, _) = self
            .ready
            .wait_timeout_while(guard, timeout, |r| r.len == 0)
            .unwrap_or_else(PoisonError::into_inner);
        if ring.len == 0 {
            return None;
        }
        let head = ring.head;
        ring.head = (head + 1) % N;
        ring.len -= 1;
        ring.items[head].take()
    }
}

/// Where the driver thread sends its commands.
enum CommandSink<'a> {
    /// `Publisher::put` on the driver thread (about 3 small allocations per call inside zenoh, measured).
    Direct(&'a mut comanip_bus::Publisher<RobotCommand>, RobotCommand),
    /// Copy into the mailbox; the publisher thread puts.
    Thread(&'a Mailbox<Command>),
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
                mailbox.post(*command);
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

#[derive(Clone, Copy)]
struct StatusReport {
    snapshot: DriverSnapshot,
    timing: LoopTiming,
    /// Ticks in the window whose wrench-sync wait ended without the wrench of their instant.
    wrench_late: u64,
    /// Such ticks since start (counted here: the queue drops its oldest report when the status thread lags,
    /// so a sum of the windows would not be the total).
    wrench_late_total: u64,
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

/// The `DriverStatus` message for a snapshot (allocates: status thread only). The faults are those of the
/// snapshot's window ([`DriverSnapshot::window_faults`]), with `wrench_decode_rejected` when the bus refused
/// wrench payloads in the window and `wrench_late` when `wrench_late_in_window` ticks waited
/// `timing.wrench_sync_s` in vain for the wrench of their instant; `wrench_late_total`: such ticks since start.
pub fn status_message(
    snapshot: &DriverSnapshot,
    timing: LoopTiming,
    plan_decode_rejects: u64,
    wrench_decode_rejects_in_window: bool,
    wrench_late_in_window: u64,
    wrench_late_total: u64,
) -> DriverStatus {
    let mut flags = u64::from(snapshot.window_faults);
    if wrench_decode_rejects_in_window {
        flags |= DriverFault::WrenchDecodeRejected.bit();
    }
    if wrench_late_in_window > 0 {
        flags |= DriverFault::WrenchLate.bit();
    }
    let faults: Vec<String> = DriverFault::in_flags(flags)
        .map(|f| f.name().to_owned())
        .collect();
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
        wrench_late: wrench_late_total,
        timing,
        fault_flags: flags,
        peak_force_n: snapshot.peak_force_n,
        quasi_static_limit_n: snapshot.quasi_static_limit_n,
        transient_limit_n: snapshot.transient_limit_n,
        force_limit_events: snapshot.force_limit_events,
        clock_faults: snapshot.clock_faults,
        clock_resets: snapshot.clock_resets,
        stops: snapshot.stops,
    }
}

/// Runs the driver until `shutdown` is triggered: declares the liveliness token `driver`, subscribes
/// `robot/state`, `sensing/wrench` and `planner/plan`, publishes `robot/command` and `driver/status`.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    config.validate()?;
    let _alive = bus.declare_alive("driver")?;

    let states = Arc::new(Mailbox::<StateInput>::new());
    // The wrench with a count of the wrenches received, so the driver thread tells a new one from a repeat
    // whatever its stamp says (the wall-clock watchdog).
    let wrenches = Arc::new(Mailbox::<(WrenchInput, u64)>::new());
    let plans = Arc::new(Mutex::new(PlanMailbox {
        fresh: false,
        buffer: PlanBuffer::boxed(),
        rejects: [0; RejectReason::COUNT],
    }));
    let status = ReportQueue::<StatusReport, STATUS_QUEUE>::new();

    let s = Arc::clone(&states);
    let _state_sub = bus.subscribe(&streams::ROBOT_STATE, move |received| {
        s.post(state_input(&received.message));
    })?;

    let w = Arc::clone(&wrenches);
    let wrench_stats = Arc::new(SubscriberStats::default());
    let received = std::sync::atomic::AtomicU64::new(0);
    let _wrench_sub =
        bus.subscribe_with_stats(&streams::SENSING_WRENCH, Arc::clone(&wrench_stats), move |r| {
            let count = received.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            w.post((
                WrenchInput {
                    stamp_ns: r.message.header.stamp.as_nanos(),
                    wrench: r.message.wrench.to_array(),
                },
                count,
            ));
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

    let mailbox = Mailbox::<Command>::new();
    std::thread::scope(|scope| -> Result<(), Error> {
        let status_thread = std::thread::Builder::new()
            .name("driver-status".into())
            .spawn_scoped(scope, || {
                let mut last_wrench_rejects = 0;
                while !shutdown.is_triggered() {
                    let Some(report) = status.take_within(Duration::from_millis(50)) else {
                        continue;
                    };
                    let wrench_rejects = wrench_stats.snapshot().rejected;
                    let msg = status_message(
                        &report.snapshot,
                        report.timing,
                        plan_stats.snapshot().rejected,
                        wrench_rejects > last_wrench_rejects,
                        report.wrench_late,
                        report.wrench_late_total,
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
                            if let Some(command) = mailbox.take_within(Duration::from_millis(10)) {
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
        let result = control_loop(config, shutdown, &states, &wrenches, &plans, &status, sink);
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
    states: &Mailbox<StateInput>,
    wrenches: &Mailbox<(WrenchInput, u64)>,
    plans: &Mutex<PlanMailbox>,
    status: &ReportQueue<StatusReport, STATUS_QUEUE>,
    mut sink: CommandSink<'_>,
) -> Result<(), Error> {
    let mut driver = Driver::new(config);
    let mut stats = LoopStats::default();
    let mut wrench: Option<(WrenchInput, u64)> = None;
    // The wall-clock watchdogs: when the newest wrench and plan arrived, and states since that wrench.
    let mut wrench_seen: Option<(u64, Instant)> = None;
    let mut states_since_wrench = 0u32;
    let mut plan_at: Option<Instant> = None;
    let state_timeout = Duration::from_secs_f64(config.timing.state_timeout_s);
    let status_period = Duration::from_secs_f64(1.0 / config.timing.status_rate_hz);
    let budget_ns = (config.timing.compute_budget_us * 1e3) as u64;
    let wrench_sync = Duration::from_secs_f64(config.timing.wrench_sync_s);
    let mut wrench_late = 0u64;
    let mut wrench_late_total = 0u64;
    let mut seen_state = false;
    let mut last_start: Option<Instant> = None;
    let mut last_status = Instant::now();
    let mut reported_mode = driver.mode();

    while !shutdown.is_triggered() {
        let Some(state) = states.take_within(state_timeout) else {
            if seen_state && driver.mode() != DriverMode::Stopped {
                driver.state_stale();
                last_start = None;
            }
            if last_status.elapsed() >= status_period || driver.mode() != reported_mode {
                last_status = Instant::now();
                reported_mode = driver.mode();
                status.post(StatusReport {
                    snapshot: driver.take_window(),
                    timing: stats.report(),
                    wrench_late,
                    wrench_late_total,
                });
                wrench_late = 0;
            }
            continue;
        };
        seen_state = true;
        let start = Instant::now();
        let mut state_gap_s = None;
        if let Some(previous) = last_start {
            let gap = start.duration_since(previous);
            stats.period.record(gap.as_nanos() as u64);
            state_gap_s = Some(gap.as_secs_f64());
        }
        last_start = Some(start);

        // The wrench of this state's instant: wait for it (bounded), or take the latest at once.
        if wrench_sync.is_zero() {
            if let Some(latest) = wrenches.try_copy() {
                wrench = latest;
            }
        } else {
            let (latest, timed_out) = wrenches.copy_when(wrench_sync, |w| w.0.stamp_ns >= state.stamp_ns);
            wrench = latest;
            if timed_out {
                wrench_late += 1;
                wrench_late_total += 1;
            }
        }
        let compute_start = Instant::now();
        states_since_wrench = states_since_wrench.saturating_add(1);
        if let Some((_, count)) = wrench
            && wrench_seen.is_none_or(|(seen, _)| seen != count)
        {
            wrench_seen = Some((count, compute_start));
            states_since_wrench = 1;
        }

        if let Ok(mut mail) = plans.try_lock() {
            if mail.fresh {
                mail.fresh = false;
                // A refused plan is counted inside the core. The plan watchdog times the plan being rendered,
                // so only an accepted one restarts it: refused plans arriving (older, from before a reset) must
                // not keep a plan alive that nothing renews.
                if driver.offer_plan(&mut mail.buffer, state.stamp_ns).is_ok() {
                    plan_at = Some(compute_start);
                }
            }
            for (reason, count) in RejectReason::ALL.iter().zip(mail.rejects.iter_mut()) {
                if *count > 0 {
                    driver.count_reject(*reason, *count);
                    *count = 0;
                }
            }
        }
        let watch = InputWatch {
            state_gap_s,
            wrench_age_s: wrench_seen.map(|(_, at)| compute_start.duration_since(at).as_secs_f64()),
            states_since_wrench,
            plan_age_s: plan_at.map(|at| compute_start.duration_since(at).as_secs_f64()),
        };
        let command = driver.tick_watched(&state, wrench.as_ref().map(|(w, _)| w), &watch);
        if let Some(command) = command {
            sink.send(&command);
        }
        let compute = compute_start.elapsed().as_nanos() as u64;
        stats.compute.record(compute);
        if compute > budget_ns {
            stats.overruns += 1;
        }

        // A change of mode is reported at once, the rest every status period.
        let mode = driver.mode();
        if (mode != reported_mode || last_status.elapsed() >= status_period)
            && status.try_post(StatusReport {
                snapshot: driver.snapshot(),
                timing: stats.report(),
                wrench_late,
                wrench_late_total,
            })
        {
            last_status = Instant::now();
            reported_mode = mode;
            stats.reset_window();
            // The report carried the window's faults and peak force; the next window starts here.
            let _ = driver.take_window();
            wrench_late = 0;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_reports_before_the_status_thread_wakes_are_both_taken_in_order() {
        let queue = ReportQueue::<u32, 4>::new();
        assert!(queue.try_post(1)); // fallback
        assert!(queue.try_post(2)); // hold, a tick later
        assert_eq!(queue.take_within(Duration::ZERO), Some(1));
        assert_eq!(queue.take_within(Duration::ZERO), Some(2));
        assert_eq!(queue.take_within(Duration::from_millis(1)), None);
    }

    #[test]
    fn a_full_queue_replaces_its_oldest_report() {
        let queue = ReportQueue::<u32, 3>::new();
        for v in 1..=5 {
            queue.post(v);
        }
        let taken: Vec<_> = std::iter::from_fn(|| queue.take_within(Duration::ZERO)).collect();
        assert_eq!(taken, [3, 4, 5]);
        // It wraps around and keeps working after being drained.
        queue.post(6);
        assert_eq!(queue.take_within(Duration::ZERO), Some(6));
    }

    #[test]
    fn a_report_wakes_a_waiting_status_thread() {
        let queue = Arc::new(ReportQueue::<u32, 2>::new());
        let q = Arc::clone(&queue);
        let waiter = std::thread::spawn(move || q.take_within(Duration::from_secs(10)));
        std::thread::sleep(Duration::from_millis(20));
        queue.post(7);
        assert_eq!(waiter.join().unwrap(), Some(7));
    }
}
