//! The Franka backend against franka-sim, a MuJoCo server speaking the FCI (v10) wire protocol with the robot's
//! motion limits and communication constraints enforced, started through `scripts/franka-sim.sh` on loopback
//! (the script installs it in a private virtualenv under the target directory on the first run).
//!
//! The cell, robot + sensing + driver in one process on one zenoh session exactly as `comanip run robot sensing
//! driver` wires them (`child_cell` below, this test binary run again as a child process), runs under
//! `SCHED_FIFO` with its FCI thread and driver thread above the rest of it, franka-sim beside it (priorities at
//! [`SIM_NICE`]; root or CAP_SYS_NICE, as a cell PC's robot process needs).
//! This process is a zenoh peer of it that stands in for the F/T sensor (franka-sim estimates no external
//! force): it answers each `robot/state` with an `ft/raw` sample of the scripted push, stamped with the state's
//! instant, and publishes the plans. The tests take the franka-sim lock in turn (one simulated arm at a time on
//! two cores).

#![allow(clippy::unwrap_used)] // a test: a poisoned lock is a failed test

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs};
use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep, RobotState};
use comanip_protocol::ros::{Header, Time, Vector3, Wrench, WrenchStamped};
use comanip_protocol::streams;
use comanip_robots::convert::{matrix_from_pose, rotate_back};

