//! `recover` streams: a 200 MB file with a truncated tail is recovered by a child process (this test binary run
//! again in its child mode, so nothing the parent allocated counts) whose peak RSS stays under 64 MiB, under a
//! third of the file. Every complete chunk must come back, in order.
//!
//! A test without libtest's harness (`harness = false` in Cargo.toml): the child mode is chosen by an environment
//! variable in `main`, so no test filter or output capture stands between the child's figures and the parent.
#![allow(clippy::unwrap_used)] // a test binary: a failed step is the test's failure

use std::path::Path;
use std::process::{Command, ExitCode};

use comanip_recorder::{Compression, Config, Log, Recording, peak_rss_bytes, recover};

/// The memory cap the child must stay under, bytes.
const CAP: u64 = 64 << 20;
/// Size of the generated file, bytes (before its tail is cut).
const FILE: u64 = 200_000_000;
/// Bytes cut off the end: less than one 4 MiB chunk, so the last written chunk is incomplete.
const CUT: u64 = 3_000_000;

/// Set in the child's environment: `INPUT\nOUTPUT`.
const CHILD_ENV: &str = "COMANIP_RECOVER_CHILD";
/// The child's report line: `CHILD_REPORT <messages> <peak RSS bytes> <peak RSS before recover, bytes>`.
const REPORT: &str = "CHILD_REPORT";

/// Writes about FILE bytes of uncompressed 4 KiB messages on two channels, each message numbered in bytes
/// 8..16; returns the message count.
fn generate(path: &Path) -> u64 {
    let config = Config {
        compression: Compression::None,
        ..Config::default()
    };
    let mut rec = Recording::create(path, &config).unwrap();
    assert_eq!(rec.path(), path, "the recording went to another file");
    let keys = [
        comanip_protocol::streams::FT_RAW.key("cell1").unwrap(),
        comanip_protocol::streams::ROBOT_STATE.key("cell1").unwrap(),
    ];
    let mut payload = vec![0u8; 4096];
    payload[1] = 1;
    let mut n = 0u64;
    while rec.file_bytes() < FILE {
        // Not a valid header stamp: publish_time falls back to the log time, which is fine for this.
        payload[8..16].copy_from_slice(&n.to_le_bytes());
        rec.write(&keys[(n % 2) as usize], &payload, 1_000_000_000 + n * 1000)
            .unwrap();
        n += 1;
    }
    // A SIGKILL: no summary, the chunk being filled never written; then the tail cut in the middle of a chunk.
    std::mem::forget(rec);
    n
}

/// The child: recover INPUT into OUTPUT and report.
fn child(args: &str) -> ExitCode {
    let (input, output) = args.split_once('\n').expect("INPUT\\nOUTPUT");
    let before = peak_rss_bytes();
    let report = recover(Path::new(input), Path::new(output)).expect("recover");
    println!(
        "{REPORT} {} {} {before}",
        report.written.messages,
        peak_rss_bytes()
    );
    ExitCode::SUCCESS
}

fn parent() -> ExitCode {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    let started = std::time::Instant::now();
    let generated = generate(&path);
    let full = std::fs::metadata(&path).unwrap().len();
    assert!(full >= FILE, "generated {full} bytes, wanted at least {FILE}");
    let cut = full - CUT;
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(cut)
        .unwrap();
    let generated_s = started.elapsed().as_secs_f64();
    let out = dir.path().join("big.recovered.mcap");
    let started = std::time::Instant::now();
    let child = Command::new(std::env::current_exe().unwrap())
        .env(CHILD_ENV, format!("{}\n{}", path.display(), out.display()))
        .output()
        .unwrap();
    let recover_s = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&child.stdout);
    let stderr = String::from_utf8_lossy(&child.stderr);
    assert!(
        child.status.success(),
        "child failed: {}\n{stdout}\n{stderr}",
        child.status
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix(REPORT))
        .unwrap_or_else(|| panic!("no {REPORT} line in the child's output:\n{stdout}\n{stderr}"));
    let figures: Vec<u64> = line.split_whitespace().map(|f| f.parse().unwrap()).collect();
    let [messages, rss, rss_before] = figures[..] else {
        panic!("bad report line {line:?}")
    };
    println!(
        "recover_memory: generated {full} bytes ({generated} messages of 4 KiB) in {generated_s:.1} s, cut to \
         {cut}; the child recovered {messages} messages in {recover_s:.1} s, peak RSS {:.1} MiB ({:.1} MiB before \
         recover; cap {} MiB)",
        rss as f64 / 1_048_576.0,
        rss_before as f64 / 1_048_576.0,
        CAP >> 20
    );
    assert!(rss > 0, "no VmHWM read");
    assert!(rss < CAP, "peak RSS {rss} bytes, cap {CAP}");
    assert!(cut > 3 * CAP, "the file must be well past the cap");
    // Every complete chunk came back; missing are only the cut chunk and the one still open at the "kill"
    // (about 1016 messages of 4 KiB each per 4 MiB chunk).
    assert!(
        messages < generated && messages + 2100 > generated,
        "{messages} of {generated}"
    );
    let fixed = Log::open(&out).unwrap();
    assert!(fixed.is_complete());
    let mut seen = 0u64;
    fixed
        .for_each(|m| {
            assert_eq!(m.data[8..16], seen.to_le_bytes());
            seen += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(seen, messages);
    println!("recover_memory: ok");
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    // `--list` (cargo test -- --list, test runners): name the one test, run nothing.
    if std::env::args().any(|a| a == "--list") {
        println!("recover_memory: test");
        return ExitCode::SUCCESS;
    }
    match std::env::var(CHILD_ENV) {
        Ok(args) => child(&args),
        Err(_) => parent(),
    }
}
