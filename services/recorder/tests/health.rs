//! The recorder's health and files on an in-process bus: a full disk (a real ENOSPC on a small tmpfs when
//! root, as CI runs) makes it unhealthy at once and its result an error; files are never overwritten; files
//! split by size and by duration; gaps in a publisher's sequence are counted as lost.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown, SourceInfo};
use comanip_protocol::msgs::RecorderState;
use comanip_protocol::streams;
use comanip_recorder::load::publish_load;
use comanip_recorder::{Compression, Config, Error, Log, RecordReport, Recording, record};
use zenoh::Wait;

fn start(
    bus: &Bus,
    config: Config,
    path: PathBuf,
    shutdown: &Shutdown,
) -> std::thread::JoinHandle<Result<RecordReport, Error>> {
    let (bus, shutdown) = (bus.clone(), shutdown.clone());
    std::thread::spawn(move || record(&bus, &config, &path, &shutdown, None))
}

fn wait_alive(bus: &Bus, service: &str, alive: bool, within: Duration) -> bool {
    let end = Instant::now() + within;
    while Instant::now() < end {
        let now = bus
            .alive_services(Duration::from_millis(300))
            .unwrap()
            .iter()
            .any(|s| s == service);
        if now == alive {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

/// A tmpfs of `size` mounted on a fresh folder; unmounted when dropped.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(size: &str) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Self { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| {
        s.lines()
            .find(|l| l.starts_with("Uid:"))
            .is_some_and(|l| l.split_whitespace().nth(1) == Some("0"))
    })
}

#[test]
fn a_full_disk_makes_the_recorder_unhealthy_at_once_and_its_result_an_error() {
    if !is_root() {
        // Not root (CI is): the same error path through a writer that fails like a full disk.
        return a_failing_writer_fails_the_write();
    }
    let disk = Tmpfs::mount("1m").expect("mount a 1 MiB tmpfs (root)");
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let statuses = bus.channel(&streams::RECORDER_STATUS, 1000).unwrap();
    let shutdown = Shutdown::new();
    let config = Config {
        compression: Compression::None,
        flush_interval_s: 0.2,
        ..Config::default()
    };
    let recorder = start(&bus, config, disk.path().join("full.mcap"), &shutdown);
    assert!(
        wait_alive(&bus, "recorder", true, Duration::from_secs(10)),
        "recorder never alive"
    );
    // 8 streams at 1 kHz, uncompressed: about 1.5 MB/s, so the 1 MiB disk fills within a second or two.
    let load = {
        let bus = bus.clone();
        std::thread::spawn(move || publish_load(&bus, 1000.0, 8.0, false, &Shutdown::new()))
    };
    let started = Instant::now();
    let mut error_status = None;
    while started.elapsed() < Duration::from_secs(30) {
        if let Some(s) = statuses.recv_timeout(Duration::from_millis(500))
            && s.message.state == RecorderState::Error
        {
            error_status = Some((s.message, started.elapsed()));
            break;
        }
    }
    let (status, at) = error_status.expect("no error status within 30 s");
    println!(
        "ENOSPC: error status {:.2} s after the load began: {:?}, {} written, {} bytes in {}",
        at.as_secs_f64(),
        status.error,
        status.written,
        status.file_bytes,
        status.file
    );
    assert!(
        status.error.contains("No space left") || status.error.contains("os error 28"),
        "{}",
        status.error
    );
    // The token goes with the error; the status carries it.
    let gone_at = Instant::now();
    assert!(
        wait_alive(&bus, "recorder", false, Duration::from_secs(5)),
        "the token stayed"
    );
    println!(
        "ENOSPC: token gone {:.3} s after the error status arrived",
        gone_at.elapsed().as_secs_f64()
    );
    load.join().unwrap().unwrap();
    shutdown.trigger();
    match recorder.join().unwrap() {
        Err(Error::Recording { reason, report, .. }) => {
            println!(
                "ENOSPC: record() -> Err: {reason}; received {} written {} dropped {}",
                report.received, report.written, report.dropped
            );
            assert!(
                report.dropped > 0,
                "samples after the error are counted as dropped"
            );
            assert!(report.error.is_some());
        }
        other => panic!("expected Error::Recording, got {other:?}"),
    }
    // What reached the disk before the error reads back as whole chunks.
    let log = Log::open(&disk.path().join("full.mcap")).unwrap();
    let outcome = log.for_each(|_| Ok(())).unwrap();
    println!("ENOSPC: {} messages readable in the cut file", outcome.messages);
    assert!(outcome.messages > 0 && !outcome.complete);
}

/// A writer that fails like a full disk after `limit` bytes.
struct FullAfter {
    inner: std::io::Cursor<Vec<u8>>,
    limit: u64,
}

