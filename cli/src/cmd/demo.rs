//! `comanip demo`, `comanip teach`, `comanip fit`: the whole cell in one process (comanip-cell does the work).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use comanip_bus::{Bus, ConnectArgs};
use comanip_cell::{CellOptions, LiveStatus, TeachSettings, bundled_model, fit, run_cell, teach};

#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// The scenario: peg-in-hole (default), contact-soft, contact-variance, contact-stiff, rail, polishing, or a
    /// scenario TOML file.
    #[arg(long, default_value = "peg-in-hole")]
    scenario: String,
    /// Step the sim at 1 kHz on the wall clock instead of in lockstep (as fast as the cell allows).
    #[arg(long)]
    realtime: bool,
    /// A GP model set (from `comanip fit`); default: the one bundled for the scenario.
    #[arg(long)]
    model: Option<PathBuf>,
    /// A planner configuration (the planner service's TOML, e.g. `experiments/contact/well-damped.toml`);
    /// default: the planner's defaults (the baseline). Its `model` key is replaced by the demo's model.
    #[arg(long)]
    planner_config: Option<PathBuf>,
    /// Simulated seconds (default: the scenario's duration).
    #[arg(long)]
    duration: Option<f64>,
    /// In lockstep, at most this many times real time, so the MPC (which solves on the wall clock) keeps up.
    #[arg(long, default_value_t = 2.0)]
    max_speed: f64,
    /// Where the run's MCAP log (and the model used) go.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Do not record an MCAP log.
    #[arg(long)]
    no_record: bool,
    /// Print the final summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// No live status lines.
    #[arg(long, short = 'q')]
    quiet: bool,
}

