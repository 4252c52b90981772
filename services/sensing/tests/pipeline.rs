//! The sensing pipeline alone, and against the simulator's ground truth.

use comanip_sensing::{
    Butterworth2, Config, Implausible, Outcome, RawSample, Sensing, TareEvent, TareRefusal, fault,
};
use comanip_sim::{Scenario, Sim};

fn sample(k: u64, w: [f64; 6]) -> RawSample {
    RawSample {
        stamp_ns: k * 1_000_000,
        wrench: w,
    }
}

fn add(a: [f64; 6], b: [f64; 6]) -> [f64; 6] {
    std::array::from_fn(|i| a[i] + b[i])
}

fn quat_about_y(angle: f64) -> [f64; 4] {
    [0.0, (angle / 2.0).sin(), 0.0, (angle / 2.0).cos()]
}

#[test]
fn tare_and_gravity_compensation_follow_the_orientation() {
    let config = Config::default();
    let mut s = Sensing::new(&config);
    let bias = [1.5, -0.8, 2.0, 0.05, -0.03, 0.01];
    assert_eq!(s.process(&sample(0, bias)), Outcome::NoPose);
    s.set_pose([0.0, 0.0, 0.0, 1.0], 0.0);
    for k in 0..config.tare_samples as u64 - 2 {
        let raw = add(bias, s.payload_wrench([0.0, 0.0, 0.0, 1.0]));
        assert_eq!(s.process(&sample(k, raw)), Outcome::Taring);
    }
    let raw = add(bias, s.payload_wrench([0.0, 0.0, 0.0, 1.0]));
    assert_eq!(s.process(&sample(199, raw)), Outcome::Taring);
    assert!(matches!(s.process(&sample(200, raw)), Outcome::Wrench(_)));
    let snap = s.snapshot();
    for (got, want) in snap.bias.iter().zip(bias) {
        assert!((got - want).abs() < 1e-12);
    }
    // At rest upright the weight is (0, 0, -9.81) N with no torque: the sim's convention.
    let w = s.payload_wrench([0.0, 0.0, 0.0, 1.0]);
    assert!((w[2] + 9.81).abs() < 1e-12 && w[3].abs() < 1e-12);
    // Tilt the tool 90 degrees about y: the weight moves to the sensor's x axis and makes a torque, and the
    // compensated output stays zero.
    for k in 0..500u64 {
        let q = quat_about_y(std::f64::consts::FRAC_PI_2 * k as f64 / 500.0);
        s.set_pose(q, 0.0);
        let raw = add(bias, s.payload_wrench(q));
        let Outcome::Wrench(out) = s.process(&sample(300 + k, raw)) else {
            panic!("no output");
        };
        assert!(out.iter().all(|v| v.abs() < 1e-9), "{out:?}");
    }
    let tilted = s.payload_wrench(quat_about_y(std::f64::consts::FRAC_PI_2));
    assert!((tilted[0] - 9.81).abs() < 1e-9, "{tilted:?}");
    assert!((tilted[4].abs() - 9.81 * 0.05).abs() < 1e-9, "{tilted:?}");
}

#[test]
fn output_is_in_the_base_frame_about_the_control_point() {
    let mut config = Config::default();
    config.tool.mass_kg = 0.0;
    config.tool.sensor_to_tcp_m = [0.0, 0.0, -0.1];
    config.tare_samples = 1;
    let mut s = Sensing::new(&config);
    // Tool rotated 90 degrees about z: the sensor's x is the base's y.
    let q = [
        0.0,
        0.0,
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ];
    s.set_pose(q, 0.0);
    s.process(&sample(0, [0.0; 6]));
    // A 10 N force along the sensor's x applied at the TCP (0.1 m below the sensor) reads as a torque
    // r x F = (0, 0, -0.1) x (10, 0, 0) = (0, -1, 0) at the sensor; about the TCP it is zero.
    let mut out = [0.0; 6];
    for k in 1..200 {
        if let Outcome::Wrench(w) = s.process(&sample(k, [10.0, 0.0, 0.0, 0.0, -1.0, 0.0])) {
            out = w;
        }
    }
    let expected = [0.0, 10.0, 0.0, 0.0, 0.0, 0.0];
    for i in 0..6 {
        assert!((out[i] - expected[i]).abs() < 1e-6, "{out:?}");
    }
}

