//! `comanip bench cell`: the running cell's timing, measured from outside its services.
//!
//! The bench process is the cell's zenoh router and hosts the sim in real time (1 kHz on the wall clock, as a
//! robot); sensing, intent, ergonomics, planner and driver run as their own processes (`comanip run SERVICE`),
//! connected to it as in a deployment. It stamps, on its own monotonic clock, every raw wrench and robot state
//! the sim publishes (zenoh delivers them to the bench's own subscriptions inside the sim's `put`, which the
//! report checks), every compensated wrench and every command that reaches it, and every plan. From these:
//!
//! - **sensor-to-command latency**: from the publication of raw wrench `k` to the arrival of the first command
//!   that can have used it (stamp at least `k`'s, arriving after the compensated wrench `k` reached the router
//!   that forwards it to the driver): the path sim -> sensing -> driver -> robot, two services and four hops.
//!   With `colocate` (sensing and driver in one process, the wrench handed over inside it) the path has two
//!   hops, and the answer is the first command stamped at least `k`'s (the driver's wrench-sync wait makes
//!   command `k` render wrench `k`; the ticks where it ran out are counted as `wrench_late` reports). With
//!   `in_process` sensing and driver are threads of the bench's process, on the session that hosts the sim (a
//!   cell PC whose robot and F/T interfaces live in the control process): no network hop at all, the same
//!   answer as with `colocate`.
//! - **state-to-command latency**: from robot state `k` to command `k` (the driver's tick alone, two hops).
//! - **period error** of the commands as the robot receives them, `|interval - 1 ms|` between commands `k` and
//!   `k + 1`, and of the robot's own state publication (the sim's pacing, the driver's clock); a **miss** is a
//!   state left unanswered or a command interval off by more than half a period.
//! - **MPC plans per second** reaching the driver's side of the bus.
//!
//! Two phases of equal length follow a warm-up: the machine as it is, then with one lowest-priority CPU burner
//! per core (`comanip bench burn`, `nice -n 19`), so the CPUs never idle. The 1-minute load average is read at
//! each phase's start and end (`/proc/loadavg`), because the figures mean little without it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::bench::quantile;
use comanip_bus::{Bus, BusError, ConnectArgs, Mode, Shutdown, Subscription};
use comanip_protocol::msgs::DriverFault;
use comanip_protocol::streams;
use serde::Serialize;
use thiserror::Error;

/// What to run.
#[derive(Debug, Clone)]
pub struct CellBenchOptions {
    /// The `comanip` binary: each service runs as `comanip run SERVICE`, the burners as `comanip bench burn`.
    pub exe: PathBuf,
    /// A bundled scenario's name or a scenario file. Default `peg-in-hole`.
    pub scenario: String,
    /// The GP model set for intent and planner; default the scenario's bundled one.
    pub model: Option<PathBuf>,
    /// Seconds of each phase (idle, busy), > 0. Default 10.
    pub phase_s: f64,
    /// Seconds before the idle phase (services settle, the person starts), >= 0. Default 2.
    pub warmup_s: f64,
    /// CPU burners in the busy phase; default one per core.
    pub burners: Option<usize>,
    /// Sensing and driver in one process (`comanip run sensing driver`), as on a cell PC: the compensated
    /// wrench reaches the driver inside the process, and the sensor-to-command path has two network hops, not
    /// four. Default false: every service a process of its own.
    pub colocate: bool,
    /// Sensing and driver as threads of the bench's own process, on the session that hosts the sim: the
    /// layout of a cell PC whose robot and F/T interfaces live in the control process (as libfranka's or
    /// ur_rtde's do), so the sensor-to-command path crosses no network hop; intent, ergonomics and planner stay
    /// processes of their own. Excludes `colocate`. Default false.
    pub in_process: bool,
    /// Real-time priority (SCHED_FIFO, 1..=99) for the robot's side of the path: the bench's router and sim,
    /// and sensing and driver (started under `chrt -f`); the other services and the burners stay at the normal
    /// policy (`chrt -o 0`). As on a cell PC where the control path runs real-time and the planner does not.
    /// Needs CAP_SYS_NICE (root) and `chrt` (util-linux). Default None: every thread at the normal policy.
    pub realtime_priority: Option<u8>,
}

impl CellBenchOptions {
    /// Defaults, with the `comanip` binary at `exe`.
    pub fn new(exe: PathBuf) -> Self {
        Self {
            exe,
            scenario: "peg-in-hole".into(),
            model: None,
            phase_s: 10.0,
            warmup_s: 2.0,
            burners: None,
            colocate: false,
            in_process: false,
            realtime_priority: None,
        }
    }
}

