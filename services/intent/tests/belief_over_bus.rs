//! The intent service over an in-process bus with two synthetic GP modes: both push the tool along +x with
//! 5 N, `left` pulls it 1 N towards +y and `right` 1 N towards -y, anywhere in the workspace. With 2 N of
//! noise per axis a single sample says little; the belief has to accumulate evidence.
// Helpers outside #[test] functions unwrap too: a failed setup is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::thread;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Receiver, Shutdown};
use comanip_intent::{Config, IntentCounters, run_counted};
use comanip_models::{GpForceModel, Hyperparameters, MeanFunction, ModelSet, ScalarGp, SplitMix64};
use comanip_protocol::msgs::{Belief, RobotState};
use comanip_protocol::ros::{Header, Point, Pose, Time, Wrench, WrenchStamped};
use comanip_protocol::streams;

const PUSH_N: f64 = 5.0;
const PULL_N: f64 = 1.0;

/// One mode: a GP per force axis over a 3x3x3 grid of positions, pushing `PUSH_N` along x and `fy` along y.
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
    let dims = [PUSH_N, fy, 0.0]
        .iter()
        .map(|&f| ScalarGp::new(3, inputs.clone(), vec![f; m], hyper.clone(), MeanFunction::Zero).unwrap())
        .collect();
    GpForceModel::new(name, dims).unwrap()
}

fn model_file() -> PathBuf {
    let set = ModelSet::new(
        "base",
        "m",
        "N",
        vec![mode("left", PULL_N), mode("right", -PULL_N)],
    )
    .unwrap();
    // One directory per harness: the tests of this file run in parallel.
    static HARNESSES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = HARNESSES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("comanip-intent-test-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("models.json");
    set.save(&path).unwrap();
    path
}

struct Harness {
    bus: Bus,
    shutdown: Shutdown,
    node: Option<thread::JoinHandle<IntentCounters>>,
    beliefs: Receiver<Belief>,
    state: comanip_bus::Publisher<RobotState>,
    wrench: comanip_bus::Publisher<WrenchStamped>,
    t_ns: u64,
    rng: SplitMix64,
}

impl Harness {
    fn start() -> Self {
        let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
        let config = Config {
            model: model_file(),
            ..Config::default()
        };
        let shutdown = Shutdown::new();
        let node = {
            let (bus, shutdown) = (bus.clone(), shutdown.clone());
            thread::spawn(move || run_counted(&bus, &config, &shutdown).unwrap())
        };
        let beliefs = bus.channel(&streams::INTENT_BELIEF, 4096).unwrap();
        let state = bus.publisher(&streams::ROBOT_STATE).unwrap();
        let wrench = bus.publisher(&streams::SENSING_WRENCH).unwrap();
        let mut h = Self {
            bus,
            shutdown,
            node: Some(node),
            beliefs,
            state,
            wrench,
            t_ns: 1_000_000_000,
            rng: SplitMix64::new(7),
        };
        // The node declares its subscribers on its own thread: retry until the first belief comes back.
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            h.send([0.0; 3]);
            if h.beliefs.recv_timeout(Duration::from_millis(50)).is_some() {
                break;
            }
            assert!(Instant::now() < deadline, "the intent node never answered");
        }
        while h.beliefs.try_recv().is_some() {}
        h
    }

    /// Publishes a state at a random workspace position and then a force sample, both stamped now.
    fn send(&mut self, force: [f64; 3]) {
        self.t_ns += 1_000_000;
        let stamp = Time::from_nanos(self.t_ns);
        let pos = [
            0.3 + 0.4 * self.rng.next_f64(),
            -0.2 + 0.4 * self.rng.next_f64(),
            0.2 + 0.4 * self.rng.next_f64(),
        ];
        let state = RobotState {
            header: Header::new(stamp, "base"),
            pose: Pose {
                position: Point::from_array(pos),
                ..Pose::default()
            },
            ..RobotState::default()
        };
        self.state.put(&state).unwrap();
        let w = WrenchStamped {
            header: Header::new(stamp, "control"),
            wrench: Wrench::from_array([force[0], force[1], force[2], 0.0, 0.0, 0.0]),
        };
        self.wrench.put(&w).unwrap();
    }

    /// Sends one sample and waits for the belief that answers it.
    fn step(&mut self, force: [f64; 3]) -> Belief {
        self.send(force);
        let want = Time::from_nanos(self.t_ns);
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let b = self
                .beliefs
                .recv_timeout(left)
                .expect("no belief for the sample")
                .message;
            if b.header.stamp == want {
                return b;
            }
        }
    }

    /// The common push and a pull along y, with noise of sd 2 N per axis.
    fn pull(&mut self, fy: f64) -> [f64; 3] {
        let sd = 2.0;
        [
            PUSH_N + sd * self.rng.next_normal(),
            fy + sd * self.rng.next_normal(),
            sd * self.rng.next_normal(),
        ]
    }

    fn stop(mut self) -> IntentCounters {
        self.shutdown.trigger();
        let counters = self.node.take().unwrap().join().unwrap();
        drop(self.bus);
        counters
    }
}

