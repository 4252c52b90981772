//! The recorder on the bus: a raw subscription feeding a bounded queue, a writer thread writing the MCAP files,
//! and the recorder's health (`@alive/recorder`, `recorder/status`).
//!
//! A write error (a full disk, an I/O error) stops the writing at once: the writer thread undeclares the
//! liveliness token (so `comanip services --expect recorder` and the stack's health check fail), publishes a
//! `recorder/status` in state `Error` naming the error, counts everything that arrives after as dropped, and
//! [`record`] returns [`Error::Recording`] when it is stopped, so the process exits non-zero.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::{AliveToken, Bus, Publisher, RawSample, Shutdown, SourceInfo};
use comanip_protocol::msgs::{RecorderState, RecorderStatus};
use comanip_protocol::ros::{Header, Time};
use comanip_protocol::streams;
use serde::Serialize;

use crate::out::{ChannelCount, RecordingSummary, SyncFile, Written};
use crate::{Config, Error, Recording};

/// Longest error text a status carries (the message's string limit).
const MAX_ERROR_TEXT: usize = 250;

/// Per-publisher sequence numbers seen by zenoh's callback: a jump is that many messages lost on the way.
#[derive(Debug, Default)]
struct Sequences {
    /// Last sequence number per publisher GID, and the key it publishes on.
    last: HashMap<[u8; 16], (i64, usize)>,
    /// Keys seen, indexed by `last`'s second field.
    keys: Vec<String>,
    /// Messages lost per key index.
    lost: Vec<u64>,
    /// Samples whose number was not above the last one (reordered or repeated).
    out_of_order: u64,
}

impl Sequences {
    /// Notes a sample; returns the messages lost before it.
    fn note(&mut self, key: &str, source: &SourceInfo) -> u64 {
        match self.last.get_mut(&source.gid) {
            None => {
                // The first sample of a publisher: what it sent before the recorder listened is not lost.
                let index = match self.keys.iter().position(|k| k == key) {
                    Some(i) => i,
                    None => {
                        self.keys.push(key.to_owned());
                        self.lost.push(0);
                        self.keys.len() - 1
                    }
                };
                self.last.insert(source.gid, (source.sequence, index));
                0
            }
            Some((last, index)) => {
                if source.sequence <= *last {
                    self.out_of_order += 1;
                    return 0;
                }
                let gap = (source.sequence - *last - 1) as u64;
                *last = source.sequence;
                self.lost[*index] += gap;
                gap
            }
        }
    }

    fn by_key(&self) -> BTreeMap<String, u64> {
        self.keys
            .iter()
            .zip(&self.lost)
            .filter(|(_, n)| **n > 0)
            .map(|(k, n)| (k.clone(), *n))
            .collect()
    }
}

/// What zenoh's callback, the writer thread and the status publisher share.
struct Shared {
    received: AtomicU64,
    dropped: AtomicU64,
    written: AtomicU64,
    lost: AtomicU64,
    file_bytes: AtomicU64,
    files: AtomicU32,
    failed: AtomicBool,
    sequences: Mutex<Sequences>,
    health: Mutex<Health>,
}

struct Health {
    file: PathBuf,
    error: Option<String>,
    alive: Option<AliveToken>,
    status: Option<Publisher<RecorderStatus>>,
}

impl Shared {
    fn new(file: PathBuf) -> Self {
        Self {
            received: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            written: AtomicU64::new(0),
            lost: AtomicU64::new(0),
            file_bytes: AtomicU64::new(0),
            files: AtomicU32::new(1),
            failed: AtomicBool::new(false),
            sequences: Mutex::new(Sequences::default()),
            health: Mutex::new(Health {
                file,
                error: None,
                alive: None,
                status: None,
            }),
        }
    }

