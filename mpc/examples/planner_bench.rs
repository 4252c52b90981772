//! Runs the planner benchmark: `cargo run --release -p comanip-mpc --example planner_bench [-- --json]
//! [--analytic] [--clarabel] [--solves N] [--problem FILE] [--write-problem FILE] [--horizon H --dt S]
//! [--mode converge|rti] [--row SUBSTRING] [--hinge-smoothing M] [--problem-set hard] [--problem-filter TEXT]
//! [--reference-every N] [--kink-width M] [--max-iterations N] [--write-problem-set DIR]`.
use comanip_mpc::{PlannerBenchSettings, QpBackend, SolveMode, builtin_problem, run_planner_benchmark};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let has = |f: &str| args.iter().any(|a| a == f);
    let mut settings = PlannerBenchSettings::default();
    if let Some(i) = args.iter().position(|a| a == "--solves") {
        settings.solves = args.get(i + 1).and_then(|v| v.parse().ok()).unwrap_or(200);
    }
    let arg = |f: &str| {
        args.iter()
            .position(|a| a == f)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    if let Some(path) = arg("--write-problem") {
        let p = builtin_problem(5, 0.045, !has("--analytic"))?;
        comanip_mpc::write_problem(std::path::Path::new(&path), &p)?;
        println!("wrote {path}");
        return Ok(());
    }
    if let Some(path) = arg("--problem") {
        let mut p = comanip_mpc::read_problem(std::path::Path::new(&path))?;
        if has("--clarabel") {
            p.settings.solver.qp_backend = QpBackend::Clarabel;
        }
        settings.problem = Some(p);
    } else if has("--analytic") || has("--clarabel") {
        let mut p = builtin_problem(5, 0.045, !has("--analytic"))?;
        if has("--clarabel") {
            p.settings.solver.qp_backend = QpBackend::Clarabel;
        }
        settings.problem = Some(p);
    }
    if let Some(dir) = arg("--write-problem-set") {
        for p in comanip_mpc::hard_problems()? {
            let name = p.description.split(':').next().unwrap_or("problem").to_string();
            let path = std::path::Path::new(&dir).join(format!("{name}.json"));
            comanip_mpc::write_problem(&path, &p)?;
            println!("wrote {}", path.display());
        }
        return Ok(());
    }
    if arg("--problem-set").as_deref() == Some("hard") {
        let filter = arg("--problem-filter");
        settings.problems = comanip_mpc::hard_problems()?
            .into_iter()
            .filter(|p| filter.as_ref().is_none_or(|f| p.description.contains(f.as_str())))
            .collect();
    }
    if let Some(h) = arg("--horizon") {
        settings.horizon = Some(h.parse()?);
    }
    if let Some(dt) = arg("--dt") {
        settings.dt = Some(dt.parse()?);
    }
    if let Some(w) = arg("--kink-width") {
        settings.kink_width = Some(w.parse()?);
    }
    if let Some(it) = arg("--max-iterations") {
        settings.max_iterations = Some(it.parse()?);
    }
    if let Some(r) = arg("--reference-every") {
        settings.reference_every = r.parse()?;
    }
    match arg("--mode").as_deref() {
        Some("converge") => settings.modes = vec![SolveMode::Converge],
        Some("rti") => settings.modes = vec![SolveMode::RealTimeIteration],
        Some(other) => return Err(format!("--mode {other}: expected converge or rti").into()),
        None => {}
    }
    settings.row_filter = arg("--row");
    if let Some(w) = arg("--hinge-smoothing") {
        let mut p = match settings.problem.take() {
            Some(p) => p,
            None => builtin_problem(5, 0.045, !has("--analytic"))?,
        };
        p.settings.hinge_smoothing = w.parse()?;
        settings.regenerate_replay = true;
        settings.problem = Some(p);
    }
    let report = run_planner_benchmark(&settings)?;
    if has("--json") {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}
