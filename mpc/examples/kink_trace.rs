//! Where the SQP stalls on a hard problem: `cargo run --release -p comanip-mpc --example kink_trace --
//! PROBLEM ROW [MODE]` (e.g. `k126-per_step-h5 baseline converge`) replays the row and prints, for every solve
//! that did not converge, its iterations (merit, KKT residual, predicted decrease, step, accepted step length)
//! and the predicted z of mode 0 relative to the surface.
use comanip_mpc::{Planner, PlannerInput, SolveMode, SolveStatus, hard_problems, table2_rows};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "k126-per_step-h5".into());
    let row = args.get(2).cloned().unwrap_or_else(|| "baseline".into());
    let mode = match args.get(3).map(String::as_str) {
        Some("rti") => SolveMode::RealTimeIteration,
        _ => SolveMode::Converge,
    };
    let verbose = args.iter().any(|a| a == "-v");
    let quiet = args.iter().any(|a| a == "-q");
    let problems = hard_problems()?;
    let prob = problems
        .iter()
        .find(|p| p.description.starts_with(&name))
        .ok_or("no such problem")?;
    let (_, _, apply) = table2_rows()
        .into_iter()
        .find(|r| r.0.contains(row.as_str()))
        .ok_or("no such row")?;
    let mut s = prob.settings.clone();
    s.solver.mode = mode;
    let arg = |f: &str| {
        args.iter()
            .position(|a| a == f)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<f64>().ok())
    };
    if let Some(w) = arg("--hinge-smoothing") {
        s.hinge_smoothing = w;
    }
    if let Some(it) = arg("--max-iterations") {
        s.solver.max_iterations = it as usize;
    }
    let modes = apply(&mut s);
    let model = prob.planner_model(None)?.truncated(modes);
    let mut planner = Planner::new(model, s)?;
    let (mut m, mut d) = (prob.initial_mass.clone(), prob.initial_damping.clone());
    let mut counts = [0usize; 4];
    for (i, rec) in prob.replay.iter().enumerate() {
        let plan = planner
            .solve(&PlannerInput {
                pose: &rec.pose,
                velocity: &rec.velocity,
                belief: &rec.belief[..modes],
                mass: &m,
                damping: &d,
            })?
            .clone();
        counts[plan.status as usize] += 1;
        if arg("--curvature").is_some_and(|c| c as usize == i) {
            // Gauss-Newton against the exact Hessian (central differences of the exact gradient), diagonal.
            let z = planner.decision().to_vec();
            let lin = planner.linearisation_at(&z);
            let nz = z.len();
            for j in 0..nz {
                let h = if j < 3 * plan.horizon {
                    1e-3
                } else if j < 3 * plan.horizon + (nz - 3 * plan.horizon) / 2 {
                    1e-4
                } else {
                    1e-2
                };
                let mut zp = z.clone();
                zp[j] += h;
                let gp = planner.linearisation_at(&zp).gradient;
                let mut zm = z.clone();
                zm[j] -= h;
                let gm = planner.linearisation_at(&zm).gradient;
                let exact = (gp[j] - gm[j]) / (2.0 * h);
                println!(
                    "  var {j}: z {:+.4e} grad {:+.3e} GN {:.3e} exact {:.3e}",
                    z[j],
                    lin.gradient[j],
                    lin.hessian[j * nz + j],
                    exact
                );
            }
            break;
        }
        m.copy_from_slice(plan.mass_at(0));
        d.copy_from_slice(plan.damping_at(0));
        if (plan.status != SolveStatus::Converged || verbose) && !quiet {
            let zs: Vec<String> = (1..=plan.horizon)
                .map(|k| format!("{:+.3}", (plan.predicted_state(0, k).pose[2] + 0.34) * 1e3))
                .collect();
            println!(
                "solve {i} z0 {:+.3} mm: {:?} after {} it, obj {:.6e}, M {:.2?} D {:.1?}; z+0.34 (mm) {}",
                (rec.pose[2] + 0.34) * 1e3,
                plan.status,
                plan.sqp_iterations,
                plan.objective,
                plan.mass_at(0),
                plan.damping_at(0),
                zs.join(" ")
            );
            for (k, t) in planner.trace().iter().enumerate() {
                println!(
                    "  it {k}: merit {:.9e} kkt {:.2e} pred {:.2e} step {:.2e} alpha {:.4} trials {} after {:.9e} qp {}",
                    t.merit,
                    t.kkt,
                    t.predicted,
                    t.step_max,
                    t.alpha,
                    t.trials,
                    t.merit_after,
                    t.qp_iterations
                );
            }
        }
    }
    println!(
        "converged {} iteration_limit {} softened {} failed {}",
        counts[0], counts[1], counts[2], counts[3]
    );
    Ok(())
}
