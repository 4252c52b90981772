//! The recorder benchmark behind `comanip bench record`: `comanip record` runs as its own process over TCP on
//! loopback, as in a cell. Its CPU share at the cell's rates (eight streams at 1 kHz, plans, statuses) is its
//! process CPU time (`/proc/<pid>/stat`) over wall time; the message rate it sustains is found by flooding it at
//! doubling rates until it loses messages; the MCAP writer alone is timed without zenoh.

use std::fmt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use serde::Serialize;

use crate::load::{LOAD_STREAMS, STATUS_STREAMS, load_message, publish_cell_load, publish_load};
use crate::{Config, Error, Recording};

/// Benchmark settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchOptions {
    /// Seconds of the phase at the cell's rates.
    pub seconds: f64,
    /// Seconds of each flood step.
    pub flood_seconds: f64,
    /// Rate per stream of the first flood step, Hz; each step doubles it, the last publishes as fast as it can.
    pub flood_start_hz: f64,
    /// The writer queue of the recorder during the flood steps, messages: small enough that a writer slower than
    /// the offered rate overflows it within a step (the cell phase uses the recorder's default).
    pub flood_queue: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            seconds: 10.0,
            flood_seconds: 2.0,
            flood_start_hz: 2000.0,
            flood_queue: 4096,
        }
    }
}

/// One flood step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloodStep {
    /// Rate offered per stream, Hz (0: as fast as the publisher can).
    pub offered_hz_per_stream: f64,
    /// Messages per second the publisher actually handed to zenoh, all streams.
    pub published_msgs_per_s: f64,
    /// Messages published.
    pub published: u64,
    /// Messages the recorder wrote.
    pub written: u64,
    /// Messages the recorder dropped from its full writer queue.
    pub queue_dropped: u64,
    /// Messages that never reached the recorder (dropped by zenoh's congestion control).
    pub transport_lost: u64,
    /// The recorder's CPU, percent of one core.
    pub recorder_cpu_percent: f64,
}

/// The benchmark's figures; JSON keys carry their units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordBench {
    /// Streams of the cell load: eight at 1 kHz and the slower plan and status streams.
    pub streams: usize,
    /// Messages per second offered at the cell's rates.
    pub cell_msgs_per_s: f64,
    /// The recorder process's CPU at the cell's rates, percent of one core.
    pub recorder_cpu_percent: f64,
    /// ... percent of the machine (all cores).
    pub recorder_cpu_percent_of_machine: f64,
    /// Cores of the machine.
    pub cores: usize,
    /// Messages published at the cell's rates.
    pub cell_published: u64,
    /// Messages written at the cell's rates.
    pub cell_written: u64,
    /// Messages lost at the cell's rates, queue and transport (should be 0).
    pub cell_lost: u64,
    /// File growth at the cell's rates, bytes per second (zstd level 1).
    pub file_bytes_per_s: f64,
    /// The highest rate, messages per second, at which a flood step lost nothing.
    pub sustained_msgs_per_s: f64,
    /// True when even the fastest step lost nothing: the figure is then the publisher's limit, not the
    /// recorder's.
    pub sustained_is_publisher_limited: bool,
    /// The flood steps, in order.
    pub flood: Vec<FloodStep>,
    /// Messages per second the MCAP writer alone takes (no zenoh, no queue).
    pub writer_only_msgs_per_s: f64,
    /// The 1-minute load average when the benchmark started and ended (the machine may be shared).
    pub loadavg_1min: [f64; 2],
}

impl fmt::Display for RecordBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "recorder benchmark: `comanip record` in its own process, TCP on loopback (load average {:.2} -> {:.2}, {} cores)",
            self.loadavg_1min[0], self.loadavg_1min[1], self.cores
        )?;
        writeln!(
            f,
            "  cell rates ({} streams)       {:>10.0} msg/s",
            self.streams, self.cell_msgs_per_s
        )?;
        writeln!(
            f,
            "  recorder CPU                {:>10.1} % of a core ({:.1} % of the machine)",
            self.recorder_cpu_percent, self.recorder_cpu_percent_of_machine
        )?;
        writeln!(
            f,
            "  published / written / lost  {:>10} / {} / {}",
            self.cell_published, self.cell_written, self.cell_lost
        )?;
        writeln!(
            f,
            "  file growth                 {:>10.0} B/s",
            self.file_bytes_per_s
        )?;
        writeln!(
            f,
            "  sustained (no loss)         {:>10.0} msg/s{}",
            self.sustained_msgs_per_s,
            if self.sustained_is_publisher_limited {
                " (the publisher's limit: no step lost anything)"
            } else {
                ""
            }
        )?;
        for s in &self.flood {
            writeln!(
                f,
                "    offered {:>7} Hz/stream  published {:>8.0} msg/s  written {:>8}  queue-dropped {:>7}  transport-lost {:>7}  CPU {:>5.1} %",
                if s.offered_hz_per_stream > 0.0 {
                    format!("{:.0}", s.offered_hz_per_stream)
                } else {
                    "max".to_owned()
                },
                s.published_msgs_per_s,
                s.written,
                s.queue_dropped,
                s.transport_lost,
                s.recorder_cpu_percent
            )?;
        }
        writeln!(
            f,
            "  MCAP writer alone           {:>10.0} msg/s",
            self.writer_only_msgs_per_s
        )
    }
}

