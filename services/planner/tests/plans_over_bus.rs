//! The planner service over an in-process bus, with two synthetic GP modes and a robot clock running 10x faster
//! than the wall clock (like the lockstep simulation faster than real time), so the planner's latency spans
//! several robot states.
// Helpers outside #[test] functions unwrap too: a failed setup is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_models::{GpForceModel, Hyperparameters, MeanFunction, ModelSet, ScalarGp};
use comanip_planner::{Config, run_counted};
use comanip_protocol::msgs::{Belief, DriverMode, DriverStatus, ImpedancePlan, RobotState, SolverStatus};
use comanip_protocol::ros::{Header, Point, Pose, Time, Twist, Vector3, Wrench, WrenchStamped};
use comanip_protocol::{Validate, streams};

const SPEED: u64 = 10;
const MASS: f64 = 10.0;
const DAMPING: f64 = 800.0;
const V: f64 = 0.02;
const X0: f64 = 0.45;
const T0_NS: u64 = 5_000_000_000;

/// One mode: a GP per force axis over a 3x3x3 grid of positions, pulling `fy` along y.
fn mode(name: &str, fy: f64) -> GpForceModel {
    let mut inputs = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                inputs.extend([0.3 + 0.2 * i as f64, -0.2 + 0.2 * j as f64, 0.2 + 0.2 * k as f64]);
            }
        }
    }
    let m = inputs.len() / 3;
    let hyper = Hyperparameters {
        length_scales: vec![0.25; 3],
        signal_variance: 25.0,
        noise_variance: 2.0,
    };
    let dims = [0.0, fy, 0.0]
        .iter()
        .map(|&f| ScalarGp::new(3, inputs.clone(), vec![f; m], hyper.clone(), MeanFunction::Zero).unwrap())
        .collect();
    GpForceModel::new(name, dims).unwrap()
}

