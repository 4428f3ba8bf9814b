//! ARX and ARMAX models `y_k = -sum a_i y_{k-i} + sum b_j x_{k-nk-j} + sum c_l e_{k-l} + k0`
//! by least squares (ARMAX by pseudo-linear regression), their simulation error, pole
//! checks and the order choice by AIC.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::estimate::moments::{self, PvMoments, XMoments};

/// An identified linear model `y_k = -sum a_i y_{k-i} + sum b_j x_{k-nk-j} + sum c_l e_{k-l} + k0`.
#[derive(Debug, Clone, Serialize)]
pub struct LinearModel {
    /// "arx" or "armax".
    pub kind: &'static str,
    /// AR coefficients `a_1..a_na`.
    pub a: Vec<f64>,
    /// Input coefficients `b_0..b_{nb-1}`.
    pub b: Vec<f64>,
    /// Input delay (samples).
    pub nk: usize,
    /// MA coefficients (ARMAX).
    pub c: Vec<f64>,
    /// Intercept.
    pub k0: f64,
    /// Residual variance (one-step).
    pub sigma2: f64,
    /// Akaike information criterion `N ln(sigma2) + 2 p`.
    pub aic: f64,
    /// Steady-state gain `sum b / (1 + sum a)`.
    pub gain: f64,
}

pub(crate) fn lag_start(na: usize, nb: usize, nk: usize, nc: usize) -> usize {
    na.max(nk + nb - 1).max(nc) + 1
}

// Rows are built from lagged indices of several series: index loops are the clear form.
#[allow(clippy::needless_range_loop)]
/// Least squares with regressors built by `row(k, out)` for `k` in `k0..n`.
pub(crate) fn lstsq(
    n: usize,
    k0: usize,
    p: usize,
    y: &[f64],
    row: impl Fn(usize, &mut [f64]),
) -> Option<(DVector<f64>, f64)> {
    let mut xtx = DMatrix::<f64>::zeros(p, p);
    let mut xty = DVector::<f64>::zeros(p);
    let mut r = vec![0.0; p];
    for k in k0..n {
        row(k, &mut r);
        for i in 0..p {
            xty[i] += r[i] * y[k];
            for j in i..p {
                xtx[(i, j)] += r[i] * r[j];
            }
        }
    }
    for i in 0..p {
        for j in 0..i {
            xtx[(i, j)] = xtx[(j, i)];
        }
    }
    let scale = (0..p).map(|i| xtx[(i, i)]).fold(0.0, f64::max).max(1e-300);
    for i in 0..p {
        xtx[(i, i)] += 1e-12 * scale;
    }
    let th = xtx.cholesky()?.solve(&xty);
    let mut sse = 0.0;
    for k in k0..n {
        row(k, &mut r);
        let e = y[k] - r.iter().zip(th.iter()).map(|(a, b)| a * b).sum::<f64>();
        sse += e * e;
    }
    Some((th, sse / (n - k0) as f64))
}

/// Centred copies of `y` and `x` with their means.
pub(crate) fn centred(y: &[f64], x: &[f64]) -> (Vec<f64>, f64, Vec<f64>, f64) {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (my, mx) = (mean(y), mean(x));
    (
        y.iter().map(|v| v - my).collect(),
        my,
        x.iter().map(|v| v - mx).collect(),
        mx,
    )
}

/// A moment-table ARX in the units of the centred data's originals.
pub(crate) fn to_linear(a: &moments::Arx, y_mean: f64, x_mean: f64) -> LinearModel {
    let av = a.a[..a.na].to_vec();
    let bv = a.b[..a.nb].to_vec();
    let sa: f64 = av.iter().sum();
    let sb: f64 = bv.iter().sum();
    LinearModel {
        kind: "arx",
        gain: sb / (1.0 + sa),
        k0: a.c + y_mean * (1.0 + sa) - x_mean * sb,
        a: av,
        b: bv,
        nk: a.nk,
        c: vec![],
        sigma2: a.sigma2,
        aic: a.aic,
    }
}

/// ARX fit of orders (na, nb, nk) by least squares (`na <= 3`, `1 <= nb <= 2`), on the
/// samples from `max(3, nk + 1) + 1` on (the range of the moment table, [`moments`]).
pub fn arx(y: &[f64], x: &[f64], na: usize, nb: usize, nk: usize) -> Option<LinearModel> {
    let n = y.len();
    if x.len() != n || n < lag_start(na, nb, nk, 0) + 10 * (na + nb + 1) {
        return None;
    }
    let (yc, my, xc, mx) = centred(y, x);
    let t = PvMoments::with_range(&yc, &[nk], lag_start(na, nb, nk, 0))?;
    let mut xm = XMoments::default();
    t.cross(&yc, &xc, None, &mut xm);
    t.solve(&xm, na, nb, nk).map(|a| to_linear(&a, my, mx))
}

