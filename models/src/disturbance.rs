//! Disturbance rejection cost (paper section 4.2.3, eqs. 16-17).
//!
//! A process force with the high-pass spectrum `F^d(s) = alpha s / (s + w)` moves the admittance
//! `A(s) = 1/(M s^2 + D s + K)` by `X^d(s) = A(s) F^d(s)`; the cost is the squared H2 norm of `X^d`, which by
//! Parseval equals the energy of the position deviation of the impulse response. With a state-space realisation
//! `(A_d, B_d, C_d)` of `X^d` it is `C_d P C_d^T` with the controllability Gramian `A_d P + P A_d^T + B_d B_d^T = 0`
//! (eqs. 16-17 state the dual observability form). For `K = 0` the pole at the origin cancels and
//! `X^d(s) = alpha / ((M s + D)(s + w))`, whose squared norm has the closed form
//! `(alpha/M)^2 / (2 a w (a + w)) = alpha^2 / (2 w D (D + w M))` with `a = D/M`
//! ([`h2_free_closed_form`]; convex in `(M, D)` since it is the exponential of a convex function).
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

/// The disturbance force model `F^d(s) = alpha s / (s + w)`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DisturbanceModel {
    /// High-frequency gain `alpha` (N per unit input).
    pub alpha: f64,
    /// Cut-off frequency `w` (rad/s), 5-10 in the authors' configs.
    pub cutoff: f64,
}

/// Errors of the disturbance cost.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DisturbanceError {
    /// A parameter is out of its domain.
    #[error("disturbance parameter `{field}` = {value} must be {range}")]
    Parameter {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        range: &'static str,
    },
    /// The Lyapunov equation's linear system is singular (the realisation is not stable).
    #[error("the Lyapunov equation is singular (unstable or marginal realisation)")]
    Singular,
}

/// The squared H2 norm and its gradient with respect to the admittance parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct H2Cost {
    /// `||X^d||_2^2` (m^2 s).
    pub value: f64,
    /// d value / d M.
    pub d_mass: f64,
    /// d value / d D.
    pub d_damping: f64,
    /// d value / d K; `None` at `K = 0`, where the reduced realisation has no stiffness parameter.
    pub d_stiffness: Option<f64>,
}

/// The closed-form squared H2 norm for `K = 0`, with gradient and Hessian over `(M, D)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct H2Free {
    /// `alpha^2 / (2 w D (D + w M))`.
    pub value: f64,
    /// `[d/dM, d/dD]`.
    pub gradient: [f64; 2],
    /// Hessian over `(M, D)` (positive definite).
    pub hessian: [[f64; 2]; 2],
}

fn check(field: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), DisturbanceError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(DisturbanceError::Parameter { field, value, range })
    }
}

/// The closed form of eqs. 16-17 for zero stiffness: `(alpha/M)^2 / (2 a w (a + w))`, `a = D/M`.
pub fn h2_free_closed_form(
    model: &DisturbanceModel,
    mass: f64,
    damping: f64,
) -> Result<H2Free, DisturbanceError> {
    check("mass", mass, mass > 0.0, "> 0")?;
    check("damping", damping, damping > 0.0, "> 0")?;
    check("cutoff", model.cutoff, model.cutoff > 0.0, "> 0")?;
    check("alpha", model.alpha, true, "finite")?;
    let w = model.cutoff;
    let c = model.alpha * model.alpha / (2.0 * w);
    let g = damping * (damping + w * mass);
    let gm = w * damping;
    let gd = 2.0 * damping + w * mass;
    let g2 = g * g;
    let g3 = g2 * g;
    // f = c/g: grad = -c grad g / g^2, hess = c (2 grad g grad g^T / g^3 - hess g / g^2), hess g = [[0, w], [w, 2]].
    Ok(H2Free {
        value: c / g,
        gradient: [-c * gm / g2, -c * gd / g2],
        hessian: [
            [c * 2.0 * gm * gm / g3, c * (2.0 * gm * gd / g3 - w / g2)],
            [
                c * (2.0 * gm * gd / g3 - w / g2),
                c * (2.0 * gd * gd / g3 - 2.0 / g2),
            ],
        ],
    })
}

/// Solves the Lyapunov equation `A P + P A^T + Q = 0` for symmetric `P`, of order `n <= 3`, by vectorising over
/// the `n (n + 1) / 2` unknowns of `P` and Gaussian elimination with partial pivoting (at most 6x6: cheap and,
/// with pivoting, accurate for the physically scaled realisations used here).
pub fn solve_lyapunov(
    a: &[[f64; 3]; 3],
    q: &[[f64; 3]; 3],
    n: usize,
) -> Result<[[f64; 3]; 3], DisturbanceError> {
    let n = n.min(3);
    // Index of the unknown P[i][j], i <= j.
    let mut idx = [[0usize; 3]; 3];
    let mut m = 0;
    for i in 0..n {
        for j in i..n {
            idx[i][j] = m;
            idx[j][i] = m;
            m += 1;
        }
    }
    let mut lhs = [[0.0f64; 6]; 6];
    let mut rhs = [0.0f64; 6];
    // Row for equation (i, j), i <= j: sum_k A[i][k] P[k][j] + P[i][k] A[j][k] = -Q[i][j].
    for i in 0..n {
        for j in i..n {
            let r = idx[i][j];
            for k in 0..n {
                lhs[r][idx[k][j]] += a[i][k];
                lhs[r][idx[i][k]] += a[j][k];
            }
            rhs[r] = -q[i][j];
        }
    }
    let x = solve_dense(&mut lhs, &mut rhs, m)?;
    let mut p = [[0.0; 3]; 3];
    for i in 0..n {
        for j in 0..n {
            p[i][j] = x[idx[i][j]];
        }
    }
    Ok(p)
}

