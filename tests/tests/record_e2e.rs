//! End to end, two processes: `comanip record` as a child recording what this process publishes over TCP.
//!
//! Needs the release binary: `cargo build --release -p comanip` first (it is looked up beside this test's
//! executable, in target/release).
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_recorder::Log;
use comanip_recorder::load::{LOAD_STREAMS, LoadSent, publish_load};

/// The tests of this file each drive a recorder with 8 streams at 1 kHz; run side by side on 2 cores they
/// starved each other's zenoh threads (a 164 ms stall that dropped 30 ticks of the 30 s run), so they take turns.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn comanip_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/release/deps/record_e2e-<hash> -> target/release/comanip
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .map(|dir| dir.join("comanip"))
        .expect("target dir");
    assert!(
        bin.exists(),
        "{} is missing: build it first with `cargo build --release -p comanip`",
        bin.display()
    );
    bin
}

/// A bus listening on a fresh port for cell `cell`, and the `-e` endpoint for children.
fn listening_bus(cell: &str) -> (Bus, String) {
    let endpoint = comanip_bus::bench::free_loopback_endpoint().expect("a free port");
    let args = ConnectArgs {
        listen: vec![endpoint.clone()],
        cfg: vec!["connect/endpoints:[]".into()],
        cell: cell.into(),
        ..ConnectArgs::default()
    };
    (Bus::open(&args).unwrap(), endpoint)
}

/// Kills the child when dropped, so a failing test leaves nothing running.
struct Recorder(Option<Child>);

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn_recorder(endpoint: &str, cell: &str, out: &Path) -> Recorder {
    let child = Command::new(comanip_binary())
        .args([
            "-e",
            endpoint,
            "--cfg",
            "listen/endpoints:[]",
            "--cell",
            cell,
            "record",
            "--json",
            "--out",
        ])
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn comanip record");
    Recorder(Some(child))
}

/// Waits for the recorder's liveliness token (declared once it has subscribed), then for routes to settle.
fn wait_for_recorder(bus: &Bus) {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let alive = bus.alive_services(Duration::from_millis(300)).unwrap();
        if alive.iter().any(|s| s == "recorder") {
            break;
        }
        assert!(Instant::now() < deadline, "the recorder never came up");
    }
    std::thread::sleep(Duration::from_millis(300));
}

fn stop_gracefully(child: &Child) {
    let status = Command::new("sh")
        .arg("-c")
        .arg(format!("kill -INT {}", child.id()))
        .status()
        .unwrap();
    assert!(status.success());
}

/// Messages per load stream as read from `path`, in file order.
fn read_per_stream(path: &Path, cell: &str) -> (Vec<Vec<Vec<u8>>>, comanip_recorder::ReadOutcome) {
    let log = Log::open(path).unwrap();
    let mut got: Vec<Vec<Vec<u8>>> = vec![Vec::new(); LOAD_STREAMS.len()];
    let outcome = log
        .for_each(|m| {
            let i = LOAD_STREAMS
                .iter()
                .position(|s| m.channel.topic == format!("/comanip/{cell}/{}", s.name))
                .unwrap_or_else(|| panic!("unexpected channel {}", m.channel.topic));
            got[i].push(m.data.to_vec());
            Ok(())
        })
        .unwrap();
    (got, outcome)
}

