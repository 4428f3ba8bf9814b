//! ARX least squares from lagged moments: the normal equations of every ARX order of the
//! grid (`na <= 3`, `nb <= 2`, a set of input delays) are assembled from one table of
//! lagged cross-products of the PV and the stem on a common sample range, so a stem costs
//! one pass over the data for all orders, and each order a 6x6 solve. The PV-only part of
//! the table ([`PvMoments`]) is computed once per record. The residual sum of squares comes
//! from the same table (`y'y - 2 theta'b + theta'G theta`), with the PV and the stem
//! centred by constants of the record to keep that difference well conditioned.
//!
//! This is what [`super::hammerstein`]'s fits run on: about 40,000 stems per record in the
//! extended estimate, each formerly 18 ARX fits of two passes each.

/// Largest AR order of the grid.
pub(crate) const NA_MAX: usize = 3;
/// Largest number of input coefficients of the grid.
pub(crate) const NB_MAX: usize = 2;
/// Most input delays of the grid (each adds lags `nk` and `nk + 1`).
pub(crate) const NK_MAX_COUNT: usize = 9;
const LAGS_MAX: usize = 2 * NK_MAX_COUNT;
const P_MAX: usize = NA_MAX + NB_MAX + 1;

/// The PV part of the moment table on the sample range `k0..n` of a centred PV `y`:
/// `yy[i][j] = sum y[k-i] y[k-j]` and `ys[i] = sum y[k-i]` for `i, j <= NA_MAX`, and the
/// distinct input lags the table covers.
#[derive(Debug, Clone)]
pub struct PvMoments {
    /// First sample of the common range.
    pub k0: usize,
    /// Number of samples in the range.
    pub count: usize,
    yy: [[f64; NA_MAX + 1]; NA_MAX + 1],
    ys: [f64; NA_MAX + 1],
    /// Distinct input lags, ascending.
    lags: Vec<usize>,
}

/// The stem part of the moment table for one stem `x`, per lag slot `s` (lag `l = lags[s]`):
/// `xy[s][i] = sum x[k-l] y[k-i]`, `xs[s] = sum x[k-l]`, `xx0[s] = sum x[k-l]^2`,
/// `xx1[s] = sum x[k-l] x[k-l-1]`.
#[derive(Debug, Clone)]
pub struct XMoments {
    xy: [[f64; NA_MAX + 1]; LAGS_MAX],
    xs: [f64; LAGS_MAX],
    xx0: [f64; LAGS_MAX],
    xx1: [f64; LAGS_MAX],
}

impl Default for XMoments {
    fn default() -> Self {
        XMoments {
            xy: [[0.0; NA_MAX + 1]; LAGS_MAX],
            xs: [0.0; LAGS_MAX],
            xx0: [0.0; LAGS_MAX],
            xx1: [0.0; LAGS_MAX],
        }
    }
}

/// One ARX fit in centred coordinates: `y'_k = -sum a_i y'_{k-i} + sum b_j x'_{k-nk-j} + c`.
/// Unused coefficients are zero.
#[derive(Debug, Clone, Copy)]
pub struct Arx {
    /// AR order.
    pub na: usize,
    /// Number of input coefficients.
    pub nb: usize,
    /// Input delay (samples).
    pub nk: usize,
    /// `a_1..a_3` (zeros past `na`).
    pub a: [f64; NA_MAX],
    /// `b_0, b_1` (zeros past `nb`).
    pub b: [f64; NB_MAX],
    /// Intercept in centred coordinates.
    pub c: f64,
    /// One-step residual variance.
    pub sigma2: f64,
    /// `count ln(sigma2) + 2 p`.
    pub aic: f64,
}

