//! `comanip bench NAME [--json]`: each benchmark prints a table, or one JSON object whose keys carry units.

use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use comanip_bus::bench::Wait;
use comanip_bus::{Bus, ConnectArgs, bench};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    which: Which,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    json: bool,
}

/// `comanip bench planner --hessian`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum HessianArg {
    /// Gauss-Newton.
    GaussNewton,
    /// The exact Hessian of the Lagrangian.
    Exact,
    /// Both, side by side.
    Both,
}

#[derive(Debug, clap::Subcommand)]
enum Which {
    /// CDR encode/decode and pub/sub round trips between two processes on loopback.
    Bus {
        /// Round trips per figure.
        #[arg(long, default_value_t = 5000)]
        samples: usize,
        /// The zenoh link between the two processes: `tcp` (the cell's default), `udp` or `unixsock`
        /// (`unixsock-stream`).
        #[arg(long, default_value = "tcp", value_parser = ["tcp", "udp", "unixsock"])]
        link: String,
    },
    /// GP prediction (mean, variance, gradients, Hessian) at M = 25..200 and hyperparameter fit time.
    Gp {
        /// Prediction queries per M.
        #[arg(long, default_value_t = 20_000)]
        queries: usize,
        /// Fits timed.
        #[arg(long, default_value_t = 5)]
        fits: usize,
    },
    /// Simulated seconds per wall second in lockstep with the full sensor model, per scenario.
    Sim {
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Runs per scenario (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// The recorder, as its own process over TCP: its CPU share at the cell's rates (8 streams at 1 kHz, plans and
    /// statuses) and the message rate it sustains (flooded at doubling rates until it loses messages).
    Record {
        /// Seconds at the cell's rates.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Seconds of each flood step.
        #[arg(long, default_value_t = 2.0)]
        flood_seconds: f64,
    },
    /// The paper's Table 2 rows: planner solve times along a replay that crosses into contact.
    Planner {
        /// A problem file (see mpc/README.md); default the built-in one.
        #[arg(long)]
        problem: Option<std::path::PathBuf>,
        /// Write the built-in problem to this file and exit.
        #[arg(long)]
        write_problem: Option<std::path::PathBuf>,
        /// Solves per row.
        #[arg(long, default_value_t = 200)]
        solves: usize,
        /// The QP Hessian: Gauss-Newton (what runs online), the exact one (an offline reference), or both
        /// side by side in one run.
        #[arg(long, value_enum, default_value_t = HessianArg::GaussNewton)]
        hessian: HessianArg,
        /// Only the rows whose name contains this text (e.g. `baseline`, `all`).
        #[arg(long)]
        rows: Option<String>,
        /// A shipped problem set instead of one problem: `hard` (mpc/README.md, "Hard problems": stiff hinges,
        /// low GP noise, wide bounds, both schedules, H = 5 and 20), each problem at its own H and dt.
        #[arg(long, value_parser = ["hard"], conflicts_with_all = ["problem", "write_problem"])]
        problem_set: Option<String>,
        /// Only the problems of the set whose description contains this text (e.g. `k126`, `held-h20`).
        #[arg(long, requires = "problem_set")]
        problem_filter: Option<String>,
        /// Write the hard problem set as problem files into this directory and exit.
        #[arg(long)]
        write_problem_set: Option<std::path::PathBuf>,
        /// Horizon of every row (default: the problem's own; the built-in one runs at 5 and 20).
        #[arg(long)]
        horizon: Option<usize>,
        /// Step of every row, s (default: the problem's own; the built-in one runs at 0.045 and 0.02 s).
        #[arg(long)]
        dt: Option<f64>,
        /// Solve modes: both (default), `converge` or `rti` (not `--mode`, which is the zenoh session's).
        #[arg(long, value_parser = ["converge", "rti"])]
        solve_mode: Option<String>,
        /// Also solve every N-th state of each row with the reference (exact Hessian, up to 100 iterations,
        /// from the plan and from a cold start) and report the plans' objective against it; 0 = off.
        #[arg(long, default_value_t = 0)]
        reference_every: usize,
        /// SQP iterations per solve of every row (`solver.max_iterations`, 1..=1000; default: the problem's).
        #[arg(long)]
        max_iterations: Option<usize>,
        /// Width over which every row's planner smooths a stiff hinge's kink, m (`solver.kink_width`, 0 = off;
        /// default: the problem's). The reference plans on the exact hinge.
        #[arg(long)]
        kink_width: Option<f64>,
    },
    /// The running cell: sensor-to-command latency, driver period error and MPC plans per second, with the
    /// services in their own processes and the sim in real time, idle and with a busy CPU.
    Cell {
        /// Seconds of each phase (idle, busy).
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Seconds before the idle phase.
        #[arg(long, default_value_t = 2.0)]
        warmup: f64,
        /// The scenario.
        #[arg(long, default_value = "peg-in-hole")]
        scenario: String,
        /// A GP model set (default: the scenario's bundled one).
        #[arg(long)]
        model: Option<std::path::PathBuf>,
        /// CPU burners in the busy phase (default: one per core).
        #[arg(long)]
        burners: Option<usize>,
        /// Sensing and driver in one process (`comanip run sensing driver`), as on a cell PC.
        #[arg(long, conflicts_with = "in_process")]
        colocate: bool,
        /// Sensing and driver as threads of the bench's process, beside the sim (the robot's interface), as on
        /// a cell PC whose robot and F/T interfaces live in the control process: no network hop on the
        /// sensor-to-command path.
        #[arg(long)]
        in_process: bool,
        /// SCHED_FIFO priority (1-99) for the control path: the bench's router and sim, sensing and driver
        /// (needs root or CAP_SYS_NICE, and `chrt`); planner, intent, ergonomics and burners stay normal.
        #[arg(long, value_name = "PRIORITY")]
        realtime: Option<u8>,
    },
    /// (internal) The second process of `bench bus`: answers pings over zenoh and echoes UDP.
    #[command(hide = true)]
    BusPong,
    /// (internal) Keeps a CPU busy at the lowest priority for the given seconds.
    #[command(hide = true)]
    Burn {
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
    },
}

pub fn run(connect: &ConnectArgs, args: Args) -> Result<()> {
    match args.which {
        Which::Bus { samples, link } => bus(connect, samples, &link, args.json),
        Which::Gp { queries, fits } => {
            let settings = comanip_models::GpBenchSettings {
                queries,
                fit_repeats: fits,
            };
            print_report(&comanip_models::run_gp_benchmark(&settings)?, args.json)
        }
        Which::Sim { seconds, repeats } => {
            let config = comanip_sim::BenchConfig {
                simulated_s: seconds,
                repeats,
            };
            print_report(&comanip_sim::run_bench(&config)?, args.json)
        }
        Which::Record {
            seconds,
            flood_seconds,
        } => {
            let options = comanip_recorder::bench::BenchOptions {
                seconds,
                flood_seconds,
                ..Default::default()
            };
            let report = comanip_recorder::bench::run(&options, &std::env::current_exe()?)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(())
        }
        Which::Planner {
            problem,
            write_problem,
            solves,
            hessian,
            rows,
            problem_set,
            problem_filter,
            write_problem_set,
            horizon,
            dt,
            solve_mode,
            reference_every,
            max_iterations,
            kink_width,
        } => {
            if let Some(path) = write_problem {
                let p = comanip_mpc::builtin_problem(5, 0.045, true)?;
                comanip_mpc::write_problem(&path, &p)?;
                eprintln!("wrote {}", path.display());
                return Ok(());
            }
            if let Some(dir) = write_problem_set {
                std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
                for p in comanip_mpc::hard_problems()? {
                    let name = p.description.split(':').next().unwrap_or("problem");
                    let path = dir.join(format!("{name}.json"));
                    comanip_mpc::write_problem(&path, &p)?;
                    eprintln!("wrote {}", path.display());
                }
                return Ok(());
            }
            if let Some(h) = horizon
                && !(1..=100).contains(&h)
            {
                bail!("--horizon {h}: expected 1..=100 steps");
            }
            if let Some(d) = dt
                && !(d > 0.0 && d <= 1.0)
            {
                bail!("--dt {d}: expected (0, 1] s");
            }
            let problem = problem.map(|p| comanip_mpc::read_problem(&p)).transpose()?;
            let problems = match problem_set.as_deref() {
                Some(_) => comanip_mpc::hard_problems()?
                    .into_iter()
                    .filter(|p| {
                        problem_filter
                            .as_deref()
                            .is_none_or(|f| p.description.contains(f))
                    })
                    .collect(),
                None => Vec::new(),
            };
            if problem_set.is_some() && problems.is_empty() {
                bail!("--problem-filter matches no problem of the set");
            }
            use comanip_mpc::SolveMode;
            let modes = match solve_mode.as_deref() {
                Some("converge") => vec![SolveMode::Converge],
                Some(_) => vec![SolveMode::RealTimeIteration],
                None => vec![SolveMode::Converge, SolveMode::RealTimeIteration],
            };
            use comanip_mpc::HessianKind;
            let hessians = match hessian {
                HessianArg::GaussNewton => vec![HessianKind::GaussNewton],
                HessianArg::Exact => vec![HessianKind::Exact],
                HessianArg::Both => vec![HessianKind::GaussNewton, HessianKind::Exact],
            };
            let settings = comanip_mpc::PlannerBenchSettings {
                problem,
                problems,
                solves,
                hessians,
                row_filter: rows,
                horizon,
                dt,
                modes,
                reference_every,
                max_iterations,
                kink_width,
                ..Default::default()
            };
            print_report(&comanip_mpc::run_planner_benchmark(&settings)?, args.json)
        }
        Which::Cell {
            seconds,
            warmup,
            scenario,
            model,
            burners,
            colocate,
            in_process,
            realtime,
        } => {
            let options = comanip_cell::CellBenchOptions {
                scenario,
                model,
                phase_s: seconds,
                warmup_s: warmup,
                burners,
                colocate,
                in_process,
                realtime_priority: realtime,
                ..comanip_cell::CellBenchOptions::new(std::env::current_exe()?)
            };
            print_report(&comanip_cell::run_cell_bench(&options)?, args.json)
        }
        Which::BusPong => {
            let bus = Bus::open(connect)?;
            let _pong = bench::serve_pong(&bus)?;
            let udp = bench::serve_udp_echo().context("starting the UDP echo")?;
            // The pinging process reads this line to find the echo.
            println!("udp-echo {udp}");
            super::park_forever()
        }
        Which::Burn { seconds } => {
            let end = std::time::Instant::now() + Duration::from_secs_f64(seconds);
            let mut x = 0u64;
            while std::time::Instant::now() < end {
                for _ in 0..10_000 {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            }
            Ok(())
        }
    }
}

/// Starts a `bench bus-pong` process connected to `endpoint` with the extra `--cfg` overrides; returns it with
/// the address of its UDP echo (the first line it prints).
fn spawn_pong(
    exe: &std::path::Path,
    cell: &str,
    endpoint: &str,
    cfg: &[&str],
) -> Result<(std::process::Child, std::net::SocketAddr)> {
    use std::io::BufRead;
    let mut command = Command::new(exe);
    command.args(["--cell", cell, "-e", endpoint, "--cfg", "listen/endpoints:[]"]);
    for c in cfg {
        command.args(["--cfg", c]);
    }
    let mut child = command
        .args(["bench", "bus-pong"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .context("starting the pong process")?;
    let mut line = String::new();
    let stdout = child.stdout.take().context("the pong process's stdout")?;
    std::io::BufReader::new(stdout)
        .read_line(&mut line)
        .context("reading the pong process's UDP address")?;
    let address = line
        .trim()
        .strip_prefix("udp-echo ")
        .and_then(|a| a.parse().ok())
        .with_context(|| format!("the pong process printed {line:?}, not `udp-echo ADDRESS`"));
    match address {
        Ok(address) => Ok((child, address)),
        Err(e) => {
            let _ = child.kill();
            let _ = child.wait();
            Err(e)
        }
    }
}

/// A free endpoint on loopback for `bench bus --link LINK`; a unix socket is `DIR/comanip-bench-PID-NAME.sock`
/// (a stale one of that name is removed first).
fn bench_endpoint(link: &str, dir: &std::path::Path, name: &str) -> Result<String> {
    let tcp = bench::free_loopback_endpoint().context("finding a free port")?;
    Ok(match link {
        "udp" => tcp.replacen("tcp/", "udp/", 1),
        "unixsock" => {
            let path = dir.join(format!("comanip-bench-{}-{name}.sock", std::process::id()));
            let _ = std::fs::remove_file(&path);
            format!("unixsock-stream/{}", path.display())
        }
        _ => tcp,
    })
}

/// One phase (idle or busy) of `bench bus`: every row interleaved, so that all see the same machine state.
struct BusPhase {
    small: bench::RoundTrip,
    plan: bench::RoundTrip,
    polling: bench::RoundTrip,
    wakeup: bench::RoundTrip,
    lowlatency_small: bench::RoundTrip,
    lowlatency_plan: bench::RoundTrip,
    udp: bench::RoundTrip,
}

impl BusPhase {
    fn measure(
        default: &bench::Pinger,
        lowlatency: &bench::Pinger,
        udp: &bench::UdpPinger,
        plan_bytes: usize,
        samples: usize,
    ) -> Self {
        use bench::Probe;
        let rows = [
            (Probe::Zenoh(default, Wait::Block), 64),
            (Probe::Zenoh(default, Wait::Block), plan_bytes),
            (Probe::Zenoh(default, Wait::BusyPoll), 64),
            (Probe::Zenoh(default, Wait::Wakeup), 64),
            (Probe::Zenoh(lowlatency, Wait::Block), 64),
            (Probe::Zenoh(lowlatency, Wait::Block), plan_bytes),
            (Probe::Udp(udp), 64),
        ];
        let r = bench::interleaved_round_trips(&rows, samples);
        Self {
            small: r[0],
            plan: r[1],
            polling: r[2],
            wakeup: r[3],
            lowlatency_small: r[4],
            lowlatency_plan: r[5],
            udp: r[6],
        }
    }

    fn default_lost(&self) -> usize {
        self.small.lost + self.plan.lost + self.polling.lost + self.wakeup.lost
    }
}

fn bus(connect: &ConnectArgs, samples: usize, link: &str, json: bool) -> Result<()> {
    let exe = std::env::current_exe()?;
    // Two session pairs, each ours <-> one pong process: zenoh's default transport and its low-latency one
    // (which both ends of a link must use). Each pair has a cell of its own so that no ping crosses over.
    let socket_dir = std::env::temp_dir();
    let endpoint = bench_endpoint(link, &socket_dir, "default")?;
    let mut ours = connect.clone();
    ours.listen = vec![endpoint.clone()];
    ours.connect = vec![];
    let bus = Bus::open(&ours).context("opening the benchmark session")?;
    let lowlatency_endpoint = bench_endpoint(link, &socket_dir, "lowlatency")?;
    let mut ours_lowlatency = ours.clone();
    ours_lowlatency.cell = format!("{}-lowlatency", bus.cell());
    ours_lowlatency.listen = vec![lowlatency_endpoint.clone()];
    ours_lowlatency
        .cfg
        .extend(bench::LOWLATENCY_CFG.iter().map(|c| c.to_string()));
    let bus_lowlatency = Bus::open(&ours_lowlatency).context("opening the low-latency benchmark session")?;
    let mut children = comanip_cell::Children(vec![]);
    let (pong, udp_echo) = spawn_pong(&exe, bus.cell(), &endpoint, &[])?;
    children.0.push(pong);
    let (pong, _) = spawn_pong(
        &exe,
        bus_lowlatency.cell(),
        &lowlatency_endpoint,
        &bench::LOWLATENCY_CFG,
    )?;
    children.0.push(pong);
    if !bench::wait_for_pong(&bus, Duration::from_secs(15))? {
        bail!("the pong process did not answer within 15 s");
    }
    if !bench::wait_for_pong(&bus_lowlatency, Duration::from_secs(15))? {
        bail!("the low-latency pong process did not answer within 15 s");
    }
    let default = bench::Pinger::new(&bus)?;
    let lowlatency = bench::Pinger::new(&bus_lowlatency)?;
    let udp = bench::UdpPinger::new(udp_echo).context("opening the UDP pinger")?;
    let (encode_wrench_ns, decode_wrench_ns) = bench::cdr_wrench_ns(200_000);
    let plan_bytes = bench::plan_payload_bytes();
    let idle = BusPhase::measure(&default, &lowlatency, &udp, plan_bytes, samples);
    // Busy: one lowest-priority burner per core keeps the CPUs from idling.
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    for _ in 0..cores {
        children.0.push(
            comanip_cell::spawn_burner(&exe, 600.0)
                .context("starting a CPU burner (needs `chrt` and `nice`)")?,
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    let busy = BusPhase::measure(&default, &lowlatency, &udp, plan_bytes, samples);
    drop(children);
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let report = bench::BusReport {
        encode_wrench_ns,
        decode_wrench_ns,
        plan_payload_bytes: plan_bytes,
        roundtrip_64b_idle_p50_us: idle.small.p50_us,
        roundtrip_64b_idle_p99_us: idle.small.p99_us,
        roundtrip_plan_idle_p50_us: idle.plan.p50_us,
        roundtrip_plan_idle_p99_us: idle.plan.p99_us,
        roundtrip_64b_busy_p50_us: busy.small.p50_us,
        roundtrip_64b_busy_p99_us: busy.small.p99_us,
        roundtrip_plan_busy_p50_us: busy.plan.p50_us,
        roundtrip_plan_busy_p99_us: busy.plan.p99_us,
        roundtrip_64b_idle_polling_p50_us: idle.polling.p50_us,
        roundtrip_64b_idle_polling_p99_us: idle.polling.p99_us,
        roundtrip_64b_busy_polling_p50_us: busy.polling.p50_us,
        roundtrip_64b_busy_polling_p99_us: busy.polling.p99_us,
        roundtrip_64b_idle_wakeup_p50_us: idle.wakeup.p50_us,
        roundtrip_64b_idle_wakeup_p99_us: idle.wakeup.p99_us,
        roundtrip_64b_busy_wakeup_p50_us: busy.wakeup.p50_us,
        roundtrip_64b_busy_wakeup_p99_us: busy.wakeup.p99_us,
        roundtrip_spin_us: bench::SPIN.as_secs_f64() * 1e6,
        roundtrip_samples: idle.small.samples,
        lost: idle.default_lost() + busy.default_lost(),
        roundtrip_64b_idle_lowlatency_p50_us: idle.lowlatency_small.p50_us,
        roundtrip_64b_idle_lowlatency_p99_us: idle.lowlatency_small.p99_us,
        roundtrip_plan_idle_lowlatency_p50_us: idle.lowlatency_plan.p50_us,
        roundtrip_plan_idle_lowlatency_p99_us: idle.lowlatency_plan.p99_us,
        roundtrip_64b_busy_lowlatency_p50_us: busy.lowlatency_small.p50_us,
        roundtrip_64b_busy_lowlatency_p99_us: busy.lowlatency_small.p99_us,
        roundtrip_plan_busy_lowlatency_p50_us: busy.lowlatency_plan.p50_us,
        roundtrip_plan_busy_lowlatency_p99_us: busy.lowlatency_plan.p99_us,
        lowlatency_lost: idle.lowlatency_small.lost
            + idle.lowlatency_plan.lost
            + busy.lowlatency_small.lost
            + busy.lowlatency_plan.lost,
        floor_udp_64b_idle_p50_us: idle.udp.p50_us,
        floor_udp_64b_idle_p99_us: idle.udp.p99_us,
        floor_udp_64b_busy_p50_us: busy.udp.p50_us,
        floor_udp_64b_busy_p99_us: busy.udp.p99_us,
        floor_udp_lost: idle.udp.lost + busy.udp.lost,
        zenoh_over_floor_64b_idle_p50: ratio(idle.small.p50_us, idle.udp.p50_us),
        zenoh_over_floor_64b_busy_p50: ratio(busy.small.p50_us, busy.udp.p50_us),
        zenoh_over_floor_64b_idle_lowlatency_p50: ratio(idle.lowlatency_small.p50_us, idle.udp.p50_us),
        zenoh_over_floor_64b_busy_lowlatency_p50: ratio(busy.lowlatency_small.p50_us, busy.udp.p50_us),
    };
    print_report(&report, json)
}

pub fn print_report<R: serde::Serialize + std::fmt::Display>(report: &R, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}
