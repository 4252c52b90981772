//! End to end: the whole cell with every service in its own OS process (`comanip run <service>`), talking over
//! Zenoh through a `comanip router`, the sim in lockstep. This process watches the cell on the bus (the
//! [`comanip_cell::Monitor`] plus its own subscriptions) and checks what the paper's cell must do: find the
//! person's goal and insert the peg, keep contact on a stiff surface, fall back safely when the planner dies, and
//! hold when the wrench turns to NaN.
//!
//! Needs the release binary: `cargo build --release -p comanip` first (it is looked up beside this test's
//! executable). Each test has its own router and cell name, but the cells run one at a time ([`ONE_CELL`]): six
//! cells of seven processes each at once starved a 2-core machine, whose driver then stopped on stale states and
//! the stiff-contact test lost its contact.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs};
use comanip_cell::{Monitor, Summary};
use comanip_protocol::msgs::{DriverMode, RobotCommand};
use comanip_protocol::ros::{Header, Time, Wrench, WrenchStamped};
use comanip_protocol::{decode, encode, streams};
use comanip_tests::{Proc, comanip, router};

/// Right hole centre of sim/scenarios/peg-in-hole.toml (`environment.centers_m[1]`), m.
const RIGHT_HOLE_XY: [f64; 2] = [0.78, 0.0];
/// Flange height below which the peg is in the hole: plate top 0.30 m + the peg's end 0.11 m below the flange.
const PEG_IN_HOLE_Z: f64 = 0.41;
/// Driver `limits.max_acceleration_m_s2` (services/driver/driver.toml), m/s^2.
const MAX_ACCELERATION: f64 = 2.0;
/// Driver `limits.max_angular_acceleration_rad_s2`, rad/s^2.
const MAX_ANGULAR_ACCELERATION: f64 = 5.0;
/// ISO/TS 15066 transient contact limit for the hand, N: the contact force the cell must stay below.
const HAND_FORCE_LIMIT_N: f64 = 140.0;

/// Held by each [`Cell`] while it lives: one cell of this test binary runs at a time.
static ONE_CELL: Mutex<()> = Mutex::new(());

/// One cell: a router, a bus in this process, the service processes and their config/log directory.
struct Cell {
    name: String,
    endpoint: String,
    dir: tempfile::TempDir,
    bus: Bus,
    procs: BTreeMap<&'static str, Proc>,
    _router: Proc,
    // Last, so that it is released after the processes are gone (a failed test's panic poisons it; the next
    // cell takes it all the same).
    _one_cell: std::sync::MutexGuard<'static, ()>,
}

impl Cell {
    fn new(name: &str) -> Self {
        let one_cell = ONE_CELL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let (router, endpoint) = router();
        let bus = Bus::open(&ConnectArgs {
            connect: vec![endpoint.clone()],
            cell: name.into(),
            ..Default::default()
        })
        .expect("open the test's bus");
        Self {
            name: name.into(),
            endpoint,
            dir: tempfile::tempdir().expect("temp dir"),
            bus,
            procs: BTreeMap::new(),
            _router: router,
            _one_cell: one_cell,
        }
    }

    fn path(&self, file: &str) -> PathBuf {
        self.dir.path().join(file)
    }

    /// Starts `service` in its own process, `comanip run <service> [--config FILE]` (without a config, the
    /// documented defaults); its stderr goes to `<dir>/<service>.log`.
    fn spawn(&mut self, service: &'static str, config: &str) {
        let log = std::fs::File::create(self.path(&format!("{service}.log"))).expect("log file");
        let mut c = comanip(&self.endpoint, &self.name);
        c.arg("run").arg(service);
        if !config.is_empty() {
            let config_path = self.path(&format!("{service}.toml"));
            std::fs::write(&config_path, config).expect("write config");
            c.arg("--config").arg(&config_path);
        }
        c.stdin(Stdio::null());
        c.current_dir(self.dir.path()).stdout(Stdio::null()).stderr(log);
        if let Some(mut old) = self.procs.insert(service, Proc::spawn(&mut c)) {
            old.kill();
        }
    }

    fn kill(&mut self, service: &str) {
        if let Some(mut p) = self.procs.remove(service) {
            p.kill();
        }
    }

