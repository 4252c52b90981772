//! Sensing and driver nodes on an in-process bus against the simulator, in lockstep: the harness publishes
//! `ft/raw` and `robot/state` from each `SimOutput`, waits for the driver's `robot/command` for that state, and
//! steps the sim with it.

use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Publisher, RawPublisher, Receiver, Shutdown};
use comanip_protocol::msgs::{
    DriverFault, DriverMode, DriverStatus, ImpedancePlan, ImpedanceStep, RobotCommand, RobotState,
    SensingFault, SensingStatus,
};
use comanip_protocol::ros::{Header, Point, Pose, Quaternion, Time, Twist, Vector3, Wrench, WrenchStamped};
use comanip_protocol::streams;
use comanip_sim::{Scenario, Sim, SimOutput};

struct Cell {
    bus: Bus,
    shutdown: Shutdown,
    threads: Vec<std::thread::JoinHandle<()>>,
    sim: Sim,
    command: comanip_sim::RobotCommand,
    ft: Publisher<WrenchStamped>,
    ft_raw: RawPublisher,
    wrench_raw: RawPublisher,
    state: Publisher<RobotState>,
    plan: Publisher<ImpedancePlan>,
    commands: Receiver<RobotCommand>,
    wrenches: Receiver<WrenchStamped>,
    statuses: Receiver<DriverStatus>,
    sensing_statuses: Receiver<SensingStatus>,
    /// Every driver status received, in order.
    log: Vec<DriverStatus>,
    sequence: u64,
    sensing_live: bool,
    missed_commands: u64,
    last: Option<SimOutput>,
    /// Steps whose raw sample is replaced by a NaN payload.
    poison_ft: std::ops::Range<u64>,
    /// Steps with no raw sample; instead the harness publishes a compensated wrench stamped 2 ms before the
    /// state (fresh, but never the wrench of the state's instant).
    lagging_wrench: std::ops::Range<u64>,
    /// Steps after which the harness waits for a driver status of that step, so the status log resolves the
    /// mode to a step.
    sync_status: std::ops::Range<u64>,
}

fn state_msg(out: &SimOutput, sequence: u64) -> RobotState {
    let r = &out.robot;
    RobotState {
        header: Header::new(Time::from_nanos(out.time_ns()), "base"),
        pose: Pose {
            position: Point::from_array(r.position),
            orientation: Quaternion::from_array(r.orientation),
        },
        twist: Twist {
            linear: Vector3::from_array(r.linear_velocity),
            angular: Vector3::from_array(r.angular_velocity),
        },
        sequence,
    }
}

/// A valid `WrenchStamped` payload with force.x replaced by NaN.
fn nan_wrench_payload(stamp_ns: u64) -> Vec<u8> {
    let sentinel = 12345.678_f64;
    let msg = WrenchStamped {
        header: Header::new(Time::from_nanos(stamp_ns), "sensor"),
        wrench: Wrench::from_array([sentinel, 0.0, 0.0, 0.0, 0.0, 0.0]),
    };
    let mut bytes = comanip_protocol::encode(&msg).expect("valid");
    let pattern = sentinel.to_le_bytes();
    let at = bytes
        .windows(8)
        .position(|w| w == pattern)
        .expect("sentinel in payload");
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    bytes
}

impl Cell {
    fn start(scenario: &str, driver: comanip_driver::Config) -> Self {
        let bus = Bus::open(&ConnectArgs::in_process()).expect("bus");
        let shutdown = Shutdown::new();
        let mut threads = Vec::new();
        {
            let (bus, shutdown) = (bus.clone(), shutdown.clone());
            threads.push(std::thread::spawn(move || {
                comanip_sensing::run(&bus, &comanip_sensing::Config::default(), &shutdown)
                    .expect("sensing runs");
            }));
        }
        {
            let (bus, shutdown) = (bus.clone(), shutdown.clone());
            threads.push(std::thread::spawn(move || {
                comanip_driver::run(&bus, &driver, &shutdown).expect("driver runs");
            }));
        }
        let sim = Sim::new(Scenario::builtin(scenario).expect("scenario")).expect("sim");
        let command = sim.initial_command();
        let cell = Self {
            ft: bus.publisher(&streams::FT_RAW).expect("pub"),
            ft_raw: bus.raw_publisher(&streams::FT_RAW.info()).expect("pub"),
            wrench_raw: bus.raw_publisher(&streams::SENSING_WRENCH.info()).expect("pub"),
            state: bus.publisher(&streams::ROBOT_STATE).expect("pub"),
            plan: bus.publisher(&streams::PLANNER_PLAN).expect("pub"),
            commands: bus.channel(&streams::ROBOT_COMMAND, 1024).expect("sub"),
            wrenches: bus.channel(&streams::SENSING_WRENCH, 4096).expect("sub"),
            statuses: bus.channel(&streams::DRIVER_STATUS, 100_000).expect("sub"),
            sensing_statuses: bus.channel(&streams::SENSING_STATUS, 1000).expect("sub"),
            bus,
            shutdown,
            threads,
            sim,
            command,
            log: Vec::new(),
            sequence: 0,
            sensing_live: false,
            missed_commands: 0,
            last: None,
            poison_ft: 0..0,
            lagging_wrench: 0..0,
            sync_status: 0..0,
        };
        // Let both nodes declare their subscriptions before the first sample.
        std::thread::sleep(Duration::from_millis(300));
        cell
    }