/// Why the bench could not run.
#[derive(Debug, Error)]
pub enum CellBenchError {
    /// An option is out of range or names nothing.
    #[error("bench cell: {0}")]
    Options(String),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A file or process could not be made.
    #[error("bench cell: {what}: {reason}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS error.
        reason: String,
    },
    /// A service did not come up or died.
    #[error("bench cell: {0}")]
    Service(String),
    /// The sim failed.
    #[error("bench cell: sim: {0}")]
    Sim(String),
}

/// The figures of one phase. Times in microseconds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PhaseReport {
    /// 1-minute load average at the phase's start and end (None off Linux).
    pub load_average_1m: Option<[f64; 2]>,
    /// Sim steps (robot states) in the phase.
    pub ticks: u64,
    /// Raw wrenches whose latency was measured (a command rendered them within 20 ms).
    pub latency_samples: u64,
    /// Raw wrenches of the phase no command rendered within 20 ms, or whose compensated wrench never arrived:
    /// not in the latency percentiles, so counted here.
    pub unanswered_wrenches: u64,
    /// Median sensor-to-command latency, us.
    pub sensor_to_command_p50_us: f64,
    /// 99th percentile sensor-to-command latency, us.
    pub sensor_to_command_p99_us: f64,
    /// Longest sensor-to-command latency, us.
    pub sensor_to_command_max_us: f64,
    /// Median state-to-command latency (the driver's tick and two hops), us.
    pub state_to_command_p50_us: f64,
    /// 99th percentile state-to-command latency, us.
    pub state_to_command_p99_us: f64,
    /// Median command period error, us.
    pub period_error_p50_us: f64,
    /// 99th percentile command period error, us.
    pub period_error_p99_us: f64,
    /// Largest command period error, us.
    pub period_error_max_us: f64,
    /// Unanswered states plus command intervals off by more than 500 us, per 10^5 ticks.
    pub misses_per_1e5_ticks: f64,
    /// States no command answered.
    pub unanswered_states: u64,
    /// Median period error of the sim's own state publication (the driver's clock), us.
    pub robot_period_error_p50_us: f64,
    /// 99th percentile period error of the state publication, us.
    pub robot_period_error_p99_us: f64,
    /// Driver status reports (50 Hz) with the `wrench_late` fault: a tick's wrench-sync wait ran out.
    pub wrench_late_reports: u64,
    /// Driver status reports in the phase.
    pub status_reports: u64,
    /// MPC plans per wall second.
    pub plans_per_s: f64,
}

/// What `comanip bench cell` measured.
#[derive(Debug, Clone, Serialize)]
pub struct CellBenchReport {
    /// The scenario run.
    pub scenario: String,
    /// How the services ran.
    pub layout: &'static str,
    /// SCHED_FIFO priority of the control path, if it ran real-time.
    pub realtime_priority: Option<u8>,
    /// Seconds per phase.
    pub phase_s: f64,
    /// CPU burners in the busy phase.
    pub burners: usize,
    /// Share of raw wrenches the bench stamped inside the sim's own `put` (1: the publication times are exact).
    pub raw_stamped_inline: f64,
    /// The machine as it is.
    pub idle: PhaseReport,
    /// With the burners.
    pub busy: PhaseReport,
    /// Goal for the sensor-to-command p99, us.
    pub goal_latency_p99_us: f64,
    /// Goal for the period error p99 when the machine is not overloaded, us.
    pub goal_period_error_p99_us: f64,
}

const GOAL_LATENCY_P99_US: f64 = 200.0;
const GOAL_PERIOD_ERROR_P99_US: f64 = 100.0;
/// A command interval off by more than this is a miss, us (half the 1 ms period).
const MISS_US: f64 = 500.0;
const SIM_THREAD: &str = "bench-cell-sim";

