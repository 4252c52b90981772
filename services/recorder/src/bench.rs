//! The recorder benchmark behind `comanip bench record`: the CPU share it takes at the cell's rates (eight
//! streams at 1 kHz), the message rate it sustains under a flood, and the rate of the file writer alone.

use std::fmt;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use serde::Serialize;

use crate::load::{LOAD_STREAMS, load_message, publish_load};
use crate::{Config, Error, Recording, record};

/// Benchmark settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchOptions {
    /// Seconds of each phase at the cell's rate (with and without the recorder).
    pub seconds: f64,
    /// Rate of each of the eight streams, Hz.
    pub rate_hz: f64,
    /// Seconds of the flood phase.
    pub flood_seconds: f64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            seconds: 10.0,
            rate_hz: 1000.0,
            flood_seconds: 3.0,
        }
    }
}

/// The benchmark's figures; JSON keys carry their units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordBench {
    /// Streams published.
    pub streams: usize,
    /// Messages offered per second at the cell's rate, all streams.
    pub offered_msgs_per_s: f64,
    /// Process CPU (all threads) publishing the load with no recorder, percent of one core.
    pub baseline_cpu_percent: f64,
    /// Process CPU publishing the load and recording it, percent of one core.
    pub with_recorder_cpu_percent: f64,
    /// The recorder's share: the difference of the two, percent of one core.
    pub recorder_cpu_percent: f64,
    /// Messages written at the cell's rate.
    pub cell_written: u64,
    /// Messages dropped at the cell's rate (should be 0).
    pub cell_dropped: u64,
    /// File growth at the cell's rate, bytes per second (zstd level 1).
    pub file_bytes_per_s: f64,
    /// Messages per second written while publishing as fast as one thread can.
    pub flood_written_msgs_per_s: f64,
    /// Messages dropped during the flood.
    pub flood_dropped: u64,
    /// Messages per second the MCAP writer alone takes (no zenoh, no queue).
    pub writer_only_msgs_per_s: f64,
}

impl fmt::Display for RecordBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "recorder benchmark ({} streams, in-process bus)", self.streams)?;
        writeln!(
            f,
            "  offered at cell rate         {:>12.0} msg/s",
            self.offered_msgs_per_s
        )?;
        writeln!(
            f,
            "  CPU without recorder         {:>12.1} % of a core",
            self.baseline_cpu_percent
        )?;
        writeln!(
            f,
            "  CPU with recorder            {:>12.1} % of a core",
            self.with_recorder_cpu_percent
        )?;
        writeln!(
            f,
            "  recorder CPU share           {:>12.1} % of a core",
            self.recorder_cpu_percent
        )?;
        writeln!(
            f,
            "  written / dropped            {:>12} / {}",
            self.cell_written, self.cell_dropped
        )?;
        writeln!(
            f,
            "  file growth                  {:>12.0} B/s",
            self.file_bytes_per_s
        )?;
        writeln!(
            f,
            "  flood: written               {:>12.0} msg/s",
            self.flood_written_msgs_per_s
        )?;
        writeln!(f, "  flood: dropped               {:>12}", self.flood_dropped)?;
        writeln!(
            f,
            "  MCAP writer alone            {:>12.0} msg/s",
            self.writer_only_msgs_per_s
        )
    }
}

/// CPU time of this process (user + system, every thread), from `/proc/self/stat`.
pub fn process_cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14 and stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    // USER_HZ is 100 on every Linux ABI.
    Some(Duration::from_millis((utime + stime) * 10))
}

fn temp_file(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("comanip-bench-record-{}-{tag}.mcap", std::process::id()))
}

fn cpu_percent(cpu: Duration, wall: f64) -> f64 {
    cpu.as_secs_f64() / wall.max(1e-9) * 100.0
}