/// CPU time (user + system, every thread) of process `pid`, or of this process, from `/proc/<pid>/stat`.
pub fn process_cpu_time(pid: Option<u32>) -> Option<Duration> {
    let path = match pid {
        Some(pid) => format!("/proc/{pid}/stat"),
        None => "/proc/self/stat".to_owned(),
    };
    let stat = std::fs::read_to_string(path).ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14 and stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    // USER_HZ is 100 on every Linux ABI.
    Some(Duration::from_millis((utime + stime) * 10))
}

/// The 1-minute load average, from `/proc/loadavg` (NaN where there is none).
pub fn loadavg_1min() -> f64 {
    comanip_bus::bench::load_average_1min().unwrap_or(f64::NAN)
}

fn temp_file(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("comanip-bench-record-{}-{tag}.mcap", std::process::id()))
}

/// A `comanip record` child, killed when dropped so an error never leaves it running.
struct RecorderProcess {
    child: Option<Child>,
}

impl Drop for RecorderProcess {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// What the recorder reported when it stopped.
struct Stopped {
    written: u64,
    dropped: u64,
}

impl RecorderProcess {
    /// Starts `exe record` connected to `endpoint` and waits until it has subscribed.
    fn start(exe: &Path, bus: &Bus, endpoint: &str, out: &Path, queue: usize) -> Result<Self, Error> {
        let child = Command::new(exe)
            .args([
                "-e",
                endpoint,
                "--cfg",
                "listen/endpoints:[]",
                "--cell",
                bus.cell(),
            ])
            .args(["record", "--json", "--queue", &queue.to_string(), "--out"])
            .arg(out)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| Error::Writer(format!("starting {} record: {e}", exe.display())))?;
        let process = Self { child: Some(child) };
        let deadline = Instant::now() + Duration::from_secs(20);
        while !bus
            .alive_services(Duration::from_millis(300))?
            .iter()
            .any(|s| s == "recorder")
        {
            if Instant::now() > deadline {
                return Err(Error::Writer(
                    "the recorder process did not come up within 20 s".into(),
                ));
            }
        }
        // Routes settle shortly after the token appears.
        std::thread::sleep(Duration::from_millis(300));
        Ok(process)
    }

    fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Stops it with SIGINT (it closes its file) and reads its JSON report.
    fn stop(mut self) -> Result<Stopped, Error> {
        let child = self
            .child
            .take()
            .ok_or_else(|| Error::Writer("recorder already stopped".into()))?;
        let signalled = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .map_err(|e| Error::Writer(format!("kill -INT: {e}")))?;
        if !signalled.success() {
            return Err(Error::Writer("kill -INT failed".into()));
        }
        let output = child
            .wait_with_output()
            .map_err(|e| Error::Writer(format!("waiting for the recorder: {e}")))?;
        if !output.status.success() {
            return Err(Error::Writer(format!("the recorder failed: {}", output.status)));
        }
        let report: serde_json::Value = serde_json::from_slice(&output.stdout)
            .map_err(|e| Error::Writer(format!("the recorder's report: {e}")))?;
        let field = |k: &str| report[k].as_u64().unwrap_or(0);
        Ok(Stopped {
            written: field("written"),
            dropped: field("dropped"),
        })
    }
}

fn cpu_percent(cpu: Duration, wall: f64) -> f64 {
    cpu.as_secs_f64() / wall.max(1e-9) * 100.0
}

/// One flood step: a fresh recorder, the eight load streams at `rate_hz` each (0: flat out) for `seconds`.
fn flood_step(
    exe: &Path,
    bus: &Bus,
    endpoint: &str,
    rate_hz: f64,
    options: &BenchOptions,
) -> Result<FloodStep, Error> {
    let path = temp_file("flood");
    let recorder = RecorderProcess::start(exe, bus, endpoint, &path, options.flood_queue)?;
    let cpu0 = process_cpu_time(recorder.pid()).unwrap_or_default();
    let started = Instant::now();
    let sent = publish_load(bus, rate_hz, options.flood_seconds, false, &Shutdown::new())?;
    // Let the recorder take what is in flight; its CPU until then belongs to the step.
    std::thread::sleep(Duration::from_millis(500));
    let cpu = process_cpu_time(recorder.pid())
        .unwrap_or_default()
        .saturating_sub(cpu0);
    let wall = started.elapsed().as_secs_f64();
    let stopped = recorder.stop()?;
    let _ = std::fs::remove_file(&path);
    let published: u64 = sent.sent.iter().sum();
    Ok(FloodStep {
        offered_hz_per_stream: rate_hz,
        published_msgs_per_s: published as f64 / sent.wall_s.max(1e-9),
        published,
        written: stopped.written,
        queue_dropped: stopped.dropped,
        transport_lost: published.saturating_sub(stopped.written + stopped.dropped),
        recorder_cpu_percent: cpu_percent(cpu, wall),
    })
}

