//! The recorder on the bus: a raw subscription feeding a bounded queue, a writer thread writing the MCAP file.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, RawSample, Shutdown};
use serde::Serialize;

use crate::out::{RecordingSummary, Written};
use crate::{Config, Error, Recording};

/// Counters shared by zenoh's callback and the writer thread.
#[derive(Debug, Default)]
struct Counters {
    received: AtomicU64,
    dropped: AtomicU64,
}

/// What a recording session did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordReport {
    /// The file written.
    pub path: PathBuf,
    /// Key expression recorded.
    pub keys: String,
    /// Samples that arrived.
    pub received: u64,
    /// Messages written to the file.
    pub written: u64,
    /// Samples dropped because the writer's queue was full (or the writer had stopped).
    pub dropped: u64,
    /// Samples on keys that name no comanip stream, skipped (counted per key in `file.unknown_keys`).
    pub unknown: u64,
    /// Wall time recorded, s.
    pub wall_s: f64,
    /// What the file holds.
    pub file: RecordingSummary,
}

impl fmt::Display for RecordReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "recorded {} for {:.1} s into {}",
            self.keys,
            self.wall_s,
            self.path.display()
        )?;
        writeln!(
            f,
            "received {}  written {}  dropped {}  unknown-key {}",
            self.received, self.written, self.dropped, self.unknown
        )?;
        for c in &self.file.channels {
            writeln!(f, "  {:<40} {:<36} {:>9}", c.topic, c.type_name, c.messages)?;
        }
        for (key, n) in &self.file.unknown_keys {
            writeln!(f, "  skipped {n} samples on {key} (no comanip stream)")?;
        }
        if self.dropped > 0 {
            writeln!(f, "WARNING: {} samples were dropped", self.dropped)?;
        }
        Ok(())
    }
}

/// Records `config.pattern(cell)` into `out` until `shutdown` is triggered or `duration` has passed, then closes
/// the file properly. Chunks are closed every `config.flush_interval_s`, so a SIGKILL loses at most that much.
/// A drop (full queue) is reported on stderr when it happens and counted in the report.
pub fn record(
    bus: &Bus,
    config: &Config,
    out: &Path,
    shutdown: &Shutdown,
    duration: Option<Duration>,
) -> Result<RecordReport, Error> {
    config.validate()?;
    let keys = config.pattern(bus.cell());
    let recording = Recording::create(out, config)?;
    let (tx, rx) = flume::bounded::<RawSample>(config.queue_capacity);
    let counters = Arc::new(Counters::default());
    let stop = Arc::new(AtomicBool::new(false));
    let flush_every = Duration::from_secs_f64(config.flush_interval_s);

    let writer = {
        let counters = counters.clone();
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("recorder-writer".into())
            .spawn(move || write_loop(recording, &rx, &counters, &stop, flush_every))
            .map_err(|e| Error::Writer(e.to_string()))?
    };

    let started = Instant::now();
    let subscription = {
        let counters = counters.clone();
        bus.subscribe_raw(&keys, move |sample| {
            counters.received.fetch_add(1, Ordering::Relaxed);
            if tx.try_send(sample).is_err() {
                counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        })?
    };
    // Declared once the subscription is: a test or launcher waiting for it knows the recorder is listening.
    let _alive = bus.declare_alive("recorder")?;
    match duration {
        Some(d) => {
            shutdown.wait_timeout(d);
        }
        None => shutdown.wait(),
    }
    // Undeclaring drops the callback and with it the queue's only sender, which ends the writer's loop once it
    // has written everything queued.
    drop(subscription);
    let wall_s = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let file = writer
        .join()
        .map_err(|_| Error::Writer("the writer thread panicked".into()))??;
    let unknown = file.unknown_keys.values().sum();
    Ok(RecordReport {
        path: out.to_owned(),
        keys,
        received: counters.received.load(Ordering::Relaxed),
        written: file.messages,
        dropped: counters.dropped.load(Ordering::Relaxed),
        unknown,
        wall_s,
        file,
    })
}

fn write_loop(
    mut recording: Recording<std::io::BufWriter<std::fs::File>>,
    rx: &flume::Receiver<RawSample>,
    counters: &Counters,
    stop: &AtomicBool,
    flush_every: Duration,
) -> Result<RecordingSummary, Error> {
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
                if recording.write(&sample.key, &sample.payload, sample.received_ns)? == Written::UnknownKey
                    && recording.unknown_count(&sample.key) == 1
                {
                    eprintln!(
                        "comanip recorder: skipping samples on {} (no comanip stream has this key)",
                        sample.key
                    );
                }
            }
            Err(flume::RecvTimeoutError::Timeout) => {}
            Err(flume::RecvTimeoutError::Disconnected) => break,
        }
        let now = Instant::now();
        if now >= next_flush {
            recording.flush()?;
            next_flush = now + flush_every;
            let dropped = counters.dropped.load(Ordering::Relaxed);
            if dropped > reported_drops {
                eprintln!(
                    "comanip recorder: DROPPED {} samples (writer queue full), {dropped} in all",
                    dropped - reported_drops
                );
                reported_drops = dropped;
            }
        }
        // Zenoh may hold the callback (and its sender) a little after undeclaring; never wait on it forever.
        if stop.load(Ordering::Relaxed) {
            let since = *stop_seen.get_or_insert(now);
            if since.elapsed() > Duration::from_secs(2) && rx.is_empty() {
                break;
            }
        }
    }
    while let Ok(sample) = rx.try_recv() {
        recording.write(&sample.key, &sample.payload, sample.received_ns)?;
    }
    recording.finish()
}

/// The file `run` writes: `<out_dir>/comanip-<cell>-<unix seconds>.mcap`.
pub fn default_file(config: &Config, cell: &str) -> PathBuf {
    let unix_s = comanip_bus::wall_clock_ns() / 1_000_000_000;
    config.out_dir.join(format!("comanip-{cell}-{unix_s}.mcap"))
}

/// The recorder as a service of the cell: records everything `config` selects into a new file in
/// `config.out_dir` until `shutdown`, then prints its report to stderr.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    config.validate()?;
    std::fs::create_dir_all(&config.out_dir).map_err(|e| Error::io(&config.out_dir, e))?;
    let path = default_file(config, bus.cell());
    eprintln!("comanip recorder: writing {}", path.display());
    let report = record(bus, config, &path, shutdown, None)?;
    eprint!("{report}");
    Ok(())
}