    fn log(&self, service: &str) -> String {
        std::fs::read_to_string(self.path(&format!("{service}.log"))).unwrap_or_default()
    }

    /// Waits until every service in `names` has its liveliness token up.
    fn wait_alive(&self, names: &[&str], timeout: Duration) {
        let deadline = Instant::now() + timeout;
        loop {
            let alive = self
                .bus
                .alive_services(Duration::from_millis(200))
                .unwrap_or_default();
            if names.iter().all(|n| alive.iter().any(|a| a == n)) {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "services {names:?} not all alive after {timeout:?}: alive {alive:?}; logs:\n{}",
                names
                    .iter()
                    .map(|n| format!("--- {n}\n{}", self.log(n)))
                    .collect::<String>()
            );
        }
    }

    /// Starts sensing, intent, ergonomics, planner and driver with `model`, waits for their tokens.
    fn start_services(&mut self, model: &Path, planner_extra: &str, driver_config: &str) {
        let model = model.display().to_string();
        self.spawn("sensing", "");
        self.spawn("intent", &format!("model = {model:?}\n"));
        self.spawn("ergonomics", "");
        self.spawn("planner", &planner_config(&model, planner_extra));
        self.spawn("driver", driver_config);
        self.wait_alive(
            &["sensing", "intent", "ergonomics", "planner", "driver"],
            Duration::from_secs(20),
        );
        // Subscriptions are declared with the tokens; give the routes a moment to settle.
        std::thread::sleep(Duration::from_millis(300));
    }

    /// Starts the sim (lockstep, at most 1.5x real time so the planner process keeps up).
    fn start_sim(&mut self, scenario: &str, duration_s: Option<f64>) {
        let mut config = format!("scenario = {scenario:?}\nmax_speed = 1.5\n");
        if let Some(d) = duration_s {
            config.push_str(&format!("duration_s = {d}\n"));
        }
        self.spawn("sim", &config);
    }

    /// Waits for the sim process to end (the scenario is over), then lets the last messages arrive.
    fn wait_sim(&mut self, timeout: Duration) {
        let sim = self.procs.get_mut("sim").expect("sim started");
        let status = sim.wait_timeout(timeout);
        assert!(
            status.is_some_and(|s| s.success()),
            "sim did not finish within {timeout:?} (status {status:?}); log:\n{}",
            self.log("sim")
        );
        std::thread::sleep(Duration::from_millis(300));
    }
}

fn planner_config(model: &str, extra: &str) -> String {
    format!("model = {model:?}\n{extra}\n")
}

