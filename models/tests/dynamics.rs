//! Stochastic admittance dynamics (eqs. 4-9): block covariance vs the full form, Jacobians vs finite differences.
#![allow(clippy::needless_range_loop)]
use comanip_models::dynamics::{
    axis_coefficients, covariance_axis_jacobian, step_covariance_axis, step_mean_axis,
};
use comanip_models::{
    Admittance, AxisCovariance, Discretisation, ForceModel, ForcePrediction, Integrator, StepJacobian,
    StochasticState, step,
};

/// Smooth hinge contact on every axis, a small cross-axis coupling, and a pose-dependent variance bump.
struct SmoothHinge;

fn sig(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

impl ForceModel for SmoothHinge {
    fn input_dim(&self) -> usize {
        3
    }
    fn output_dim(&self) -> usize {
        3
    }
    fn predict_into(&self, x: &[f64], out: &mut ForcePrediction) {
        *out = ForcePrediction::zeros(3, 3);
        let (k, c2) = (200.0, -3000.0);
        let c3 = [0.1, -0.05, 0.3];
        let p = [0.05, 0.0, 0.25];
        let l2 = 0.02;
        let r2: f64 = (0..3).map(|j| (x[j] - p[j]).powi(2)).sum();
        let bump = (-r2 / l2).exp();
        for i in 0..3 {
            let u = k * (x[i] - c3[i]);
            let sp = if u > 30.0 { u / k } else { (1.0 + u.exp()).ln() / k };
            let s = sig(u);
            let j = (i + 1) % 3;
            out.mean[i] = -5.0 + c2 * sp + 4.0 * x[j].sin();
            out.mean_grad[i][i] = c2 * s;
            out.mean_grad[i][j] += 4.0 * x[j].cos();
            out.mean_hessian[i][i][i] = c2 * k * s * (1.0 - s);
            out.mean_hessian[i][j][j] += -4.0 * x[j].sin();
            let v1 = 2.0 + i as f64;
            out.variance[i] = 1.0 + v1 * bump;
            for m in 0..3 {
                out.variance_grad[i][m] = v1 * bump * (-2.0 * (x[m] - p[m]) / l2);
            }
        }
    }
}

fn state() -> StochasticState {
    let mut s = StochasticState::deterministic(3, &[0.09, -0.04, 0.28], &[0.05, -0.02, 0.1]);
    s.covariance[0] = AxisCovariance {
        pos: 1e-4,
        cross: 2e-5,
        vel: 3e-4,
    };
    s.covariance[1] = AxisCovariance {
        pos: 2e-4,
        cross: -1e-5,
        vel: 1e-4,
    };
    s.covariance[2] = AxisCovariance {
        pos: 5e-5,
        cross: 1e-5,
        vel: 4e-4,
    };
    s
}

fn adm() -> Admittance {
    let mut a = Admittance::uniform(3, 10.0, 800.0);
    a.mass[1] = 14.0;
    a.damping[2] = 1500.0;
    a
}

const DISC: [Discretisation; 2] = [
    Discretisation {
        dt: 0.045,
        integrator: Integrator::Implicit,
    },
    Discretisation {
        dt: 0.02,
        integrator: Integrator::Authors,
    },
];

fn run(s: &StochasticState, a: &Admittance, fr: &[f64; 3], d: Discretisation) -> StochasticState {
    let mut p = ForcePrediction::zeros(3, 3);
    SmoothHinge.predict_into(&s.pose[..3], &mut p);
    let mut next = *s;
    step(s, &p, a, fr, d, &mut next, None);
    next
}

fn flat(s: &StochasticState) -> Vec<f64> {
    let mut v = Vec::new();
    v.extend_from_slice(&s.pose[..3]);
    v.extend_from_slice(&s.velocity[..3]);
    for c in &s.covariance[..3] {
        v.extend_from_slice(&[c.pos, c.cross, c.vel]);
    }
    v
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn block_covariance_equals_full_a_s_at_plus_b_sf_bt() {
    for d in DISC {
        let s = state();
        let a = adm();
        let next = run(&s, &a, &[1.0, -2.0, 3.0], d);
        let mut pred = ForcePrediction::zeros(3, 3);
        SmoothHinge.predict_into(&s.pose[..3], &mut pred);
        // Full 6x6 with ordering [x0 x1 x2 v0 v1 v2].
        let mut am = [[0.0; 6]; 6];
        let mut bm = [[0.0; 3]; 6];
        let mut sm = [[0.0; 6]; 6];
        for i in 0..3 {
            let c = axis_coefficients(a.mass[i], a.damping[i], d.dt, d.integrator);
            am[i][i] = 1.0;
            am[i][3 + i] = d.dt * c.a;
            am[3 + i][3 + i] = c.a;
            bm[i][i] = d.dt * c.b;
            bm[3 + i][i] = c.b;
            let cv = s.covariance[i];
            sm[i][i] = cv.pos;
            sm[i][3 + i] = cv.cross;
            sm[3 + i][i] = cv.cross;
            sm[3 + i][3 + i] = cv.vel;
        }
        let mut full = [[0.0; 6]; 6];
        for r in 0..6 {
            for c in 0..6 {
                let mut v = 0.0;
                for k in 0..6 {
                    for l in 0..6 {
                        v += am[r][k] * sm[k][l] * am[c][l];
                    }
                }
                for k in 0..3 {
                    v += bm[r][k] * pred.variance[k] * bm[c][k];
                }
                full[r][c] = v;
            }
        }
        // Eq. 9 vectorised: (A kron A) vec(S) equals vec(A S A^T); (A kron A^T) does not.
        let vec_s: Vec<f64> = (0..36).map(|k| sm[k % 6][k / 6]).collect();
        let mut kron_err = 0.0f64;
        let mut wrong_err = 0.0f64;
        for r in 0..36 {
            let (ri, rj) = (r % 6, r / 6);
            let mut good = 0.0;
            let mut bad = 0.0;
            for c in 0..36 {
                let (ci, cj) = (c % 6, c / 6);
                // (X kron Y)[(a*6+b),(c*6+d)] = X[a][c] Y[b][d], column-major vec.
                good += am[rj][cj] * am[ri][ci] * vec_s[c];
                bad += am[rj][cj] * am[ci][ri] * vec_s[c];
            }
            let mut asat = 0.0;
            for k in 0..6 {
                for l in 0..6 {
                    asat += am[ri][k] * sm[k][l] * am[rj][l];
                }
            }
            kron_err = kron_err.max((good - asat).abs());
            wrong_err = wrong_err.max((bad - asat).abs());
        }
        assert!(kron_err < 1e-15, "A kron A mismatch {kron_err}");
        assert!(wrong_err > 1e-8, "A kron A^T should differ (got {wrong_err})");
        for r in 0..6 {
            for c in 0..6 {
                let (ar, ac) = (r % 3, c % 3);
                let block = if ar != ac {
                    0.0
                } else {
                    let cv = next.covariance[ar];
                    match (r < 3, c < 3) {
                        (true, true) => cv.pos,
                        (false, false) => cv.vel,
                        _ => cv.cross,
                    }
                };
                assert!(
                    (full[r][c] - block).abs() <= 1e-14 + 1e-12 * full[r][c].abs(),
                    "({r},{c}): full {} block {}",
                    full[r][c],
                    block
                );
            }
        }
    }
}

#[test]
fn step_jacobian_matches_finite_differences() {
    for d in DISC {
        let s0 = state();
        let a0 = adm();
        let fr0 = [1.5, -2.0, 4.0];
        let mut pred = ForcePrediction::zeros(3, 3);
        SmoothHinge.predict_into(&s0.pose[..3], &mut pred);
        let mut next = s0;
        let mut jac = StepJacobian::zeros();
        step(&s0, &pred, &a0, &fr0, d, &mut next, Some(&mut jac));
        let base = flat(&next);
        let h = 1e-7;
        // Columns: pose (3), velocity (3), covariance (9), force reference (3), mass (3), damping (3).
        for col in 0..24 {
            let (mut s, mut a, mut fr) = (s0, a0, fr0);
            let hs = match col {
                0..=2 => {
                    s.pose[col] += h;
                    h
                }
                3..=5 => {
                    s.velocity[col - 3] += h;
                    h
                }
                6..=14 => {
                    let (ax, r) = ((col - 6) / 3, (col - 6) % 3);
                    let c = &mut s.covariance[ax];
                    let hh = 1e-9;
                    match r {
                        0 => c.pos += hh,
                        1 => c.cross += hh,
                        _ => c.vel += hh,
                    }
                    hh
                }
                15..=17 => {
                    fr[col - 15] += 1e-5;
                    1e-5
                }
                18..=20 => {
                    a.mass[col - 18] += 1e-5;
                    1e-5
                }
                _ => {
                    a.damping[col - 21] += 1e-4;
                    1e-4
                }
            };
            let pert = flat(&run(&s, &a, &fr, d));
            for row in 0..15 {
                let fd = (pert[row] - base[row]) / hs;
                let an = analytic(&jac, row, col);
                let scale_row = if row < 6 { 1.0 } else { 1e-3 };
                assert!(
                    (fd - an).abs() <= 1e-4 * scale_row + 1e-4 * an.abs(),
                    "{:?} row {row} col {col}: fd {fd} analytic {an}",
                    d.integrator
                );
            }
        }
    }
}

fn analytic(j: &StepJacobian, row: usize, col: usize) -> f64 {
    if row < 6 {
        // Mean rows.
        let axis = row % 3;
        let k = if row < 3 { 0 } else { 1 };
        match col {
            0..=5 => j.mean_wrt_mean[row][col],
            6..=14 => 0.0,
            15..=17 if col - 15 == axis => j.mean_wrt_force_reference[axis][k],
            18..=20 if col - 18 == axis => j.mean_wrt_mass[axis][k],
            21..=23 if col - 21 == axis => j.mean_wrt_damping[axis][k],
            _ => 0.0,
        }
    } else {
        let (axis, r) = ((row - 6) / 3, (row - 6) % 3);
        match col {
            0..=2 => j.cov_wrt_pose[axis][r][col],
            3..=5 | 15..=17 => 0.0,
            6..=14 => {
                let (cax, cr) = ((col - 6) / 3, (col - 6) % 3);
                if cax == axis {
                    j.cov_axis[axis].wrt_cov[r][cr]
                } else {
                    0.0
                }
            }
            18..=20 if col - 18 == axis => j.cov_axis[axis].wrt_mass[r],
            21..=23 if col - 21 == axis => j.cov_axis[axis].wrt_damping[r],
            _ => 0.0,
        }
    }
}

#[test]
fn axis_coefficient_and_covariance_partials_match_finite_differences() {
    for integ in [Integrator::Implicit, Integrator::Authors] {
        let (m, d, dt) = (9.0, 700.0, 0.03);
        let c = axis_coefficients(m, d, dt, integ);
        let h = 1e-6;
        let cm = axis_coefficients(m + h, d, dt, integ);
        let cd = axis_coefficients(m, d + h, dt, integ);
        assert!(close((cm.a - c.a) / h, c.da_dm, 1e-5));
        assert!(close((cm.b - c.b) / h, c.db_dm, 1e-5));
        assert!(close((cd.a - c.a) / h, c.da_dd, 1e-5));
        assert!(close((cd.b - c.b) / h, c.db_dd, 1e-5));
        let cov = AxisCovariance {
            pos: 1e-4,
            cross: 1e-5,
            vel: 2e-4,
        };
        let j = covariance_axis_jacobian(&cov, 3.0, &c, dt);
        let base = step_covariance_axis(&cov, 3.0, &c, dt);
        let ps = step_covariance_axis(&cov, 3.0 + 1e-3, &c, dt);
        let fd = [
            (ps.pos - base.pos) / 1e-3,
            (ps.cross - base.cross) / 1e-3,
            (ps.vel - base.vel) / 1e-3,
        ];
        for r in 0..3 {
            assert!(close(fd[r], j.wrt_force_variance[r], 1e-6));
        }
    }
}

#[test]
fn implicit_integrator_settles_at_force_over_damping() {
    let (m, d, dt, f) = (10.0, 1000.0, 0.045, 20.0);
    for (integ, expected) in [
        (Integrator::Implicit, f / d),
        (Integrator::Authors, f / d * (1.0 + dt * d / m)),
    ] {
        let c = axis_coefficients(m, d, dt, integ);
        let (mut x, mut v) = (0.0, 0.0);
        for _ in 0..2000 {
            (x, v) = step_mean_axis(x, v, f, 0.0, &c, dt);
        }
        assert!(close(v, expected, 1e-9), "{integ:?}: {v} vs {expected}");
        assert!(x > 0.0);
        // The force reference is what the robot applies: f_r = f holds the tool still.
        let (_, v1) = step_mean_axis(0.0, 0.0, f, f, &c, dt);
        assert_eq!(v1, 0.0);
    }
}