/// Samples until belief(`mode`) >= 0.9; returns how many it took.
fn samples_to_confidence(h: &mut Harness, fy: f64, mode: usize, max: usize) -> usize {
    for i in 1..=max {
        let f = h.pull(fy);
        let b = h.step(f);
        assert_eq!(b.modes, ["left", "right"]);
        assert!((b.probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        if b.probabilities[mode] >= 0.9 {
            return i;
        }
    }
    panic!("belief in mode {mode} never reached 0.9 in {max} samples");
}

#[test]
fn belief_follows_the_goal_and_switches_back() {
    let mut h = Harness::start();
    let first = h.step([0.0; 3]);
    assert!(!first.updated);
    assert!(
        (first.probabilities[0] - 0.5).abs() < 1e-12,
        "uniform prior: {first:?}"
    );

    let to_left = samples_to_confidence(&mut h, PULL_N, 0, 300);
    // It stays there while the person keeps pulling left.
    let mut last = first;
    for _ in 0..200 {
        let f = h.pull(PULL_N);
        last = h.step(f);
    }
    assert!(last.probabilities[0] >= 0.9, "{last:?}");
    // The floor (-8) bounds how sure it can get, so a change of mind is picked up fast.
    let to_right = samples_to_confidence(&mut h, -PULL_N, 1, 300);
    eprintln!("samples to belief >= 0.9: left {to_left}, switch to right {to_right}");

    // A force below the 3 N gate carries the belief over unchanged.
    let before = h.step(h_pull_small());
    let after = h.step(h_pull_small());
    assert!(!after.updated);
    assert_eq!(after.probabilities, before.probabilities);
    // The likelihoods are reported anyway: a small +y push is likelier under `left`.
    let b = h.step([0.0, 1.0, 0.0]);
    assert!(!b.updated && b.log_likelihoods[0] > b.log_likelihoods[1], "{b:?}");

    let counters = h.stop();
    let sent = (to_left + 200 + to_right) as u64;
    // Almost all informative samples pass the gate (|f| is about 5 N); the 3 small ones do not.
    assert!(counters.updates + 3 >= sent - sent / 10, "{counters:?}");
    assert!(counters.below_gate >= 3, "{counters:?}");
    assert_eq!(counters.publish_failures, 0);
    assert_eq!(counters.bad_prediction, 0);
}

fn h_pull_small() -> [f64; 3] {
    [1.0, -1.5, 0.5]
}

#[test]
fn a_wrench_without_a_fresh_state_is_not_used() {
    let mut h = Harness::start();
    let b = h.step([PUSH_N, PULL_N, 0.0]);
    assert!(b.updated);
    // A wrench 100 ms after the last state (max_state_age_s = 0.05): skipped.
    h.t_ns += 100_000_000;
    let stamp = Time::from_nanos(h.t_ns);
    h.wrench
        .put(&WrenchStamped {
            header: Header::new(stamp, "control"),
            wrench: Wrench::from_array([PUSH_N, PULL_N, 0.0, 0.0, 0.0, 0.0]),
        })
        .unwrap();
    let got = loop {
        let m = h
            .beliefs
            .recv_timeout(Duration::from_secs(5))
            .expect("no belief")
            .message;
        if m.header.stamp == stamp {
            break m;
        }
    };
    assert!(!got.updated);
    assert_eq!(got.probabilities, b.probabilities);
    let counters = h.stop();
    assert_eq!(counters.stale_state, 1, "{counters:?}");
}

#[test]
fn a_missing_model_file_is_an_error_naming_it() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let config = Config {
        model: PathBuf::from("/nonexistent/models.json"),
        ..Config::default()
    };
    let e = run_counted(&bus, &config, &Shutdown::new()).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/models.json"), "{e}");
}