fn model_file() -> PathBuf {
    let set = ModelSet::new("base", "m", "N", vec![mode("left", 5.0), mode("right", -5.0)]).unwrap();
    // One directory per harness: the tests of this file run in parallel.
    static HARNESSES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = HARNESSES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("comanip-planner-test-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("models.json");
    set.save(&path).unwrap();
    path
}

/// Where the robot is at robot time `t_ns`: moving along x at `V`, the speed at which the measured force
/// `D V` balances the damping (so the admittance keeps it).
fn x_at(t_ns: u64) -> f64 {
    X0 + V * (t_ns - T0_NS) as f64 * 1e-9
}

/// The state's y encodes its stamp (at rest along y with no force, so the prediction keeps it): a plan's step 0
/// tells which state it was planned from.
const Y_PER_S: f64 = 0.01;

fn y_at(t_ns: u64) -> f64 {
    Y_PER_S * (t_ns - T0_NS) as f64 * 1e-9
}

fn stamp_of_y(y: f64) -> f64 {
    T0_NS as f64 + y / Y_PER_S * 1e9
}

/// The robot clock: `SPEED` times the wall time since `start`, from `T0_NS`, in whole milliseconds (the robot's
/// 1 kHz cycle).
fn robot_time(start: Instant) -> u64 {
    let ms = start.elapsed().as_nanos() as u64 * SPEED / 1_000_000;
    T0_NS + ms * 1_000_000
}

/// Publishes a state for every new robot millisecond (checking every 100 us of wall time) and, every `SPEED`
/// ms, the wrench, driver status and belief.
fn robot(bus: Bus, start: Instant, stop: Arc<AtomicBool>) {
    let mut states = bus.publisher(&streams::ROBOT_STATE).unwrap();
    let mut wrenches = bus.publisher(&streams::SENSING_WRENCH).unwrap();
    let mut driver = bus.publisher(&streams::DRIVER_STATUS).unwrap();
    let mut beliefs = bus.publisher(&streams::INTENT_BELIEF).unwrap();
    let (mut last, mut last_aux) = (0, 0);
    while !stop.load(Ordering::Relaxed) {
        thread::sleep(Duration::from_micros(100));
        let t = robot_time(start);
        if t == last {
            continue;
        }
        last = t;
        let h = Header::new(Time::from_nanos(t), "base");
        if t >= last_aux + SPEED * 1_000_000 {
            last_aux = t;
            wrenches
                .put(&WrenchStamped {
                    header: h.clone(),
                    wrench: Wrench::from_array([DAMPING * V, 0.0, 0.0, 0.0, 0.0, 0.0]),
                })
                .unwrap();
            driver
                .put(&DriverStatus {
                    header: h.clone(),
                    mode: DriverMode::Mpc,
                    mass: [MASS; 6],
                    damping: [DAMPING; 6],
                    ..DriverStatus::default()
                })
                .unwrap();
            beliefs
                .put(&Belief {
                    header: h.clone(),
                    modes: vec!["right".into(), "left".into()],
                    probabilities: vec![0.3, 0.7],
                    log_likelihoods: vec![0.0, 0.0],
                    updated: true,
                })
                .unwrap();
        }
        states
            .put(&RobotState {
                header: h,
                pose: Pose {
                    position: Point::new(x_at(t), y_at(t), 0.4),
                    ..Pose::default()
                },
                twist: Twist {
                    linear: Vector3::new(V, 0.0, 0.0),
                    ..Twist::default()
                },
                sequence: 0,
            })
            .unwrap();
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn plans_are_valid_counted_and_stamped_for_their_application_time() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let mut config = Config {
        model: model_file(),
        period_s: 0.005,
        rotational_mass: [0.7, 0.8, 0.9],
        ..Config::default()
    };
    // The long horizon of the paper's computational comparison makes a solve last several robot steps.
    config.mpc.horizon = 20;
    config.mpc.dt = 0.02;
    config.validate().unwrap();
    let shutdown = Shutdown::new();
    let node = {
        let (bus, config, shutdown) = (bus.clone(), config.clone(), shutdown.clone());
        thread::spawn(move || run_counted(&bus, &config, &shutdown).unwrap())
    };
    let plans = bus.channel(&streams::PLANNER_PLAN, 4096).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let start = Instant::now();
    let feeder = {
        let (bus, stop) = (bus.clone(), stop.clone());
        thread::spawn(move || robot(bus, start, stop))
    };

    let mut got: Vec<(ImpedancePlan, u64)> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while got.len() < 120 && Instant::now() < deadline {
        if let Some(p) = plans.recv_timeout(Duration::from_millis(100)) {
            got.push((p.message, robot_time(start)));
        }
    }
    stop.store(true, Ordering::Relaxed);
    feeder.join().unwrap();
    shutdown.trigger();
    let counters = node.join().unwrap();
    eprintln!("{counters:?}");
    assert!(got.len() >= 60, "only {} plans", got.len());

    let mut ids = Vec::new();
    let mut residual_ms = Vec::new();
    let mut lag_ms = Vec::new();
    for (i, (p, robot_now)) in got.iter().enumerate() {
        p.validate().unwrap();
        ids.push(p.plan_id);
        assert_eq!(p.steps.len(), config.mpc.horizon);
        assert_eq!(p.step_dt, config.mpc.dt);
        assert!((p.valid_for - 3.0 * config.mpc.dt).abs() < 1e-12);
        for s in &p.steps {
            assert_eq!(s.mass[3..], [0.7, 0.8, 0.9]);
            assert_eq!(s.damping[3..], [20.0; 3]);
            assert_eq!(s.force_reference.torque.to_array(), [0.0; 3]);
            assert!(s.mass[..3].iter().all(|m| (7.0..=20.0).contains(m)), "{s:?}");
            assert!(
                s.damping[..3].iter().all(|d| (500.0..=2000.0).contains(d)),
                "{s:?}"
            );
        }
        assert_ne!(p.solver_status, SolverStatus::Failed, "{p:?}");
        assert_eq!(p.trajectories.len(), 2);
        assert_eq!(p.trajectories[0].mode, "left");
        if i < 5 {
            // The first solves may precede the first belief or wrench (counted below).
            continue;
        }
        assert!((p.trajectories[0].belief - 0.7).abs() < 1e-12);
        assert!((p.trajectories[1].belief - 0.3).abs() < 1e-12);
        let stamp = p.header.stamp.as_nanos();
        for t in &p.trajectories {
            assert_eq!(t.position.len(), config.mpc.horizon + 1);
            // Step 0 is the state predicted for the plan's stamp: at constant velocity, exactly where the robot
            // is at that robot time, which is later than the state it was planned from.
            let x0 = t.position[0].x;
            assert!(
                (x0 - x_at(stamp)).abs() < 1e-9,
                "x {x0} vs {} at the stamp",
                x_at(stamp)
            );
            assert_eq!(t.position_variance[0].to_array(), [0.0; 3]);
            assert!(t.position_variance[config.mpc.horizon].x > 0.0);
        }
        let planned_from = stamp_of_y(p.trajectories[0].position[0].y);
        let lookahead_ms = (stamp as f64 - planned_from) * 1e-6;
        assert!((-1e-3..=100.0).contains(&lookahead_ms), "{lookahead_ms}");
        residual_ms.push((*robot_now as f64 - stamp as f64) * 1e-6);
        lag_ms.push((*robot_now as f64 - planned_from) * 1e-6);
        if std::env::var("PLANNER_TEST_DEBUG").is_ok() {
            eprintln!("stamp {stamp} from {planned_from} now {robot_now}");
        }
    }
    assert!(ids.windows(2).all(|w| w[1] > w[0]), "plan ids increase");

    // Solves are counted by status, all with the driver's impedance and the belief mapped by mode name.
    let by_status = counters.converged + counters.iteration_limit + counters.softened + counters.failed;
    assert_eq!(by_status, counters.solves);
    assert_eq!(counters.published + counters.invalid_plans, counters.solves);
    assert_eq!(counters.invalid_plans, 0);
    assert!(counters.driver_impedance + 5 >= counters.solves, "{counters:?}");
    assert!(counters.uniform_belief <= 5, "{counters:?}");

    // The latency compensation: each plan is stamped ahead of its state by the measured latency, so it arrives
    // about when its stamp is due, whereas a plan stamped with its state's time would arrive a latency late.
    let mean_lookahead_ms = counters.lookahead_sum_s / counters.solves as f64 * 1e3;
    let late = median(residual_ms.iter().map(|r| r.abs()).collect());
    let lag = median(lag_ms);
    eprintln!(
        "mean lookahead {mean_lookahead_ms:.1} ms robot time; median |arrival - stamp| {late:.1} ms, median \
         arrival - state stamp {lag:.1} ms; latency estimate {:.1} ms; mean solve {:.2} ms wall",
        counters.latency_estimate_s * 1e3,
        counters.solve_time_sum_s / counters.solves as f64 * 1e3
    );
    assert!(mean_lookahead_ms > 1.0, "{mean_lookahead_ms}");
    assert!(
        late < 0.5 * lag,
        "|arrival - stamp| {late} ms vs state age {lag} ms"
    );
}

#[test]
fn a_model_file_the_mpc_cannot_use_is_an_error() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let config = Config {
        model: PathBuf::from("/nonexistent/models.json"),
        ..Config::default()
    };
    let e = run_counted(&bus, &config, &Shutdown::new()).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/models.json"), "{e}");
}

/// A robot clock that jumps back (a controller reboot, `docker-compose restart sim`) does not stop the planner:
/// it resets (warm start, latency estimate) and plans on the new clock; one state stamped far in the future is
/// set aside and counted, and planning carries on.
#[test]
fn a_clock_reset_and_a_far_future_state_do_not_stop_the_planner() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let config = Config {
        model: model_file(),
        period_s: 0.005,
        ..Config::default()
    };
    let shutdown = Shutdown::new();
    let node = {
        let (bus, config, shutdown) = (bus.clone(), config.clone(), shutdown.clone());
        thread::spawn(move || run_counted(&bus, &config, &shutdown).unwrap())
    };
    let plans = bus.channel(&streams::PLANNER_PLAN, 4096).unwrap();
    let mut states = bus.publisher(&streams::ROBOT_STATE).unwrap();
    let state = |t_ns: u64| RobotState {
        header: Header::new(Time::from_nanos(t_ns), "base"),
        pose: Pose {
            position: Point {
                x: X0,
                y: 0.0,
                z: 0.4,
            },
            ..Pose::default()
        },
        twist: Twist::default(),
        sequence: 0,
    };
    // Publishes a state per ms of wall time from `from_ns` on the robot clock, for `ms` ms; returns the plans
    // received meanwhile.
    let mut run = |from_ns: u64, ms: u64, far_future_at: Option<u64>| {
        let mut got = Vec::new();
        for k in 0..ms {
            let t = if far_future_at == Some(k) {
                from_ns + 1_000_000 * 1_000_000_000
            } else {
                from_ns + k * 1_000_000
            };
            states.put(&state(t)).unwrap();
            // The far-future state stays the newest for 20 ms, so the planner surely reads it.
            let pause = if far_future_at == Some(k) { 20 } else { 1 };
            thread::sleep(Duration::from_millis(pause));
            while let Some(p) = plans.try_recv() {
                got.push(p.message.header.stamp.as_nanos());
            }
        }
        got
    };
    let before = run(100_000_000_000, 600, Some(300));
    let after = run(1_000_000, 600, None);
    shutdown.trigger();
    let counters = node.join().unwrap();
    eprintln!("{counters:?}");
    assert!(before.len() >= 10, "{} plans before the reset", before.len());
    // On the new clock: plans stamped near its start (within the lookahead), and many of them.
    let on_new: Vec<_> = after.iter().filter(|&&t| t < 2_000_000_000).collect();
    assert!(
        on_new.len() >= 10,
        "{} plans on the new clock of {}",
        on_new.len(),
        after.len()
    );
    assert_eq!(counters.clock_resets, 1, "{counters:?}");
    assert!(counters.clock_faults >= 1, "{counters:?}");
    // No plan was made from the far-future state.
    assert!(before.iter().all(|&t| t < 200_000_000_000), "{before:?}");
}