    fn health(&self) -> std::sync::MutexGuard<'_, Health> {
        self.health.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn status(&self, health: &Health) -> RecorderStatus {
        let mut error = health.error.clone().unwrap_or_default();
        if error.len() > MAX_ERROR_TEXT {
            let mut cut = MAX_ERROR_TEXT;
            while !error.is_char_boundary(cut) {
                cut -= 1;
            }
            error.truncate(cut);
        }
        let mut file = health.file.display().to_string();
        if file.len() > MAX_ERROR_TEXT {
            // The end of a long path: its file name.
            let mut start = file.len() - MAX_ERROR_TEXT;
            while !file.is_char_boundary(start) {
                start += 1;
            }
            file = file[start..].to_owned();
        }
        RecorderStatus {
            header: Header {
                stamp: Time::from_nanos(comanip_bus::wall_clock_ns()),
                frame_id: String::new(),
            },
            state: if health.error.is_some() {
                RecorderState::Error
            } else {
                RecorderState::Recording
            },
            file: file.replace('\0', ""),
            files: self.files.load(Ordering::Relaxed),
            received: self.received.load(Ordering::Relaxed),
            written: self.written.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            lost: self.lost.load(Ordering::Relaxed),
            file_bytes: self.file_bytes.load(Ordering::Relaxed),
            error: error.replace('\0', ""),
        }
    }

    /// Publishes the current status (a failed put is reported, never fatal: the bus may be down).
    fn publish_status(&self) {
        let mut health = self.health();
        let status = self.status(&health);
        if let Some(publisher) = health.status.as_mut()
            && let Err(e) = publisher.put(&status)
        {
            eprintln!("comanip recorder: publishing recorder/status failed: {e}");
        }
    }

    /// A write failed: unhealthy at once (token undeclared, error status out), writing stops.
    fn fail(&self, reason: String) {
        eprintln!("comanip recorder: WRITE FAILED, recording stopped: {reason}");
        self.failed.store(true, Ordering::Relaxed);
        {
            let mut health = self.health();
            health.error = Some(reason);
            health.alive = None;
        }
        self.publish_status();
    }

    fn set_file(&self, path: &Path) {
        self.health().file = path.to_owned();
    }
}

/// One file of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordedFile {
    /// Its path.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// What it holds.
    pub summary: RecordingSummary,
}

/// What a recording session did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordReport {
    /// The (first) file written.
    pub path: PathBuf,
    /// Every file written, in order (one unless split by size or duration).
    pub files: Vec<RecordedFile>,
    /// Key expression recorded.
    pub keys: String,
    /// Samples that arrived.
    pub received: u64,
    /// Messages given to the file writer (after a write error, those of the chunk it was writing are not on disk).
    pub written: u64,
    /// Samples dropped because the writer's queue was full, or because a write had failed.
    pub dropped: u64,
    /// Messages that never arrived: jumps in each publisher's sequence number (rmw_zenoh's attachment).
    pub lost: u64,
    /// `lost` per key, only keys that lost some.
    pub lost_by_key: BTreeMap<String, u64>,
    /// Samples whose sequence number was not above their publisher's last (reordered or repeated).
    pub out_of_order: u64,
    /// Samples on keys that name no comanip stream, skipped (counted per key in `file.unknown_keys`).
    pub unknown: u64,
    /// Wall time recorded, s.
    pub wall_s: f64,
    /// What the files hold, all together.
    pub file: RecordingSummary,
    /// The write error that stopped the recording, if one did.
    pub error: Option<String>,
}

impl fmt::Display for RecordReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "recorded {} for {:.1} s into {}{}",
            self.keys,
            self.wall_s,
            self.path.display(),
            if self.files.len() > 1 {
                format!(" and {} more files", self.files.len() - 1)
            } else {
                String::new()
            }
        )?;
        writeln!(
            f,
            "received {}  written {}  dropped {}  lost {}  unknown-key {}",
            self.received, self.written, self.dropped, self.lost, self.unknown
        )?;
        for c in &self.file.channels {
            writeln!(f, "  {:<40} {:<36} {:>9}", c.topic, c.type_name, c.messages)?;
        }
        for (key, n) in &self.file.unknown_keys {
            writeln!(f, "  skipped {n} samples on {key} (no comanip stream)")?;
        }
        for (key, n) in &self.lost_by_key {
            writeln!(
                f,
                "  lost {n} messages on {key} (gaps in the publisher's sequence)"
            )?;
        }
        for file in self.files.iter().skip(1) {
            writeln!(f, "  file {} ({} bytes)", file.path.display(), file.bytes)?;
        }
        if self.dropped > 0 {
            writeln!(f, "WARNING: {} samples were dropped", self.dropped)?;
        }
        if let Some(e) = &self.error {
            writeln!(f, "ERROR: recording stopped by a write error: {e}")?;
        }
        Ok(())
    }
}

