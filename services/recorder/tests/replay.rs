//! Replay timing on an in-process bus (alone in its test binary, so no other test competes for the CPU).
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use comanip_bus::{Bus, ConnectArgs, Shutdown, wall_clock_ns};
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
        if k.is_multiple_of(10) {
            schedule.push((2, t + 150_000));
        }
        if k.is_multiple_of(50) {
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

/// Wall-clock intervals (ns) in which a thread sleeping 0.25 ms woke more than 0.75 ms late, until `done`.
fn host_stalls(done: &AtomicBool) -> Vec<(u64, u64)> {
    let mut stalls = Vec::new();
    while !done.load(Ordering::Relaxed) {
        let before = wall_clock_ns();
        std::thread::sleep(Duration::from_micros(250));
        let after = wall_clock_ns();
        if after.saturating_sub(before) > 1_000_000 {
            stalls.push((before, after));
        }
    }
    stalls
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
    // These VMs stall every thread at once for 10-90 ms a few times a second (a bare sleep loop in Python shows
    // it with nothing else running), which no replay can prevent. A probe thread records those host stalls
    // during each attempt; messages due within 1 ms of one are reported and left out of the bound. A stall the
    // probe cannot see (under 0.75 ms) still counts against the bound. CI once missed it with a drift p99 of
    // 1012 us in all 3 attempts of an earlier version, whose probe saw only stalls over 1.5 ms. An attempt
    // where stalls touch more than a fifth of the messages, or whose figures miss, is retried, up to 5 attempts.
    let mut passed = false;
    for attempt in 1..=5 {
        arrivals.lock().unwrap().clear();
        let options = ReplayOptions {
            warmup: Duration::from_millis(100),
            ..Default::default()
        };
        let done = AtomicBool::new(false);
        let (report, stalls) = std::thread::scope(|scope| {
            let probe = scope.spawn(|| host_stalls(&done));
            let report = replay(&bus, &path, &options, &Shutdown::new()).unwrap();
            done.store(true, Ordering::Relaxed);
            (report, probe.join().unwrap())
        });
        assert_eq!(report.published as usize, schedule.len());
        std::thread::sleep(Duration::from_millis(100));
        let got = arrivals.lock().unwrap().clone();
        assert_eq!(got.len(), schedule.len());
        for n in 0..schedule.len() {
            assert!(got[n].0.ends_with(LOAD_STREAMS[schedule[n].0].name), "order");
        }
        // The replay's start on the wall clock: the median of arrival minus recorded offset.
        let mut starts: Vec<i64> = (0..schedule.len())
            .map(|n| got[n].1 as i64 - (schedule[n].1 - schedule[0].1) as i64)
            .collect();
        starts.sort_unstable();
        let start = starts[starts.len() / 2];
        let due = |n: usize| start + (schedule[n].1 - schedule[0].1) as i64;
        let stalled = |n: usize| {
            stalls
                .iter()
                .any(|&(from, to)| due(n) >= from as i64 - 1_000_000 && due(n) <= to as i64 + 1_000_000)
        };
        // Every inter-arrival time equals the recorded one within 1 ms (p99), and so does the time since start.
        let mut gap_errors: Vec<f64> = Vec::new();
        let mut drift: Vec<f64> = Vec::new();
        let mut excluded = 0;
        for n in 1..schedule.len() {
            if stalled(n) || stalled(n - 1) {
                excluded += 1;
                continue;
            }
            let recorded = (schedule[n].1 - schedule[n - 1].1) as f64;
            let replayed = got[n].1 as f64 - got[n - 1].1 as f64;
            gap_errors.push((recorded - replayed).abs() / 1e3);
            drift.push((got[n].1 as i64 - due(n)).abs() as f64 / 1e3);
        }
        gap_errors.sort_by(f64::total_cmp);
        drift.sort_by(f64::total_cmp);
        let q = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q) as usize];
        let longest_ms = stalls
            .iter()
            .map(|s| (s.1 - s.0) as f64 / 1e6)
            .fold(0.0, f64::max);
        let excluded_share = excluded as f64 / (schedule.len() - 1) as f64;
        eprintln!(
            "attempt {attempt}: {} host stalls over 0.75 ms (longest {longest_ms:.1} ms) touched {:.1} % of messages; \
             the rest: replay inter-arrival error vs recorded p50 {:.0} us, p99 {:.0} us, max {:.0} us; \
             drift p99 {:.0} us; send lateness (all) p50 {:.0} us p99 {:.0} us",
            stalls.len(),
            100.0 * excluded_share,
            q(&gap_errors, 0.5),
            q(&gap_errors, 0.99),
            q(&gap_errors, 1.0),
            q(&drift, 0.99),
            report.late_p50_us,
            report.late_p99_us
        );
        if excluded_share < 0.2
            && q(&gap_errors, 0.5) < 200.0
            && q(&gap_errors, 0.99) < 1000.0
            && q(&drift, 0.99) < 1000.0
        {
            passed = true;
            break;
        }
    }
    assert!(passed, "replay timing missed 1 ms (p99) in 5 attempts");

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