/// Receive latency per load stream, µs, sorted: a message's `log_time` (receive time) minus the wall time its
/// tick was published (a load message of tick `k` is stamped `k` ms, its `publish_time`).
fn latencies_us(path: &Path, cell: &str, tick_wall_ns: &[u64]) -> Vec<Vec<f64>> {
    let log = Log::open(path).unwrap();
    let mut out = vec![Vec::new(); LOAD_STREAMS.len()];
    log.for_each(|m| {
        let i = LOAD_STREAMS
            .iter()
            .position(|s| m.channel.topic == format!("/comanip/{cell}/{}", s.name))
            .unwrap();
        let k = (m.publish_time / 1_000_000) as usize;
        out[i].push(m.log_time.saturating_sub(tick_wall_ns[k]) as f64 * 1e-3);
        Ok(())
    })
    .unwrap();
    for v in &mut out {
        v.sort_by(f64::total_cmp);
    }
    out
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// How many of `sent` are missing from `got`, which must be an in-order subsequence of it, and the first missing
/// index.
fn missing(got: &[Vec<u8>], sent: &[Vec<u8>]) -> (usize, Option<usize>) {
    let mut next = 0;
    let mut first = None;
    for (k, message) in got.iter().enumerate() {
        let Some(at) = sent[next..].iter().position(|p| p == message) else {
            panic!("recorded message {k} was not published (or out of order)");
        };
        if at > 0 && first.is_none() {
            first = Some(next);
        }
        next += at + 1;
    }
    if next < sent.len() && first.is_none() {
        first = Some(next);
    }
    (sent.len() - got.len(), first)
}

// The 1 kHz streams drop rather than block when zenoh's transmit queue is full. With express QoS (each message in
// a batch of its own) this test lost 3 % of the samples on this loaded machine, in bursts of a few ticks when the
// transmit thread ran late; batched (the streams' QoS now) it loses none.
#[test]
fn records_eight_streams_at_1khz_for_30_s_exactly_as_published() {
    let _turn = one_at_a_time();
    let cell = format!("rec{}", std::process::id());
    let (bus, endpoint) = listening_bus(&cell);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cell.mcap");
    let mut recorder = spawn_recorder(&endpoint, &cell, &out);
    wait_for_recorder(&bus);

    let sent: LoadSent = publish_load(&bus, 1000.0, 30.0, true, &Shutdown::new()).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let child = recorder.0.take().unwrap();
    stop_gracefully(&child);
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "comanip record failed: {:?}",
        output.status
    );
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let total: u64 = sent.sent.iter().sum();
    eprintln!(
        "published {total} in {:.2} s ({} late ticks); recorder: received {} written {} dropped {}",
        sent.wall_s, sent.late_ticks, report["received"], report["written"], report["dropped"]
    );
    for (i, l) in latencies_us(&out, &cell, &sent.tick_wall_ns).iter().enumerate() {
        eprintln!(
            "{:<18} latency publish->recorder p50 {:7.0} us  p99 {:7.0} us  max {:7.0} us",
            LOAD_STREAMS[i].name,
            percentile(l, 0.5),
            percentile(l, 0.99),
            l[l.len() - 1]
        );
    }
    let (got, outcome) = read_per_stream(&out, &cell);
    for (i, stream) in LOAD_STREAMS.iter().enumerate() {
        let bytes: usize = sent.payloads[i].iter().map(Vec::len).sum();
        let (lost, first) = missing(&got[i], &sent.payloads[i]);
        eprintln!(
            "{:<18} published {} ({bytes} B), recorded {}, missing {lost} (first {first:?})",
            stream.name,
            sent.payloads[i].len(),
            got[i].len()
        );
    }
    assert!(total >= 8 * 29_000, "the publisher only managed {total} messages");
    assert_eq!(report["dropped"], 0, "{report}");
    assert_eq!(report["unknown"], 0, "{report}");
    assert_eq!(report["written"].as_u64(), Some(total), "{report}");
    assert!(outcome.complete && outcome.stopped.is_none(), "{outcome:?}");

    for (i, stream) in LOAD_STREAMS.iter().enumerate() {
        assert_eq!(got[i].len(), sent.payloads[i].len(), "{}: count", stream.name);
        let bytes_got: usize = got[i].iter().map(Vec::len).sum();
        let bytes_sent: usize = sent.payloads[i].iter().map(Vec::len).sum();
        assert_eq!(bytes_got, bytes_sent, "{}: bytes", stream.name);
        assert!(
            got[i] == sent.payloads[i],
            "{}: content or order differs",
            stream.name
        );
    }
    if let Ok(keep) = std::env::var("COMANIP_KEEP_RECORDING") {
        std::fs::copy(&out, keep).unwrap();
    }
}