/// ARMAX fit by pseudo-linear regression (extended least squares, 10 passes) starting from
/// the ARX residuals.
pub fn armax(
    y: &[f64],
    x: &[f64],
    na: usize,
    nb: usize,
    nk: usize,
    nc: usize,
) -> Option<LinearModel> {
    let n = y.len();
    let k0 = lag_start(na, nb, nk, nc);
    let p = na + nb + nc + 1;
    if n < k0 + 10 * p {
        return None;
    }
    let mut e = vec![0.0; n];
    let mut last = None;
    for _ in 0..10 {
        let (th, s2) = lstsq(n, k0, p, y, |k, r| {
            for i in 0..na {
                r[i] = -y[k - 1 - i];
            }
            for j in 0..nb {
                r[na + j] = x[k - nk - j];
            }
            for l in 0..nc {
                r[na + nb + l] = e[k - 1 - l];
            }
            r[p - 1] = 1.0;
        })?;
        // New residuals, recursively.
        let mut ne = vec![0.0; n];
        for k in k0..n {
            let mut pred = th[p - 1];
            for i in 0..na {
                pred -= th[i] * y[k - 1 - i];
            }
            for j in 0..nb {
                pred += th[na + j] * x[k - nk - j];
            }
            for l in 0..nc {
                pred += th[na + nb + l] * ne[k - 1 - l];
            }
            ne[k] = y[k] - pred;
        }
        e = ne;
        last = Some((th, s2));
    }
    let (th, _) = last?;
    let s2 = e[k0..].iter().map(|v| v * v).sum::<f64>() / (n - k0) as f64;
    if !s2.is_finite() {
        return None;
    }
    let a: Vec<f64> = th.iter().take(na).copied().collect();
    let b: Vec<f64> = th.iter().skip(na).take(nb).copied().collect();
    let c: Vec<f64> = th.iter().skip(na + nb).take(nc).copied().collect();
    let den = 1.0 + a.iter().sum::<f64>();
    Some(LinearModel {
        kind: "armax",
        gain: b.iter().sum::<f64>() / den,
        a,
        b,
        nk,
        c,
        k0: th[p - 1],
        sigma2: s2,
        aic: (n - k0) as f64 * s2.max(1e-300).ln() + 2.0 * p as f64,
    })
}

/// Mean square error of the model's simulated output (from the input only, started on
/// the measured output), or infinity if the simulation runs away.
pub fn simulation_mse(m: &LinearModel, y: &[f64], x: &[f64]) -> f64 {
    let n = y.len();
    let k0 = lag_start(m.a.len(), m.b.len(), m.nk, 0);
    let mut yh = y[..k0.min(n)].to_vec();
    let bound = 1e6 * (1.0 + y.iter().fold(0.0f64, |s, v| s.max(v.abs())));
    let mut sse = 0.0;
    for k in k0..n {
        let mut v = m.k0;
        for (i, a) in m.a.iter().enumerate() {
            v -= a * yh[k - 1 - i];
        }
        for (j, b) in m.b.iter().enumerate() {
            v += b * x[k - m.nk - j];
        }
        let bounded = v.abs() < bound; // false for NaN too
        if !bounded {
            return f64::INFINITY;
        }
        yh.push(v);
        sse += (y[k] - v).powi(2);
    }
    sse / (n - k0).max(1) as f64
}

/// Orders searched.
pub(crate) const NA: [usize; 3] = [1, 2, 3];
pub(crate) const NB: [usize; 2] = [1, 2];

/// Block means of `v` over blocks of `q` samples (anti-aliased decimation).
pub fn decimate(v: &[f64], q: usize) -> Vec<f64> {
    if q <= 1 {
        return v.to_vec();
    }
    v.chunks_exact(q)
        .map(|c| c.iter().sum::<f64>() / q as f64)
        .collect()
}