/// Publishes the load on `bus` for `seconds` at `rate_hz` (0: flood), recording it when `out` is given.
/// Returns (process CPU, wall s, record report).
fn phase(
    bus: &Bus,
    rate_hz: f64,
    seconds: f64,
    out: Option<&PathBuf>,
) -> Result<(Duration, f64, Option<crate::RecordReport>), Error> {
    let shutdown = Shutdown::new();
    let recorder = out.map(|path| {
        let (bus, path, shutdown) = (bus.clone(), path.clone(), shutdown.clone());
        std::thread::spawn(move || record(&bus, &Config::default(), &path, &shutdown, None))
    });
    // Let the subscription be declared before the load starts.
    std::thread::sleep(Duration::from_millis(200));
    let cpu0 = process_cpu_time().unwrap_or_default();
    let started = Instant::now();
    publish_load(bus, rate_hz, seconds, false, &Shutdown::new())?;
    let mut report = None;
    // Give the writer a moment to drain, inside the measured window: it is the recorder's cost (the baseline
    // waits as long, so both windows are alike).
    std::thread::sleep(Duration::from_millis(300));
    if let Some(handle) = recorder {
        shutdown.trigger();
        report = Some(
            handle
                .join()
                .map_err(|_| Error::Writer("the recorder thread panicked".into()))??,
        );
    }
    let wall = started.elapsed().as_secs_f64();
    let cpu = process_cpu_time().unwrap_or_default().saturating_sub(cpu0);
    Ok((cpu, wall, report))
}

/// Runs the benchmark on an in-process bus.
pub fn run(options: &BenchOptions) -> Result<RecordBench, Error> {
    let bus = Bus::open(&ConnectArgs::in_process())?;
    let cell_path = temp_file("cell");
    let flood_path = temp_file("flood");
    let writer_path = temp_file("writer");

    let (cpu_base, wall_base, _) = phase(&bus, options.rate_hz, options.seconds, None)?;
    let (cpu_rec, wall_rec, cell) = phase(&bus, options.rate_hz, options.seconds, Some(&cell_path))?;
    let file_bytes = std::fs::metadata(&cell_path).map(|m| m.len()).unwrap_or(0);
    let (_, wall_flood, flood) = phase(&bus, 0.0, options.flood_seconds, Some(&flood_path))?;

    // The writer alone, on pre-encoded messages.
    let keys: Vec<String> = LOAD_STREAMS
        .iter()
        .map(|s| s.key(bus.cell()))
        .collect::<Result<_, _>>()
        .map_err(comanip_bus::BusError::from)?;
    let payloads: Vec<Vec<u8>> = (0..LOAD_STREAMS.len()).map(|i| load_message(i, 1)).collect();
    let mut recording = Recording::create(&writer_path, &Config::default())?;
    let n = 400_000u64;
    let started = Instant::now();
    for k in 0..n {
        let i = (k % 8) as usize;
        recording.write(&keys[i], &payloads[i], k * 125_000)?;
    }
    recording.finish()?;
    let writer_only = n as f64 / started.elapsed().as_secs_f64();
    for p in [&cell_path, &flood_path, &writer_path] {
        let _ = std::fs::remove_file(p);
    }

    let (cell_written, cell_dropped) = cell.as_ref().map_or((0, 0), |r| (r.written, r.dropped));
    let (flood_written, flood_dropped) = flood.as_ref().map_or((0, 0), |r| (r.written, r.dropped));
    let baseline = cpu_percent(cpu_base, wall_base);
    let with = cpu_percent(cpu_rec, wall_rec);
    Ok(RecordBench {
        streams: LOAD_STREAMS.len(),
        offered_msgs_per_s: options.rate_hz * LOAD_STREAMS.len() as f64,
        baseline_cpu_percent: baseline,
        with_recorder_cpu_percent: with,
        recorder_cpu_percent: (with - baseline).max(0.0),
        cell_written,
        cell_dropped,
        file_bytes_per_s: file_bytes as f64 / wall_rec,
        flood_written_msgs_per_s: flood_written as f64 / wall_flood,
        flood_dropped,
        writer_only_msgs_per_s: writer_only,
    })
}