/// The path of part `index` of a split recording of `out`: `run.mcap` -> `run_0.mcap`, `run_1.mcap`, ...
pub fn split_path(out: &Path, index: u32) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or_else(|| "recording".to_owned(), |s| s.to_string_lossy().into_owned());
    let name = match out.extension() {
        Some(e) => format!("{stem}_{index}.{}", e.to_string_lossy()),
        None => format!("{stem}_{index}"),
    };
    out.with_file_name(name)
}

/// The current file and the ones finished, splitting by size and duration.
struct Files {
    config: Config,
    out: PathBuf,
    current: Option<Recording<SyncFile>>,
    started: Instant,
    index: u32,
    done: Vec<RecordedFile>,
}

impl Files {
    fn split(config: &Config) -> bool {
        config.split_size_bytes > 0 || config.split_duration_s > 0.0
    }

    fn open(config: &Config, out: &Path) -> Result<Self, Error> {
        let first = if Self::split(config) {
            split_path(out, 0)
        } else {
            out.to_owned()
        };
        Ok(Self {
            config: config.clone(),
            out: out.to_owned(),
            current: Some(Recording::create(&first, config)?),
            started: Instant::now(),
            index: 0,
            done: Vec::new(),
        })
    }

    fn path(&self) -> PathBuf {
        self.current
            .as_ref()
            .map(|r| r.path().to_owned())
            .or_else(|| self.done.last().map(|f| f.path.clone()))
            .unwrap_or_else(|| self.out.clone())
    }

    fn write(&mut self, sample: &RawSample) -> Result<Written, Error> {
        let Some(recording) = self.current.as_mut() else {
            return Err(Error::Writer("no file open".into()));
        };
        recording.write(&sample.key, &sample.payload, sample.received_ns)
    }

    fn flush(&mut self) -> Result<(), Error> {
        match self.current.as_mut() {
            Some(r) => r.flush(),
            None => Ok(()),
        }
    }

    fn bytes(&self) -> u64 {
        self.current.as_ref().map_or(0, |r| r.file_bytes())
    }

    /// Starts the next file when the current one is past the split size or duration; returns its path then.
    fn maybe_rotate(&mut self) -> Result<Option<PathBuf>, Error> {
        let by_size = self.config.split_size_bytes > 0 && self.bytes() >= self.config.split_size_bytes;
        let by_time = self.config.split_duration_s > 0.0
            && self.started.elapsed().as_secs_f64() >= self.config.split_duration_s;
        if !(by_size || by_time) {
            return Ok(None);
        }
        self.finish_current()?;
        self.index += 1;
        let next = Recording::create(&split_path(&self.out, self.index), &self.config)?;
        let path = next.path().to_owned();
        self.current = Some(next);
        self.started = Instant::now();
        Ok(Some(path))
    }

    fn finish_current(&mut self) -> Result<(), Error> {
        if let Some(recording) = self.current.take() {
            let path = recording.path().to_owned();
            let summary = recording.finish()?;
            let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            self.done.push(RecordedFile { path, bytes, summary });
        }
        Ok(())
    }

    /// After a write error: what the failed file was given, without touching the file again.
    fn abandon(&mut self) {
        if let Some(recording) = self.current.take() {
            let path = recording.path().to_owned();
            let summary = recording.summary();
            let bytes = recording.file_bytes();
            // Dropping tries to write the summary; the file refuses it (an earlier write failed).
            drop(recording);
            self.done.push(RecordedFile { path, bytes, summary });
        }
    }
}