/// Runs the benchmark, starting the recorder as `exe record` (the `comanip` binary).
pub fn run(options: &BenchOptions, exe: &Path) -> Result<RecordBench, Error> {
    let loadavg_start = loadavg_1min();
    let endpoint = comanip_bus::bench::free_loopback_endpoint()
        .map_err(|e| Error::Writer(format!("finding a free port: {e}")))?;
    let args = ConnectArgs {
        listen: vec![endpoint.clone()],
        cfg: vec!["connect/endpoints:[]".into()],
        cell: format!("benchrec{}", std::process::id()),
        ..ConnectArgs::default()
    };
    let bus = Bus::open(&args)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());

    // The cell's rates, with the recorder's default queue.
    let cell_path = temp_file("cell");
    let recorder =
        RecorderProcess::start(exe, &bus, &endpoint, &cell_path, Config::default().queue_capacity)?;
    let cpu0 = process_cpu_time(recorder.pid()).unwrap_or_default();
    let started = Instant::now();
    let (sent, status_sent) = publish_cell_load(&bus, options.seconds, &Shutdown::new())?;
    let cpu = process_cpu_time(recorder.pid())
        .unwrap_or_default()
        .saturating_sub(cpu0);
    let wall = started.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(500));
    let stopped = recorder.stop()?;
    let file_bytes = std::fs::metadata(&cell_path).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_file(&cell_path);
    let cell_published = sent.sent.iter().sum::<u64>() + status_sent;
    let recorder_cpu = cpu_percent(cpu, wall);

    // Flood at doubling rates until a step loses messages or the publisher cannot go faster.
    // A lossy step after a clean one is followed by one step halfway (in ratio) between them, and the flood ends.
    let mut flood = Vec::new();
    let mut rate = options.flood_start_hz;
    let mut last_clean: Option<f64> = None;
    let mut refined = false;
    loop {
        let step = flood_step(exe, &bus, &endpoint, rate, options)?;
        let lost = step.queue_dropped + step.transport_lost > 0;
        let offered = rate * LOAD_STREAMS.len() as f64;
        let publisher_behind = rate > 0.0 && step.published_msgs_per_s < 0.9 * offered;
        flood.push(step);
        if lost {
            match last_clean {
                Some(clean) if !refined && rate > 1.2 * clean => {
                    rate = (clean * rate).sqrt();
                    refined = true;
                    continue;
                }
                _ => break,
            }
        }
        if refined || rate == 0.0 {
            break;
        }
        last_clean = Some(rate);
        // Once the publisher falls behind its offered rate, the last step publishes flat out.
        rate = if publisher_behind { 0.0 } else { rate * 2.0 };
    }
    let clean: Vec<&FloodStep> = flood
        .iter()
        .filter(|s| s.queue_dropped + s.transport_lost == 0)
        .collect();
    let sustained = clean.iter().map(|s| s.published_msgs_per_s).fold(0.0, f64::max);

    // The writer alone, on pre-encoded messages.
    let writer_path = temp_file("writer");
    let keys: Vec<String> = LOAD_STREAMS
        .iter()
        .map(|s| s.key(bus.cell()))
        .collect::<Result<_, _>>()
        .map_err(comanip_bus::BusError::from)?;
    let payloads: Vec<Vec<u8>> = (0..LOAD_STREAMS.len()).map(|i| load_message(i, 1)).collect();
    let mut recording = Recording::create(&writer_path, &Config::default())?;
    let writer_path = recording.path().to_owned();
    let n = 400_000u64;
    let t0 = Instant::now();
    for k in 0..n {
        let i = (k % 8) as usize;
        recording.write(&keys[i], &payloads[i], k * 125_000)?;
    }
    recording.finish()?;
    let writer_only = n as f64 / t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&writer_path);

    Ok(RecordBench {
        streams: LOAD_STREAMS.len() + STATUS_STREAMS.len(),
        cell_msgs_per_s: cell_published as f64 / sent.wall_s.max(1e-9),
        recorder_cpu_percent: recorder_cpu,
        recorder_cpu_percent_of_machine: recorder_cpu / cores as f64,
        cores,
        cell_published,
        cell_written: stopped.written,
        cell_lost: cell_published.saturating_sub(stopped.written),
        file_bytes_per_s: file_bytes as f64 / wall,
        sustained_msgs_per_s: sustained,
        sustained_is_publisher_limited: clean.len() == flood.len(),
        flood,
        writer_only_msgs_per_s: writer_only,
        loadavg_1min: [loadavg_start, loadavg_1min()],
    })
}