    /// One lockstep step: sim, publish raw and (once sensing answered) state, wait for the command.
    fn step(&mut self) -> &SimOutput {
        let out = self.sim.step(&self.command);
        let t = out.time_ns();
        if self.poison_ft.contains(&out.step) {
            self.ft_raw.put(&nan_wrench_payload(t)).expect("put");
        } else if self.lagging_wrench.contains(&out.step) {
            let old = WrenchStamped {
                header: Header::new(Time::from_nanos(t.saturating_sub(2_000_000)), "base"),
                wrench: Wrench::default(),
            };
            let bytes = comanip_protocol::encode(&old).expect("valid");
            self.wrench_raw.put(&bytes).expect("put");
        } else {
            let raw = WrenchStamped {
                header: Header::new(Time::from_nanos(t), "sensor"),
                wrench: Wrench::from_array(out.ft_raw),
            };
            self.ft.put(&raw).expect("put");
            // Sensing runs beside the driver at the sensor rate: let its wrench for this sample arrive first,
            // as on a real cell where both streams are 1 kHz.
            if self.sensing_live {
                let deadline = Instant::now() + Duration::from_millis(50);
                while let Some(w) = self
                    .wrenches
                    .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                {
                    if w.message.header.stamp.as_nanos() >= t {
                        break;
                    }
                }
            } else {
                while self.wrenches.try_recv().is_some() {
                    self.sensing_live = true;
                }
            }
        }
        self.sequence += 1;
        self.state.put(&state_msg(&out, self.sequence)).expect("put");
        let deadline = Instant::now() + Duration::from_millis(200);
        let mut answered = false;
        while let Some(c) = self
            .commands
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            if c.message.header.stamp.as_nanos() == t {
                let m = &c.message;
                self.command = comanip_sim::RobotCommand {
                    position: m.pose.position.to_array(),
                    orientation: m.pose.orientation.to_array(),
                    linear_velocity: m.twist.linear.to_array(),
                    angular_velocity: m.twist.angular.to_array(),
                };
                answered = true;
                break;
            }
        }
        if !answered {
            self.missed_commands += 1;
        }
        while let Some(s) = self.statuses.try_recv() {
            self.log.push(s.message);
        }
        if self.sync_status.contains(&out.step) {
            let deadline = Instant::now() + Duration::from_millis(100);
            while self.log.last().is_none_or(|s| s.header.stamp.as_nanos() < t) {
                let Some(s) = self
                    .statuses
                    .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                else {
                    break;
                };
                self.log.push(s.message);
            }
        }
        self.last = Some(out);
        self.last.as_ref().expect("just set")
    }

    fn run_for(&mut self, seconds: f64) {
        let steps = (seconds * 1000.0).round() as u64;
        for _ in 0..steps {
            self.step();
        }
    }

    fn now_ns(&self) -> u64 {
        self.last.as_ref().map_or(0, |o| o.time_ns())
    }

    /// Statuses received so far, after waiting `wait` for stragglers.
    fn drain_statuses(&mut self, wait: Duration) {
        std::thread::sleep(wait);
        while let Some(s) = self.statuses.try_recv() {
            self.log.push(s.message);
        }
    }

    fn publish_plan(&mut self, id: u64, valid_for: f64) {
        let step = ImpedanceStep {
            force_reference: Wrench::default(),
            mass: [20.0, 20.0, 20.0, 0.5, 0.5, 0.5],
            damping: [1500.0, 1500.0, 1500.0, 10.0, 10.0, 10.0],
        };
        let mut plan = ImpedancePlan {
            plan_id: id,
            step_dt: 0.05,
            valid_for,
            steps: vec![step; 5],
            ..ImpedancePlan::default()
        };
        plan.header = Header::new(Time::from_nanos(self.now_ns()), "base");
        self.plan.put(&plan).expect("put");
    }

    fn stop(mut self) -> Vec<DriverStatus> {
        self.shutdown.trigger();
        for t in self.threads.drain(..) {
            t.join().expect("node thread");
        }
        let _ = &self.bus;
        self.log
    }
}