fn write_bundled_model(cell: &Cell) -> PathBuf {
    let path = cell.path("peg-in-hole.model.json");
    std::fs::write(
        &path,
        comanip_cell::bundled_model("peg-in-hole").expect("bundled peg-in-hole model"),
    )
    .expect("write model");
    path
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The latest sim clock, s (0 before the first tick).
fn sim_clock(bus: &Bus) -> (Arc<Mutex<f64>>, comanip_bus::Subscription) {
    let now = Arc::new(Mutex::new(0.0));
    let n = now.clone();
    let sub = bus
        .subscribe(&streams::SIM_CLOCK, move |r| {
            *n.lock().unwrap() = r.message.clock.as_secs_f64();
        })
        .expect("subscribe sim/clock");
    (now, sub)
}

/// A robot state's stamp (s) and tool position (m).
type StampedPosition = (f64, [f64; 3]);

/// Every driver status as (stamp s, mode, faults).
type StatusLog = Arc<Mutex<Vec<(f64, DriverMode, Vec<String>)>>>;

fn status_log(bus: &Bus) -> (StatusLog, comanip_bus::Subscription) {
    let log: StatusLog = Arc::default();
    let l = log.clone();
    let sub = bus
        .subscribe(&streams::DRIVER_STATUS, move |r| {
            let m = r.message;
            l.lock()
                .unwrap()
                .push((m.header.stamp.as_secs_f64(), m.mode, m.faults));
        })
        .expect("subscribe driver/status");
    (log, sub)
}

/// Every robot command, decoded here from the raw payload so that a command the bus would refuse (a NaN) is
/// counted instead of silently dropped.
#[derive(Default)]
struct CommandLog {
    commands: Vec<RobotCommand>,
    undecodable: u64,
}

fn command_log(bus: &Bus) -> (Arc<Mutex<CommandLog>>, comanip_bus::Subscription) {
    let log: Arc<Mutex<CommandLog>> = Arc::default();
    let l = log.clone();
    let sub = bus
        .subscribe_raw(&bus.key(&streams::ROBOT_COMMAND), move |s| {
            let mut g = l.lock().unwrap();
            match decode::<RobotCommand>(&s.payload) {
                Ok(c) => g.commands.push(c),
                Err(_) => g.undecodable += 1,
            }
        })
        .expect("subscribe robot/command");
    (log, sub)
}

/// Asserts test (1)'s figures on a peg-in-hole run's summary; with `belief_held`, also that the belief in the
/// last goal is >= 0.9 at the end (the bundled model; a model fitted in the test from one demonstration per goal
/// is not held to it).
fn check_peg_in_hole(summary: &Summary, belief_held: bool) {
    eprintln!("{summary}");
    for goal in ["left", "right"] {
        let seg = summary
            .segments
            .iter()
            .find(|s| s.goal == goal)
            .unwrap_or_else(|| panic!("no `{goal}` segment in {:?}", summary.segments));
        eprintln!(
            "peg-in-hole: goal {goal} from {:.2} s: belief >= 0.9 after {:?} s, belief at end {:.3}",
            seg.start_s, seg.time_to_belief_90_s, seg.belief_at_end
        );
        let t = seg
            .time_to_belief_90_s
            .unwrap_or_else(|| panic!("belief in `{goal}` never reached 0.9"));
        assert!(
            t <= 3.0,
            "belief in `{goal}` reached 0.9 only {t:.2} s after the person headed for it (limit 3 s)"
        );
    }
    if belief_held {
        let last = summary.segments.last().expect("segments");
        assert!(
            last.belief_at_end >= 0.9,
            "belief in `{}` at the end of the run {:.3} (the peg is in its hole; needs >= 0.9)",
            last.goal,
            last.belief_at_end
        );
    }
    let p = summary.tool_position;
    let dxy = ((p[0] - RIGHT_HOLE_XY[0]).powi(2) + (p[1] - RIGHT_HOLE_XY[1]).powi(2)).sqrt();
    eprintln!(
        "peg-in-hole: final flange position [{:.4}, {:.4}, {:.4}] m, {:.1} mm from the right hole's axis, \
         z limit {PEG_IN_HOLE_Z} m; {} plans",
        p[0],
        p[1],
        p[2],
        dxy * 1e3,
        summary.plans
    );
    assert!(summary.plans > 100, "only {} plans", summary.plans);
    assert!(
        dxy <= 0.015,
        "tool ends {:.1} mm from the right hole's axis (limit 15 mm)",
        dxy * 1e3
    );
    assert!(
        p[2] < PEG_IN_HOLE_Z,
        "flange ends at z = {:.3} m: the peg is not in the hole (needs z < {PEG_IN_HOLE_Z} m)",
        p[2]
    );
}

/// Runs peg-in-hole on `model` (None: the bundled model) in a multi-process cell and checks it; prints when the
/// peg first went into the right hole, so the logs show the margin to the scenario's end (20 s).
fn peg_in_hole_run(cell_name: &str, model: Option<PathBuf>) {
    let mut cell = Cell::new(cell_name);
    let bundled = model.is_none();
    let model = model.unwrap_or_else(|| write_bundled_model(&cell));
    cell.start_services(&model, "", "");
    let monitor = Monitor::start(&cell.bus).expect("monitor");
    let inserted_at: Arc<Mutex<Option<f64>>> = Arc::default();
    let i = inserted_at.clone();
    let _state_sub = cell
        .bus
        .subscribe(&streams::ROBOT_STATE, move |r| {
            let p = r.message.pose.position.to_array();
            let dxy = ((p[0] - RIGHT_HOLE_XY[0]).powi(2) + (p[1] - RIGHT_HOLE_XY[1]).powi(2)).sqrt();
            if p[2] < PEG_IN_HOLE_Z && dxy < 0.015 {
                i.lock()
                    .unwrap()
                    .get_or_insert(r.message.header.stamp.as_secs_f64());
            }
        })
        .expect("subscribe robot/state");
    cell.start_sim("peg-in-hole", None);
    cell.wait_sim(Duration::from_secs(120));
    eprintln!(
        "peg-in-hole ({cell_name}): peg first in the right hole at {:?} s of 20 s",
        *inserted_at.lock().unwrap()
    );
    check_peg_in_hole(&monitor.summary(), bundled);
}

#[test]
fn peg_in_hole_finds_the_goal_and_inserts_the_peg() {
    peg_in_hole_run("e2e-peg", None);
}

#[test]
fn teach_fit_run_peg_in_hole_on_the_fitted_model() {
    let work = tempfile::tempdir().expect("temp dir");
    let (_router, endpoint) = router();
    let demos = work.path().join("demos");
    let model = work.path().join("model.json");
    teach_and_fit(&endpoint, "e2e-teach-peg", "peg-in-hole", 1, &demos, &model);
    peg_in_hole_run("e2e-fitted-peg", Some(model));
}

/// `comanip teach` then `comanip fit`, both must succeed.
fn teach_and_fit(endpoint: &str, cell: &str, scenario: &str, demos: u32, dir: &Path, model: &Path) {
    let started = Instant::now();
    let out = comanip(endpoint, cell)
        .args(["teach", "--scenario", scenario, "--demos"])
        .arg(demos.to_string())
        .args(["--duration", "6", "--out"])
        .arg(dir)
        .output()
        .expect("run comanip teach");
    assert!(
        out.status.success(),
        "comanip teach failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = comanip(endpoint, cell)
        .arg("fit")
        .arg(dir)
        .arg("--out")
        .arg(model)
        .output()
        .expect("run comanip fit");
    assert!(
        out.status.success(),
        "comanip fit failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!(
        "teach + fit ({scenario}, {demos} demos per goal): {:.1} s\n{}",
        started.elapsed().as_secs_f64(),
        String::from_utf8_lossy(&out.stdout)
    );
}

/// Why it holds contact under load: on the 126 N/mm table the admittance is well damped only with
/// `D >= 2 zeta sqrt(M K_e)` (eq. 20, about 2700 Ns/m at 10 kg), which the planner's plans raise the damping
/// towards; a starved planner whose plan expires used to hand the contact to the fallback's 600 Ns/m (zeta 0.27),
/// which chatters off the table. The driver's fallback now keeps the plan's higher damping
/// (`fallback.keep_plan_damping`), so a late plan costs at most a stiffer feel, not the contact.
#[test]
fn contact_stiff_well_damped_keeps_contact_below_the_force_limit() {
    let mut cell = Cell::new("e2e-stiff");
    let demos = cell.path("demos");
    let model = cell.path("contact-stiff.model.json");
    teach_and_fit(
        &cell.endpoint,
        "e2e-stiff-teach",
        "contact-stiff",
        2,
        &demos,
        &model,
    );
    cell.start_services(&model, "[mpc.well_damped]\nenabled = true\n", "");
    let monitor = Monitor::start(&cell.bus).expect("monitor");
    cell.start_sim("contact-stiff", None);
    cell.wait_sim(Duration::from_secs(40));
    let s = monitor.summary();
    eprintln!("{s}");
    eprintln!(
        "contact-stiff (well-damped on): first contact {:?} s, {} losses after, peak contact force {:.1} N \
         (limit {HAND_FORCE_LIMIT_N} N), RMS {:.1} N, {} plans",
        s.first_contact_s, s.contact_losses, s.peak_contact_force_n, s.rms_contact_force_n, s.plans
    );
    assert!(s.plans > 100, "only {} plans", s.plans);
    assert!(s.first_contact_s.is_some(), "the tool never touched the table");
    assert_eq!(s.contact_losses, 0, "contact was lost after the first touch");
    assert!(
        s.peak_contact_force_n < HAND_FORCE_LIMIT_N,
        "peak contact force {:.1} N >= {HAND_FORCE_LIMIT_N} N",
        s.peak_contact_force_n
    );
}

/// Consecutive commands that change velocity faster than the driver's acceleration limits: the worst excess over
/// the limit (m/s, rad/s; <= 0: within) and a line per violation.
fn velocity_steps(commands: &[RobotCommand]) -> (f64, f64, Vec<String>) {
    let mut worst_lin = f64::NEG_INFINITY;
    let mut worst_ang = f64::NEG_INFINITY;
    let mut violations = Vec::new();
    for w in commands.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dt = b.header.stamp.as_secs_f64() - a.header.stamp.as_secs_f64();
        // The driver integrates at most timing.max_dt_s = 0.02 s in one tick.
        let dt = dt.clamp(0.0, 0.02);
        let (va, vb) = (a.twist.to_array(), b.twist.to_array());
        let dv = norm3([vb[0] - va[0], vb[1] - va[1], vb[2] - va[2]]);
        let dw = norm3([vb[3] - va[3], vb[4] - va[4], vb[5] - va[5]]);
        let lin_excess = dv - (MAX_ACCELERATION * dt + 1e-6);
        let ang_excess = dw - (MAX_ANGULAR_ACCELERATION * dt + 1e-6);
        worst_lin = worst_lin.max(lin_excess);
        worst_ang = worst_ang.max(ang_excess);
        if lin_excess > 0.0 || ang_excess > 0.0 {
            violations.push(format!(
                "seq {}->{} t {:.4}->{:.4} s mode {:?}->{:?}: |dv| {dv:.5} m/s, |dw| {dw:.5} rad/s in {dt:.4} s; \
                 v {:?} -> {:?}",
                a.sequence,
                b.sequence,
                a.header.stamp.as_secs_f64(),
                b.header.stamp.as_secs_f64(),
                a.mode,
                b.mode,
                &va[..3],
                &vb[..3]
            ));
        }
    }
    (worst_lin, worst_ang, violations)
}

fn sorted_commands(log: &Mutex<CommandLog>) -> (Vec<RobotCommand>, u64) {
    let g = log.lock().unwrap();
    let mut c = g.commands.clone();
    c.sort_by_key(|c| c.sequence);
    c.dedup_by_key(|c| c.sequence);
    (c, g.undecodable)
}

/// One run checks fallback, recovery and the continuity of the commanded velocity through both switches.
#[test]
fn planner_killed_driver_falls_back_and_recovers_with_continuous_velocity() {
    planner_kill_run("e2e-kill-planner");
}

/// Kills the planner at 5 s of sim time and restarts it 1.5 s later; checks fallback and recovery, and that the
/// commanded velocity never steps beyond the acceleration limits.
fn planner_kill_run(cell_name: &str) {
    let mut cell = Cell::new(cell_name);
    let model = write_bundled_model(&cell);
    // A plan is valid for one MPC step (45 ms) so that its expiry, the driver's only sign of a dead planner,
    // comes within 50 ms of the kill; status at 500 Hz to time the switch to 2 ms.
    cell.start_services(
        &model,
        "valid_for_steps = 1\n",
        "[timing]\nstatus_rate_hz = 500.0\n",
    );
    let (clock, _clock_sub) = sim_clock(&cell.bus);
    let (statuses, _status_sub) = status_log(&cell.bus);
    let (commands, _command_sub) = command_log(&cell.bus);
    cell.start_sim("peg-in-hole", None);

    let wait_sim_time = |t: f64, timeout: Duration| {
        let deadline = Instant::now() + timeout;
        while *clock.lock().unwrap() < t {
            assert!(
                Instant::now() < deadline,
                "sim time stuck at {}",
                clock.lock().unwrap()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    // Kill at 5 s, after the driver has been on plans for a while.
    wait_sim_time(5.0, Duration::from_secs(20));
    let mpc_before = statuses
        .lock()
        .unwrap()
        .iter()
        .filter(|s| s.1 == DriverMode::Mpc)
        .count();
    let fallback_before = statuses
        .lock()
        .unwrap()
        .iter()
        .filter(|s| s.1 == DriverMode::Fallback)
        .count();
    cell.kill("planner");
    let kill_t = *clock.lock().unwrap();
    // Restart it 1.5 s of sim time later.
    wait_sim_time(kill_t + 1.5, Duration::from_secs(10));
    let restart_t = *clock.lock().unwrap();
    let model_s = model.display().to_string();
    cell.spawn("planner", &planner_config(&model_s, "valid_for_steps = 1\n"));
    cell.wait_sim(Duration::from_secs(40));

    let statuses = statuses.lock().unwrap().clone();
    let after_kill: Vec<_> = statuses.iter().filter(|s| s.0 >= kill_t).collect();
    let first_fallback = after_kill
        .iter()
        .find(|s| s.1 == DriverMode::Fallback)
        .map(|s| s.0);
    let back_on_mpc = statuses
        .iter()
        .find(|s| s.0 > restart_t && s.1 == DriverMode::Mpc)
        .map(|s| s.0);
    let (cmds, undecodable) = sorted_commands(&commands);
    let (worst_lin, worst_ang, violations) = velocity_steps(&cmds);
    eprintln!(
        "planner kill: {mpc_before} MPC and {fallback_before} fallback statuses before the kill at sim {kill_t:.3} s; \
         first fallback status at {first_fallback:?} s ({:?} ms after the kill); planner restarted at {restart_t:.3} s, \
         MPC again at {back_on_mpc:?} s ({:?} s after the restart); {} commands checked, {undecodable} undecodable, \
         {} velocity steps beyond the limits, worst excess {worst_lin:.2e} m/s, {worst_ang:.2e} rad/s \
         (<= 0: within)",
        first_fallback.map(|t| (t - kill_t) * 1e3),
        back_on_mpc.map(|t| t - restart_t),
        cmds.len(),
        violations.len()
    );
    assert!(
        mpc_before > 0,
        "the driver was never on MPC plans before the kill"
    );
    let first_fallback = first_fallback.expect("the driver never reported fallback after the planner died");
    assert!(
        first_fallback - kill_t <= 0.05,
        "fallback {:.1} ms after the kill (limit 50 ms)",
        (first_fallback - kill_t) * 1e3
    );
    assert!(
        back_on_mpc.is_some(),
        "the driver did not return to MPC after the planner restarted; planner log:\n{}",
        cell.log("planner")
    );
    assert_eq!(undecodable, 0, "undecodable commands on robot/command");
    assert!(cmds.len() > 10_000, "only {} commands seen", cmds.len());
    assert!(
        violations.is_empty(),
        "{} commanded velocity steps beyond the acceleration limits ({MAX_ACCELERATION} m/s^2, \
         {MAX_ANGULAR_ACCELERATION} rad/s^2); first ones:\n{}",
        violations.len(),
        violations[..violations.len().min(8)].join("\n")
    );
}

/// A WrenchStamped's CDR payload with NaN in force.x (encode refuses NaN, so it is patched in afterwards).
fn nan_wrench_payload(stamp: Time) -> Vec<u8> {
    const SENTINEL: f64 = 12_345.678_9;
    let wrench = WrenchStamped {
        header: Header::new(stamp, "tool"),
        wrench: Wrench::from_array([SENTINEL, 0.0, 0.0, 0.0, 0.0, 0.0]),
    };
    let mut bytes = encode(&wrench).expect("encode a valid wrench");
    let needle = SENTINEL.to_le_bytes();
    let at = bytes
        .windows(8)
        .position(|w| w == needle)
        .expect("force.x in the payload");
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    bytes
}

/// Kills sensing at 3 s and publishes NaN wrenches in its place; checks the driver holds and reports it, that no
/// bad command leaves it, that the commanded pose stays put and that the robot does (the sim latches the pose a
/// hold starts at; re-reading the measured pose on every hold let the person's push walk the robot ~9 mm in
/// 4.5 s, so the bound is the servo's give under the person's 30 N, 0.06 mm, with margin).
#[test]
fn nan_wrench_makes_the_driver_hold_and_the_robot_holds_position() {
    let mut cell = Cell::new("e2e-nan-wrench");
    let model = write_bundled_model(&cell);
    cell.start_services(&model, "", "[timing]\nstatus_rate_hz = 500.0\n");
    let (clock, _clock_sub) = sim_clock(&cell.bus);
    let (statuses, _status_sub) = status_log(&cell.bus);
    let (commands, _command_sub) = command_log(&cell.bus);
    let positions: Arc<Mutex<Vec<StampedPosition>>> = Arc::default();
    let p = positions.clone();
    let _state_sub = cell
        .bus
        .subscribe(&streams::ROBOT_STATE, move |r| {
            let m = r.message;
            p.lock()
                .unwrap()
                .push((m.header.stamp.as_secs_f64(), m.pose.position.to_array()));
        })
        .expect("subscribe robot/state");
    cell.start_sim("peg-in-hole", Some(8.0));

    let deadline = Instant::now() + Duration::from_secs(20);
    while *clock.lock().unwrap() < 3.0 {
        assert!(Instant::now() < deadline, "sim did not reach 3 s");
        std::thread::sleep(Duration::from_millis(1));
    }
    // The sensing process dies; in its place a NaN wrench, stamped with the current sim time, on every tick.
    cell.kill("sensing");
    let inject_t = *clock.lock().unwrap();
    let raw = Arc::new(
        cell.bus
            .raw_publisher(&streams::SENSING_WRENCH.info())
            .expect("raw publisher"),
    );
    let injected = Arc::new(Mutex::new(0u64));
    let (r, n) = (raw.clone(), injected.clone());
    let inject_sub = cell
        .bus
        .subscribe(&streams::SIM_CLOCK, move |m| {
            if r.put(&nan_wrench_payload(m.message.clock)).is_ok() {
                *n.lock().unwrap() += 1;
            }
        })
        .expect("subscribe sim/clock");
    cell.wait_sim(Duration::from_secs(30));
    drop(inject_sub);

    let statuses = statuses.lock().unwrap().clone();
    let after: Vec<_> = statuses.iter().filter(|s| s.0 > inject_t).collect();
    let first_hold = after.iter().find(|s| s.1 == DriverMode::Hold).map(|s| s.0);
    let last = after.last().cloned();
    let faults: Vec<String> = after.iter().flat_map(|s| s.2.iter().cloned()).collect();
    let (cmds, undecodable) = sorted_commands(&commands);
    let non_finite = cmds
        .iter()
        .filter(|c| {
            c.pose
                .position
                .to_array()
                .iter()
                .chain(c.twist.to_array().iter())
                .any(|v| !v.is_finite())
        })
        .count();
    let held_from = first_hold.map_or(f64::INFINITY, |t| t + 0.5);
    let held: Vec<[f64; 3]> = positions
        .lock()
        .unwrap()
        .iter()
        .filter(|p| p.0 >= held_from)
        .map(|p| p.1)
        .collect();
    let drift = held
        .iter()
        .map(|p| norm3([p[0] - held[0][0], p[1] - held[0][1], p[2] - held[0][2]]))
        .fold(0.0, f64::max);
    let held_commands: Vec<[f64; 3]> = cmds
        .iter()
        .filter(|c| c.header.stamp.as_secs_f64() >= held_from)
        .map(|c| c.pose.position.to_array())
        .collect();
    let command_drift = held_commands
        .iter()
        .map(|p| {
            let q = held_commands[0];
            norm3([p[0] - q[0], p[1] - q[1], p[2] - q[2]])
        })
        .fold(0.0, f64::max);
    let max_speed_held = cmds
        .iter()
        .filter(|c| c.header.stamp.as_secs_f64() >= held_from)
        .map(|c| {
            let v = c.twist.to_array();
            norm3([v[0], v[1], v[2]])
        })
        .fold(0.0, f64::max);
    let mut distinct_faults = faults.clone();
    distinct_faults.sort();
    distinct_faults.dedup();
    eprintln!(
        "NaN wrench: sensing killed at sim {inject_t:.3} s, {} NaN wrenches injected; first hold status at \
         {first_hold:?} s ({:?} ms later); last status {:?}; faults after {distinct_faults:?}; \
         {} commands, {undecodable} undecodable, {non_finite} non-finite; from 0.5 s after the hold: \
         {} states, position drift {:.3} mm, commanded position drift {:.3} mm, commanded speed max {:.2e} m/s",
        injected.lock().unwrap(),
        first_hold.map(|t| (t - inject_t) * 1e3),
        last.as_ref().map(|s| (s.0, s.1)),
        cmds.len(),
        held.len(),
        drift * 1e3,
        command_drift * 1e3,
        max_speed_held,
    );
    assert!(*injected.lock().unwrap() > 100, "too few NaN wrenches sent");
    let first_hold = first_hold.expect("the driver never held after the NaN wrench");
    assert!(
        first_hold - inject_t <= 0.1,
        "hold only {:.1} ms after the injection",
        (first_hold - inject_t) * 1e3
    );
    // Stopped is what the driver reports once the sim has ended (no robot state); anything else must be Hold.
    let left_hold: Vec<_> = after
        .iter()
        .filter(|s| s.0 >= first_hold && !matches!(s.1, DriverMode::Hold | DriverMode::Stopped))
        .map(|s| (s.0, s.1))
        .collect();
    assert!(last.is_some(), "no status after the injection");
    assert!(left_hold.is_empty(), "the driver left hold: {left_hold:?}");
    assert!(
        faults.iter().any(|f| f.starts_with("wrench")),
        "no wrench fault reported: {distinct_faults:?}"
    );
    assert_eq!(undecodable, 0, "a command the bus refuses was published");
    assert_eq!(non_finite, 0, "a non-finite command was published");
    assert!(held.len() > 1000, "only {} states during the hold", held.len());
    assert!(
        command_drift < 1e-4,
        "the commanded position moved {:.3} mm while holding",
        command_drift * 1e3
    );
    assert!(
        drift < 5e-4,
        "the robot moved {:.3} mm while holding (limit 0.5 mm)",
        drift * 1e3
    );
    assert!(
        max_speed_held < 1e-3,
        "commanded speed {max_speed_held:.2e} m/s while holding"
    );
}

/// `comanip bench cell --json`: the whole cell in processes, timed from outside (a short run). The figures
/// depend on the machine's load, so they are printed and checked for being measured, not against the goals.
#[test]
fn bench_cell_reports_latency_period_error_and_mpc_rate() {
    // Every service a process, then sim, sensing and driver in one (the figures of README "Timing").
    for (extra, layout) in [
        (None, "every service a process"),
        (Some("--in-process"), "sim, sensing and driver in one process"),
    ] {
        check_bench_cell(extra, layout);
    }
}

/// Runs `comanip bench cell` briefly with `extra` and checks that every figure is there and consistent.
fn check_bench_cell(extra: Option<&str>, layout: &str) {
    let out = std::process::Command::new(comanip_tests::comanip_bin())
        .env_remove("COMANIP_CONNECT")
        .env_remove("COMANIP_LISTEN")
        .env_remove("COMANIP_ZENOH_CONFIG")
        .args(["bench", "cell", "--seconds", "2", "--warmup", "1", "--json"])
        .args(extra)
        .stdin(Stdio::null())
        .output()
        .expect("run comanip bench cell");
    assert!(
        out.status.success(),
        "comanip bench cell {extra:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("bench cell {extra:?}: {text}");
    let report: serde_json::Value = serde_json::from_str(text.trim()).expect("one JSON object");
    assert_eq!(report["layout"].as_str(), Some(layout), "{report}");
    assert!(report["raw_stamped_inline"].as_f64().unwrap() > 0.99, "{report}");
    for phase in ["idle", "busy"] {
        let p = &report[phase];
        let f = |k: &str| {
            p[k].as_f64()
                .unwrap_or_else(|| panic!("{phase}.{k} missing: {p}"))
        };
        assert!(f("ticks") >= 1000.0, "{phase}: {p}");
        assert!(f("latency_samples") >= 0.9 * f("ticks"), "{phase}: {p}");
        assert!(f("sensor_to_command_p50_us") > 0.0, "{phase}: {p}");
        assert!(
            f("sensor_to_command_p99_us") >= f("sensor_to_command_p50_us"),
            "{phase}: {p}"
        );
        assert!(
            f("period_error_p99_us") >= f("period_error_p50_us"),
            "{phase}: {p}"
        );
        assert!(f("plans_per_s") > 0.0, "{phase}: no plans: {p}");
    }
}
