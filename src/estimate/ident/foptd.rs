//! First-order-plus-dead-time (or integrator-plus-dead-time) process fits of the stem (or
//! OP) to the PV, by a grid over the delay and least squares for the rest.

use serde::Serialize;

/// A first-order-plus-dead-time (or integrator-plus-dead-time) process reduced from the
/// identified linear part.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReducedProcess {
    /// Static gain (PV units per %), or the integrating rate (PV units per % per time unit).
    pub gain: f64,
    /// Time constant (time units); 0 for an integrator.
    pub time_constant: f64,
    /// Dead time (time units).
    pub dead_time: f64,
    /// Whether the process integrates.
    pub integrating: bool,
}

/// Output-error fit of a first-order-plus-dead-time model from the stem `x` to the PV `y`
/// (both sampled every `ts`): for each time constant on a log grid from `ts` to 50 record
/// lengths and each whole-sample delay up to `max_delay`, the simulated response
/// `z_{k+1} = phi z_k + (1 - phi) x_{k-m}` enters `y_k = c + K z_k + r phi^k` (offset, gain
/// and the unknown initial state by least squares); the best simulated-PV MSE wins. A time
/// constant above 5 record lengths is reported as an integrator of rate `K / T`.
pub fn fit_foptd(x: &[f64], y: &[f64], ts: f64, max_delay: usize) -> Option<(ReducedProcess, f64)> {
    fit_foptd_grid(x, y, ts, max_delay, 40, 20)
}

/// [`fit_foptd`] with `nt` time constants and about `nm` delays.
pub(crate) fn fit_foptd_grid(
    x: &[f64],
    y: &[f64],
    ts: f64,
    max_delay: usize,
    nt: usize,
    nm: usize,
) -> Option<(ReducedProcess, f64)> {
    let n = x.len().min(y.len());
    if n < 50 {
        return None;
    }
    let record = n as f64 * ts;
    let ts_grid: Vec<f64> = (0..nt)
        .map(|i| ts * (50.0 * record / ts).powf(i as f64 / (nt - 1).max(1) as f64))
        .collect();
    let step = (max_delay / nm.max(1)).max(1);
    let mut best: Option<(f64, f64, usize, f64)> = None; // (mse, T, m, K)
    let mut z = vec![0.0; n];
    let ms: Vec<usize> = (0..=max_delay.min(n / 4)).step_by(step).collect();
    let mut pairs: Vec<(f64, usize)> = ts_grid
        .iter()
        .flat_map(|&t| ms.iter().map(move |&m| (t, m)))
        .collect();
    // Then a finer pass around the best: 24 time constants within one grid step either side,
    // and every delay within one delay step.
    let ratio = (50.0 * record / ts).powf(1.0 / (nt - 1).max(1) as f64);
    let mut pass = 0;
    let passes = if nt >= 20 { 2 } else { 1 };
    while pass < passes {
        for &(t, m) in &pairs {
            let phi = (-ts / t).exp();
            {
                z[0] = x[0];
                for k in 1..n {
                    let u = x[k.saturating_sub(1 + m)];
                    z[k] = phi * z[k - 1] + (1.0 - phi) * u;
                }
                // Normal equations for [1, z_k, phi^k].
                let mut a = [[0.0f64; 3]; 3];
                let mut b = [0.0f64; 3];
                let mut p = 1.0;
                for k in 0..n {
                    let r = [1.0, z[k], p];
                    for i in 0..3 {
                        b[i] += r[i] * y[k];
                        for j in 0..3 {
                            a[i][j] += r[i] * r[j];
                        }
                    }
                    p *= phi;
                }
                let Some(th) = solve3(a, b) else { continue };
                let mut sse = 0.0;
                let mut p = 1.0;
                for k in 0..n {
                    let e = y[k] - th[0] - th[1] * z[k] - th[2] * p;
                    sse += e * e;
                    p *= phi;
                }
                let mse = sse / n as f64;
                if mse.is_finite() && best.is_none_or(|bb| mse < bb.0) {
                    best = Some((mse, t, m, th[1]));
                }
            }
        }
        pass += 1;
        let (_, tb, mb, _) = best?;
        let lo_m = mb.saturating_sub(step);
        let hi_m = (mb + step).min(max_delay.min(n / 4));
        pairs = (0..=24)
            .map(|i| tb * ratio.powf(-1.0 + i as f64 / 12.0))
            .flat_map(|t| (lo_m..=hi_m).map(move |m| (t, m)))
            .collect();
    }
    let (mse, t, m, k) = best?;
    let integrating = t > 5.0 * record;
    Some((
        ReducedProcess {
            gain: if integrating { k / t } else { k },
            time_constant: if integrating { 0.0 } else { t },
            dead_time: m as f64 * ts,
            integrating,
        },
        mse,
    ))
}

/// [`fit_foptd`] on the eq 1 stem of band `d` from OP, with the unknown initial stem
/// position searched: 33 starts across `op[0] +- d` scored on a coarse grid (10 time
/// constants, about 5 delays), then the full grid at the best start. (From a start in
/// mid-band a stem whose OP swings by less than `2 d` never slips at all.)
pub fn fit_foptd_stem(
    op: &[f64],
    y: &[f64],
    ts: f64,
    d: f64,
    max_delay: usize,
) -> Option<(ReducedProcess, f64)> {
    use rayon::prelude::*;
    let u0 = *op.first()?;
    let starts: Vec<f64> = (0..33)
        .map(|i| u0 + d * (-0.999 + 1.998 * i as f64 / 32.0))
        .collect();
    let scored: Vec<(f64, f64)> = starts
        .par_iter()
        .map(|&x0| {
            let x = crate::estimate::hammerstein::stem_from(op, d, x0);
            let m = fit_foptd_grid(&x, y, ts, max_delay, 10, 5).map_or(f64::INFINITY, |f| f.1);
            (m, x0)
        })
        .collect();
    let (_, x0) = scored.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0))?;
    fit_foptd(
        &crate::estimate::hammerstein::stem_from(op, d, x0),
        y,
        ts,
        max_delay,
    )
}

/// Solve a 3x3 system by Gaussian elimination with partial pivoting. Kept by hand rather
/// than nalgebra's LU: the LU's different operation order changes the FOPTD fit in its last
/// bits, which flips the bundled temperature loop's recommendation (measured: a 0.7985 ->
/// 0.8188 %, hk 4 -> 3 samples), and outputs are kept byte-identical.
fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> Option<[f64; 3]> {
    for c in 0..3 {
        let p = (c..3).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let pivot = a[c];
        for r in c + 1..3 {
            let f = a[r][c] / pivot[c];
            for (x, p) in a[r].iter_mut().zip(pivot.iter()).skip(c) {
                *x -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 3];
    for r in (0..3).rev() {
        let s: f64 = (r + 1..3).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}