impl Write for FullAfter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.inner.position() + buf.len() as u64 > self.limit {
            return Err(std::io::Error::from_raw_os_error(28));
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FullAfter {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

fn a_failing_writer_fails_the_write() {
    let w = FullAfter {
        inner: std::io::Cursor::new(Vec::new()),
        limit: 20_000,
    };
    let config = Config {
        compression: Compression::None,
        chunk_size_bytes: 4096,
        ..Config::default()
    };
    let mut rec = Recording::new(w, "x.mcap", &config).unwrap();
    let key = streams::FT_RAW.key("cell1").unwrap();
    let payload = comanip_recorder::load::load_message(0, 1);
    let mut failed = None;
    for k in 0..10_000u64 {
        if let Err(e) = rec.write(&key, &payload, k) {
            let mut text = e.to_string();
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                text = format!("{text}: {s}");
                source = s.source();
            }
            failed = Some((k, text));
            break;
        }
    }
    let (k, e) = failed.expect("the write never failed");
    assert!(e.contains("os error 28"), "{e}");
    assert!(k > 10, "{k}");
}

#[test]
fn an_existing_file_is_never_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    std::fs::write(&path, b"an earlier run").unwrap();
    std::fs::write(dir.path().join("run-1.mcap"), b"another").unwrap();
    let rec = Recording::create(&path, &Config::default()).unwrap();
    assert_eq!(rec.path(), dir.path().join("run-2.mcap"));
    rec.finish().unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"an earlier run");
    assert_eq!(std::fs::read(dir.path().join("run-1.mcap")).unwrap(), b"another");
    assert!(Log::open(&dir.path().join("run-2.mcap")).unwrap().is_complete());
}

fn read_back(files: &[comanip_recorder::RecordedFile]) -> u64 {
    let mut total = 0;
    for f in files {
        let log = Log::open(&f.path).unwrap();
        assert!(log.is_complete(), "{}", f.path.display());
        let outcome = log.for_each(|_| Ok(())).unwrap();
        assert_eq!(outcome.messages, f.summary.messages, "{}", f.path.display());
        total += outcome.messages;
    }
    total
}

#[test]
fn recordings_split_by_duration_and_by_size_and_lose_nothing() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // By duration: 1 s files over about 3.5 s.
    let shutdown = Shutdown::new();
    let config = Config {
        split_duration_s: 1.0,
        ..Config::default()
    };
    let recorder = start(&bus, config, dir.path().join("t.mcap"), &shutdown);
    assert!(wait_alive(&bus, "recorder", true, Duration::from_secs(10)));
    let sent = publish_load(&bus, 1000.0, 3.5, false, &Shutdown::new()).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    shutdown.trigger();
    let report = recorder.join().unwrap().unwrap();
    let total: u64 = sent.sent.iter().sum();
    let names: Vec<_> = report
        .files
        .iter()
        .map(|f| f.path.file_name().unwrap().to_owned())
        .collect();
    println!(
        "split by duration: {} files {names:?}, {} of {total} messages",
        names.len(),
        report.written
    );
    assert!(report.files.len() >= 3, "{names:?}");
    assert_eq!(report.files[0].path, dir.path().join("t_0.mcap"));
    assert_eq!(report.files[1].path, dir.path().join("t_1.mcap"));
    assert_eq!(report.dropped, 0);
    assert_eq!(report.written, total);
    assert_eq!(read_back(&report.files), total);
    assert_eq!(report.lost, 0, "{:?}", report.lost_by_key);

    // By size: 256 KiB files, uncompressed 64 KiB chunks.
    let shutdown = Shutdown::new();
    let config = Config {
        split_size_bytes: 256 << 10,
        chunk_size_bytes: 64 << 10,
        compression: Compression::None,
        ..Config::default()
    };
    let recorder = start(&bus, config, dir.path().join("s.mcap"), &shutdown);
    assert!(wait_alive(&bus, "recorder", true, Duration::from_secs(10)));
    let sent = publish_load(&bus, 1000.0, 2.0, false, &Shutdown::new()).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    shutdown.trigger();
    let report = recorder.join().unwrap().unwrap();
    let total: u64 = sent.sent.iter().sum();
    let sizes: Vec<u64> = report.files.iter().map(|f| f.bytes).collect();
    println!(
        "split by size (256 KiB): {} files of {sizes:?} bytes",
        sizes.len()
    );
    assert!(report.files.len() >= 3, "{sizes:?}");
    // Every file but the last passed the split size by at most one chunk (plus its summary).
    for &b in &sizes[..sizes.len() - 1] {
        assert!(
            (256 << 10..(256 << 10) + (64 << 10) + (64 << 10)).contains(&b),
            "{sizes:?}"
        );
    }
    assert_eq!(read_back(&report.files), total);
}

#[test]
fn gaps_in_a_publishers_sequence_are_counted_as_lost() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let shutdown = Shutdown::new();
    let recorder = start(&bus, Config::default(), dir.path().join("g.mcap"), &shutdown);
    assert!(wait_alive(&bus, "recorder", true, Duration::from_secs(10)));
    // The attachment a comanip publisher sends, written by hand with jumps: 1, 2, 5 (3 and 4 lost), 6, 10.
    let key = streams::FT_RAW.key(bus.cell()).unwrap();
    let payload = comanip_recorder::load::load_message(0, 1);
    for seq in [1i64, 2, 5, 6, 10] {
        let info = SourceInfo {
            gid: [9; 16],
            sequence: seq,
            source_timestamp_ns: 0,
        };
        bus.session()
            .put(&key, payload.clone())
            .attachment(info.to_attachment())
            .wait()
            .unwrap();
    }
    // And a real publisher, which numbers its messages itself: nothing lost on an in-process bus.
    let sent = publish_load(&bus, 1000.0, 0.5, false, &Shutdown::new()).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    shutdown.trigger();
    let report = recorder.join().unwrap().unwrap();
    println!(
        "lost {} {:?} of {} sent",
        report.lost,
        report.lost_by_key,
        sent.sent.iter().sum::<u64>() + 5
    );
    assert_eq!(report.lost, 5);
    assert_eq!(report.lost_by_key.get(&key), Some(&5));
    assert_eq!(report.lost_by_key.len(), 1);
}