#[derive(Debug, clap::Args)]
pub struct TeachArgs {
    /// The scenario whose goals are demonstrated.
    #[arg(long, default_value = "peg-in-hole")]
    scenario: String,
    /// Demonstrations per goal.
    #[arg(long, default_value_t = 3)]
    demos: usize,
    /// Simulated seconds per demonstration (at most the scenario's duration).
    #[arg(long, default_value_t = 8.0)]
    duration: f64,
    /// Directory for the recordings (`<goal>-<k>.mcap`).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, clap::Args)]
pub struct FitArgs {
    /// Directory of `<goal>-<k>.mcap` demonstrations (from `comanip teach`).
    dir: PathBuf,
    /// The model file to write (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Training points per mode.
    #[arg(long, default_value_t = 50)]
    points: usize,
    /// Pose axis with a hinge mean (the contact axis): x, y, z or none.
    #[arg(long, default_value = "z")]
    hinge: String,
    /// Floor on every GP length scale, m (0: none). Demonstrations along one path otherwise fit length
    /// scales of a few millimetres, and the models disagree with a run a few millimetres off that path.
    #[arg(long, default_value_t = 0.0)]
    length_scale_min: f64,
    /// Print the fit report as JSON.
    #[arg(long)]
    json: bool,
}

/// The cell's default options for a scenario and model file.
pub fn cell_options(scenario: &str, model: &Path, realtime: bool, duration: Option<f64>) -> CellOptions {
    let intent = comanip_intent::Config {
        model: model.to_path_buf(),
        ..Default::default()
    };
    let planner = comanip_planner::Config {
        model: model.to_path_buf(),
        ..Default::default()
    };
    CellOptions {
        sim: comanip_sim_node::Config {
            scenario: scenario.to_owned(),
            realtime,
            duration_s: duration,
            ..Default::default()
        },
        scenario: None,
        sensing: Default::default(),
        intent: Some(intent),
        ergonomics: Some(Default::default()),
        planner: Some(planner),
        driver: Default::default(),
        record: None,
        recorder: Default::default(),
    }
}

fn live(status: &LiveStatus) {
    let s = &status.summary;
    let belief: Vec<String> = s
        .modes
        .iter()
        .zip(&s.belief)
        .map(|(m, p)| format!("{m} {p:.2}"))
        .collect();
    let goal = s.segments.last().map_or("-", |g| g.goal.as_str());
    eprintln!(
        "t={:>6.2} s (wall {:>5.1} s)  goal {:<8} belief [{}]  driver {:<8} plans {:>5} ({:>5.1}/s)  contact peak {:>5.1} N",
        s.sim_time_s,
        status.wall_s,
        goal,
        belief.join(", "),
        s.driver_mode,
        s.plans,
        s.plans_per_wall_s,
        s.peak_contact_force_n
    );
}

pub fn demo(connect: &ConnectArgs, args: &DemoArgs) -> Result<()> {
    let shutdown = super::run::shutdown_on_signals()?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let model = match &args.model {
        Some(m) => m.clone(),
        None => {
            let name = Path::new(&args.scenario)
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default();
            let Some(json) = bundled_model(name) else {
                bail!(
                    "no GP model is bundled for scenario `{}`: make one with `comanip teach --scenario {0} --out DIR` \
                     and `comanip fit DIR --out model.json`, then pass --model model.json",
                    args.scenario
                );
            };
            let path = args.out.join(format!("{name}.model.json"));
            std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
            path
        }
    };
    let mut options = cell_options(&args.scenario, &model, args.realtime, args.duration);
    options.sim.max_speed = Some(args.max_speed);
    if let Some(path) = &args.planner_config {
        let mut planner = comanip_planner::Config::load(path)?;
        planner.model = model.clone();
        options.planner = Some(planner);
    }
    if !args.no_record {
        let name = Path::new(&args.scenario)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("demo");
        options.record = Some(args.out.join(format!("{name}.mcap")));
    }
    options.sim.validate()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    eprintln!(
        "comanip demo: scenario `{}`, {}, model {}, planner {}, cell `{}`",
        args.scenario,
        if args.realtime { "real time" } else { "lockstep" },
        model.display(),
        args.planner_config
            .as_ref()
            .map_or("defaults".to_owned(), |p| p.display().to_string()),
        bus.cell()
    );
    let quiet = args.quiet;
    let report = run_cell(&bus, &options, &shutdown, &mut |s| {
        if !quiet {
            live(s)
        }
    })?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!("\n== comanip demo summary ({:.1} s wall) ==", report.wall_s);
    println!("{}", report.summary);
    println!(
        "sim                   {} steps, {:.1}x real time, {} late commands, {} refused",
        report.sim.steps,
        report.sim.simulated_s / report.wall_s.max(1e-9),
        report.sim.late_commands,
        report.sim.rejected_commands
    );
    if let (Some(r), Some(path)) = (&report.record, &options.record) {
        println!(
            "log                   {} ({} messages written, {} dropped)",
            path.display(),
            r.written,
            r.dropped
        );
    }
    Ok(())
}

pub fn teach_cmd(connect: &ConnectArgs, args: &TeachArgs) -> Result<()> {
    let shutdown = super::run::shutdown_on_signals()?;
    let config = comanip_sim_node::Config {
        scenario: args.scenario.clone(),
        ..Default::default()
    };
    let scenario = config.load_scenario()?;
    let mut base = cell_options(&args.scenario, Path::new("unused.json"), false, None);
    // Teaching by hand: a fixed low impedance (the authors' low-impedance floor is 5 kg, 500 N s/m).
    base.driver.safe.mass_kg = 5.0;
    base.driver.safe.damping_ns_per_m = 300.0;
    let bus = Bus::open(connect).context("opening the bus")?;
    let settings = TeachSettings {
        demos: args.demos,
        duration_s: args.duration,
        out_dir: args.out.clone(),
    };
    let report = teach(&bus, &scenario, &settings, &base, &shutdown, &mut |line| {
        eprintln!("{line}")
    })?;
    for f in &report.files {
        println!(
            "{}  goal {:<10} {} messages",
            f.path.display(),
            f.goal,
            f.messages
        );
    }
    Ok(())
}

pub fn fit_cmd(args: &FitArgs) -> Result<()> {
    let hinge = match args.hinge.as_str() {
        "x" => Some(0),
        "y" => Some(1),
        "z" => Some(2),
        "none" => None,
        other => bail!("--hinge `{other}`: expected x, y, z or none"),
    };
    let (set, report) = fit(
        &args.dir,
        args.points,
        hinge,
        args.length_scale_min,
        &mut |line| eprintln!("{line}"),
    )?;
    set.save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{report}");
        println!("model set written to {}", args.out.display());
    }
    Ok(())
}