fn fast_status() -> comanip_driver::Config {
    let mut config = comanip_driver::Config::default();
    // One status per wall millisecond resolves the mode in sim time to a few steps.
    config.timing.status_rate_hz = 1000.0;
    // The harness thread shares 2 cores with two nodes and zenoh: do not stop on a scheduling hiccup.
    config.timing.state_timeout_s = 0.5;
    // The lockstep harness may run slower than real time here: plans expire by their validity on the robot
    // clock in these tests, not by the wall-clock watchdog (its own test is in tests/safety.rs).
    config.timing.plan_silent_s = 10.0;
    config
}

#[test]
fn without_a_plan_the_person_moves_the_tool_at_the_safe_impedance() {
    let mut cell = Cell::start("contact-soft", fast_status());
    let z0 = cell.sim.robot_state().position[2];
    cell.run_for(3.0);
    let out = cell.last.clone().expect("stepped");
    let z = out.robot.position[2];
    let missed = cell.missed_commands;
    cell.drain_statuses(Duration::from_millis(50));
    let log = cell.stop();
    assert!(missed < 10, "{missed} commands missed");
    // The person pulls the hand 9 cm down; at 600 Ns/m the tool follows (and reaches the table at z = 0.46).
    assert!(z0 - z > 0.03, "the tool moved from {z0} to {z}");
    let late: Vec<_> = log
        .iter()
        .filter(|s| s.header.stamp.as_nanos() > 1_000_000_000)
        .collect();
    assert!(!late.is_empty(), "statuses arrive");
    for s in &late {
        assert_eq!(s.mode, DriverMode::Fallback, "{s:?}");
        assert_eq!(s.mass[0], 10.0);
        assert_eq!(s.damping[2], 600.0);
        assert!(s.has_fault(DriverFault::NoPlan));
    }
    let timing = late.last().expect("some").timing;
    assert!(timing.compute_p50_us > 0.0);
    eprintln!(
        "driver node in lockstep: tick+publish compute p50 {:.1} us, p99 {:.1} us; period p50 {:.0} us, p99 {:.0} us, max {:.0} us; overruns {}",
        timing.compute_p50_us,
        timing.compute_p99_us,
        timing.period_p50_us,
        timing.period_p99_us,
        timing.period_max_us,
        timing.overruns
    );
}

#[test]
fn a_plan_that_stops_coming_falls_back_within_50_ms() {
    let mut cell = Cell::start("contact-soft", fast_status());
    cell.run_for(0.5);
    let mut last_expiry = 0;
    for id in 1..=20u64 {
        cell.publish_plan(id, 0.2);
        last_expiry = cell.now_ns() + 200_000_000;
        cell.run_for(0.05);
    }
    let expiry_step = last_expiry / 1_000_000;
    cell.sync_status = expiry_step - 20..expiry_step + 60;
    cell.run_for(0.5);
    cell.drain_statuses(Duration::from_millis(50));
    let log = cell.stop();
    let mpc: Vec<_> = log.iter().filter(|s| s.mode == DriverMode::Mpc).collect();
    assert!(!mpc.is_empty(), "the plan was rendered");
    assert!(mpc.iter().all(|s| s.header.stamp.as_nanos() <= last_expiry));
    assert!(
        mpc.iter().any(|s| s.mass[0] > 15.0),
        "mass ramped towards the plan's 20 kg"
    );
    let fallback = log
        .iter()
        .find(|s| s.header.stamp.as_nanos() > last_expiry && s.mode == DriverMode::Fallback)
        .expect("fallback after expiry");
    let delay_ms = (fallback.header.stamp.as_nanos() - last_expiry) as f64 / 1e6;
    assert!(delay_ms <= 50.0, "fallback {delay_ms} ms after expiry");
    // The status before it (synchronised per step around the expiry) was still the plan's.
    let before = log
        .iter()
        .rev()
        .find(|s| s.header.stamp.as_nanos() <= last_expiry)
        .expect("a status before expiry");
    assert_eq!(before.mode, DriverMode::Mpc);
    assert!(fallback.has_fault(DriverFault::PlanExpired));
    let end = log.last().expect("statuses");
    assert_eq!(end.plans_accepted, 20);
    assert_eq!(end.mode, DriverMode::Fallback);
    eprintln!("fallback {delay_ms:.1} ms of sim time after expiry");
}

