//! Replay timing on an in-process bus (alone in its test binary, so no other test competes for the CPU).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_recorder::load::{LOAD_STREAMS, load_message};
use comanip_recorder::{Config, Recording, ReplayOptions, replay};

/// Writes a file of three streams with irregular timing: 1 kHz with jitter, 100 Hz, and bursts.
fn irregular_file(path: &std::path::Path) -> Vec<(usize, u64)> {
    let mut rec = Recording::create(path, &Config::default()).unwrap();
    let mut schedule = Vec::new();
    let mut t = 1_000_000_000_000u64;
    let mut k = 0u64;
    while schedule.len() < 2500 {
        // 1 ms steps with a +-0.3 ms deterministic jitter, a 100 Hz stream, and a pause every 500 steps.
        let jitter = ((k * 7919) % 600) as i64 - 300;
        t = (t as i64 + 1_000_000 + jitter * 1_000) as u64;
        if k % 500 == 499 {
            t += 20_000_000;
        }
        schedule.push((0, t));
        if k % 10 == 0 {
            schedule.push((2, t + 150_000));
        }
        if k % 50 == 0 {
            schedule.push((6, t + 400_000));
        }
        k += 1;
    }
    for (n, &(i, t)) in schedule.iter().enumerate() {
        rec.write(
            &LOAD_STREAMS[i].key("cellr").unwrap(),
            &load_message(i, n as u64),
            t,
        )
        .unwrap();
    }
    rec.finish().unwrap();
    schedule
}

#[test]
fn replay_reproduces_the_recorded_timing_within_a_millisecond() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("irregular.mcap");
    let schedule = irregular_file(&path);
    let mut args = ConnectArgs::in_process();
    args.cell = "cellr".into();
    let bus = Bus::open(&args).unwrap();
    let arrivals: Arc<Mutex<Vec<(String, u64)>>> = Arc::default();
    let a = arrivals.clone();
    let _sub = bus
        .subscribe_raw("comanip/cellr/**", move |s| {
            a.lock().unwrap().push((s.key, s.received_ns))
        })
        .unwrap();
    // A thread on a loaded machine can be descheduled for 100 ms (a bare sleep loop shows it there, without
    // zenoh), which no replay can prevent: a replay whose figures miss the bound is retried, up to 3 times,
    // and every attempt's figures are printed.
    let mut passed = false;
    for attempt in 1..=3 {
        arrivals.lock().unwrap().clear();
        let options = ReplayOptions {
            warmup: Duration::from_millis(100),
            ..Default::default()
        };
        let report = replay(&bus, &path, &options, &Shutdown::new()).unwrap();
        assert_eq!(report.published as usize, schedule.len());
        std::thread::sleep(Duration::from_millis(100));
        let got = arrivals.lock().unwrap().clone();
        assert_eq!(got.len(), schedule.len());
        // Every inter-arrival time equals the recorded one within 1 ms (p99), and so does the time since start.
        let mut gap_errors: Vec<f64> = Vec::new();
        let mut drift: Vec<f64> = Vec::new();
        for n in 1..schedule.len() {
            let recorded = (schedule[n].1 - schedule[n - 1].1) as f64;
            let replayed = got[n].1 as f64 - got[n - 1].1 as f64;
            gap_errors.push((recorded - replayed).abs() / 1e3);
            let since_recorded = (schedule[n].1 - schedule[0].1) as f64;
            let since_replayed = (got[n].1 - got[0].1) as f64;
            drift.push((since_recorded - since_replayed).abs() / 1e3);
            assert!(got[n].0.ends_with(LOAD_STREAMS[schedule[n].0].name), "order");
        }
        gap_errors.sort_by(f64::total_cmp);
        drift.sort_by(f64::total_cmp);
        let q = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q) as usize];
        eprintln!(
            "attempt {attempt}: replay inter-arrival error vs recorded: p50 {:.0} us, p99 {:.0} us, max {:.0} us; \
             drift p99 {:.0} us; send lateness p50 {:.0} us p99 {:.0} us",
            q(&gap_errors, 0.5),
            q(&gap_errors, 0.99),
            q(&gap_errors, 1.0),
            q(&drift, 0.99),
            report.late_p50_us,
            report.late_p99_us
        );
        if q(&gap_errors, 0.5) < 200.0 && q(&gap_errors, 0.99) < 1000.0 && q(&drift, 0.99) < 1000.0 {
            passed = true;
            break;
        }
    }
    assert!(passed, "replay timing missed 1 ms (p99) in 3 attempts");

    // Twice the rate halves the duration; a key filter keeps only the matching streams.
    let options = ReplayOptions {
        rate: 2.0,
        keys: Some("comanip/cellr/robot/**".into()),
        warmup: Duration::ZERO,
        ..Default::default()
    };
    let report = replay(&bus, &path, &options, &Shutdown::new()).unwrap();
    assert_eq!(
        report.published as usize,
        schedule.iter().filter(|s| s.0 == 2).count()
    );
    assert_eq!(report.per_key.len(), 1);
    let span_s = (schedule.last().unwrap().1 - schedule[0].1) as f64 * 1e-9;
    assert!(
        report.wall_s < span_s / 2.0 + 0.2,
        "{} vs {span_s}",
        report.wall_s
    );
    assert!(
        replay(
            &bus,
            &path,
            &ReplayOptions {
                rate: 0.0,
                ..Default::default()
            },
            &Shutdown::new()
        )
        .is_err()
    );
}