/// A table row: name, the figure of a phase, and a note.
type Row = (&'static str, fn(&PhaseReport) -> f64, Option<f64>);

impl std::fmt::Display for CellBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let policy = self
            .realtime_priority
            .map_or("normal scheduling".to_owned(), |p| {
                format!("control path SCHED_FIFO {p}")
            });
        writeln!(
            f,
            "cell timing: {} in real time, {}, {policy}, {} s per phase, busy = {} burners at nice 19",
            self.scenario, self.layout, self.phase_s, self.burners
        )?;
        writeln!(f, "  {:<44} {:>12} {:>12}", "", "idle", "busy")?;
        let load = |p: &PhaseReport| {
            p.load_average_1m
                .map_or("-".to_owned(), |l| format!("{:.2}->{:.2}", l[0], l[1]))
        };
        writeln!(
            f,
            "  {:<44} {:>12} {:>12}",
            "load average (1 min)",
            load(&self.idle),
            load(&self.busy)
        )?;
        let rows: [Row; 14] = [
            ("ticks", |p| p.ticks as f64, None),
            ("sensor-to-command p50 (us)", |p| p.sensor_to_command_p50_us, None),
            (
                "sensor-to-command p99 (us)",
                |p| p.sensor_to_command_p99_us,
                Some(GOAL_LATENCY_P99_US),
            ),
            ("sensor-to-command max (us)", |p| p.sensor_to_command_max_us, None),
            ("state-to-command p50 (us)", |p| p.state_to_command_p50_us, None),
            ("state-to-command p99 (us)", |p| p.state_to_command_p99_us, None),
            ("command period error p50 (us)", |p| p.period_error_p50_us, None),
            (
                "command period error p99 (us)",
                |p| p.period_error_p99_us,
                Some(GOAL_PERIOD_ERROR_P99_US),
            ),
            ("command period error max (us)", |p| p.period_error_max_us, None),
            ("misses per 10^5 ticks", |p| p.misses_per_1e5_ticks, None),
            (
                "raw wrenches unanswered within 20 ms",
                |p| p.unanswered_wrenches as f64,
                None,
            ),
            (
                "robot (sim) period error p99 (us)",
                |p| p.robot_period_error_p99_us,
                None,
            ),
            (
                "driver reports with wrench_late",
                |p| p.wrench_late_reports as f64,
                None,
            ),
            ("MPC plans per s", |p| p.plans_per_s, None),
        ];
        for (name, get, goal) in rows {
            let note = goal.map_or(String::new(), |g| format!("goal <= {g:.0}"));
            writeln!(
                f,
                "  {:<44} {:>12.1} {:>12.1}  {note}",
                name,
                get(&self.idle),
                get(&self.busy)
            )?;
        }
        write!(
            f,
            "  raw wrenches stamped inside the sim's put: {:.1} %",
            self.raw_stamped_inline * 100.0
        )
    }
}

/// Arrival times by sim step (`stamp / 1 ms`), preallocated: the callbacks allocate nothing.
struct Arrivals {
    at: Mutex<Vec<Option<Instant>>>,
}

impl Arrivals {
    fn new(steps: usize) -> Arc<Self> {
        Arc::new(Self {
            at: Mutex::new(vec![None; steps]),
        })
    }

    /// Records the first arrival of step `stamp_ns / 1 ms`.
    fn record(&self, stamp_ns: u64, now: Instant) {
        let k = usize::try_from(stamp_ns / 1_000_000).unwrap_or(usize::MAX);
        let mut at = self.at.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(slot) = at.get_mut(k) {
            slot.get_or_insert(now);
        }
    }

    fn take(&self) -> Vec<Option<Instant>> {
        std::mem::take(&mut *self.at.lock().unwrap_or_else(PoisonError::into_inner))
    }
}

