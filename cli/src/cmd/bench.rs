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
        #[arg(long)]
        colocate: bool,
        /// SCHED_FIFO priority (1-99) for the control path: the bench's router and sim, sensing and driver
        /// (needs root or CAP_SYS_NICE, and `chrt`); planner, intent, ergonomics and burners stay normal.
        #[arg(long, value_name = "PRIORITY")]
        realtime: Option<u8>,
    },
    /// (internal) The second process of `bench bus`: answers pings.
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
        Which::Bus { samples } => bus(connect, samples, args.json),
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
        } => {
            if let Some(path) = write_problem {
                let p = comanip_mpc::builtin_problem(5, 0.045, true)?;
                comanip_mpc::write_problem(&path, &p)?;
                eprintln!("wrote {}", path.display());
                return Ok(());
            }
            let problem = problem.map(|p| comanip_mpc::read_problem(&p)).transpose()?;
            use comanip_mpc::HessianKind;
            let hessians = match hessian {
                HessianArg::GaussNewton => vec![HessianKind::GaussNewton],
                HessianArg::Exact => vec![HessianKind::Exact],
                HessianArg::Both => vec![HessianKind::GaussNewton, HessianKind::Exact],
            };
            let settings = comanip_mpc::PlannerBenchSettings {
                problem,
                solves,
                hessians,
                row_filter: rows,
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
            realtime,
        } => {
            let options = comanip_cell::CellBenchOptions {
                scenario,
                model,
                phase_s: seconds,
                warmup_s: warmup,
                burners,
                colocate,
                realtime_priority: realtime,
                ..comanip_cell::CellBenchOptions::new(std::env::current_exe()?)
            };
            print_report(&comanip_cell::run_cell_bench(&options)?, args.json)
        }
        Which::BusPong => {
            let bus = Bus::open(connect)?;
            let _pong = bench::serve_pong(&bus)?;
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

fn bus(connect: &ConnectArgs, samples: usize, json: bool) -> Result<()> {
    let exe = std::env::current_exe()?;
    let endpoint = bench::free_loopback_endpoint().context("finding a free port")?;
    let mut ours = connect.clone();
    ours.listen = vec![endpoint.clone()];
    ours.connect = vec![];
    let bus = Bus::open(&ours).context("opening the benchmark session")?;
    let mut children = comanip_cell::Children(vec![
        Command::new(&exe)
            .args([
                "--cell",
                bus.cell(),
                "-e",
                &endpoint,
                "--cfg",
                "listen/endpoints:[]",
                "bench",
                "bus-pong",
            ])
            .stdin(Stdio::null())
            .spawn()
            .context("starting the pong process")?,
    ]);
    if !bench::wait_for_pong(&bus, Duration::from_secs(15))? {
        bail!("the pong process did not answer within 15 s");
    }
    let (encode_wrench_ns, decode_wrench_ns) = bench::cdr_wrench_ns(200_000);
    let plan_bytes = bench::plan_payload_bytes();
    let idle_small = bench::round_trips(&bus, 64, samples, Wait::Block)?;
    let idle_plan = bench::round_trips(&bus, plan_bytes, samples, Wait::Block)?;
    let idle_polling = bench::round_trips(&bus, 64, samples, Wait::BusyPoll)?;
    let idle_wakeup = bench::round_trips(&bus, 64, samples, Wait::Wakeup)?;
    // Busy: one lowest-priority burner per core keeps the CPUs from idling.
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    for _ in 0..cores {
        children.0.push(
            comanip_cell::spawn_burner(&exe, 600.0)
                .context("starting a CPU burner (needs `chrt` and `nice`)")?,
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    let busy_small = bench::round_trips(&bus, 64, samples, Wait::Block)?;
    let busy_plan = bench::round_trips(&bus, plan_bytes, samples, Wait::Block)?;
    let busy_polling = bench::round_trips(&bus, 64, samples, Wait::BusyPoll)?;
    let busy_wakeup = bench::round_trips(&bus, 64, samples, Wait::Wakeup)?;
    drop(children);
    let report = bench::BusReport {
        encode_wrench_ns,
        decode_wrench_ns,
        plan_payload_bytes: plan_bytes,
        roundtrip_64b_idle_p50_us: idle_small.p50_us,
        roundtrip_64b_idle_p99_us: idle_small.p99_us,
        roundtrip_plan_idle_p50_us: idle_plan.p50_us,
        roundtrip_plan_idle_p99_us: idle_plan.p99_us,
        roundtrip_64b_busy_p50_us: busy_small.p50_us,
        roundtrip_64b_busy_p99_us: busy_small.p99_us,
        roundtrip_plan_busy_p50_us: busy_plan.p50_us,
        roundtrip_plan_busy_p99_us: busy_plan.p99_us,
        roundtrip_64b_idle_polling_p50_us: idle_polling.p50_us,
        roundtrip_64b_idle_polling_p99_us: idle_polling.p99_us,
        roundtrip_64b_busy_polling_p50_us: busy_polling.p50_us,
        roundtrip_64b_busy_polling_p99_us: busy_polling.p99_us,
        roundtrip_64b_idle_wakeup_p50_us: idle_wakeup.p50_us,
        roundtrip_64b_idle_wakeup_p99_us: idle_wakeup.p99_us,
        roundtrip_64b_busy_wakeup_p50_us: busy_wakeup.p50_us,
        roundtrip_64b_busy_wakeup_p99_us: busy_wakeup.p99_us,
        roundtrip_spin_us: bench::SPIN.as_secs_f64() * 1e6,
        roundtrip_samples: idle_small.samples,
        lost: [
            idle_small,
            idle_plan,
            idle_polling,
            idle_wakeup,
            busy_small,
            busy_plan,
            busy_polling,
            busy_wakeup,
        ]
        .iter()
        .map(|r| r.lost)
        .sum(),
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