#[test]
fn a_change_of_mode_is_reported_at_once_not_at_the_status_rate() {
    let mut config = fast_status();
    // Two statuses a second: without a report on the change the fallback could show up to 500 ms late.
    config.timing.status_rate_hz = 2.0;
    let mut cell = Cell::start("contact-soft", config);
    cell.run_for(0.3);
    cell.publish_plan(1, 0.1);
    let expiry = cell.now_ns() + 100_000_000;
    // The sim waits (its clock stands still) while the plan travels to the driver: on a loaded machine it
    // could otherwise arrive after its 100 ms of validity and never be rendered.
    std::thread::sleep(Duration::from_millis(100));
    cell.run_for(0.3);
    cell.drain_statuses(Duration::from_millis(50));
    let log = cell.stop();
    let first_mpc = log
        .iter()
        .find(|s| s.mode == DriverMode::Mpc)
        .expect("the plan was rendered and reported");
    let fallback = log
        .iter()
        .find(|s| s.header.stamp.as_nanos() > expiry && s.mode == DriverMode::Fallback)
        .expect("fallback after expiry");
    let delay_ms = (fallback.header.stamp.as_nanos() - expiry) as f64 / 1e6;
    assert!(delay_ms <= 2.0, "fallback reported {delay_ms} ms after expiry");
    assert!(fallback.has_fault(DriverFault::PlanExpired));
    // Only the changes and the periodic reports: no status per tick.
    assert!(log.len() < 10, "{} statuses in 0.6 s at 2 Hz", log.len());
    eprintln!(
        "at 2 Hz status: MPC reported at {:.3} s, fallback {delay_ms:.1} ms after expiry",
        first_mpc.header.stamp.as_nanos() as f64 * 1e-9
    );
}

#[test]
fn nan_wrench_makes_the_driver_hold_and_report_it() {
    let mut cell = Cell::start("contact-soft", fast_status());
    cell.run_for(1.0);
    let start = cell.sim.steps();
    cell.poison_ft = start + 1..start + 101;
    cell.sync_status = start + 1..start + 101;
    cell.run_for(0.1);
    // A NaN straight on the driver's input stream as well.
    let t = cell.now_ns();
    cell.wrench_raw.put(&nan_wrench_payload(t)).expect("put");
    cell.run_for(0.3);
    // Sensing reports at 10 Hz (wall clock): wait for a report after the poisoned samples.
    cell.drain_statuses(Duration::from_millis(250));
    let mut sensing_faults = Vec::new();
    while let Some(s) = cell.sensing_statuses.try_recv() {
        sensing_faults.push(s.message);
    }
    let log = cell.stop();
    let from = (start + 10) * 1_000_000;
    let to = (start + 100) * 1_000_000;
    let during: Vec<_> = log
        .iter()
        .filter(|s| (from..=to).contains(&s.header.stamp.as_nanos()))
        .collect();
    assert!(!during.is_empty());
    for s in &during {
        assert_eq!(s.mode, DriverMode::Hold, "{s:?}");
        assert!(s.has_fault(DriverFault::WrenchStale), "{:?}", s.faults);
    }
    assert!(log.iter().any(|s| s.has_fault(DriverFault::WrenchDecodeRejected)));
    let end = log.last().expect("statuses");
    assert_eq!(end.mode, DriverMode::Fallback, "recovers once the wrench is back");
    assert!(end.wrench_stale >= 90);
    assert!(
        sensing_faults
            .iter()
            .any(|s| s.has_fault(SensingFault::DecodeRejected) && s.rejected >= 100),
        "sensing reports the rejected samples"
    );
}

