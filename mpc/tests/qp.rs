//! The dense interior point against Clarabel on random QPs with boxes, soft and hard rows.
use comanip_mpc::{DenseIpm, DenseQp, QpSolution, QpStatus, solve_clarabel};

fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn random_qp(seed: u64, n: usize, m: usize, semidefinite: bool) -> DenseQp {
    let mut st = seed;
    let mut qp = DenseQp::with_capacity(n + 3, m + 2);
    qp.reset(n, m);
    let ld = qp.ld;
    // P = B B^T (+ diagonal), rank-deficient if semidefinite.
    let r = if semidefinite { n / 2 } else { n };
    let b: Vec<f64> = (0..n * r).map(|_| lcg(&mut st)).collect();
    for i in 0..n {
        for j in 0..n {
            let mut v: f64 = (0..r).map(|k| b[i * r + k] * b[j * r + k]).sum();
            if i == j && !semidefinite {
                v += 0.1;
            }
            qp.p[i * ld + j] = v;
        }
        qp.q[i] = 3.0 * lcg(&mut st);
        qp.lb[i] = -1.0 - lcg(&mut st).abs();
        qp.ub[i] = 1.0 + lcg(&mut st).abs();
    }
    for j in 0..m {
        for i in 0..n {
            qp.a[j * ld + i] = lcg(&mut st);
        }
        qp.b[j] = 0.3 * lcg(&mut st);
        qp.penalty[j] = if j % 2 == 0 {
            1.0 + 5.0 * lcg(&mut st).abs()
        } else {
            0.0
        };
    }
    qp
}

#[test]
fn dense_ipm_matches_clarabel() {
    for (seed, n, m, semi) in [
        (1, 5, 0, false),
        (2, 12, 4, false),
        (3, 21, 6, true),
        (4, 40, 10, false),
        (5, 66, 20, true),
        (6, 30, 30, false),
    ] {
        let qp = random_qp(seed, n, m, semi);
        let mut a = QpSolution::with_capacity(qp.ld, m + 2);
        let mut ipm = DenseIpm::new(qp.ld, m + 2);
        ipm.solve(&qp, &mut a);
        let mut b = QpSolution::with_capacity(qp.ld, m + 2);
        solve_clarabel(&qp, &mut b, 1e-10, 200);
        assert_eq!(
            a.status,
            QpStatus::Solved,
            "seed {seed}: {} iterations",
            a.iterations
        );
        assert_eq!(b.status, QpStatus::Solved, "seed {seed}");
        let (fa, fb) = (qp.objective(&a.x, &a.sigma), qp.objective(&b.x, &b.sigma));
        assert!(
            (fa - fb).abs() <= 1e-6 * (1.0 + fb.abs()),
            "seed {seed}: dense {fa} clarabel {fb}"
        );
        for i in 0..n {
            assert!(a.x[i] >= qp.lb[i] - 1e-9 && a.x[i] <= qp.ub[i] + 1e-9);
        }
        for j in 0..m {
            let ax: f64 = (0..n).map(|i| qp.a[j * qp.ld + i] * a.x[i]).sum();
            assert!(ax - a.sigma[j] <= qp.b[j] + 1e-7, "seed {seed} row {j}");
        }
        println!(
            "seed {seed}: n {n} m {m}: {} IPM iterations, clarabel {}",
            a.iterations, b.iterations
        );
    }
}