/// Child processes, killed (and reaped) when dropped, so an error never leaves them running.
#[derive(Debug, Default)]
pub struct Children(pub Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> CellBenchError {
    let what = what.into();
    move |e| CellBenchError::Io {
        what,
        reason: e.to_string(),
    }
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

/// `|b - a - 1 ms|`, us.
fn period_error_us(a: Instant, b: Instant) -> f64 {
    (b.saturating_duration_since(a).as_secs_f64() * 1e6 - 1000.0).abs()
}

/// Everything recorded during a run.
#[derive(Clone)]
struct Recorded {
    raw: Vec<Option<Instant>>,
    state: Vec<Option<Instant>>,
    wrench: Vec<Option<Instant>>,
    command: Vec<Option<Instant>>,
    plans: Vec<Instant>,
    /// (arrival, has `wrench_late`).
    statuses: Vec<(Instant, bool)>,
    /// The compensated wrench travels through the router to the driver (separate processes): a command
    /// answers wrench `k` only if it left after wrench `k` reached the router.
    wrench_via_router: bool,
}

/// The figures of steps `range` of a run.
fn phase(rec: &Recorded, range: std::ops::Range<usize>, load: Option<[f64; 2]>) -> PhaseReport {
    let mut latency = Vec::with_capacity(range.len());
    let mut state_latency = Vec::with_capacity(range.len());
    let mut period = Vec::with_capacity(range.len());
    let mut robot_period = Vec::with_capacity(range.len());
    let mut unanswered = 0u64;
    let mut unanswered_wrenches = 0u64;
    let mut misses = 0u64;
    for k in range.clone() {
        let (raw, state, cmd) = (rec.raw[k], rec.state[k], rec.command[k]);
        if let Some(raw) = raw {
            // The first command that can have rendered wrench k: stamped k or later, leaving after wrench k
            // reached the router (when the router forwards it to the driver).
            let answer = rec.wrench[k].and_then(|wrench| {
                (k..(k + 20).min(rec.command.len()))
                    .filter_map(|j| rec.command[j])
                    .find(|c| !rec.wrench_via_router || *c >= wrench)
            });
            match answer {
                Some(c) => latency.push(us(c.saturating_duration_since(raw))),
                None => unanswered_wrenches += 1,
            }
        }
        match (state, cmd) {
            (Some(s), Some(c)) => state_latency.push(us(c.saturating_duration_since(s))),
            (Some(_), None) => {
                unanswered += 1;
                misses += 1;
            }
            _ => {}
        }
        if k + 1 < rec.command.len() {
            if let (Some(a), Some(b)) = (cmd, rec.command[k + 1]) {
                let e = period_error_us(a, b);
                period.push(e);
                if e > MISS_US {
                    misses += 1;
                }
            }
            if let (Some(a), Some(b)) = (state, rec.state[k + 1]) {
                robot_period.push(period_error_us(a, b));
            }
        }
    }
    for v in [&mut latency, &mut state_latency, &mut period, &mut robot_period] {
        v.sort_by(f64::total_cmp);
    }
    let start = rec.state[range.start];
    let end = rec.state[range.end.saturating_sub(1)];
    let (plans_per_s, wrench_late, statuses) = match (start, end) {
        (Some(a), Some(b)) if b > a => {
            let within = |t: &Instant| *t >= a && *t < b;
            let plans = rec.plans.iter().filter(|t| within(t)).count();
            let late = rec.statuses.iter().filter(|s| within(&s.0) && s.1).count();
            let n = rec.statuses.iter().filter(|s| within(&s.0)).count();
            (plans as f64 / (b - a).as_secs_f64(), late as u64, n as u64)
        }
        _ => (0.0, 0, 0),
    };
    let ticks = range.len() as u64;
    PhaseReport {
        load_average_1m: load,
        ticks,
        latency_samples: latency.len() as u64,
        unanswered_wrenches,
        sensor_to_command_p50_us: quantile(&mut latency, 0.5),
        sensor_to_command_p99_us: quantile(&mut latency, 0.99),
        sensor_to_command_max_us: latency.last().copied().unwrap_or(0.0),
        state_to_command_p50_us: quantile(&mut state_latency, 0.5),
        state_to_command_p99_us: quantile(&mut state_latency, 0.99),
        period_error_p50_us: quantile(&mut period, 0.5),
        period_error_p99_us: quantile(&mut period, 0.99),
        period_error_max_us: period.last().copied().unwrap_or(0.0),
        misses_per_1e5_ticks: misses as f64 * 1e5 / ticks.max(1) as f64,
        unanswered_states: unanswered,
        robot_period_error_p50_us: quantile(&mut robot_period, 0.5),
        robot_period_error_p99_us: quantile(&mut robot_period, 0.99),
        wrench_late_reports: wrench_late,
        status_reports: statuses,
        plans_per_s,
    }
}

/// A fresh directory for the run's configs, model and logs.
fn work_dir() -> Result<PathBuf, CellBenchError> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let dir = std::env::temp_dir().join(format!("comanip-bench-cell-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
    Ok(dir)
}

/// `comanip run SERVICES...` as a child process; `config`, when given, is the TOML of a single service.
fn spawn_service(
    exe: &Path,
    dir: &Path,
    endpoint: &str,
    cell: &str,
    services: &[&str],
    config: Option<String>,
    policy: Policy,
) -> Result<Child, CellBenchError> {
    let service = services.join("+");
    let log = std::fs::File::create(dir.join(format!("{service}.log"))).map_err(io("creating a log file"))?;
    let mut c = policy.command(exe);
    c.env_remove("COMANIP_CONNECT")
        .env_remove("COMANIP_LISTEN")
        .env_remove("COMANIP_ZENOH_CONFIG")
        .args(["--cell", cell, "-e", endpoint, "run"])
        .args(services);
    if let Some(text) = config {
        let path = dir.join(format!("{service}.toml"));
        std::fs::write(&path, text).map_err(io(format!("writing {}", path.display())))?;
        c.arg("--config").arg(path);
    }
    c.current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .map_err(io(format!("starting `{} run {service}`", exe.display())))
}

/// The scheduling policy a child process starts with.
#[derive(Debug, Clone, Copy)]
enum Policy {
    /// Whatever the bench has (no real-time anywhere).
    Inherit,
    /// `chrt -o 0`: the normal policy, also when the bench itself runs real-time.
    Normal,
    /// `chrt -f P`: SCHED_FIFO at priority P.
    Fifo(u8),
}

impl Policy {
    fn command(self, program: &Path) -> Command {
        match self {
            Self::Inherit => Command::new(program),
            Self::Normal => {
                let mut c = Command::new("chrt");
                c.args(["-o", "0"]).arg(program);
                c
            }
            Self::Fifo(p) => {
                let mut c = Command::new("chrt");
                c.args(["-f", &p.to_string()]).arg(program);
                c
            }
        }
    }
}

/// Starts `exe bench burn --seconds S`: one CPU kept busy at the lowest priority, `chrt -o 0 nice -n 19`. The
/// normal policy is set explicitly, so a bench started under a real-time policy (`chrt -f`) does not hand it to
/// a burner that never sleeps (which would starve the machine).
pub fn spawn_burner(exe: &Path, seconds: f64) -> std::io::Result<Child> {
    Policy::Normal
        .command(Path::new("nice"))
        .arg("-n19")
        .arg(exe)
        .args(["bench", "burn", "--seconds"])
        .arg(format!("{seconds}"))
        .stdin(Stdio::null())
        .spawn()
}

/// Puts the calling thread under SCHED_FIFO at `priority` (`chrt -f -p` on its thread id): the threads it
/// starts afterwards (zenoh's runtime, the sim) inherit it.
fn make_this_thread_realtime(priority: u8) -> Result<(), CellBenchError> {
    let link = std::fs::read_link("/proc/thread-self").map_err(io("reading /proc/thread-self"))?;
    let tid = link
        .file_name()
        .and_then(|t| t.to_str())
        .ok_or_else(|| CellBenchError::Options("no thread id in /proc/thread-self".into()))?
        .to_owned();
    let out = Command::new("chrt")
        .args(["-f", "-p", &priority.to_string(), &tid])
        .output()
        .map_err(io("running chrt (util-linux) for the real-time priority"))?;
    if !out.status.success() {
        return Err(CellBenchError::Options(format!(
            "realtime priority {priority}: chrt failed ({}); it needs CAP_SYS_NICE",
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(())
}

/// Triggers a shutdown when dropped.
struct StopOnDrop(Shutdown);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.trigger();
    }
}

fn logs(dir: &Path, services: &[&str]) -> String {
    services
        .iter()
        .map(|s| {
            let text = std::fs::read_to_string(dir.join(format!("{s}.log"))).unwrap_or_default();
            format!("--- {s}\n{text}")
        })
        .collect()
}

/// Runs the bench (about `warmup_s + 2 phase_s + 5` s of wall time).
pub fn run_cell_bench(options: &CellBenchOptions) -> Result<CellBenchReport, CellBenchError> {
    if !(options.phase_s > 0.0 && options.phase_s <= 600.0) {
        return Err(CellBenchError::Options(format!(
            "phase_s = {}: must be in (0, 600]",
            options.phase_s
        )));
    }
    if options.realtime_priority.is_some_and(|p| !(1..=99).contains(&p)) {
        return Err(CellBenchError::Options(format!(
            "realtime_priority = {:?}: must be in 1..=99",
            options.realtime_priority
        )));
    }
    if !(options.warmup_s >= 0.0 && options.warmup_s <= 60.0) {
        return Err(CellBenchError::Options(format!(
            "warmup_s = {}: must be in [0, 60]",
            options.warmup_s
        )));
    }
    if options.colocate && options.in_process {
        return Err(CellBenchError::Options(
            "colocate and in_process: choose one layout".into(),
        ));
    }
    let dir = work_dir()?;
    let result = run_in(options, &dir);
    // Keep the logs of a failed run; a good run leaves nothing behind.
    if result.is_ok() {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        eprintln!("bench cell: logs kept in {}", dir.display());
    }
    result
}

fn run_in(options: &CellBenchOptions, dir: &Path) -> Result<CellBenchReport, CellBenchError> {
    let model = match &options.model {
        Some(m) => m.canonicalize().map_err(io(format!("model {}", m.display())))?,
        None => {
            let text = crate::bundled_model(&options.scenario).ok_or_else(|| {
                CellBenchError::Options(format!(
                    "no bundled model for scenario `{}`: give one with --model",
                    options.scenario
                ))
            })?;
            let path = dir.join("model.json");
            std::fs::write(&path, text).map_err(io("writing the bundled model"))?;
            path
        }
    };
    let endpoint = comanip_bus::bench::free_loopback_endpoint().map_err(io("finding a free port"))?;
    let cell = format!("bench-cell-{}", std::process::id());
    if let Some(p) = options.realtime_priority {
        make_this_thread_realtime(p)?;
    }
    let (control_policy, other_policy) = match options.realtime_priority {
        Some(p) => (Policy::Fifo(p), Policy::Normal),
        None => (Policy::Inherit, Policy::Inherit),
    };
    let bus = Bus::open_as(
        &ConnectArgs {
            listen: vec![endpoint.clone()],
            cell: cell.clone(),
            ..Default::default()
        },
        Mode::Router,
    )?;
    let model_line = format!("model = {:?}\n", model.display().to_string());
    let mut processes: Vec<(&[&str], Option<String>)> = vec![
        (&["intent"], Some(model_line.clone())),
        (&["ergonomics"], None),
        (&["planner"], Some(model_line)),
    ];
    if options.colocate {
        processes.insert(0, (&["sensing", "driver"], None));
    } else if options.in_process {
        // Started below, on this process's session (threads inherit this thread's real-time policy).
    } else {
        processes.insert(0, (&["sensing"], None));
        processes.insert(1, (&["driver"], None));
    }
    let names: Vec<&str> = processes.iter().flat_map(|p| p.0.iter().copied()).collect();
    let log_names: Vec<String> = processes.iter().map(|p| p.0.join("+")).collect();
    let log_names: Vec<&str> = log_names.iter().map(String::as_str).collect();
    let mut children = Children(Vec::new());
    for (services, config) in processes {
        let control = services.iter().any(|s| *s == "sensing" || *s == "driver");
        children.0.push(spawn_service(
            &options.exe,
            dir,
            &endpoint,
            &cell,
            services,
            config,
            if control { control_policy } else { other_policy },
        )?);
    }
    let control_shutdown = Shutdown::new();
    let mut control_threads = Vec::new();
    if options.in_process {
        // The same thread helper as `comanip demo`'s cell.
        let (b, s) = (bus.clone(), control_shutdown.clone());
        crate::cell::spawn(&mut control_threads, "sensing", move || {
            comanip_sensing::run(&b, &comanip_sensing::Config::default(), &s).map_err(|e| e.to_string())
        });
        let (b, s) = (bus.clone(), control_shutdown.clone());
        crate::cell::spawn(&mut control_threads, "driver", move || {
            comanip_driver::run(&b, &comanip_driver::Config::default(), &s).map_err(|e| e.to_string())
        });
    }
    // Stops the in-process services however this function returns.
    let _stop_control = StopOnDrop(control_shutdown.clone());
    let ready_by = Instant::now() + Duration::from_secs(30);
    loop {
        let alive = bus.alive_services(Duration::from_millis(200)).unwrap_or_default();
        if names.iter().all(|n| alive.iter().any(|a| a == n)) {
            break;
        }
        if Instant::now() > ready_by
            || children.0.iter_mut().any(|c| matches!(c.try_wait(), Ok(Some(_))))
            || control_threads.iter().any(|(_, t)| t.is_finished())
        {
            return Err(CellBenchError::Service(format!(
                "services not all up within 30 s (alive {alive:?}); logs:\n{}",
                logs(dir, &log_names)
            )));
        }
    }
    // Routes follow the liveliness tokens; let them settle.
    std::thread::sleep(Duration::from_millis(500));

    let total_s = options.warmup_s + 2.0 * options.phase_s + 1.0;
    let steps = (total_s * 1000.0).round() as usize + 2;
    let raw = Arrivals::new(steps);
    let state = Arrivals::new(steps);
    let wrench = Arrivals::new(steps);
    let command = Arrivals::new(steps);
    let plans = Arc::new(Mutex::new(Vec::with_capacity(steps)));
    let statuses = Arc::new(Mutex::new(Vec::with_capacity(steps / 10)));
    let inline = Arc::new(AtomicU64::new(0));
    let raw_seen = Arc::new(AtomicU64::new(0));
    let latest_step = Arc::new(AtomicU64::new(0));
    let mut subs: Vec<Subscription> = Vec::new();
    {
        let (a, inline, seen) = (raw.clone(), inline.clone(), raw_seen.clone());
        subs.push(bus.subscribe(&streams::FT_RAW, move |r| {
            let now = Instant::now();
            seen.fetch_add(1, Ordering::Relaxed);
            if std::thread::current().name() == Some(SIM_THREAD) {
                inline.fetch_add(1, Ordering::Relaxed);
            }
            a.record(r.message.header.stamp.as_nanos(), now);
        })?);
        let (a, latest) = (state.clone(), latest_step.clone());
        subs.push(bus.subscribe(&streams::ROBOT_STATE, move |r| {
            let stamp = r.message.header.stamp.as_nanos();
            a.record(stamp, Instant::now());
            latest.fetch_max(stamp / 1_000_000, Ordering::Relaxed);
        })?);
        let a = wrench.clone();
        subs.push(bus.subscribe(&streams::SENSING_WRENCH, move |r| {
            a.record(r.message.header.stamp.as_nanos(), Instant::now());
        })?);
        let a = command.clone();
        subs.push(bus.subscribe(&streams::ROBOT_COMMAND, move |r| {
            a.record(r.message.header.stamp.as_nanos(), Instant::now());
        })?);
        let p = plans.clone();
        subs.push(bus.subscribe(&streams::PLANNER_PLAN, move |_| {
            p.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(Instant::now());
        })?);
        let s = statuses.clone();
        subs.push(bus.subscribe(&streams::DRIVER_STATUS, move |r| {
            let late = r.message.has_fault(DriverFault::WrenchLate);
            s.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push((Instant::now(), late));
        })?);
    }

    let sim_config = comanip_sim_node::Config {
        scenario: options.scenario.clone(),
        realtime: true,
        duration_s: Some(total_s),
        ..Default::default()
    };
    let shutdown = Shutdown::new();
    let sim = {
        let (b, s) = (bus.clone(), shutdown.clone());
        std::thread::Builder::new()
            .name(SIM_THREAD.into())
            .spawn(move || comanip_sim_node::run(&b, &sim_config, &s).map_err(|e| e.to_string()))
            .map_err(io("starting the sim thread"))?
    };

    let to_step = |s: f64| (s * 1000.0).round() as usize;
    let idle = to_step(options.warmup_s)..to_step(options.warmup_s + options.phase_s);
    // The busy phase starts 0.5 s after the burners do (they need a moment to start).
    let burn_at = idle.end;
    let busy = to_step(options.warmup_s + options.phase_s + 0.5)..to_step(total_s - 0.5);
    let burners = options
        .burners
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let wait_for_step = |k: usize| -> Result<(), CellBenchError> {
        while (latest_step.load(Ordering::Relaxed) as usize) < k {
            if sim.is_finished() {
                return Err(CellBenchError::Sim(format!("ended before step {k}")));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    };
    let load = comanip_bus::bench::load_average_1min;
    // Until the sim has ended on its own: an error here stops it (and returns only once it has stopped).
    let measured = (|| {
        wait_for_step(idle.start)?;
        let idle_load_start = load();
        wait_for_step(burn_at)?;
        let idle_load_end = load();
        let mut burning = Children(Vec::new());
        for _ in 0..burners {
            burning.0.push(
                spawn_burner(&options.exe, options.phase_s + 5.0)
                    .map_err(io("starting a CPU burner (needs `chrt` and `nice`)"))?,
            );
        }
        wait_for_step(busy.start)?;
        Ok::<_, CellBenchError>((idle_load_start, idle_load_end, load(), burning))
    })();
    if measured.is_err() {
        shutdown.trigger();
    }
    let sim_result = sim.join().map_err(|_| CellBenchError::Sim("panicked".into()))?;
    let (idle_load_start, idle_load_end, busy_load_start, burning) = measured?;
    let busy_load_end = load();
    drop(burning);
    std::thread::sleep(Duration::from_millis(200));
    drop(subs);
    let sim_report = sim_result.map_err(CellBenchError::Sim)?;
    for c in &mut children.0 {
        if let Ok(Some(status)) = c.try_wait() {
            return Err(CellBenchError::Service(format!(
                "a service exited during the run ({status}); logs:\n{}",
                logs(dir, &log_names)
            )));
        }
    }
    drop(children);
    control_shutdown.trigger();
    for (name, t) in control_threads {
        match t.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(CellBenchError::Service(format!("in-process {name}: {e}"))),
            Err(_) => return Err(CellBenchError::Service(format!("in-process {name} panicked"))),
        }
    }
    if sim_report.steps < busy.end as u64 {
        return Err(CellBenchError::Sim(format!(
            "only {} steps simulated",
            sim_report.steps
        )));
    }

    let rec = Recorded {
        raw: raw.take(),
        state: state.take(),
        wrench: wrench.take(),
        command: command.take(),
        plans: std::mem::take(&mut *plans.lock().unwrap_or_else(PoisonError::into_inner)),
        statuses: std::mem::take(&mut *statuses.lock().unwrap_or_else(PoisonError::into_inner)),
        wrench_via_router: !(options.colocate || options.in_process),
    };
    let pair = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| [a, b]);
    let seen = raw_seen.load(Ordering::Relaxed).max(1);
    Ok(CellBenchReport {
        scenario: options.scenario.clone(),
        realtime_priority: options.realtime_priority,
        layout: if options.colocate {
            "sensing+driver in one process"
        } else if options.in_process {
            "sim, sensing and driver in one process"
        } else {
            "every service a process"
        },
        phase_s: options.phase_s,
        burners,
        raw_stamped_inline: inline.load(Ordering::Relaxed) as f64 / seen as f64,
        idle: phase(&rec, idle, pair(idle_load_start, idle_load_end)),
        busy: phase(&rec, busy, pair(busy_load_start, busy_load_end)),
        goal_latency_p99_us: GOAL_LATENCY_P99_US,
        goal_period_error_p99_us: GOAL_PERIOD_ERROR_P99_US,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic run: raw at k ms, wrench +50 us, state +10 us, command +120 us; every 10th command 300 us
    /// late and every 100th missing.
    #[test]
    fn phase_figures_follow_their_definitions() {
        let t0 = Instant::now();
        let at = |us: f64| Some(t0 + Duration::from_secs_f64(us * 1e-6));
        let n = 1000;
        let mut rec = Recorded {
            raw: vec![None; n],
            state: vec![None; n],
            wrench: vec![None; n],
            command: vec![None; n],
            plans: (0..50).map(|i| t0 + Duration::from_millis(i * 20)).collect(),
            statuses: vec![],
            wrench_via_router: true,
        };
        for k in 0..n {
            let base = k as f64 * 1000.0;
            rec.raw[k] = at(base);
            rec.wrench[k] = at(base + 50.0);
            rec.state[k] = at(base + 10.0);
            let late = if k % 10 == 5 { 300.0 } else { 0.0 };
            if k % 100 != 7 {
                rec.command[k] = at(base + 120.0 + late);
            }
        }
        let p = phase(&rec, 0..n - 1, None);
        assert_eq!(p.ticks, 999);
        assert!((p.sensor_to_command_p50_us - 120.0).abs() < 1e-6, "{p:?}");
        // Nearest rank over 999 samples: the 990th, the first of the ten 1120 us (below).
        assert!((p.sensor_to_command_p99_us - 1120.0).abs() < 1e-6, "{p:?}");
        assert_eq!((p.latency_samples, p.unanswered_wrenches), (999, 0));
        // A missing command: wrench k is answered by command k + 1, 1120 us after it was published.
        assert!((p.sensor_to_command_max_us - 1120.0).abs() < 1e-6, "{p:?}");
        assert!((p.state_to_command_p50_us - 110.0).abs() < 1e-6, "{p:?}");
        assert_eq!(p.unanswered_states, 10);
        assert!((p.period_error_p50_us - 0.0).abs() < 1e-6, "{p:?}");
        assert!((p.period_error_max_us - 300.0).abs() < 1e-6, "{p:?}");
        assert!(
            (p.misses_per_1e5_ticks - 10.0 * 1e5 / 999.0).abs() < 1e-6,
            "{p:?}"
        );
        // Plans at 20 ms intervals; the phase runs from state 0 (10 us) to state 998: 49 plans in 998 ms.
        assert!((p.plans_per_s - 49.0 / 0.998).abs() < 1e-3, "{p:?}");
        assert_eq!(p.robot_period_error_p99_us, 0.0);
        assert_eq!((p.status_reports, p.wrench_late_reports), (0, 0));

        // A command 700 us late makes two intervals miss by 700 us; a compensated wrench that never arrived is
        // unanswered; statuses in the phase are counted, those with `wrench_late` apart.
        let mut late = rec.clone();
        late.command[600] = at(600_000.0 + 120.0 + 700.0);
        late.wrench[300] = None;
        late.statuses = [(1.0, false), (2.0, true), (3.0, false), (2000.0, true)]
            .iter()
            .map(|&(ms, w)| (t0 + Duration::from_secs_f64(ms * 1e-3), w))
            .collect();
        let q = phase(&late, 0..n - 1, None);
        assert!((q.period_error_max_us - 700.0).abs() < 1e-6, "{q:?}");
        assert!(
            (q.misses_per_1e5_ticks - 12.0 * 1e5 / 999.0).abs() < 1e-6,
            "{q:?}"
        );
        assert_eq!((q.latency_samples, q.unanswered_wrenches), (998, 1));
        assert_eq!((q.status_reports, q.wrench_late_reports), (3, 1));

        // Sensing and driver in one process: a command that reaches the router before the wrench it rendered
        // still answers it (the wrench went to the driver inside the process).
        for k in 0..n {
            rec.wrench[k] = at(k as f64 * 1000.0 + 200.0);
        }
        let via_router = phase(&rec, 0..n - 1, None);
        rec.wrench_via_router = false;
        let colocated = phase(&rec, 0..n - 1, None);
        assert!(
            (colocated.sensor_to_command_p50_us - 120.0).abs() < 1e-6,
            "{colocated:?}"
        );
        assert!(
            (via_router.sensor_to_command_p50_us - 1120.0).abs() < 1e-6,
            "{via_router:?}"
        );
    }
}