/// Records `config.pattern(cell)` into `out` until `shutdown` is triggered or `duration` has passed, then closes
/// the file properly. Chunks are closed (and fsynced) every `config.flush_interval_s` and every
/// `chunk_size_bytes`, so a SIGKILL loses at most that much. An existing `out` is never overwritten: the file
/// gets a suffix (`run-1.mcap`). With a split in `config` the files are `out` with `_0`, `_1`, ... A drop (full
/// queue) is reported on stderr when it happens and counted in the report; a write error makes the recorder
/// unhealthy at once (module docs) and the result [`Error::Recording`].
pub fn record(
    bus: &Bus,
    config: &Config,
    out: &Path,
    shutdown: &Shutdown,
    duration: Option<Duration>,
) -> Result<RecordReport, Error> {
    config.validate()?;
    let keys = config.pattern(bus.cell());
    let files = Files::open(config, out)?;
    let shared = Arc::new(Shared::new(files.path()));
    let (tx, rx) = flume::bounded::<RawSample>(config.queue_capacity);
    let stop = Arc::new(AtomicBool::new(false));
    let flush_every = Duration::from_secs_f64(config.flush_interval_s);

    let writer = {
        let shared = shared.clone();
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("recorder-writer".into())
            .spawn(move || write_loop(files, &rx, &shared, &stop, flush_every))
            .map_err(|e| Error::Writer(e.to_string()))?
    };

    let status = bus.publisher(&streams::RECORDER_STATUS)?;
    let own = status.gid();
    let started = Instant::now();
    let subscription = {
        let shared = shared.clone();
        bus.subscribe_raw(&keys, move |sample| {
            // Its own status is not part of the recording (nor of its counts).
            if sample.source.is_some_and(|s| s.gid == own) {
                return;
            }
            shared.received.fetch_add(1, Ordering::Relaxed);
            if let Some(source) = &sample.source {
                let lost = shared
                    .sequences
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .note(&sample.key, source);
                if lost > 0 {
                    shared.lost.fetch_add(lost, Ordering::Relaxed);
                }
            }
            if shared.failed.load(Ordering::Relaxed) || tx.try_send(sample).is_err() {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        })?
    };
    // Declared once the subscription is: a test or launcher waiting for it knows the recorder is listening.
    let alive = bus.declare_alive("recorder")?;
    {
        let mut health = shared.health();
        health.status = Some(status);
        // A write may already have failed; then the token goes at once.
        if health.error.is_none() {
            health.alive = Some(alive);
        }
    }
    shared.publish_status();
    let deadline = duration.map(|d| started + d);
    loop {
        let now = Instant::now();
        let wait = match deadline {
            Some(d) if now >= d => break,
            Some(d) => (d - now).min(Duration::from_secs(1)),
            None => Duration::from_secs(1),
        };
        if shutdown.wait_timeout(wait) {
            break;
        }
        shared.publish_status();
    }
    // Undeclaring drops the callback and with it the queue's only sender, which ends the writer's loop once it
    // has written everything queued.
    drop(subscription);
    let wall_s = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let (done, error) = writer
        .join()
        .map_err(|_| Error::Writer("the writer thread panicked".into()))?;
    shared.publish_status();
    {
        let mut health = shared.health();
        health.alive = None;
        health.status = None;
    }
    let sequences = shared.sequences.lock().unwrap_or_else(PoisonError::into_inner);
    let file = merge(done.iter().map(|f| &f.summary));
    let report = RecordReport {
        path: done.first().map_or_else(|| out.to_owned(), |f| f.path.clone()),
        keys,
        received: shared.received.load(Ordering::Relaxed),
        written: file.messages,
        dropped: shared.dropped.load(Ordering::Relaxed),
        lost: shared.lost.load(Ordering::Relaxed),
        lost_by_key: sequences.by_key(),
        out_of_order: sequences.out_of_order,
        unknown: file.unknown_keys.values().sum(),
        wall_s,
        file,
        files: done,
        error: error.clone(),
    };
    match error {
        Some(reason) => Err(Error::Recording {
            path: report
                .files
                .last()
                .map_or_else(|| out.to_owned(), |f| f.path.clone()),
            reason,
            report: Box::new(report),
        }),
        None => Ok(report),
    }
}

/// The summaries of several files as one: channels by topic, counts summed.
fn merge<'a>(summaries: impl Iterator<Item = &'a RecordingSummary>) -> RecordingSummary {
    let mut channels: Vec<ChannelCount> = Vec::new();
    let mut unknown_keys = BTreeMap::new();
    let mut bounds: Option<(u64, u64)> = None;
    let mut messages = 0;
    for s in summaries {
        for c in &s.channels {
            match channels.iter_mut().find(|m| m.topic == c.topic) {
                Some(m) => {
                    m.messages += c.messages;
                    m.bytes += c.bytes;
                }
                None => channels.push(c.clone()),
            }
        }
        for (k, n) in &s.unknown_keys {
            *unknown_keys.entry(k.clone()).or_insert(0) += n;
        }
        messages += s.messages;
        if s.messages > 0 {
            bounds = Some(match bounds {
                None => (s.start_ns, s.end_ns),
                Some((a, b)) => (a.min(s.start_ns), b.max(s.end_ns)),
            });
        }
    }
    let (start_ns, end_ns) = bounds.unwrap_or((0, 0));
    RecordingSummary {
        channels,
        messages,
        unknown_keys,
        start_ns,
        end_ns,
    }
}