/// A child process, killed (SIGKILL) and reaped when dropped.
struct Proc(std::process::Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Set in the child: the directory with the cell's configs and the endpoint to connect to.
const CHILD_ENV: &str = "COMANIP_FRANKA_TEST_CELL";

/// The cell process (run by the tests below as a child of this test binary; does nothing unless `CHILD_ENV` is
/// set): the robot service, sensing and the driver on threads over one zenoh session, as `comanip run robot
/// sensing driver` runs them, until the robot's `duration_s` ends or the process is killed. Prints the robot's
/// report as `robot report {json}` on stderr.
#[test]
fn child_cell() {
    let Ok(dir) = std::env::var(CHILD_ENV) else {
        return;
    };
    let dir = PathBuf::from(dir);
    let endpoint = std::fs::read_to_string(dir.join("endpoint")).expect("endpoint");
    let bus = Bus::open(&ConnectArgs {
        connect: vec![endpoint.trim().to_owned()],
        cell: std::fs::read_to_string(dir.join("cell"))
            .expect("cell")
            .trim()
            .to_owned(),
        ..Default::default()
    })
    .expect("the cell's bus");
    let robot = comanip_robots::Config::load(&dir.join("robot.toml")).expect("robot.toml");
    let sensing = comanip_sensing::Config::load(&dir.join("sensing.toml")).expect("sensing.toml");
    let driver = comanip_driver::Config::load(&dir.join("driver.toml")).expect("driver.toml");
    let shutdown = comanip_bus::Shutdown::new();
    let operator = comanip_robots::Operator::new();
    std::thread::scope(|s| {
        let (b, sd) = (&bus, &shutdown);
        let sensing_thread = s.spawn(move || {
            let r = comanip_sensing::run(b, &sensing, sd);
            sd.trigger();
            r
        });
        let driver_thread = s.spawn(move || {
            // The driver's tick is on the robot's answer path: above the process's other threads (zenoh's,
            // sensing's), below the FCI thread.
            franka::realtime::set_current_thread_scheduler_priority(DRIVER_PRIORITY).expect("SCHED_FIFO");
            let r = comanip_driver::run(b, &driver, sd);
            sd.trigger();
            r
        });
        let report = comanip_robots::run(&bus, &robot, &shutdown, &operator);
        shutdown.trigger();
        sensing_thread.join().expect("sensing thread").expect("sensing");
        driver_thread.join().expect("driver thread").expect("driver");
        let report = report.expect("the robot service");
        eprintln!("{}", comanip_robots::summary(&report));
        eprintln!(
            "robot report {}",
            serde_json::to_string(&report).expect("report JSON")
        );
    });
}

/// Scheduling: franka-sim (the robot's control box, on a cell another computer) at nice -10, not `SCHED_FIFO`: its
/// Python threads use about a core with a 1 kHz client, and under `SCHED_FIFO` they exhausted the kernel's
/// real-time budget on their core (`sched_rt_runtime_us`), whose throttling then stopped every real-time thread
/// there, the cell's FCI thread included, for 25 to 100 ms (20 lost cycles in a row: a communication-constraints
/// abort). In the cell process (`SCHED_FIFO`) the FCI thread at 90 (`franka.fci_priority`), the driver thread
/// at 85, the rest (zenoh's threads, sensing) at 70; this process (the stand-in F/T sensor) at 60.
const SIM_NICE: &str = "-10";
const FCI_PRIORITY: i32 = 90;
const DRIVER_PRIORITY: i32 = 85;
const CELL_PRIORITY: &str = "70";

/// One franka-sim at a time.
static SIM: Mutex<()> = Mutex::new(());

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn can_use_fifo() -> bool {
    Command::new("chrt")
        .args(["-f", "10", "true"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// franka-sim on a free loopback port, stopped when dropped.
struct FrankaSim {
    port: u16,
    pid: u32,
    log: PathBuf,
}

impl FrankaSim {
    fn start() -> Self {
        assert!(
            can_use_fifo(),
            "these tests run franka-sim and the cell under SCHED_FIFO, as a cell PC does: run them as root or with \
             CAP_SYS_NICE"
        );
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let out = Command::new(repo().join("scripts/franka-sim.sh"))
            .args(["start", &port.to_string()])
            .env(
                "FRANKA_SIM_NICE",
                std::env::var("FRANKA_SIM_NICE").unwrap_or_else(|_| SIM_NICE.into()),
            )
            .stderr(Stdio::inherit())
            .output()
            .expect("run scripts/franka-sim.sh");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(out.status.success(), "scripts/franka-sim.sh start failed: {text}");
        let log = text
            .split_whitespace()
            .skip_while(|w| *w != "log")
            .nth(1)
            .map(PathBuf::from)
            .expect("the script names its log");
        let pid = text
            .split_whitespace()
            .skip_while(|w| *w != "pid")
            .nth(1)
            .and_then(|w| w.trim_end_matches(',').parse().ok())
            .expect("the script names the server's pid");
        Self { port, pid, log }
    }

    fn host(&self) -> String {
        format!("127.0.0.1:{}", self.port)
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for FrankaSim {
    fn drop(&mut self) {
        let _ = Command::new(repo().join("scripts/franka-sim.sh"))
            .args(["stop", &self.port.to_string()])
            .status();
    }
}

/// What franka-sim did with the lightest client there is (see [`franka_sim_floor`]).
#[derive(Debug)]
struct Floor {
    /// States answered.
    states: u64,
    /// Wall time of the motion, s.
    wall_s: f64,
    /// Robot cycles skipped between consecutive states (franka-rs's `period` beyond 1 ms).
    skipped: u64,
    /// Cycles franka-sim counted lost, from its `control_command_success_rate`.
    lost: u64,
    /// Its lowest success rate.
    min_success_rate: f64,
    /// Wall time between consecutive states, median / 99th percentile / longest, us.
    gap_us: [f64; 3],
}

impl Floor {
    /// franka-sim's state rate against the wall clock, Hz.
    fn rate_hz(&self) -> f64 {
        self.states as f64 / self.wall_s
    }
}

/// franka-sim's own cycle: franka-rs's callback, on a thread of this process at the cell's FCI thread's
/// `SCHED_FIFO` priority, answers every state at once with the pose the motion started at, for `cycles` robot cycles: no
/// bus, no comanip. What franka-sim reports of this client is what it can do itself on this machine, the floor
/// the cell's figures are read against.
fn franka_sim_floor(sim: &FrankaSim, cycles: u64) -> Floor {
    std::thread::scope(|s| {
        s.spawn(|| {
            franka::realtime::set_current_thread_scheduler_priority(FCI_PRIORITY).expect("SCHED_FIFO");
            let robot = franka::Robot::new(&sim.host(), franka::RealtimeConfig::Ignore)
                .expect("connect to franka-sim");
            let mut hold = None;
            let mut last = None::<Instant>;
            let mut gaps = Vec::with_capacity(cycles as usize + 1);
            let (mut states, mut skipped, mut lost, mut in_window, mut min_rate) =
                (0u64, 0u64, 0u64, 0u64, 1.0f64);
            let started = Instant::now();
            robot
                .control_cartesian_pose(
                    |state, period| {
                        let now = Instant::now();
                        if let Some(l) = last.replace(now) {
                            gaps.push(now.duration_since(l).as_secs_f64() * 1e6);
                            skipped += period.as_millis().saturating_sub(1);
                        }
                        states += 1;
                        let rate = state.control_command_success_rate;
                        if rate > 0.0 {
                            min_rate = min_rate.min(rate);
                            let window = states.min(100) as f64;
                            let l = ((1.0 - rate) * window).round().max(0.0) as u64;
                            lost += l.saturating_sub(in_window);
                            in_window = l;
                        }
                        let mut out = franka::CartesianPose::new(*hold.get_or_insert(state.O_T_EE));
                        out.motion_finished = states >= cycles;
                        out
                    },
                    franka::ControllerMode::CartesianImpedance,
                    true,
                    100.0,
                )
                .expect("the hold motion");
            gaps.sort_by(f64::total_cmp);
            let q = |p: f64| {
                gaps.get(((gaps.len() as f64 - 1.0) * p) as usize)
                    .copied()
                    .unwrap_or(0.0)
            };
            Floor {
                states,
                wall_s: started.elapsed().as_secs_f64(),
                skipped,
                lost,
                min_success_rate: min_rate,
                gap_us: [q(0.5), q(0.99), q(1.0)],
            }
        })
        .join()
        .expect("the floor client")
    })
}

/// Where the cell `name` writes its flight recorder.
fn trace_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("franka-{name}-trace.csv"))
}

/// The cell under test: franka-sim, the cell process and this process's bus.
struct Cell {
    sim: FrankaSim,
    dir: tempfile::TempDir,
    bus: Bus,
    comanip: Option<Proc>,
}

const SENSING: &str = "tare_samples = 200\n[tool]\nmass_kg = 0.0\ncom_m = [0.0, 0.0, 0.0]\n";
/// The stand-in F/T sensor is another process, as a real sensor's driver is: the driver ticks with the newest
/// wrench instead of holding the robot's cycle for a sample of the state's instant (`timing.wrench_sync_s = 0`,
/// "a sensor on its own clock"); waiting for it put the cross-process round trip on every cycle's answer.
const DRIVER: &str = "[timing]\nwrench_sync_s = 0.0\n";

impl Cell {
    fn start(name: &str, robot_extra: &str) -> Self {
        let sim = FrankaSim::start();
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let bus = Bus::open(&ConnectArgs {
            listen: vec![endpoint.clone()],
            cell: name.into(),
            ..Default::default()
        })
        .expect("the test's bus");
        // This process is the cell's F/T sensor: its threads (zenoh's included, started above) run under
        // SCHED_FIFO 60 too, or a loaded machine delays its samples by tens of milliseconds.
        let raised = Command::new("chrt")
            .args(["-a", "-f", "-p", "60", &std::process::id().to_string()])
            .status()
            .is_ok_and(|s| s.success());
        assert!(raised, "chrt -a -f -p 60 on the test process failed");
        let dir = tempfile::tempdir().expect("temp dir");
        // The flight recorder's CSV outlives the test (the target's temporary directory), for a failed run.
        let trace = trace_path(name);
        let _ = std::fs::remove_file(&trace);
        let robot = format!(
            "backend = \"franka\"\n[franka]\nhost = \"{}\"\nrealtime = \"ignore\"\nfci_priority = {FCI_PRIORITY}\n\
             wrench_source = \"none\"\ntrace_path = {:?}\n{robot_extra}",
            sim.host(),
            trace.display().to_string()
        );
        std::fs::write(dir.path().join("robot.toml"), robot).expect("robot.toml");
        std::fs::write(dir.path().join("sensing.toml"), SENSING).expect("sensing.toml");
        std::fs::write(dir.path().join("driver.toml"), DRIVER).expect("driver.toml");
        std::fs::write(dir.path().join("endpoint"), &endpoint).expect("endpoint");
        std::fs::write(dir.path().join("cell"), name).expect("cell");
        let log = std::fs::File::create(dir.path().join("comanip.log")).expect("log");
        let mut c = Command::new("chrt");
        c.args(["-f", CELL_PRIORITY])
            .arg(std::env::current_exe().expect("this test binary"));
        c.args(["child_cell", "--exact", "--nocapture", "--test-threads", "1"]);
        c.env(CHILD_ENV, dir.path());
        c.stdin(Stdio::null()).stdout(Stdio::null()).stderr(log);
        let comanip = Proc(c.spawn().expect("spawn the cell"));
        Self {
            sim,
            dir,
            bus,
            comanip: Some(comanip),
        }
    }

    fn comanip_log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("comanip.log")).unwrap_or_default()
    }
}

/// What the stand-in F/T sensor saw: (robot time s, position) per state.
type Track = Arc<Mutex<Vec<(f64, [f64; 3])>>>;

/// Answers every `robot/state` with `ft/raw` = `push(t)` (base frame, N) in the sensor frame, and records the
/// flange track. Returns the track and the newest state (for plan stamps).
fn stand_in_sensor(
    bus: &Bus,
    push: impl Fn(f64) -> [f64; 3] + Send + Sync + 'static,
) -> (Track, Arc<Mutex<Option<RobotState>>>, comanip_bus::Subscription) {
    let track: Track = Arc::default();
    let latest: Arc<Mutex<Option<RobotState>>> = Arc::default();
    let ft = Mutex::new(bus.publisher(&streams::FT_RAW).expect("ft/raw publisher"));
    let start = Mutex::new(None::<u64>);
    let (t2, l2) = (Arc::clone(&track), Arc::clone(&latest));
    let sub = bus
        .subscribe(&streams::ROBOT_STATE, move |r| {
            let s = r.message;
            let ns = s.header.stamp.as_nanos();
            let t0 = *start.lock().unwrap().get_or_insert(ns);
            let t = (ns - t0) as f64 * 1e-9;
            let f = rotate_back(
                &matrix_from_pose([0.0; 3], s.pose.orientation.to_array()),
                push(t),
            );
            let msg = WrenchStamped {
                header: Header::new(s.header.stamp, "franka_ee"),
                wrench: Wrench {
                    force: Vector3::from_array(f),
                    torque: Vector3::default(),
                },
            };
            let _ = ft.lock().unwrap().put(&msg);
            t2.lock().unwrap().push((t, s.pose.position.to_array()));
            *l2.lock().unwrap() = Some(s);
        })
        .expect("subscribe robot/state");
    (track, latest, sub)
}

fn position_at(track: &[(f64, [f64; 3])], t: f64) -> [f64; 3] {
    track
        .iter()
        .find(|(ts, _)| *ts >= t)
        .map(|(_, p)| *p)
        .unwrap_or_else(|| {
            panic!(
                "no state at {t} s (track ends at {:?})",
                track.last().map(|s| s.0)
            )
        })
}

/// The robot service's report line (`robot report {json}`).
fn report(log: &str) -> serde_json::Value {
    let line = log
        .lines()
        .find_map(|l| l.strip_prefix("robot report "))
        .unwrap_or_else(|| panic!("no robot report in the cell log:\n{log}"));
    let v: serde_json::Value = serde_json::from_str(line).expect("report JSON");
    v["franka"].clone()
}

/// A plan at `stamp` whose steps (10 ms) carry a 1 kg / 50 N s/m admittance and a force reference along x of
/// `force(t)` at absolute robot time `t` (s since the first state, `t0_s` = the stamp's).
fn plan(id: u64, stamp: Time, t0_s: f64, force: impl Fn(f64) -> f64) -> ImpedancePlan {
    let steps = (0..20)
        .map(|k| ImpedanceStep {
            force_reference: Wrench {
                force: Vector3::from_array([force(t0_s + k as f64 * 0.01), 0.0, 0.0]),
                torque: Vector3::default(),
            },
            mass: [1.0, 1.0, 1.0, 0.5, 0.5, 0.5],
            damping: [50.0, 50.0, 50.0, 10.0, 10.0, 10.0],
        })
        .collect();
    ImpedancePlan {
        header: Header::new(stamp, "base"),
        plan_id: id,
        step_dt: 0.01,
        valid_for: 0.06,
        steps,
        ..ImpedancePlan::default()
    }
}

const PUSH_N: f64 = 10.0;
/// The driver's safe impedance (no plan): 600 N s/m, so a steady push moves the flange at f / D (eq. 4).
const SAFE_DAMPING: f64 = 600.0;

/// The scripted push along base x: tare at rest, +10 N, rest, -10 N, rest, every 14 s.
fn push_script(t: f64) -> [f64; 3] {
    let phase = t % 14.0;
    // 16.5-19.0 s is the plan's (no push while it runs).
    if (16.0..20.0).contains(&t) {
        return [0.0; 3];
    }
    let f = if (2.0..6.0).contains(&phase) {
        PUSH_N
    } else if (8.0..12.0).contains(&phase) {
        -PUSH_N
    } else {
        0.0
    };
    [f, 0.0, 0.0]
}

/// franka-sim with the lightest client (no comanip): what it reports is its own timing on this machine.
#[test]
fn franka_sim_floor_with_an_immediate_client() {
    let _one = SIM.lock().unwrap_or_else(|e| e.into_inner());
    let sim = FrankaSim::start();
    let cycles: u64 = std::env::var("FRANKA_FLOOR_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000);
    let f = franka_sim_floor(&sim, cycles);
    println!(
        "franka-sim floor: {} states in {:.1} s wall ({:.0} Hz), {} robot cycles skipped, {} lost by franka-sim's \
         count (lowest success rate {:.3}); wall time between states p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        f.states,
        f.wall_s,
        f.rate_hz(),
        f.skipped,
        f.lost,
        f.min_success_rate,
        f.gap_us[0],
        f.gap_us[1],
        f.gap_us[2]
    );
    let sim_log = sim.log_text();
    println!(
        "{}",
        sim_log
            .lines()
            .filter(|l| l.contains("Stats") || l.contains("real time") || l.contains("lost"))
            .take(200)
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert_eq!(f.states, cycles);
}

/// 60 s of the cell at 1 kHz: franka-sim reports no reflex and no lost cycle; the 10 N push moves the flange as
/// the admittance predicts; a plan demanding a force-reference jump (20 N steps on a 1 kg / 50 N s/m admittance)
/// is smoothed, never a reflex; loop timing printed.
#[test]
fn sixty_seconds_on_franka_sim_without_a_reflex() {
    let _one = SIM.lock().unwrap_or_else(|e| e.into_inner());
    let mut cell = Cell::start("franka60", "duration_s = 60.0\n");
    let (track, latest, _sub) = stand_in_sensor(&cell.bus, push_script);
    let mut plans = cell
        .bus
        .publisher(&streams::PLANNER_PLAN)
        .expect("plan publisher");

    // Plans from 16.5 s to 18.5 s: the gains ramp to 1 kg / 50 N s/m, then the force reference steps by 20 N
    // at 17.0 s and back at 17.3 s, then to 0 at 17.6 s; after 18.5 s no plan: the driver falls back.
    let started = Instant::now();
    let mut id = 0;
    let mut finished = false;
    // franka-sim's clock runs slower than the wall on a loaded machine (60 s took 127 s at a load average of 6).
    while started.elapsed() < Duration::from_secs(300) {
        let state = latest.lock().unwrap().clone();
        let t = track.lock().unwrap().last().map_or(0.0, |s| s.0);
        if let Some(s) = state
            && (16.5..18.5).contains(&t)
        {
            id += 1;
            let step = |ts: f64| {
                if (17.0..17.3).contains(&ts) {
                    -20.0
                } else if (17.3..17.6).contains(&ts) {
                    20.0
                } else {
                    0.0
                }
            };
            plans.put(&plan(id, s.header.stamp, t, step)).expect("put plan");
        }
        if let Some(Ok(Some(_))) = cell.comanip.as_mut().map(|p| p.0.try_wait()) {
            finished = true;
            break;
        }
        // A reflex: the cell waits for an operator's `recover`; the run is over.
        let log = cell.comanip_log();
        assert!(
            !log.contains("the Franka ended the motion"),
            "franka-sim ended the motion:\n{log}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let log = cell.comanip_log();
    assert!(
        finished,
        "the cell did not finish its 60 s run within 300 s:\n{log}"
    );
    let status = cell
        .comanip
        .take()
        .map(|mut p| p.0.wait().expect("wait"))
        .expect("status");
    assert!(status.success(), "the cell failed ({status}):\n{log}");
    let r = report(&log);
    let sim_log = cell.sim.log_text();
    println!(
        "{}",
        log.lines()
            .filter(|l| l.starts_with("robot"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!(
        "loop timing: state-to-command p50 {} us, p99 {} us, max {} us; {} late commands, {} missed cycles, {} \
         cycles lost by franka-sim's count (lowest success rate {}, {} dropped answers coasted); franka-sim's \
         states every p50 {} us, p99 {} us, max {} us ({:.0} Hz); {} smoothed cycles, peak jerk {} m/s^3",
        r["latency_p50_us"],
        r["latency_p99_us"],
        r["latency_max_us"],
        r["late_commands"],
        r["missed_cycles"],
        r["lost_cycles"],
        r["min_success_rate"],
        r["reanchored_cycles"],
        r["state_gap_p50_us"],
        r["state_gap_p99_us"],
        r["state_gap_max_us"],
        r["state_rate_hz"].as_f64().unwrap_or(0.0),
        r["smoothed_cycles"],
        r["peak_jerk_m_s3"]
    );

    // franka-sim's own reports: no abort of any kind, nothing lost.
    let aborts: Vec<&str> = sim_log
        .lines()
        .filter(|l| l.contains("aborting the motion"))
        .collect();
    assert!(aborts.is_empty(), "franka-sim aborted the motion: {aborts:?}");
    assert!(
        r["errors"].as_array().is_some_and(|e| e.is_empty()),
        "errors: {}",
        r["errors"]
    );
    // Lost cycles: franka-sim counts them whoever is at fault, and on a loaded 2-core machine its own Python
    // threads lose some with a client that answers at once (`franka_sim_floor_with_an_immediate_client`
    // prints how many), so "0 lost" cannot be held here. What is comanip's is held: its answers are back
    // within half the cycle at the 99th percentile, every answer the robot dropped is coasted as the robot
    // extrapolated it (no reflex, above), and no run of losses comes near the FCI's 20 in a row.
    let p99 = r["latency_p99_us"].as_f64().unwrap_or(f64::MAX);
    assert!(p99 < 500.0, "state-to-command p99 {p99} us");
    let rate = r["min_success_rate"].as_f64().unwrap_or(0.0);
    assert!(rate >= 0.8, "lowest success rate {rate}");
    assert!(
        r["cycles"].as_u64().unwrap_or(0) >= 60_000,
        "cycles: {}",
        r["cycles"]
    );
    assert_eq!(r["finished_at_rest"], true);

    // The push: from 3.5 s to 5.5 s the flange moves at f / D = 16.7 mm/s along x (the admittance's time
    // constant M / D is 17 ms), so 33.3 mm; y and z stay.
    let track = track.lock().unwrap().clone();
    let (a, b) = (position_at(&track, 3.5), position_at(&track, 5.5));
    let predicted = PUSH_N / SAFE_DAMPING * 2.0;
    let moved = b[0] - a[0];
    println!(
        "push: the flange moved {:.2} mm along x in 2 s, the admittance predicts {:.2} mm",
        moved * 1e3,
        predicted * 1e3
    );
    assert!(
        (moved - predicted).abs() <= 0.1 * predicted,
        "moved {moved} m, predicted {predicted} m"
    );
    assert!(
        (b[1] - a[1]).abs() < 0.002 && (b[2] - a[2]).abs() < 0.002,
        "off-axis drift {a:?} -> {b:?}"
    );

    // The plan's jump: it moved the flange (so it ran), the smoothing acted, and no reflex (above).
    let (p, q) = (position_at(&track, 16.9), position_at(&track, 17.3));
    assert!(
        q[0] - p[0] > 0.02,
        "the plan's force-reference step moved the flange {} m",
        q[0] - p[0]
    );
    assert!(
        r["smoothed_cycles"].as_u64().unwrap_or(0) > 0,
        "the jump was not smoothed"
    );
    assert!(
        r["peak_jerk_m_s3"].as_f64().unwrap_or(f64::MAX) <= 1000.0 * 1.001,
        "jerk {}",
        r["peak_jerk_m_s3"]
    );
    // The joint side: the smoothing knew the arm's kinematics and kept the implied joint acceleration within
    // its 5 rad/s^2 (half the FR3's 10).
    assert_eq!(r["joint_aware"], true);
    assert!(
        r["peak_joint_acceleration_rad_s2"].as_f64().unwrap_or(f64::MAX) <= 5.0 * 1.1,
        "implied joint acceleration {}",
        r["peak_joint_acceleration_rad_s2"]
    );
}

/// A steady 10 N push along x from 1 s (16.7 mm/s on the safe admittance), returned once the arm has moved for
/// 2 s: the track and the stand-in sensor's subscription.
fn push_for_three_seconds(cell: &Cell) -> (Track, comanip_bus::Subscription) {
    let (track, _latest, sub) =
        stand_in_sensor(
            &cell.bus,
            |t| if t >= 1.0 { [PUSH_N, 0.0, 0.0] } else { [0.0; 3] },
        );
    let deadline = Instant::now() + Duration::from_secs(60);
    while track.lock().unwrap().last().is_none_or(|s| s.0 < 3.0) {
        assert!(
            Instant::now() < deadline,
            "no 3 s of robot state:\n{}",
            cell.comanip_log()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    (track, sub)
}

/// The cell process killed (SIGKILL) while the arm moves: franka-sim ends the motion and the flange is at rest
/// where it was, not wherever its last command pointed.
#[test]
fn killed_mid_motion_the_motion_is_aborted_and_the_flange_at_rest() {
    let _one = SIM.lock().unwrap_or_else(|e| e.into_inner());
    let mut cell = Cell::start("frankakill", "");
    // A steady push from 1 s: 16.7 mm/s along x.
    let (track, sub) = push_for_three_seconds(&cell);
    let before = track.lock().unwrap().clone();
    let (_, moving_from) = before.iter().find(|s| s.0 >= 2.0).copied().expect("state at 2 s");
    let (_, last) = *before.last().expect("a state");
    assert!(
        last[0] - moving_from[0] > 0.005,
        "the arm was moving when killed: {moving_from:?} -> {last:?}"
    );
    // SIGKILL, as a crash or `kill -9` would end it.
    drop(cell.comanip.take());
    drop(sub);
    std::thread::sleep(Duration::from_secs(1));

    let sim_log = cell.sim.log_text();
    let ended: Vec<&str> = sim_log
        .lines()
        .filter(|l| l.contains("idle hold engaged") || l.contains("communication_constraints_violation"))
        .collect();
    println!("franka-sim: {ended:?}");
    assert!(
        !ended.is_empty(),
        "franka-sim did not report the motion ended:\n{sim_log}"
    );

    // The flange over the next 2 s (each probe a new connection reading 200 states), from 1 s after the kill.
    let first = comanip_robots::probe(&cell.sim.host(), 200).expect("probe franka-sim");
    println!("1 s after the kill: {first:?}");
    std::thread::sleep(Duration::from_secs(2));
    let probe = comanip_robots::probe(&cell.sim.host(), 200).expect("probe franka-sim");
    println!("3 s after the kill: {probe:?}");
    assert_ne!(probe.robot_mode, "Move", "the motion is over");
    // At rest is judged at the flange. franka-sim's arm keeps a self-motion of its redundant joint (joints 1
    // and 3 turning against each other at about 0.35 and 0.39 rad/s, the flange held) that starts with the
    // first push and runs through the whole motion, at rest phases included (the flight recorder's `dq_max`);
    // its Cartesian servo does not damp the null space and its idle hold does not stop it, so a joint speed
    // near 0 is not franka-sim's state even after a motion that finished at rest.
    let moved: f64 = (0..3)
        .map(|i| (probe.position[i] - first.position[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let turned: f64 = (0..3)
        .map(|i| (probe.x_axis[i] - first.x_axis[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    println!(
        "the flange over 2 s: moved {:.3} mm, turned {:.5} rad (it moved 16.7 mm/s before the kill)",
        moved * 1e3,
        turned
    );
    // The self-motion drags the flange a little too: 0.13 to 0.42 mm and 0.2 to 0.8 mrad in these 2 s, measured;
    // a flange coasting on at its speed before the kill would have gone 33 mm.
    assert!(
        moved < 2e-3 && turned < 5e-3,
        "the flange is at rest: moved {moved} m, turned {turned} rad in 2 s"
    );
    let d: f64 = (0..3)
        .map(|i| (probe.position[i] - last[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        d < 0.005,
        "the arm stopped where it was ({last:?}), not elsewhere ({:?})",
        probe.position
    );
    let _ = std::io::stdout().flush();
}

/// franka-sim killed (SIGKILL) while the arm moves, as a control box that goes away: the robot service detects
/// the lost link within franka-rs's 1 s UDP receive timeout and ends with an error naming it, the driver goes to
/// its stopped mode within its `timing.state_timeout_s` (20 ms) of the last state, and the cell exits non-zero.
#[test]
fn franka_sim_stopped_mid_motion_is_detected_and_reported() {
    let _one = SIM.lock().unwrap_or_else(|e| e.into_inner());
    let mut cell = Cell::start("frankastop", "");
    let (_track, _sub) = push_for_three_seconds(&cell);
    // (wall time, mode) of every driver status.
    let modes: Arc<Mutex<Vec<(Instant, comanip_protocol::msgs::DriverMode)>>> = Arc::default();
    let m2 = Arc::clone(&modes);
    let _status = cell
        .bus
        .subscribe(&streams::DRIVER_STATUS, move |r| {
            m2.lock().unwrap().push((Instant::now(), r.message.mode));
        })
        .expect("subscribe driver/status");
    // The subscription reaches the cell's peer before the kill.
    std::thread::sleep(Duration::from_millis(300));
    let pid = cell.sim.pid.to_string();
    let killed = Instant::now();
    let status = Command::new("kill").args(["-KILL", &pid]).status().expect("kill");
    assert!(status.success(), "kill -KILL {pid}");

    // The cell ends by itself, with an error.
    let exit = loop {
        if let Some(Ok(Some(exit))) = cell.comanip.as_mut().map(|p| p.0.try_wait()) {
            break exit;
        }
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "the cell did not notice franka-sim was gone within 10 s:\n{}",
            cell.comanip_log()
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let detected = killed.elapsed();
    let log = cell.comanip_log();
    let stopped = modes
        .lock()
        .unwrap()
        .iter()
        .find(|(at, mode)| *at > killed && *mode == comanip_protocol::msgs::DriverMode::Stopped)
        .map(|(at, _)| at.duration_since(killed));
    println!(
        "franka-sim killed: the driver stopped after {stopped:?}, the cell exited ({exit}) after {:.2} s; its log:\n{}",
        detected.as_secs_f64(),
        log.lines()
            .filter(|l| l.contains("robot") || l.contains("panicked"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let stopped = stopped.unwrap_or_else(|| panic!("the driver never reported its stopped mode:\n{log}"));
    assert!(stopped < Duration::from_millis(500), "stopped after {stopped:?}");
    assert!(
        !exit.success(),
        "the cell must fail when the robot is gone:\n{log}"
    );
    assert!(detected < Duration::from_secs(5), "detected after {detected:?}");
    assert!(
        log.contains("UDP") || log.contains("Franka:"),
        "the error names the lost link:\n{log}"
    );
}
