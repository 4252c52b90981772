//! `recover` streams: a 200 MB file with a truncated tail is recovered by a child process (this test binary
//! run again for one function, so nothing the parent did counts) whose peak RSS stays under 64 MiB, under a
//! third of the file.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use std::path::Path;
use std::process::Command;

use comanip_recorder::{Compression, Config, Log, Recording, peak_rss_bytes, recover};

/// The memory cap the child must stay under, bytes.
const CAP: u64 = 64 << 20;
/// Size of the generated file, bytes (before its tail is cut).
const FILE: u64 = 200_000_000;

const CHILD_ENV: &str = "COMANIP_RECOVER_CHILD";

/// Writes about FILE bytes of uncompressed 4 KiB messages on two channels; returns the message count.
fn generate(path: &Path) -> u64 {
    let config = Config {
        compression: Compression::None,
        ..Config::default()
    };
    let mut rec = Recording::create(path, &config).unwrap();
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
    // A SIGKILL: no summary; then the tail cut in the middle of a chunk.
    std::mem::forget(rec);
    n
}

#[test]
fn recover_child() {
    // Only does something when run by the test below.
    let Ok(args) = std::env::var(CHILD_ENV) else {
        return;
    };
    let (input, output) = args.split_once('\n').unwrap();
    let report = recover(Path::new(input), Path::new(output)).unwrap();
    println!("CHILD {} {}", report.written.messages, peak_rss_bytes());
}

#[test]
fn recover_streams_a_file_larger_than_its_memory_cap() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    let generated = generate(&path);
    let full = std::fs::metadata(&path).unwrap().len();
    // Cut 3 MB off the end: the last chunk (4 MiB) is incomplete.
    let cut = full - 3_000_000;
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(cut)
        .unwrap();
    let out = dir.path().join("big.recovered.mcap");
    let started = std::time::Instant::now();
    let child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "recover_child", "--nocapture", "--test-threads", "1"])
        .env(CHILD_ENV, format!("{}\n{}", path.display(), out.display()))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&child.stdout);
    assert!(
        child.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&child.stderr)
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("CHILD "))
        .expect("the child's figures");
    let (messages, rss) = line.split_once(' ').unwrap();
    let (messages, rss): (u64, u64) = (messages.parse().unwrap(), rss.parse().unwrap());
    println!(
        "recover: {cut} byte file ({generated} messages before the cut) -> {messages} messages in {:.1} s, \
         peak RSS {:.1} MiB (cap {} MiB)",
        started.elapsed().as_secs_f64(),
        rss as f64 / 1048576.0,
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
}