/// Perturbed copies of one random QP (q and the lower bounds, and the rows' right-hand sides, a little each step
/// and more every fourth, as between SQP iterations) solved in sequence by one workspace, so that from the second
/// on the active-set method starts from the previous solve's bounds and rows. Every solution must match
/// Clarabel's and meet the bounds and rows, whether the active set was right (one factorisation), needed
/// updating, or was abandoned for the interior point. Returns the iterations of each solve.
fn warm_sequence(seed: u64, n: usize, m: usize, semi: bool, steps: usize) -> Vec<usize> {
    let base = random_qp(seed, n, m, semi);
    let mut ipm = DenseIpm::new(base.ld, m + 2);
    let mut a = QpSolution::with_capacity(base.ld, m + 2);
    let mut b = QpSolution::with_capacity(base.ld, m + 2);
    let mut st = seed;
    let mut counts = Vec::new();
    for step in 0..steps {
        let mut qp = base.clone();
        let amp = if step % 4 == 3 { 1.0 } else { 0.02 };
        for i in 0..n {
            qp.q[i] += amp * lcg(&mut st);
            qp.lb[i] += 0.01 * lcg(&mut st);
        }
        for j in 0..m {
            qp.b[j] += 0.01 * amp * lcg(&mut st);
        }
        ipm.solve(&qp, &mut a);
        solve_clarabel(&qp, &mut b, 1e-10, 200);
        assert_eq!(a.status, QpStatus::Solved, "seed {seed} step {step}");
        assert_eq!(b.status, QpStatus::Solved, "seed {seed} step {step}");
        let (fa, fb) = (qp.objective(&a.x, &a.sigma), qp.objective(&b.x, &b.sigma));
        assert!(
            (fa - fb).abs() <= 1e-7 * (1.0 + fb.abs()),
            "seed {seed} step {step}: dense {fa} clarabel {fb} ({} iterations)",
            a.iterations
        );
        for i in 0..n {
            assert!(a.x[i] >= qp.lb[i] - 1e-12 && a.x[i] <= qp.ub[i] + 1e-12);
            assert!(a.z_lower[i] >= 0.0 && a.z_upper[i] >= 0.0);
        }
        for j in 0..m {
            let ax: f64 = (0..n).map(|i| qp.a[j * qp.ld + i] * a.x[i]).sum();
            assert!(
                ax - a.sigma[j] <= qp.b[j] + 1e-7,
                "seed {seed} step {step} row {j}"
            );
            assert!(a.sigma[j] >= 0.0 && a.lambda[j] >= -1e-12);
            if qp.penalty[j] > 0.0 {
                assert!(
                    a.lambda[j] <= qp.penalty[j] + 1e-9,
                    "seed {seed} step {step} row {j}"
                );
            } else {
                assert_eq!(a.sigma[j], 0.0);
            }
        }
        counts.push(a.iterations);
    }
    eprintln!("seed {seed} n {n} m {m}: iterations per solve {counts:?}");
    counts
}

/// Mean iterations of the warm solves (all but the first).
fn warm_mean(counts: &[usize]) -> f64 {
    counts[1..].iter().sum::<usize>() as f64 / (counts.len() - 1) as f64
}

/// Box-only QPs: small perturbations usually keep the active set (one factorisation) or change it a little; on
/// average the warm solves take fewer factorisations than the cold interior point (measured: 1.6 vs 8 at
/// n = 21, 2.8 vs 9 at n = 40, 6.2 vs 12 on the semidefinite n = 66 QP with its flat directions).
#[test]
fn box_qp_active_set_warm_start_matches_clarabel() {
    for (seed, n, semi) in [(11u64, 21usize, false), (12, 66, true), (13, 40, false)] {
        let counts = warm_sequence(seed, n, 0, semi, 12);
        assert!(warm_mean(&counts) < counts[0] as f64 * 0.75, "{counts:?}");
        assert!(counts[1..].contains(&1), "{counts:?}");
    }
}

/// QPs with soft and hard rows: the active-set method also carries the rows (inactive, active, violated). On
/// small perturbations of a definite QP most solves end after one factorisation (measured: 1.3 per warm solve
/// against 9 cold at n = 21, m = 8; 2.5 against 9 at n = 66, m = 30). On a semidefinite P the free block can be
/// singular where only the active rows fix x: the Schur complement step cannot be taken, and the interior point
/// solves every QP (correctly, as checked).
#[test]
fn qp_with_rows_active_set_warm_start_matches_clarabel() {
    for (seed, n, m, semi) in [
        (21u64, 21usize, 8usize, false),
        (22, 66, 30, false),
        (23, 40, 20, true),
    ] {
        let counts = warm_sequence(seed, n, m, semi, 16);
        if !semi {
            assert!(warm_mean(&counts) < counts[0] as f64 * 0.5, "{counts:?}");
            assert!(counts[1..].iter().filter(|&&c| c == 1).count() >= 6, "{counts:?}");
        }
    }
}