/// The writer thread: writes, flushes, splits; on a write error, fails the recorder and drains the queue.
fn write_loop(
    mut files: Files,
    rx: &flume::Receiver<RawSample>,
    shared: &Shared,
    stop: &AtomicBool,
    flush_every: Duration,
) -> (Vec<RecordedFile>, Option<String>) {
    let result = write_until_stopped(&mut files, rx, shared, stop, flush_every);
    let result = result.and_then(|()| {
        while let Ok(sample) = rx.try_recv() {
            files.write(&sample)?;
            shared.written.fetch_add(1, Ordering::Relaxed);
        }
        files.finish_current()
    });
    match result {
        Ok(()) => (files.done, None),
        Err(e) => {
            let reason = error_chain(&e);
            shared.fail(reason.clone());
            files.abandon();
            // Whatever still comes is dropped (and counted) until the recorder is stopped.
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(_) => {
                        shared.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(flume::RecvTimeoutError::Timeout) => {
                        if stop.load(Ordering::Relaxed) {
                            break;
                        }
                    }
                    Err(flume::RecvTimeoutError::Disconnected) => break,
                }
            }
            (files.done, Some(reason))
        }
    }
}

/// An error with its sources (`mcap: I/O error ...: No space left on device (os error 28)`): the MCAP
/// library's own message hides the I/O error it wraps.
fn error_chain(e: &Error) -> String {
    let mut text = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        let part = s.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = s.source();
    }
    text
}

