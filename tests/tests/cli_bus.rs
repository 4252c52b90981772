//! `comanip echo` prints what another process published; `comanip services` shows a service's liveliness and
//! stops showing it when the process is killed; `comanip bench bus --json` reports every figure.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::Duration;

use comanip_tests::{Proc, comanip, router};

#[test]
fn echo_prints_a_message_another_process_published() {
    let (_router, endpoint) = router();
    let cell = "echo1";
    let mut echo = Proc::spawn(
        comanip(&endpoint, cell)
            .args(["echo", "ft/raw", "-n", "1", "--timeout", "30"])
            .stdout(Stdio::piped()),
    );
    let message = r#"{"header":{"stamp":{"sec":3,"nanosec":4},"frame_id":"ft_sensor"},
        "wrench":{"force":{"x":1.5,"y":-2.0,"z":12.25},"torque":{"x":0.0,"y":0.0,"z":0.5}}}"#;
    let _publisher = Proc::spawn(
        comanip(&endpoint, cell).args(["pub", "ft/raw", message, "--rate", "20", "--name", "tester"]),
    );
    let stdout = echo.0.stdout.take().unwrap();
    let line = BufReader::new(stdout)
        .lines()
        .next()
        .expect("a line")
        .expect("utf-8");
    let json: serde_json::Value = serde_json::from_str(&line).expect("one JSON object per line");
    assert_eq!(json["wrench"]["force"]["z"], 12.25);
    assert_eq!(json["header"]["frame_id"], "ft_sensor");
    assert_eq!(json["header"]["stamp"]["sec"], 3);
    assert!(
        echo.wait_timeout(Duration::from_secs(10))
            .expect("echo exits after -n 1")
            .success()
    );
}

#[test]
fn pub_refuses_an_invalid_message() {
    let (_router, endpoint) = router();
    let out = comanip(&endpoint, "echo2")
        .args([
            "pub",
            "planner/plan",
            r#"{"header":{"stamp":{"sec":0,"nanosec":0},"frame_id":""}}"#,
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("ImpedancePlan"));
}

fn services(endpoint: &str, cell: &str) -> Vec<String> {
    let out = comanip(endpoint, cell)
        .args(["services", "--wait", "1.0"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_owned)
        .collect()
}

#[test]
fn a_killed_service_vanishes_from_comanip_services() {
    let (_router, endpoint) = router();
    let cell = "alive1";
    let mut service = Proc::spawn(comanip(&endpoint, cell).args([
        "pub",
        "sensing/tare",
        r#"{"header":{"stamp":{"sec":0,"nanosec":0},"frame_id":""},"samples":10}"#,
        "--rate",
        "10",
        "--name",
        "sensing",
    ]));
    let mut seen = false;
    for _ in 0..20 {
        if services(&endpoint, cell).contains(&"sensing".to_string()) {
            seen = true;
            break;
        }
    }
    assert!(seen, "the service's token never appeared");
    service.kill(); // SIGKILL: no goodbye, the router sees the link drop
    let mut gone = false;
    for _ in 0..20 {
        if !services(&endpoint, cell).contains(&"sensing".to_string()) {
            gone = true;
            break;
        }
    }
    assert!(gone, "the killed service is still listed");
}

#[test]
fn two_services_share_one_process() {
    let (_router, endpoint) = router();
    let cell = "colocated1";
    let dir = std::env::temp_dir().join(format!("comanip-colocated-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let driver_toml = dir.join("driver.toml");
    std::fs::write(&driver_toml, "[timing]\nstatus_rate_hz = 20.0\n").unwrap();
    let mut both = Proc::spawn(
        comanip(&endpoint, cell)
            .args(["run", "sensing", "driver", "--config"])
            .arg(format!("driver={}", driver_toml.display())),
    );
    let mut seen = Vec::new();
    for _ in 0..20 {
        seen = services(&endpoint, cell);
        if seen.contains(&"sensing".to_string()) && seen.contains(&"driver".to_string()) {
            break;
        }
    }
    assert!(
        seen.contains(&"sensing".to_string()) && seen.contains(&"driver".to_string()),
        "one process, two services: {seen:?}"
    );
    both.kill();

    // A bad config of one of them names it; a config for a service not named, or an unnamed one, is refused.
    std::fs::write(&driver_toml, "[timing]\nstatus_rate_hz = -1.0\n").unwrap();
    let out = comanip(&endpoint, cell)
        .args(["run", "sensing", "driver", "--config"])
        .arg(format!("driver={}", driver_toml.display()))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("status_rate_hz"), "{err}");
    for (config, says) in [
        (
            format!("planner={}", driver_toml.display()),
            "not one of the services named",
        ),
        (driver_toml.display().to_string(), "SERVICE=FILE"),
    ] {
        let out = comanip(&endpoint, cell)
            .args(["run", "sensing", "driver", "--config", &config])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.contains(says), "{config}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `comanip bench bus --json`: every figure the issue names (encode/decode, round trips of 64 B and plan-sized
/// payloads idle and busy), the low-latency transport's and the raw UDP floor's rows, each finite and ordered
/// (p50 <= p99), few pings lost. No timing goal is asserted: that is the benchmark's report, not a test.
#[test]
fn bench_bus_reports_every_figure_with_the_floor() {
    let out = std::process::Command::new(comanip_tests::comanip_bin())
        .args(["--cell", "benchbus", "bench", "bus", "--samples", "400", "--json"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "comanip bench bus failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("bench bus: {text}");
    let report: serde_json::Value = serde_json::from_str(text.trim()).expect("one JSON object");
    let f = |key: &str| {
        report[key]
            .as_f64()
            .unwrap_or_else(|| panic!("no number `{key}` in {report}"))
    };
    assert!(f("encode_wrench_ns") > 0.0 && f("decode_wrench_ns") > 0.0);
    assert!(f("plan_payload_bytes") > 1000.0);
    assert_eq!(f("roundtrip_samples"), 400.0);
    for payload in ["64b", "plan"] {
        for cpus in ["idle", "busy"] {
            for transport in ["", "_lowlatency"] {
                let p50 = f(&format!("roundtrip_{payload}_{cpus}{transport}_p50_us"));
                let p99 = f(&format!("roundtrip_{payload}_{cpus}{transport}_p99_us"));
                assert!(
                    p50 > 0.0 && p50 <= p99 && p99 < 1e6,
                    "{payload} {cpus}{transport}: {p50} {p99}"
                );
            }
        }
    }
    for cpus in ["idle", "busy"] {
        let p50 = f(&format!("floor_udp_64b_{cpus}_p50_us"));
        let p99 = f(&format!("floor_udp_64b_{cpus}_p99_us"));
        assert!(
            p50 > 0.0 && p50 <= p99 && p99 < 1e6,
            "UDP floor {cpus}: {p50} {p99}"
        );
        let ratio = f(&format!("zenoh_over_floor_64b_{cpus}_p50"));
        let expected = f(&format!("roundtrip_64b_{cpus}_p50_us")) / p50;
        assert!(
            (ratio - expected).abs() <= 1e-9 * expected,
            "{cpus}: {ratio} against {expected}"
        );
    }
    // Loopback loses nothing in a healthy run; a lost ping is a timeout of a second, so allow a stray one.
    for lost in ["lost", "lowlatency_lost", "floor_udp_lost"] {
        assert!(f(lost) <= 2.0, "{lost}: {}", f(lost));
    }
}
