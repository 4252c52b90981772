//! A small L-BFGS minimiser (Nocedal & Wright, algorithm 7.4/7.5) with a backtracking Armijo line search,
//! enough for the handful of GP hyperparameters; no dependency needed.

/// Result of a minimisation.
#[derive(Debug, Clone)]
pub(crate) struct Minimum {
    pub x: Vec<f64>,
    pub f: f64,
}

/// Minimises `f` from `x0`. `f(x, grad)` returns the value and writes the gradient; a non-finite value
/// marks an infeasible point and makes the line search step back.
pub(crate) fn minimize<F>(mut f: F, x0: &[f64], max_iter: usize, grad_tol: f64) -> Option<Minimum>
where
    F: FnMut(&[f64], &mut [f64]) -> f64,
{
    const MEMORY: usize = 8;
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut g = vec![0.0; n];
    let mut fx = f(&x, &mut g);
    if !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut s_hist: Vec<Vec<f64>> = Vec::with_capacity(MEMORY);
    let mut y_hist: Vec<Vec<f64>> = Vec::with_capacity(MEMORY);
    let mut rho_hist: Vec<f64> = Vec::with_capacity(MEMORY);
    let mut x_new = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    let mut dir = vec![0.0; n];
    let mut alpha_buf = [0.0; MEMORY];

    for _ in 0..max_iter {
        let gnorm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        if gnorm <= grad_tol {
            break;
        }
        // Two-loop recursion: dir = -H g.
        dir.copy_from_slice(&g);
        for i in (0..s_hist.len()).rev() {
            let a = rho_hist[i] * dotv(&s_hist[i], &dir);
            alpha_buf[i] = a;
            axpy(-a, &y_hist[i], &mut dir);
        }
        let gamma = match (s_hist.last(), y_hist.last()) {
            (Some(s), Some(y)) => dotv(s, y) / dotv(y, y),
            _ => 1.0 / gnorm.max(1.0),
        };
        for v in dir.iter_mut() {
            *v *= gamma;
        }
        for i in 0..s_hist.len() {
            let b = rho_hist[i] * dotv(&y_hist[i], &dir);
            axpy(alpha_buf[i] - b, &s_hist[i], &mut dir);
        }
        for v in dir.iter_mut() {
            *v = -*v;
        }
        let mut slope = dotv(&g, &dir);
        if slope >= 0.0 {
            // Not a descent direction (bad curvature pairs): restart with steepest descent.
            s_hist.clear();
            y_hist.clear();
            rho_hist.clear();
            for (d, gi) in dir.iter_mut().zip(&g) {
                *d = -gi / gnorm.max(1.0);
            }
            slope = dotv(&g, &dir);
        }
        // Cap the step so a log-parameter moves by at most 3 (a factor 20) per iteration.
        let dmax = dir.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut t = if dmax > 3.0 { 3.0 / dmax } else { 1.0 };
        let mut accepted = false;
        for _ in 0..40 {
            for i in 0..n {
                x_new[i] = x[i] + t * dir[i];
            }
            let f_new = f(&x_new, &mut g_new);
            if f_new.is_finite() && g_new.iter().all(|v| v.is_finite()) && f_new <= fx + 1e-4 * t * slope {
                accepted = true;
                let s: Vec<f64> = x_new.iter().zip(&x).map(|(a, b)| a - b).collect();
                let y: Vec<f64> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
                let sy = dotv(&s, &y);
                if sy > 1e-12 * dotv(&y, &y).max(1e-300) {
                    if s_hist.len() == MEMORY {
                        s_hist.remove(0);
                        y_hist.remove(0);
                        rho_hist.remove(0);
                    }
                    s_hist.push(s);
                    y_hist.push(y);
                    rho_hist.push(1.0 / sy);
                }
                let df = fx - f_new;
                x.copy_from_slice(&x_new);
                g.copy_from_slice(&g_new);
                fx = f_new;
                if df.abs() <= 1e-12 * fx.abs().max(1.0) {
                    return Some(Minimum { x, f: fx });
                }
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    Some(Minimum { x, f: fx })
}

fn dotv(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_rosenbrock() {
        let m = minimize(
            |x, g| {
                let (a, b) = (x[0], x[1]);
                g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
                g[1] = 200.0 * (b - a * a);
                (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
            },
            &[-1.2, 1.0],
            500,
            1e-10,
        )
        .unwrap();
        assert!(
            (m.x[0] - 1.0).abs() < 1e-5 && (m.x[1] - 1.0).abs() < 1e-5,
            "{:?}",
            m.x
        );
    }
}