fn solve_dense(a: &mut [[f64; 6]; 6], b: &mut [f64; 6], m: usize) -> Result<[f64; 6], DisturbanceError> {
    let scale = a
        .iter()
        .take(m)
        .flat_map(|r| r.iter().take(m))
        .fold(0.0f64, |s, v| s.max(v.abs()));
    if scale.is_nan() || scale <= 0.0 {
        return Err(DisturbanceError::Singular);
    }
    for col in 0..m {
        let mut piv = col;
        for r in col + 1..m {
            if a[r][col].abs() > a[piv][col].abs() {
                piv = r;
            }
        }
        if a[piv][col].abs() <= 1e-14 * scale {
            return Err(DisturbanceError::Singular);
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..m {
            let f = a[r][col] / a[col][col];
            for c in col..m {
                a[r][c] -= f * a[col][c];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0; 6];
    for r in (0..m).rev() {
        let mut s = b[r];
        for c in r + 1..m {
            s -= a[r][c] * x[c];
        }
        x[r] = s / a[r][r];
    }
    Ok(x)
}

/// A state-space realisation `(A, B, C)` of `X^d(s)` and its order, with the derivatives of `A` and `B` with
/// respect to `(M, D, K)`.
struct Realisation {
    n: usize,
    a: [[f64; 3]; 3],
    b: [f64; 3],
    c: [f64; 3],
    /// `da[i][t][k]` = d A[i][k] / d theta_t, theta = (M, D, K).
    da: [[[f64; 3]; 3]; 3],
    /// `db[i][t]` = d B[i] / d theta_t.
    db: [[f64; 3]; 3],
}

fn realise(model: &DisturbanceModel, m: f64, d: f64, k: f64) -> Realisation {
    let (al, w) = (model.alpha, model.cutoff);
    let mut r = Realisation {
        n: 0,
        a: [[0.0; 3]; 3],
        b: [0.0; 3],
        c: [0.0; 3],
        da: [[[0.0; 3]; 3]; 3],
        db: [[0.0; 3]; 3],
    };
    if k == 0.0 {
        // States (x, z): z' = -w z + u, M x' = -D x + alpha z (the origin pole cancels against the filter's zero).
        r.n = 2;
        r.a = [[-d / m, al / m, 0.0], [0.0, -w, 0.0], [0.0; 3]];
        r.b = [0.0, 1.0, 0.0];
        r.c = [1.0, 0.0, 0.0];
        r.da[0][0] = [d / (m * m), -al / (m * m), 0.0];
        r.da[0][1] = [-1.0 / m, 0.0, 0.0];
    } else {
        // States (x, v, z): z' = -w z + u, M v' = -K x - D v + alpha (u - w z).
        r.n = 3;
        r.a = [[0.0, 1.0, 0.0], [-k / m, -d / m, -al * w / m], [0.0, 0.0, -w]];
        r.b = [0.0, al / m, 1.0];
        r.c = [1.0, 0.0, 0.0];
        let m2 = m * m;
        r.da[1][0] = [k / m2, d / m2, al * w / m2];
        r.db[1][0] = -al / m2;
        r.da[1][1] = [0.0, -1.0 / m, 0.0];
        r.da[1][2] = [-1.0 / m, 0.0, 0.0];
    }
    r
}

/// The squared H2 norm of eqs. 16-17 for general mass, damping and stiffness (`K >= 0`), through the Lyapunov
/// equation, with its gradient (each partial from the differentiated Lyapunov equation).
pub fn h2_norm_squared(
    model: &DisturbanceModel,
    mass: f64,
    damping: f64,
    stiffness: f64,
) -> Result<H2Cost, DisturbanceError> {
    check("mass", mass, mass > 0.0, "> 0")?;
    check("damping", damping, damping > 0.0, "> 0")?;
    check("stiffness", stiffness, stiffness >= 0.0, ">= 0")?;
    check("cutoff", model.cutoff, model.cutoff > 0.0, "> 0")?;
    check("alpha", model.alpha, true, "finite")?;
    let r = realise(model, mass, damping, stiffness);
    let n = r.n;
    let mut q = [[0.0; 3]; 3];
    for i in 0..n {
        for j in 0..n {
            q[i][j] = r.b[i] * r.b[j];
        }
    }
    let p = solve_lyapunov(&r.a, &q, n)?;
    let quad = |p: &[[f64; 3]; 3]| {
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                s += r.c[i] * p[i][j] * r.c[j];
            }
        }
        s
    };
    let value = quad(&p);
    let mut grad = [0.0; 3];
    for (t, g) in grad.iter_mut().enumerate() {
        // d/dt: A P' + P' A^T + (A' P + P A'^T + B' B^T + B B'^T) = 0.
        let mut qt = [[0.0; 3]; 3];
        for i in 0..n {
            for j in 0..n {
                let mut s = r.db[i][t] * r.b[j] + r.b[i] * r.db[j][t];
                for k in 0..n {
                    s += r.da[i][t][k] * p[k][j] + p[i][k] * r.da[j][t][k];
                }
                qt[i][j] = s;
            }
        }
        let pt = solve_lyapunov(&r.a, &qt, n)?;
        *g = quad(&pt);
    }
    Ok(H2Cost {
        value,
        d_mass: grad[0],
        d_damping: grad[1],
        d_stiffness: (stiffness > 0.0).then_some(grad[2]),
    })
}