fn write_until_stopped(
    files: &mut Files,
    rx: &flume::Receiver<RawSample>,
    shared: &Shared,
    stop: &AtomicBool,
    flush_every: Duration,
) -> Result<(), Error> {
    let mut next_flush = Instant::now() + flush_every;
    let mut reported_drops = 0u64;
    let mut stop_seen: Option<Instant> = None;
    loop {
        let now = Instant::now();
        let wait = next_flush
            .saturating_duration_since(now)
            .min(Duration::from_millis(100));
        match rx.recv_timeout(wait) {
            Ok(sample) => {
                let written = files.write(&sample)?;
                if written == Written::Recorded {
                    shared.written.fetch_add(1, Ordering::Relaxed);
                } else if let Some(r) = files.current.as_ref()
                    && r.unknown_count(&sample.key) == 1
                {
                    eprintln!(
                        "comanip recorder: skipping samples on {} (no comanip stream has this key)",
                        sample.key
                    );
                }
            }
            Err(flume::RecvTimeoutError::Timeout) => {}
            Err(flume::RecvTimeoutError::Disconnected) => return Ok(()),
        }
        let now = Instant::now();
        if now >= next_flush {
            files.flush()?;
            next_flush = now + flush_every;
            let dropped = shared.dropped.load(Ordering::Relaxed);
            if dropped > reported_drops {
                eprintln!(
                    "comanip recorder: DROPPED {} samples (writer queue full), {dropped} in all",
                    dropped - reported_drops
                );
                reported_drops = dropped;
            }
        }
        if let Some(path) = files.maybe_rotate()? {
            eprintln!("comanip recorder: next file {}", path.display());
            shared.files.fetch_add(1, Ordering::Relaxed);
            shared.set_file(&path);
        }
        shared.file_bytes.store(files.bytes(), Ordering::Relaxed);
        // Zenoh may hold the callback (and its sender) a little after undeclaring; never wait on it forever.
        if stop.load(Ordering::Relaxed) {
            let since = *stop_seen.get_or_insert(now);
            if since.elapsed() > Duration::from_secs(2) && rx.is_empty() {
                return Ok(());
            }
        }
    }
}

/// The file `run` writes: `<out_dir>/comanip-<cell>-<unix seconds>.mcap` (with a suffix when that exists).
pub fn default_file(config: &Config, cell: &str) -> PathBuf {
    let unix_s = comanip_bus::wall_clock_ns() / 1_000_000_000;
    config.out_dir.join(format!("comanip-{cell}-{unix_s}.mcap"))
}

/// The recorder as a service of the cell: records everything `config` selects into a new file in
/// `config.out_dir` until `shutdown`, then prints its report to stderr. A write error is an error here, after
/// the report is printed, so the process exits non-zero.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    config.validate()?;
    std::fs::create_dir_all(&config.out_dir).map_err(|e| Error::io(&config.out_dir, e))?;
    let path = default_file(config, bus.cell());
    eprintln!("comanip recorder: writing {}", path.display());
    match record(bus, config, &path, shutdown, None) {
        Ok(report) => {
            eprint!("{report}");
            Ok(())
        }
        Err(Error::Recording { path, reason, report }) => {
            eprint!("{report}");
            Err(Error::Recording { path, reason, report })
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn source(gid: u8, sequence: i64) -> SourceInfo {
        SourceInfo {
            gid: [gid; 16],
            sequence,
            source_timestamp_ns: 0,
        }
    }

    #[test]
    fn sequence_gaps_are_counted_per_publisher_and_key() {
        let mut s = Sequences::default();
        // A publisher first seen at 5: the four before it were sent before the recorder listened.
        assert_eq!(s.note("a", &source(1, 5)), 0);
        assert_eq!(s.note("a", &source(1, 6)), 0);
        assert_eq!(s.note("a", &source(1, 9)), 2);
        // Another publisher on the same key (a restarted service has a new GID): its own sequence.
        assert_eq!(s.note("a", &source(2, 1)), 0);
        assert_eq!(s.note("a", &source(2, 3)), 1);
        assert_eq!(s.note("b", &source(3, 1)), 0);
        assert_eq!(s.note("b", &source(3, 2)), 0);
        // A repeat is not a loss.
        assert_eq!(s.note("b", &source(3, 2)), 0);
        assert_eq!(s.out_of_order, 1);
        assert_eq!(s.by_key(), BTreeMap::from([("a".to_owned(), 3)]));
    }

    #[test]
    fn split_files_are_numbered_like_rosbag2s() {
        assert_eq!(
            split_path(Path::new("/r/run.mcap"), 0),
            Path::new("/r/run_0.mcap")
        );
        assert_eq!(
            split_path(Path::new("/r/run.mcap"), 12),
            Path::new("/r/run_12.mcap")
        );
        assert_eq!(split_path(Path::new("run"), 1), Path::new("run_1"));
    }
}