/// Counts the messages of every complete chunk record in the file, independently of the message stream.
fn messages_in_complete_chunks(bytes: &[u8]) -> u64 {
    let mut n = 0u64;
    let records =
        mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    for record in records {
        match record {
            Ok(mcap::records::Record::Chunk { header, data }) => {
                for inner in mcap::read::ChunkReader::new(header, &data).unwrap() {
                    if let mcap::records::Record::Message { .. } = inner.unwrap() {
                        n += 1;
                    }
                }
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    n
}

#[test]
fn a_sigkilled_recorder_leaves_its_complete_chunks_and_recover_makes_the_file_whole() {
    let _turn = one_at_a_time();
    let cell = format!("kill{}", std::process::id());
    let (bus, endpoint) = listening_bus(&cell);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed.mcap");
    let mut recorder = spawn_recorder(&endpoint, &cell, &out);
    wait_for_recorder(&bus);

    let stop = Shutdown::new();
    let publisher = {
        let (bus, stop) = (bus.clone(), stop.clone());
        std::thread::spawn(move || publish_load(&bus, 1000.0, 60.0, true, &stop).unwrap())
    };
    std::thread::sleep(Duration::from_millis(3500));
    // SIGKILL while messages still arrive: the open chunk is lost, the closed ones must not be.
    let mut child = recorder.0.take().unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    stop.trigger();
    let sent = publisher.join().unwrap();

    let bytes = std::fs::read(&out).unwrap();
    let log = Log::open(&out).unwrap();
    assert!(
        !log.is_complete(),
        "a killed recorder cannot have written the summary"
    );
    let (got, outcome) = read_per_stream(&out, &cell);
    // Chunks close every second, so at least two seconds of the three and a half survive.
    let read: usize = got.iter().map(Vec::len).sum();
    eprintln!(
        "killed after 3.5 s: {read} messages in complete chunks, reading stopped: {:?}",
        outcome.stopped
    );
    assert!(read >= 8 * 1500, "only {read} messages survived");
    assert_eq!(
        read as u64,
        messages_in_complete_chunks(&bytes),
        "every complete chunk reads back"
    );
    // What survived is exactly the start of what was published, byte for byte and in order: nothing is lost in
    // transport, and the chunk open at the kill is what goes missing.
    for (i, stream) in LOAD_STREAMS.iter().enumerate() {
        let n = got[i].len();
        assert!(n > 0 && n <= sent.payloads[i].len(), "{}: {n}", stream.name);
        let (_, first) = missing(&got[i], &sent.payloads[i]);
        eprintln!(
            "{}: {n} recorded of {} published, first gap {first:?}",
            stream.name,
            sent.payloads[i].len()
        );
        assert!(
            got[i][..] == sent.payloads[i][..n],
            "{}: the recorded messages are not the first {n} published (first gap at {first:?})",
            stream.name
        );
    }

    let fixed = dir.path().join("fixed.mcap");
    let status = Command::new(comanip_binary())
        .args(["mcap", "recover"])
        .arg(&out)
        .arg("--out")
        .arg(&fixed)
        .status()
        .unwrap();
    assert!(status.success());
    let fixed_log = Log::open(&fixed).unwrap();
    assert!(fixed_log.is_complete());
    let (again, outcome) = read_per_stream(&fixed, &cell);
    assert!(outcome.complete && outcome.stopped.is_none());
    assert_eq!(again, got);
    let info = comanip_recorder::info(&fixed).unwrap();
    assert_eq!(info.messages as usize, read);
    if let Ok(keep) = std::env::var("COMANIP_KEEP_RECOVERED") {
        std::fs::copy(&fixed, keep).unwrap();
    }
}