/// `sum a[k] * b_m[k]` for each `m`, and `sum a[k]`, over equally long slices, in four
/// interleaved lanes (a fixed order: the result does not depend on the machine's vector
/// width).
#[inline]
fn lane_sums<const M: usize>(a: &[f64], bs: [&[f64]; M]) -> ([f64; M], f64) {
    let n = a.len();
    let mut acc = [[0.0f64; 4]; M];
    let mut sa = [0.0f64; 4];
    let full = n / 4 * 4;
    let ac = a[..full].chunks_exact(4);
    let mut bcs: [std::slice::ChunksExact<'_, f64>; M] = bs.map(|b| b[..full].chunks_exact(4));
    for av in ac {
        for (m, bc) in bcs.iter_mut().enumerate() {
            // Lengths are equal: each chunk iterator yields as many chunks as `ac`.
            if let Some(bv) = bc.next() {
                for l in 0..4 {
                    acc[m][l] += av[l] * bv[l];
                }
            }
        }
        for l in 0..4 {
            sa[l] += av[l];
        }
    }
    let mut out = [0.0; M];
    for m in 0..M {
        let mut s = (acc[m][0] + acc[m][1]) + (acc[m][2] + acc[m][3]);
        for k in full..n {
            s += a[k] * bs[m][k];
        }
        out[m] = s;
    }
    let mut s = (sa[0] + sa[1]) + (sa[2] + sa[3]);
    for v in &a[full..n] {
        s += v;
    }
    (out, s)
}

impl PvMoments {
    /// The table's PV part for a centred PV `y` and input delays `nks` (ascending, at most
    /// `NK_MAX_COUNT`), on the range that every order of the grid can use:
    /// `k0 = max(NA_MAX, max nk + NB_MAX - 1) + 1`. None if `y` is too short for that.
    pub fn new(y: &[f64], nks: &[usize]) -> Option<Self> {
        let maxk = nks.iter().copied().max().unwrap_or(1);
        Self::with_range(y, nks, NA_MAX.max(maxk + NB_MAX - 1) + 1)
    }

    /// The same with the range starting at `k0` (at least `max nk + NB_MAX` and
    /// `NA_MAX + 1`, so that every lagged index exists).
    pub(crate) fn with_range(y: &[f64], nks: &[usize], k0: usize) -> Option<Self> {
        if nks.is_empty() || nks.len() > NK_MAX_COUNT {
            return None;
        }
        let maxk = nks.iter().copied().max().unwrap_or(1);
        let k0 = k0.max(maxk + NB_MAX).max(NA_MAX + 1);
        let n = y.len();
        if n <= k0 {
            return None;
        }
        let mut lags: Vec<usize> = nks.iter().flat_map(|&k| [k, k + 1]).collect();
        lags.sort_unstable();
        lags.dedup();
        let mut yy = [[0.0; NA_MAX + 1]; NA_MAX + 1];
        let mut ys = [0.0; NA_MAX + 1];
        for i in 0..=NA_MAX {
            let yi = &y[k0 - i..n - i];
            let bs: [&[f64]; NA_MAX + 1] = std::array::from_fn(|j| &y[k0 - j..n - j]);
            let (s, si) = lane_sums(yi, bs);
            yy[i] = s;
            ys[i] = si;
        }
        Some(PvMoments {
            k0,
            count: n - k0,
            yy,
            ys,
            lags,
        })
    }

    /// Slot of lag `l` in the table.
    fn slot(&self, l: usize) -> Option<usize> {
        self.lags.binary_search(&l).ok()
    }

    /// Fill the stem part of the table for the stem `x` (centred, as long as the PV `y`),
    /// for the lags of delays `nks` only (all the table's lags when None).
    ///
    /// A lag `l + 1` whose lag `l` this call filled just before is derived from it: over the
    /// range `k0..n`, `sum x[k-l-1] y[k-i] = sum x[k-l] y[k-i+1]` plus the sample entering
    /// at `k0 - 1` and less the one leaving at `n - 1`, and likewise `x`'s sums, so only
    /// `sum x[k-l-1] y[k]` takes a pass over the data (one product where a direct slot
    /// takes six). The same sums in exact arithmetic; in floating point they differ by
    /// rounding (tested against the direct sums in `tests/estimate.rs`).
    pub fn cross(&self, y: &[f64], x: &[f64], nks: Option<&[usize]>, out: &mut XMoments) {
        let n = y.len();
        let k0 = self.k0;
        let ys: [&[f64]; NA_MAX + 1] = std::array::from_fn(|i| &y[k0 - i..n - i]);
        // The slot this call filled last: a slot right after it, one lag further, is derived.
        let mut prev: Option<usize> = None;
        let mut one = |s: usize, out: &mut XMoments| {
            let l = self.lags[s];
            if s > 0 && prev == Some(s - 1) && self.lags[s - 1] + 1 == l {
                let (p, sx) = lane_sums(&x[k0 - l..n - l], [ys[0]]);
                let (enter, leave) = (k0 - l, n - l);
                let (xe, xl) = (x[enter], x[leave]);
                for i in 1..=NA_MAX {
                    out.xy[s][i] = out.xy[s - 1][i - 1] + xe * y[k0 - i] - xl * y[n - i];
                }
                out.xy[s][0] = p[0];
                out.xs[s] = sx;
                out.xx0[s] = out.xx0[s - 1] + xe * xe - xl * xl;
                out.xx1[s] = out.xx1[s - 1] + xe * x[enter - 1] - xl * x[leave - 1];
            } else {
                let xl = &x[k0 - l..n - l];
                let xm = &x[k0 - l - 1..n - l - 1];
                let (p, sx) = lane_sums(xl, [ys[0], ys[1], ys[2], ys[3], xl, xm]);
                out.xy[s] = [p[0], p[1], p[2], p[3]];
                out.xs[s] = sx;
                out.xx0[s] = p[4];
                out.xx1[s] = p[5];
            }
            prev = Some(s);
        };
        match nks {
            None => (0..self.lags.len()).for_each(|s| one(s, out)),
            Some(ks) => {
                for &k in ks {
                    for l in [k, k + 1] {
                        if let Some(s) = self.slot(l) {
                            one(s, out);
                        }
                    }
                }
            }
        }
    }

    /// The least-squares ARX of orders `(na, nb, nk)` from the table (`nk` one of the
    /// table's delays, `na <= NA_MAX`, `1 <= nb <= NB_MAX`). None if the normal equations
    /// are not positive definite or the orders are outside the table.
    // The normal equations are assembled by block index: index loops are the clear form.
    #[allow(clippy::needless_range_loop)]
    pub fn solve(&self, xm: &XMoments, na: usize, nb: usize, nk: usize) -> Option<Arx> {
        if na > NA_MAX || nb == 0 || nb > NB_MAX {
            return None;
        }
        let s0 = self.slot(nk)?;
        if nb == 2 && self.lags.get(s0 + 1) != Some(&(nk + 1)) {
            return None;
        }
        let p = na + nb + 1;
        // Regressors: -y[k-1..k-na], x[k-nk..k-nk-nb+1], 1.
        let mut g = [[0.0; P_MAX]; P_MAX];
        let mut r = [0.0; P_MAX];
        for i in 0..na {
            for j in 0..na {
                g[i][j] = self.yy[i + 1][j + 1];
            }
            for j in 0..nb {
                g[i][na + j] = -xm.xy[s0 + j][i + 1];
            }
            g[i][p - 1] = -self.ys[i + 1];
            r[i] = -self.yy[0][i + 1];
        }
        for i in 0..nb {
            for j in 0..nb {
                g[na + i][na + j] = if i == j { xm.xx0[s0 + i] } else { xm.xx1[s0] };
            }
            g[na + i][p - 1] = xm.xs[s0 + i];
            r[na + i] = xm.xy[s0 + i][0];
        }
        g[p - 1][p - 1] = self.count as f64;
        r[p - 1] = self.ys[0];
        for i in 0..p {
            for j in 0..i {
                g[i][j] = g[j][i];
            }
        }
        let th = cholesky_solve(&g, &r, p)?;
        // SSE = y'y - 2 th'r + th'G th (G unregularised).
        let mut sse = self.yy[0][0];
        for i in 0..p {
            let mut gi = 0.0;
            for j in 0..p {
                gi += g[i][j] * th[j];
            }
            sse += th[i] * (gi - 2.0 * r[i]);
        }
        let sigma2 = sse.max(0.0) / self.count as f64;
        if !sigma2.is_finite() {
            return None;
        }
        let mut a = [0.0; NA_MAX];
        a[..na].copy_from_slice(&th[..na]);
        let mut b = [0.0; NB_MAX];
        b[..nb].copy_from_slice(&th[na..na + nb]);
        Some(Arx {
            na,
            nb,
            nk,
            a,
            b,
            c: th[p - 1],
            sigma2,
            aic: self.count as f64 * sigma2.max(1e-300).ln() + 2.0 * p as f64,
        })
    }
}

/// Solve `G th = r` for the leading `p x p` block of a symmetric `G` by Cholesky, with a
/// ridge of 1e-12 of the largest diagonal element (as a rank-deficient regressor set would
/// otherwise fail). None if not positive definite.
#[allow(clippy::needless_range_loop)]
fn cholesky_solve(g: &[[f64; P_MAX]; P_MAX], r: &[f64; P_MAX], p: usize) -> Option<[f64; P_MAX]> {
    let scale = (0..p).map(|i| g[i][i]).fold(0.0, f64::max).max(1e-300);
    let mut l = [[0.0; P_MAX]; P_MAX];
    for i in 0..p {
        for j in 0..=i {
            let mut s = g[i][j];
            if i == j {
                s += 1e-12 * scale;
            }
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 || s.is_infinite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut z = [0.0; P_MAX];
    for i in 0..p {
        let mut s = r[i];
        for k in 0..i {
            s -= l[i][k] * z[k];
        }
        z[i] = s / l[i][i];
    }
    let mut th = [0.0; P_MAX];
    for i in (0..p).rev() {
        let mut s = z[i];
        for k in i + 1..p {
            s -= l[k][i] * th[k];
        }
        th[i] = s / l[i][i];
    }
    th.iter().all(|v| v.is_finite()).then_some(th)
}

/// First sample an ARX of orders `(na, nb, nk)` can be simulated from.
pub(crate) fn sim_start(na: usize, nb: usize, nk: usize) -> usize {
    na.max(nk + nb - 1) + 1
}

/// Mean square error of the model's simulated output (centred coordinates: `y`, `x` as in
/// the fit), started on the measured output before `sim_start`; infinity if the
/// simulated output reaches `bound` in magnitude (or is NaN), or as soon as the running
/// squared error shows that the MSE exceeds `limit` (pass infinity for the exact MSE
/// always; below the limit it is exact).
pub fn sim_mse(m: &Arx, y: &[f64], x: &[f64], bound: f64, limit: f64) -> f64 {
    let n = y.len();
    let start = sim_start(m.na, m.nb, m.nk);
    if start >= n {
        return f64::INFINITY;
    }
    let [a1, a2, a3] = m.a;
    let [b0, b1] = m.b;
    // Two samples per step from the three before them: with `w_k = c + b0 x[k-nk] +
    // b1 x[k-nk-1]`, `v_k = w_k - a1 v_{k-1} - a2 v_{k-2} - a3 v_{k-3}` and `v_{k+1} =
    // w_{k+1} - a1 w_k + (a1^2 - a2) v_{k-1} + (a1 a2 - a3) v_{k-2} + a1 a3 v_{k-3}`, so
    // the recursion's chain of dependent operations is half as long (equal in exact
    // arithmetic; in floating point they differ by rounding).
    let (p1, p2, p3) = (a1 * a1 - a2, a1 * a2 - a3, a1 * a3);
    let mut sse = 0.0;
    // h[i] = yhat[k-1-i], measured before `start`; past `na` the coefficients are zero.
    let mut h = [0.0f64; NA_MAX];
    for (i, hv) in h.iter_mut().enumerate() {
        *hv = if start > i { y[start - 1 - i] } else { 0.0 };
    }
    // The limit on the sum, with a margin of 1e-12 so that rounding in `limit * count`
    // cannot stop a simulation whose MSE ends at or below `limit`.
    let sse_limit = limit * (n - start) as f64 * (1.0 + 1e-12);
    let xa = &x[start - m.nk..n - m.nk];
    let xb = &x[start - m.nk - 1..n - m.nk - 1];
    let ys = &y[start..];
    let len = ys.len();
    let pairs = len / 2;
    for p in 0..pairs {
        let k = 2 * p;
        let w0 = m.c + b0 * xa[k] + b1 * xb[k];
        let w1 = m.c + b0 * xa[k + 1] + b1 * xb[k + 1];
        let v0 = w0 - a3 * h[2] - a2 * h[1] - a1 * h[0];
        let v1 = (w1 - a1 * w0) + p3 * h[2] + p2 * h[1] + p1 * h[0];
        let bounded = v0.abs() < bound && v1.abs() < bound; // false for NaN too
        if !bounded {
            return f64::INFINITY;
        }
        h = [v1, v0, h[0]];
        let (e0, e1) = (ys[k] - v0, ys[k + 1] - v1);
        sse += e0 * e0;
        sse += e1 * e1;
        if sse > sse_limit {
            return f64::INFINITY;
        }
    }
    if len % 2 == 1 {
        let k = len - 1;
        let v = m.c + b0 * xa[k] + b1 * xb[k] - a3 * h[2] - a2 * h[1] - a1 * h[0];
        let bounded = v.abs() < bound; // false for NaN too
        if !bounded {
            return f64::INFINITY;
        }
        sse += (ys[k] - v) * (ys[k] - v);
        if sse > sse_limit {
            return f64::INFINITY;
        }
    }
    sse / (n - start) as f64
}
