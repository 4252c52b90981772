//! `comanip bench NAME [--json]`: each benchmark prints a table, or one JSON object whose keys carry units.

use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use comanip_bus::{Bus, ConnectArgs, bench};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    which: Which,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    json: bool,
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
    /// The recorder: its CPU share at the cell's rates (8 streams at 1 kHz) and the message rate it sustains.
    Record {
        /// Seconds of each phase at the cell's rate.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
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
        Which::Record { seconds } => {
            let options = comanip_recorder::bench::BenchOptions {
                seconds,
                ..Default::default()
            };
            let report = comanip_recorder::bench::run(&options)?;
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
        } => {
            if let Some(path) = write_problem {
                let p = comanip_mpc::builtin_problem(5, 0.045, true)?;
                comanip_mpc::write_problem(&path, &p)?;
                eprintln!("wrote {}", path.display());
                return Ok(());
            }
            let problem = problem.map(|p| comanip_mpc::read_problem(&p)).transpose()?;
            let settings = comanip_mpc::PlannerBenchSettings {
                problem,
                solves,
                ..Default::default()
            };
            print_report(&comanip_mpc::run_planner_benchmark(&settings)?, args.json)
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

/// Kills the child processes when dropped, so an error never leaves them running.
struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn free_port() -> Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn bus(connect: &ConnectArgs, samples: usize, json: bool) -> Result<()> {
    let exe = std::env::current_exe()?;
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut ours = connect.clone();
    ours.listen = vec![endpoint.clone()];
    ours.connect = vec![];
    let bus = Bus::open(&ours).context("opening the benchmark session")?;
    let mut children = Children(vec![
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
    let idle_small = bench::round_trips(&bus, 64, samples)?;
    let idle_plan = bench::round_trips(&bus, plan_bytes, samples)?;
    // Busy: one lowest-priority burner per core keeps the CPUs from idling.
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    for _ in 0..cores {
        children.0.push(
            Command::new("nice")
                .arg("-n19")
                .arg(&exe)
                .args(["bench", "burn", "--seconds", "600"])
                .stdin(Stdio::null())
                .spawn()
                .context("starting a CPU burner (needs `nice`)")?,
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    let busy_small = bench::round_trips(&bus, 64, samples)?;
    let busy_plan = bench::round_trips(&bus, plan_bytes, samples)?;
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
        roundtrip_samples: idle_small.samples,
        lost: idle_small.lost + idle_plan.lost + busy_small.lost + busy_plan.lost,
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