/// Roots of the AR polynomial `z^n + a_1 z^(n-1) + ... + a_n` (eigenvalues of its companion
/// matrix).
pub(crate) fn ar_poles(a: &[f64]) -> Vec<nalgebra::Complex<f64>> {
    use nalgebra::Complex;
    let n = a.len();
    match n {
        0 => return Vec::new(),
        1 => return vec![Complex::new(-a[0], 0.0)],
        2 => {
            // z^2 + a1 z + a2: the quadratic formula.
            let (p, q) = (-a[0] / 2.0, a[1]);
            let disc = p * p - q;
            return if disc >= 0.0 {
                let r = disc.sqrt();
                vec![Complex::new(p + r, 0.0), Complex::new(p - r, 0.0)]
            } else {
                let w = (-disc).sqrt();
                vec![Complex::new(p, w), Complex::new(p, -w)]
            };
        }
        3 => {
            let c = nalgebra::Matrix3::new(-a[0], -a[1], -a[2], 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
            return c.complex_eigenvalues().iter().copied().collect();
        }
        _ => {}
    }
    let mut c = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        c[(0, j)] = -a[j];
    }
    for i in 1..n {
        c[(i, i - 1)] = 1.0;
    }
    c.complex_eigenvalues().iter().copied().collect()
}

/// Whether the AR polynomial `1 + a_1 z^-1 + ... ` has all roots strictly inside the unit
/// circle (a stable model whose simulated output cannot run away).
pub fn ar_stable(a: &[f64]) -> bool {
    ar_poles(a).iter().all(|z| z.norm() < 1.0 - 1e-9)
}

/// Whether the AR polynomial is an admissible process model: stable, and every complex
/// pole pair damped to at most half its amplitude within one cycle of its own frequency
/// (damping ratio above about 0.11). Without the second condition an AR(2) part with poles
/// on the unit circle reproduces any sinusoidal PV from its initial values alone, whatever
/// the input: an external sinusoidal disturbance then "fits" as a stuck valve.
pub fn ar_admissible(a: &[f64]) -> bool {
    ar_poles(a).iter().all(|z| {
        let r = z.norm();
        let th = z.im.abs().atan2(z.re);
        r < 1.0 - 1e-9 && (th < 1e-6 || r.powf(std::f64::consts::TAU / th) <= 0.5)
    })
}

/// Best admissible ([`ar_admissible`]) ARX by AIC over the order grid for input `x`;
/// delays `nks` (ascending, at most 9). All orders are fitted on one common sample range
/// (from `max(3, max nk + 1) + 1`), so their AICs compare like for like.
pub fn best_arx(y: &[f64], x: &[f64], nks: &[usize]) -> Option<LinearModel> {
    if x.len() != y.len() {
        return None;
    }
    let (yc, my, xc, mx) = centred(y, x);
    let t = PvMoments::new(&yc, nks)?;
    best_by_aic(&t, &yc, &xc, nks, &mut XMoments::default()).map(|a| to_linear(&a, my, mx))
}

/// The ARX fits of the order grid (`NA` x `NB` x `nks`, in that order) from the moment table
/// `t` with the stem part `xm` filled, each order with 10 samples per parameter.
fn grid_fits<'a>(
    t: &'a PvMoments,
    xm: &'a XMoments,
    nks: &'a [usize],
) -> impl Iterator<Item = moments::Arx> + 'a {
    NA.iter().flat_map(move |&na| {
        NB.iter().flat_map(move |&nb| {
            nks.iter()
                .filter(move |_| t.count >= 10 * (na + nb + 1))
                .filter_map(move |&nk| t.solve(xm, na, nb, nk))
        })
    })
}

/// The least AIC of any ARX over the order grid (`NA` x `NB` x `nks`, 10 samples per
/// parameter) from the moment table `t`, stable or not: for one-step prediction, where an
/// integrating process's pole at 1 is the model, not a defect.
pub(crate) fn least_aic(
    t: &PvMoments,
    y: &[f64],
    x: &[f64],
    nks: &[usize],
    xm: &mut XMoments,
) -> Option<f64> {
    t.cross(y, x, None, xm);
    grid_fits(t, xm, nks)
        .map(|m| m.aic)
        .fold(
            None,
            |b: Option<f64>, a| {
                if b.is_none_or(|b| a < b) { Some(a) } else { b }
            },
        )
}

/// The admissible ARX of least AIC over the order grid (`NA` x `NB` x `nks`) from the
/// moment table `t` of the centred PV `y` and stem `x` (the first of equal AICs in grid
/// order); orders need 10 samples per parameter.
pub(crate) fn best_by_aic(
    t: &PvMoments,
    y: &[f64],
    x: &[f64],
    nks: &[usize],
    xm: &mut XMoments,
) -> Option<moments::Arx> {
    t.cross(y, x, None, xm);
    let mut fits: Vec<moments::Arx> = grid_fits(t, xm, nks).collect();
    // Stable sort: equal AICs keep grid order; the admissibility test (an eigenvalue
    // problem for AR(3)) runs only until the first admissible model.
    fits.sort_by(|a, b| a.aic.total_cmp(&b.aic));
    fits.into_iter().find(|m| ar_admissible(&m.a[..m.na]))
}
