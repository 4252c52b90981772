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