/// Both command paths close the lockstep loop; prints the lockstep rate of each (wall clock, shared 2-core VM).
#[test]
fn both_command_paths_close_the_loop() {
    for thread in [false, true] {
        let mut config = fast_status();
        config.timing.command_thread = thread;
        let mut cell = Cell::start("contact-soft", config);
        cell.run_for(0.3);
        // The last steps wait for their status, so the log shows the mode whatever the scheduling.
        cell.sync_status = 1290..1300;
        let start = Instant::now();
        cell.run_for(1.0);
        let rate = 1000.0 / start.elapsed().as_secs_f64();
        let missed = cell.missed_commands;
        cell.drain_statuses(Duration::from_millis(20));
        let log = cell.stop();
        assert!(missed < 10, "command_thread = {thread}: {missed} commands missed");
        assert!(log.iter().any(|s| s.mode == DriverMode::Fallback));
        eprintln!(
            "command_thread = {thread}: lockstep {rate:.0} steps/s (sim + sensing + driver + bus), {missed} missed"
        );
    }
}

#[test]
fn silent_robot_state_stops_the_driver_and_it_resumes() {
    let mut config = fast_status();
    config.timing.state_timeout_s = 0.02;
    let mut cell = Cell::start("contact-soft", config);
    cell.run_for(0.3);
    // The robot goes silent for 100 ms of wall clock.
    std::thread::sleep(Duration::from_millis(100));
    cell.drain_statuses(Duration::from_millis(10));
    let stopped = cell
        .log
        .iter()
        .rev()
        .find(|s| s.mode == DriverMode::Stopped)
        .cloned()
        .expect("a stopped status");
    assert!(stopped.state_stale >= 1);
    assert!(stopped.has_fault(DriverFault::StateStale), "{:?}", stopped.faults);
    let missed_before = cell.missed_commands;
    cell.run_for(0.3);
    let missed = cell.missed_commands - missed_before;
    let end_ns = cell.now_ns();
    cell.drain_statuses(Duration::from_millis(20));
    let log = cell.stop();
    // Commanding again: every state of the resumed stretch was answered with a command.
    assert!(missed < 10, "{missed} commands missed after resuming");
    // The change of mode out of Stopped is reported at once (how many statuses follow depends on how fast the
    // lockstep runs in wall time, at one per wall millisecond). No plan was sent, so the driver resumes in
    // fallback, and it does not stop again while the states keep coming (it stops once more when the harness
    // stops stepping, stamped with the last state: look before that).
    let after: Vec<_> = log
        .iter()
        .filter(|s| s.header.stamp.as_nanos() > stopped.header.stamp.as_nanos())
        .collect();
    let first = after
        .iter()
        .find(|s| s.mode != DriverMode::Stopped)
        .unwrap_or_else(|| panic!("no status out of Stopped after resuming: {after:?}"));
    assert_eq!(first.mode, DriverMode::Fallback, "{first:?}");
    let stopped_again: Vec<_> = after
        .iter()
        .filter(|s| s.header.stamp.as_nanos() < end_ns && s.mode == DriverMode::Stopped)
        .collect();
    assert!(
        stopped_again.is_empty(),
        "stopped while states kept coming: {stopped_again:?}"
    );
}

#[test]
fn ticks_whose_wrench_never_comes_are_counted_late() {
    let mut cell = Cell::start("contact-soft", fast_status());
    cell.run_for(0.3);
    let start = cell.now_ns() / 1_000_000 + 1;
    cell.lagging_wrench = start..start + 200;
    cell.run_for(0.2);
    let end_ns = cell.now_ns();
    cell.drain_statuses(Duration::from_millis(20));
    let log = cell.stop();
    let before = log
        .iter()
        .filter(|s| s.header.stamp.as_nanos() < start * 1_000_000)
        .map(|s| s.wrench_late)
        .max()
        .unwrap_or(0);
    let last = log
        .iter()
        .rev()
        .find(|s| s.header.stamp.as_nanos() <= end_ns)
        .expect("statuses");
    eprintln!(
        "wrench_late: {before} before the lagging wrench, {} at its end",
        last.wrench_late
    );
    // Each of the 200 ticks waited timing.wrench_sync_s for a wrench of its instant that never came.
    assert!(
        last.wrench_late - before >= 180,
        "{} late ticks counted over 200 (from {before})",
        last.wrench_late - before
    );
    assert!(
        log.iter()
            .filter(|s| s.header.stamp.as_nanos() > start * 1_000_000)
            .any(|s| s.has_fault(DriverFault::WrenchLate)),
        "no wrench_late fault reported"
    );
    // A count, never going down.
    assert!(log.windows(2).all(|w| w[1].wrench_late >= w[0].wrench_late));
}