#[test]
fn implausible_samples_are_not_forwarded() {
    let mut config = Config {
        tare_samples: 1,
        ..Config::default()
    };
    config.tool.mass_kg = 0.0;
    let mut s = Sensing::new(&config);
    s.set_pose([0.0, 0.0, 0.0, 1.0], 0.0);
    s.process(&sample(0, [0.0; 6]));
    let cases = [
        (
            [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
            Implausible::NonFinite,
            fault::NON_FINITE,
        ),
        (
            [0.0, 0.0, 0.0, 60.0, 0.0, 0.0],
            Implausible::OutOfRange,
            fault::OUT_OF_RANGE,
        ),
        (
            [400.0, 0.0, 400.0, 0.0, 0.0, 0.0],
            Implausible::OutOfRange,
            fault::OUT_OF_RANGE,
        ),
        (
            [0.0, 0.0, 0.0, 0.0, 0.0, 20.0],
            Implausible::Saturated,
            fault::SATURATED,
        ),
        ([150.0, 0.0, 0.0, 0.0, 0.0, 0.0], Implausible::Jump, fault::JUMP),
    ];
    for (k, (raw, kind, bit)) in cases.into_iter().enumerate() {
        assert_eq!(
            s.process(&sample(k as u64 + 1, raw)),
            Outcome::Rejected(kind),
            "{raw:?}"
        );
        let snap = s.take_window_faults();
        assert_ne!(snap.faults & bit, 0);
        assert_eq!(s.snapshot().faults & bit, 0, "window cleared");
    }
    assert_eq!(s.snapshot().rejected, 5);
    // A real step: after `jump_accept_after` samples at the new level it is accepted.
    let step = [150.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut accepted_at = None;
    for k in 0..20 {
        if let Outcome::Wrench(_) = s.process(&sample(100 + k, step)) {
            accepted_at = Some(k);
            break;
        }
    }
    // The jump case above already counted one consecutive rejection.
    assert_eq!(
        accepted_at,
        Some(config.plausibility.jump_accept_after as u64 - 2)
    );
}

#[test]
fn tare_on_request_replaces_the_bias() {
    let config = Config {
        tare_samples: 10,
        ..Config::default()
    };
    let mut s = Sensing::new(&config);
    let q = [0.0, 0.0, 0.0, 1.0];
    s.set_pose(q, 0.0);
    let w = s.payload_wrench(q);
    for k in 0..10 {
        s.process(&sample(k, add(w, [1.0; 6])));
    }
    assert_eq!(s.snapshot().bias, [1.0; 6]);
    // A requested tare while the tool moves is refused (the start-up tare only leaves moving samples out).
    s.request_tare(20);
    assert!(s.taring());
    s.set_pose(q, 0.5);
    s.process(&sample(10, add(w, [3.0; 6])));
    assert!(!s.taring());
    assert!(matches!(
        s.last_tare(),
        Some(TareEvent::Refused {
            reason: TareRefusal::Motion,
            ..
        })
    ));
    assert_ne!(s.take_window_faults().faults & fault::TARE_REFUSED_MOTION, 0);
    assert_eq!(s.snapshot().bias, [1.0; 6]);
    // At rest (a new bias 3.5 N from the old: below tare_max_force_n) it is taken.
    s.set_pose(q, 0.0);
    s.request_tare(20);
    for k in 11..31 {
        s.process(&sample(k, add(w, [3.0; 6])));
    }
    assert!(!s.taring());
    let snap = s.snapshot();
    assert_eq!(snap.bias, [3.0; 6]);
    assert_eq!(snap.previous_bias, [1.0; 6]);
    assert_eq!((snap.tares, snap.tares_refused), (2, 1));
    assert_eq!(
        s.last_tare(),
        Some(TareEvent::Accepted {
            old_bias: [1.0; 6],
            new_bias: [3.0; 6]
        })
    );
}

/// A tare requested while a person pushes with 30 N would take the push as bias (a phantom force once they let
/// go): it is refused and the bias kept.
#[test]
fn a_tare_under_a_push_is_refused_and_the_bias_kept() {
    let config = Config {
        tare_samples: 10,
        ..Config::default()
    };
    let mut s = Sensing::new(&config);
    let q = [0.0, 0.0, 0.0, 1.0];
    s.set_pose(q, 0.0);
    let w = s.payload_wrench(q);
    let bias = [1.5, -0.8, 2.0, 0.05, -0.03, 0.01];
    for k in 0..10 {
        s.process(&sample(k, add(w, bias)));
    }
    let pushed = add(add(w, bias), [0.0, 30.0, 0.0, 0.0, 0.0, 0.0]);
    s.request_tare(100);
    s.process(&sample(10, pushed));
    assert!(!s.taring(), "refused on the first sample");
    let Some(TareEvent::Refused { reason, force_n, .. }) = s.last_tare() else {
        panic!("{:?}", s.last_tare());
    };
    assert_eq!(reason, TareRefusal::Force);
    assert!((force_n - 30.0).abs() < 1e-9, "{force_n}");
    let snap = s.take_window_faults();
    assert_ne!(snap.faults & fault::TARE_REFUSED_FORCE, 0);
    assert_eq!(snap.tares_refused, 1);
    for (got, want) in snap.bias.iter().zip(bias) {
        assert!((got - want).abs() < 1e-12);
    }
    // The push still reads as 30 N (once through the low-pass): no phantom bias.
    let mut out = [0.0; 6];
    for k in 11..100 {
        if let Outcome::Wrench(w) = s.process(&sample(k, pushed)) {
            out = w;
        }
    }
    assert!((out[1] - 30.0).abs() < 1e-6, "{out:?}");
}

/// Against the simulator: with the robot held, taring before the person's onset, the output must match the
/// true human + contact force (base frame) within the noise, once both pass the same low-pass.
#[test]
fn matches_sim_truth_after_taring() {
    let config = Config::default();
    let mut sim = Sim::new(Scenario::builtin("contact-soft").expect("scenario")).expect("sim");
    let mut s = Sensing::new(&config);
    let hold = sim.initial_command();
    let mut truth_filters = [Butterworth2::new(config.cutoff_hz, config.sample_rate_hz); 6];
    let mut primed = false;
    let mut worst = [0.0f64; 2];
    let mut peak_force = 0.0f64;
    for _ in 0..4000 {
        let out = sim.step(&hold);
        s.set_pose(out.robot.orientation, 0.0);
        let t = &out.truth;
        let truth: [f64; 6] = std::array::from_fn(|i| {
            if i < 3 {
                t.human_force[i] + t.contact_force[i]
            } else {
                t.human_torque[i - 3] + t.contact_torque[i - 3]
            }
        });
        let result = s.process(&RawSample {
            stamp_ns: out.time_ns(),
            wrench: out.ft_raw,
        });
        let Outcome::Wrench(w) = result else {
            assert!(out.time_s <= 0.201, "no output at {}", out.time_s);
            continue;
        };
        if !primed {
            for (f, &x) in truth_filters.iter_mut().zip(&truth) {
                f.reset_to(x);
            }
            primed = true;
        }
        let filtered: [f64; 6] = std::array::from_fn(|i| truth_filters[i].update(truth[i]));
        for i in 0..6 {
            let e = (w[i] - filtered[i]).abs();
            worst[usize::from(i >= 3)] = worst[usize::from(i >= 3)].max(e);
        }
        peak_force = peak_force.max(truth[2].abs());
    }
    assert!(peak_force > 10.0, "the person pressed: {peak_force} N");
    // Noise 0.05 N / 0.003 N m white, filtered at 100 Hz; tare error about sigma / sqrt(200); drift 0.003 N/s.
    assert!(worst[0] < 0.15, "force error {} N", worst[0]);
    assert!(worst[1] < 0.01, "torque error {} N m", worst[1]);
}

#[test]
fn default_config_file_parses_and_bad_values_name_their_key() {
    let text = include_str!("../sensing.toml");
    assert_eq!(Config::from_toml_str(text).expect("parses"), Config::default());
    let err = Config::from_toml_str("cutoff_hz = 600.0\n").expect_err("above Nyquist");
    assert!(
        err.to_string()
            .starts_with("sensing.cutoff_hz = 600: must be in (0, 500)"),
        "{err}"
    );
    assert!(Config::from_toml_str("[tool]\nmass = 1\n").is_err());
}

#[test]
fn bench_reports_positive_figures() {
    let report = comanip_sensing::bench::run_bench(2000);
    assert!(report.process_p50_ns > 0.0 && report.process_p99_ns >= report.process_p50_ns);
    let json = serde_json::to_value(report).expect("serialises");
    assert!(json.get("process_p50_ns").is_some());
    assert!(report.to_string().contains("process"));
}

/// `cargo test --release -p comanip-sensing --test pipeline -- --ignored --nocapture` prints the benchmark.
#[test]
#[ignore = "benchmark, run by hand"]
fn bench_full() {
    eprintln!("{}", comanip_sensing::bench::run_bench(200_000));
}
