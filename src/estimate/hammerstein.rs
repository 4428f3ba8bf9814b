//! Model-based stiction estimation (paper section 3.1.2): a grid over the band `d`; for each
//! `d` the one-parameter model (eq 1) turns OP into a stem signal, the linear part is
//! identified by ARX least squares with orders chosen by AIC, and the fit is scored by the
//! mean square error of the model's simulated PV. The band is the minimiser (refined).

use rayon::prelude::*;
use serde::Serialize;

use super::moments::{self, PvMoments, XMoments};
use crate::sim::valve::{Asymmetric, Holds, Kano, SampledEq1, Valve};

/// Eq 1 applied to a signal: the stem holds while `|u - x| <= d`, starting at `op[0]`.
pub fn stem(op: &[f64], d: f64) -> Vec<f64> {
    stem_from(op, d, op[0])
}

/// Eq 1 from the initial stem position `x0` (unknown in recorded data: the stem may sit
/// anywhere within the band around the first OP value).
pub(crate) fn stem_from(op: &[f64], d: f64, x0: f64) -> Vec<f64> {
    let mut x = x0;
    op.iter()
        .map(|&u| {
            x = crate::sim::valve::eq1(x, u, d);
            x
        })
        .collect()
}

/// Slips of a stem: the moves that follow a hold (a stem that slides from its first sample
/// before it first holds has made no slip yet).
pub fn slips(stem: &[f64]) -> usize {
    stem.windows(3)
        .filter(|w| w[1] == w[0] && w[2] != w[1])
        .count()
}

pub use super::ident::arx::*;

/// Result of the model-based grid search.
#[derive(Debug, Clone, Serialize)]
pub struct ModelResult {
    /// Estimated band (% of span).
    pub d: f64,
    /// `(d, MSE)` over the grid (coarse and refined, sorted by d).
    pub curve: Vec<(f64, f64)>,
    /// MSE at the minimiser.
    pub mse: f64,
    /// MSE without stiction (d = 0), at most the PV variance (the mean predictor).
    pub mse_linear: f64,
    /// The identified linear part at the minimiser (ARX or ARMAX, whichever has the lower AIC).
    pub model: Option<LinearModel>,
    /// Stiction detected: the best band explains the PV clearly better than no band
    /// (MSE at most 70% of the linear model's) and is positive.
    pub stiction: bool,
    /// Decimation factor of the identification (block means of this many samples).
    pub decimation: usize,
    /// Peak-to-peak range of the OP (the grid's upper end is 0.95 of it).
    pub span: f64,
    /// Variance of the (decimated) PV, the scale of `mse`.
    pub pv_var: f64,
    /// Initial stem position of the best fit (searched within the band around `op[0]`).
    pub x0: f64,
    /// The fine scan ([`sharp_scan`]), when it ran.
    pub sharp: Option<SharpBand>,
    /// Whether `d` comes from a sharp fine-scan minimum (which then replaced the grid's).
    pub sharpened: bool,
}

impl ModelResult {
    /// Run [`sharp_scan`] and, when its minimum is sharp and fits better than the grid's,
    /// take it as the band (stiction re-judged by the same 70% rule).
    pub fn sharpen(&mut self, fd: &FitData) {
        let Some(sb) = sharp_scan(fd, self) else {
            return;
        };
        if sb.sharp && sb.mse < self.mse {
            self.d = sb.d;
            self.mse = sb.mse;
            self.x0 = sb.x0;
            self.model = fd.model(StemModel::eq1(sb.d, sb.x0));
            self.stiction = is_stiction(sb.d, sb.mse, self.mse_linear);
            self.sharpened = true;
        }
        self.sharp = Some(sb);
    }
}

/// How a fit turns the OP into a stem: the asymmetric model (eq 4; eq 1 when the bands
/// are equal) from the stem position `x0`, or Kano's model stopped at the input `us` after
/// a move in direction `dir` (`Kano::stopped_after`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StemModel {
    /// Eq 4: the stem holds while `-down <= u - x <= up`, else jumps to `u`.
    Bands {
        /// Band for upward moves (% of span).
        up: f64,
        /// Band for downward moves (% of span).
        down: f64,
        /// Initial stem position.
        x0: f64,
    },
    /// Kano's S/J model.
    Kano {
        /// Deadband plus stickband S.
        s: f64,
        /// Slip jump J.
        j: f64,
        /// Input at which the valve stopped.
        us: f64,
        /// Direction of the move before it stopped (+1 or -1).
        dir: f64,
    },
    /// Eq 1 through a sampled OP ([`SampledEq1`]): band `d`, shortfall `delta`.
    Sampled {
        /// Band (% of span).
        d: f64,
        /// Kept-OP shortfall at a slip (% of span, below `d`).
        delta: f64,
        /// Initial stem position.
        x0: f64,
    },
}

impl StemModel {
    /// Eq 1 with band `d` from `x0`.
    pub fn eq1(d: f64, x0: f64) -> Self {
        StemModel::Bands { up: d, down: d, x0 }
    }

    /// The stem at the full rate (for reports and plots; the fits use
    /// [`FitData::stem_into`]).
    pub fn stem(&self, op: &[f64]) -> Vec<f64> {
        fn run(mut v: impl Valve, op: &[f64]) -> Vec<f64> {
            op.iter().map(|&u| v.step(u)).collect()
        }
        match *self {
            StemModel::Bands { up, down, x0 } => run(Asymmetric::new(up, down, x0), op),
            StemModel::Kano { s, j, us, dir } => run(
                Kano::stopped_after(s, j, us, dir, f64::NEG_INFINITY, f64::INFINITY),
                op,
            ),
            StemModel::Sampled { d, delta, x0 } => run(SampledEq1::new(d, delta, x0), op),
        }
    }
}

/// Blocks per group in [`FitData::stem_into`]'s first hold test.
const SUPER: usize = 8;

/// A record prepared for Hammerstein fits: the OP at the full rate (stems are computed from
/// it), the PV as block means (the linear part is identified on those), and the delays
/// searched. Shared by the one-parameter grid and the extended valve fits
/// ([`super::valve_fit`]). The fits run on the moment table of [`moments`]: the PV part is
/// computed here once, the stem part once per stem for all orders.
#[derive(Debug, Clone)]
pub struct FitData<'a> {
    /// OP at the full rate.
    pub op: &'a [f64],
    /// PV as block means of `q` samples.
    pub pv: Vec<f64>,
    /// Decimation factor.
    pub q: usize,
    /// Input delays searched (decimated samples).
    pub nks: Vec<usize>,
    /// Variance of the decimated PV.
    pub pv_var: f64,
    /// Peak-to-peak range of the OP.
    pub span: f64,
    /// PV minus its mean.
    y: Vec<f64>,
    pv_mean: f64,
    /// Stems are centred by the OP mean.
    x_mean: f64,
    /// Per block of `q` OP samples, its minimum and maximum (a stem that holds through a
    /// block is not stepped sample by sample).
    bmin: Vec<f64>,
    bmax: Vec<f64>,
    /// The same over groups of [`SUPER`] blocks.
    smin: Vec<f64>,
    smax: Vec<f64>,
    table: Option<PvMoments>,
    /// Divergence bound of the simulated (centred) PV.
    bound: f64,
    /// The one-step fits' PV under an MA(1) equation error
    /// ([`FitData::with_one_step_noise`]); None for a white one.
    whitened: Option<Whitened>,
}

/// The centred PV filtered by `1 / (1 + c q^-1)` and its moment table: what the one-step
/// fits of [`FitData::one_step_aic`] run on where the equation error is `(1 + c q^-1) e`.
#[derive(Debug, Clone)]
struct Whitened {
    c: f64,
    y: Vec<f64>,
    table: PvMoments,
}

/// `v` filtered in place by `1 / (1 + c q^-1)` from rest, `z_k = v_k - c z_{k-1}`: the
/// whitening of an MA(1) equation error ([`FitData::with_one_step_noise`]).
pub fn whiten(v: &mut [f64], c: f64) {
    let mut z = 0.0;
    for x in v {
        z = *x - c * z;
        *x = z;
    }
}

impl<'a> FitData<'a> {
    /// Prepare `op`, `pv` (same length, at least a few hundred samples) with the oscillation
    /// period in samples if known.
    pub fn new(op: &'a [f64], pv: &[f64], period_samples: Option<f64>) -> Self {
        let n = op.len();
        // The linear part is identified on block means over about 1/40 of the oscillation
        // period (the stem itself is computed at the full rate), so that low ARX orders
        // suffice and the grid stays fast.
        let q = period_samples
            .map_or(1, |p| (p / 40.0).floor() as usize)
            .clamp(1, (n / 400).max(1));
        Self::with_decimation(op, pv, period_samples, q)
    }

    /// [`Self::new`] with the decimation factor `q` (at least 1) given: the PV and the
    /// stems as block means of `q` samples.
    pub fn with_decimation(
        op: &'a [f64],
        pv: &[f64],
        period_samples: Option<f64>,
        q: usize,
    ) -> Self {
        let n = op.len();
        let q = q.max(1);
        let lo = op.iter().cloned().fold(f64::MAX, f64::min);
        let hi = op.iter().cloned().fold(f64::MIN, f64::max);
        let pv = decimate(pv, q);
        let nq = pv.len();
        let pv_mean = pv.iter().sum::<f64>() / nq.max(1) as f64;
        let pv_var = pv.iter().map(|v| (v - pv_mean).powi(2)).sum::<f64>() / nq.max(1) as f64;
        // Delays up to a tenth of the oscillation period.
        let maxk = period_samples
            .map_or(10, |p| ((p / q as f64 / 10.0) as usize).clamp(1, 50))
            .min(nq / 20);
        // No delay 0: with the current OP as a regressor the fit would find the controller's
        // own (inverse) law instead of the process (closed-loop identifiability).
        let mut nks: Vec<usize> = vec![1, 2, 3, 5, 8, 12, 20, 30, 50];
        nks.retain(|&k| k <= maxk.max(1));
        let y: Vec<f64> = pv.iter().map(|v| v - pv_mean).collect();
        let x_mean = op.iter().sum::<f64>() / n.max(1) as f64;
        let blocks = op[..nq * q].chunks_exact(q.max(1));
        let bmin = blocks
            .clone()
            .map(|c| c.iter().copied().fold(f64::INFINITY, f64::min))
            .collect();
        let bmax = blocks
            .map(|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max))
            .collect();
        let group = |v: &Vec<f64>, f: fn(f64, f64) -> f64, init: f64| -> Vec<f64> {
            v.chunks_exact(SUPER)
                .map(|c| c.iter().copied().fold(init, f))
                .collect()
        };
        let smin = group(&bmin, f64::min, f64::INFINITY);
        let smax = group(&bmax, f64::max, f64::NEG_INFINITY);
        let table = PvMoments::new(&y, &nks);
        let bound = 1e6 * (1.0 + y.iter().fold(0.0f64, |s, v| s.max(v.abs())));
        FitData {
            op,
            pv,
            q,
            nks,
            pv_var,
            span: hi - lo,
            y,
            pv_mean,
            x_mean,
            bmin,
            bmax,
            smin,
            smax,
            table,
            bound,
            whitened: None,
        }
    }

    /// The window with the equation error of its one-step fits ([`super::one_step`])
    /// taken as MA(1), `(1 + c q^-1) e` with `e` white, `c` the first of `grid` under which
    /// the linear model (the stem is the OP) has the least one-step AIC. The PV and each
    /// stem are then filtered by `1 / (1 + c q^-1)` before the least squares (generalised
    /// least squares for that noise; the filter is monic, so the AICs stay those of the
    /// unfiltered model and compare across `c`). `c = 0` leaves the fits as they were. The
    /// simulation fits ([`Self::fit`], [`Self::model`]) are unchanged.
    pub fn with_one_step_noise(mut self, grid: &[f64]) -> Self {
        if self.op.is_empty() || self.table.is_none() {
            return self;
        }
        let linear = StemModel::eq1(0.0, self.op[0]);
        let mut buf = self.scratch();
        let mut best: Option<(f64, Option<Whitened>)> = None;
        for &c in grid.iter().filter(|c| c.is_finite()) {
            self.whitened = (c != 0.0)
                .then(|| {
                    let mut y = self.y.clone();
                    whiten(&mut y, c);
                    PvMoments::new(&y, &self.nks).map(|table| Whitened { c, y, table })
                })
                .flatten();
            if c != 0.0 && self.whitened.is_none() {
                continue;
            }
            if let Some(aic) = self.one_step_aic(linear, &mut buf)
                && best.as_ref().is_none_or(|b| aic < b.0)
            {
                best = Some((aic, self.whitened.take()));
            }
        }
        self.whitened = best.and_then(|b| b.1);
        self
    }

    /// The MA(1) coefficient `c` of the one-step fits' equation error
    /// ([`Self::with_one_step_noise`]; 0: white).
    pub fn one_step_ma(&self) -> f64 {
        self.whitened.as_ref().map_or(0.0, |w| w.c)
    }

    /// The PV as the one-step fits regress it: centred block means, filtered by the
    /// equation error's `1 / (1 + c q^-1)` where [`Self::with_one_step_noise`] set one.
    pub fn one_step_pv(&self) -> &[f64] {
        self.whitened.as_ref().map_or(&self.y, |w| &w.y)
    }

    /// A full-rate input series `v` (an OP or a stem, same length as the OP) as the
    /// one-step fits regress their stems: block means like the PV, less the OP's mean,
    /// filtered like [`Self::one_step_pv`].
    pub fn one_step_input(&self, v: &[f64]) -> Vec<f64> {
        let mut x: Vec<f64> = decimate(v, self.q)
            .iter()
            .map(|u| u - self.x_mean)
            .collect();
        x.truncate(self.pv.len());
        if let Some(w) = &self.whitened {
            whiten(&mut x, w.c);
        }
        x
    }

    /// A scratch buffer for [`Self::stem_into`] (one decimated stem).
    pub fn scratch(&self) -> Vec<f64> {
        vec![0.0; self.pv.len()]
    }

    /// The stem of `m` as block means like the PV, minus the OP mean, into `out` (length
    /// of the decimated PV); false if it never moves. Equal to decimating
    /// [`StemModel::stem`]: a block through which the valve holds (checked on the block's
    /// OP minimum and maximum, with the models' own comparisons) is not stepped.
    pub fn stem_into(&self, m: StemModel, out: &mut [f64]) -> bool {
        match m {
            StemModel::Bands { up, down, x0 } => self.stem_of(Asymmetric::new(up, down, x0), out),
            StemModel::Kano { s, j, us, dir } => self.stem_of(
                Kano::stopped_after(s, j, us, dir, f64::NEG_INFINITY, f64::INFINITY),
                out,
            ),
            StemModel::Sampled { d, delta, x0 } => self.stem_of(SampledEq1::new(d, delta, x0), out),
        }
    }

    /// [`Self::stem_into`] for a valve in its initial state.
    fn stem_of(&self, mut v: impl Holds, out: &mut [f64]) -> bool {
        let q = self.q;
        let c = self.x_mean;
        let nb = out.len().min(self.bmin.len());
        // Groups of SUPER blocks are tried whole first (the valve holds through most of a
        // limit cycle), then block by block, then sample by sample.
        let mut b = 0;
        while b < nb {
            if b % SUPER == 0 && b + SUPER <= nb {
                let k = b / SUPER;
                if v.holds_within(self.smin[k], self.smax[k]) {
                    v.hold_through(self.op[(b + SUPER) * q - 1]);
                    out[b..b + SUPER].fill(v.position() - c);
                    b += SUPER;
                    continue;
                }
            }
            if v.holds_within(self.bmin[b], self.bmax[b]) {
                v.hold_through(self.op[(b + 1) * q - 1]);
                out[b] = v.position() - c;
            } else {
                let mut sum = 0.0;
                for &u in &self.op[b * q..(b + 1) * q] {
                    sum += v.step(u);
                }
                out[b] = sum / q as f64 - c;
            }
            b += 1;
        }
        out.iter().any(|v| *v != out[0])
    }

    /// The best admissible ARX of the order grid by AIC for the centred stem `x` (the
    /// first of equal AICs in grid order).
    fn best_of_grid(&self, x: &[f64], xm: &mut XMoments) -> Option<moments::Arx> {
        best_by_aic(self.table.as_ref()?, &self.y, x, &self.nks, xm)
    }

    /// The least AIC of an ARX of the order grid, stable or not, fitted by one-step
    /// prediction (least squares) on the stem of `m`, under the equation error of
    /// [`Self::with_one_step_noise`] where that is set; None if no order can be fitted or
    /// the stem never moves. `buf` from [`Self::scratch`].
    pub(crate) fn one_step_aic(&self, m: StemModel, buf: &mut [f64]) -> Option<f64> {
        let (t, y) = match &self.whitened {
            Some(w) => (&w.table, &w.y),
            None => (self.table.as_ref()?, &self.y),
        };
        if !self.stem_into(m, buf) {
            return None;
        }
        if let Some(w) = &self.whitened {
            whiten(buf, w.c);
        }
        least_aic(t, y, buf, &self.nks, &mut XMoments::default())
    }

    /// Simulation MSE of the best admissible ARX (orders by AIC) for stem model `m`;
    /// infinity if no admissible model exists or the stem never moves. `buf` from
    /// [`Self::scratch`].
    pub fn fit(&self, m: StemModel, buf: &mut [f64]) -> f64 {
        self.fit_below(m, None, buf, f64::INFINITY)
    }

    /// [`Self::fit`] (orders None) or the ARX of fixed orders `(na, nb, nk)`, but infinity as soon as the
    /// simulation's running squared error shows the MSE exceeds `limit` (the exact MSE
    /// when it does not).
    fn fit_below(
        &self,
        m: StemModel,
        orders: Option<(usize, usize, usize)>,
        buf: &mut [f64],
        limit: f64,
    ) -> f64 {
        let Some(t) = self.table.as_ref() else {
            return f64::INFINITY;
        };
        if !self.stem_into(m, buf) {
            return f64::INFINITY;
        }
        let mut xm = XMoments::default();
        let model = match orders {
            None => self.best_of_grid(buf, &mut xm),
            Some((na, nb, nk)) => {
                t.cross(&self.y, buf, Some(&[nk]), &mut xm);
                t.solve(&xm, na, nb, nk)
                    .filter(|a| t.count >= 10 * (na + nb + 1) && ar_admissible(&a.a[..na]))
            }
        };
        model.map_or(f64::INFINITY, |a| {
            moments::sim_mse(&a, &self.y, buf, self.bound, limit)
        })
    }

    /// The best of the initial valve `states` by the MSE of `stem(state)`, with the linear
    /// orders `(na, nb, nk)` or, for None, orders chosen by AIC
    /// ([`Self::fit`]). The first of equal minima; `(infinity, default)` when none fits.
    /// A state's simulation stops once it is certain to be worse than the best so far.
    pub(crate) fn best_start<S: Copy>(
        &self,
        states: impl IntoIterator<Item = S>,
        default: S,
        orders: Option<(usize, usize, usize)>,
        stem: impl Fn(S) -> StemModel,
    ) -> (f64, S) {
        let mut buf = self.scratch();
        let mut best = (f64::INFINITY, default);
        for st in states {
            let mse = self.fit_below(stem(st), orders, &mut buf, best.0);
            if mse < best.0 {
                best = (mse, st);
            }
        }
        best
    }

    /// The identified linear part for stem model `m`: best ARX by AIC, replaced by the
    /// ARMAX of the same orders when that has the lower AIC.
    pub fn model(&self, m: StemModel) -> Option<LinearModel> {
        let mut x = self.scratch();
        if !self.stem_into(m, &mut x) {
            return None;
        }
        let best = self.best_of_grid(&x, &mut XMoments::default())?;
        let lm = to_linear(&best, self.pv_mean, self.x_mean);
        x.iter_mut().for_each(|v| *v += self.x_mean);
        Some(
            match armax(&self.pv, &x, lm.a.len(), lm.b.len(), lm.nk, 1) {
                Some(am) if am.aic < lm.aic => am,
                _ => lm,
            },
        )
    }
}

/// `n` initial stem positions evenly across `u0 -+ 0.999 d` (inside the band of eq 1).
pub fn starts(u0: f64, d: f64, n: usize) -> impl Iterator<Item = f64> {
    (0..n).map(move |k| u0 + (-0.999 + 1.998 * k as f64 / (n - 1) as f64) * d)
}

/// Grid search over `d` in `[0, peak-to-peak(op)]` (31 points, then 21 around the best).
pub fn estimate(op: &[f64], pv: &[f64], period_samples: Option<f64>) -> ModelResult {
    let fd = FitData::new(op, pv, period_samples);
    estimate_with(&fd)
}

/// [`estimate`] on prepared data.
pub fn estimate_with(fd: &FitData) -> ModelResult {
    let op = fd.op;
    let span = fd.span;
    let pv_var = fd.pv_var;
    // For each band the initial stem position is searched too: with eq 1 a wrong start
    // shifts every later jump, for the whole record. 17 positions across the band, then 8
    // more at 1/64 of the band around the best.
    let score_x0 = |d: f64| -> (f64, f64) {
        let stem = |x0: f64| StemModel::eq1(d, x0);
        if d == 0.0 {
            return (fd.fit(stem(op[0]), &mut fd.scratch()), op[0]);
        }
        let best = fd.best_start(starts(op[0], d, 17), op[0], None, stem);
        let c = best.1;
        let near = [-4.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0, 4.0]
            .map(|i: f64| (c + i * d / 64.0).clamp(op[0] - 0.999 * d, op[0] + 0.999 * d));
        let second = fd.best_start(near, c, None, stem);
        if second.0 < best.0 { second } else { best }
    };
    let mut curve: Vec<(f64, f64)> = Vec::new();
    let coarse: Vec<f64> = (0..31).map(|i| span * 0.95 * i as f64 / 30.0).collect();
    // Grid points are independent: evaluated in parallel, collected in order (the result
    // does not depend on the thread count).
    curve.extend(
        coarse
            .par_iter()
            .map(|&d| (d, score_x0(d).0))
            .collect::<Vec<_>>(),
    );
    let best = |c: &[(f64, f64)]| {
        c.iter()
            .copied()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0.0, f64::INFINITY))
    };
    let (d0, _) = best(&curve);
    let step = span * 0.95 / 30.0;
    let fine: Vec<f64> = (0..21)
        .map(|i| (d0 - step + 2.0 * step * i as f64 / 20.0).max(0.0))
        .collect();
    curve.extend(
        fine.par_iter()
            .map(|&d| (d, score_x0(d).0))
            .collect::<Vec<_>>(),
    );
    curve.sort_by(|a, b| a.0.total_cmp(&b.0));
    curve.dedup_by(|a, b| a.0 == b.0);
    let (d, mse) = best(&curve);
    // Without any admissible linear model of PV on OP (d = 0) the baseline is the mean
    // predictor (the PV variance): a band may not look good merely because d = 0 cannot be
    // fitted at all.
    let mse_linear = curve.first().map_or(f64::INFINITY, |c| c.1).min(pv_var);
    let x0 = score_x0(d).1;
    let model = fd.model(StemModel::eq1(d, x0));
    ModelResult {
        x0,
        sharp: None,
        sharpened: false,
        d,
        stiction: is_stiction(d, mse, mse_linear),
        curve,
        mse,
        mse_linear,
        model,
        decimation: fd.q,
        span,
        pv_var,
    }
}

/// The model-based rule for a band: positive, and its MSE at most this share of the
/// no-stiction baseline.
pub const STICTION_RATIO: f64 = 0.7;

/// Whether a fit with band `d` and simulation MSE `mse` is a stiction finding against the
/// no-stiction baseline `mse_linear` ([`STICTION_RATIO`]).
pub fn is_stiction(d: f64, mse: f64, mse_linear: f64) -> bool {
    d > 0.0 && mse.is_finite() && mse <= STICTION_RATIO * mse_linear
}

/// Points of the fine eq 1 scan over `(0, 0.95]` of the OP range.
pub(crate) const SHARP_POINTS: usize = 2000;

/// A fine-scan optimum counts as sharp when its MSE is at most this share of the scan's
/// median.
pub(crate) const SHARP_RATIO: f64 = 0.2;

/// Result of [`sharp_scan`].
#[derive(Debug, Clone, Serialize)]
pub struct SharpBand {
    /// Band at the scan's minimum.
    pub d: f64,
    /// Initial stem position there.
    pub x0: f64,
    /// MSE there with the linear orders chosen by AIC (comparable with [`ModelResult::mse`]).
    pub mse: f64,
    /// MSE there with the eq 1 optimum's orders (the scan's own scale).
    pub scan_mse: f64,
    /// Median of the scan's MSE (same orders).
    pub median: f64,
    /// Whether the minimum is sharp (`scan_mse <= SHARP_RATIO * median`).
    pub sharp: bool,
}

/// The eq 1 fit's optimum can be a narrow spike: eq 1 puts the stem on a lattice of OP
/// values anchored by the start and `d`, so a band off by a fraction of a percent misplaces
/// every later jump, and on a slow loop the grid of [`estimate`] lands anywhere. This scan
/// evaluates `SHARP_POINTS` bands over the OP range, each with 17 initial stem positions,
/// with the linear orders of the grid's optimum (one least-squares solve per point),
/// refines the 8 best (21 bands within one step, 33 positions each), and reports the
/// minimum and whether it is sharp against the scan's median. A linear loop driven by an external
/// oscillation has no such spike: no band makes its PV follow the OP exactly.
pub fn sharp_scan(fd: &FitData, m: &ModelResult) -> Option<SharpBand> {
    let lm = m.model.as_ref()?;
    let (na, nb, nk) = (lm.a.len(), lm.b.len(), lm.nk);
    let op = fd.op;
    let u0 = op[0];
    // `(d, x0, mse)` at the best of `n` initial stem positions across the band.
    let best_start = |d: f64, n: usize| -> (f64, f64, f64) {
        let (mse, x0) = fd.best_start(starts(u0, d, n), u0, Some((na, nb, nk)), |x0| {
            StemModel::eq1(d, x0)
        });
        (d, x0, mse)
    };
    let rows: Vec<(f64, f64, f64)> = (1..=SHARP_POINTS)
        .into_par_iter()
        .map(|i| best_start(fd.span * 0.95 * i as f64 / SHARP_POINTS as f64, 17))
        .collect();
    // Finite points by MSE (ties in grid order): the median, and the 8 best to refine.
    let mut order: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].2.is_finite()).collect();
    if order.is_empty() {
        return None;
    }
    order.sort_by(|&a, &b| rows[a].2.total_cmp(&rows[b].2).then(a.cmp(&b)));
    let median = rows[order[order.len() / 2]].2;
    // The 8 best points refined: +-1 step in tenths, 33 initial positions each.
    let step = fd.span * 0.95 / SHARP_POINTS as f64;
    let cands: Vec<f64> = order
        .iter()
        .take(8)
        .flat_map(|&i| {
            let c = rows[i].0;
            (-10..=10).map(move |k| c + step * k as f64 / 10.0)
        })
        .filter(|&d| d > 0.0)
        .collect();
    let refined: Vec<(f64, f64, f64)> = cands.par_iter().map(|&d| best_start(d, 33)).collect();
    let (d, x0, scan_mse) =
        rows.iter()
            .chain(refined.iter())
            .copied()
            .fold(
                (f64::NAN, u0, f64::INFINITY),
                |b, r| if r.2 < b.2 { r } else { b },
            );
    Some(SharpBand {
        d,
        x0,
        mse: fd.fit(StemModel::eq1(d, x0), &mut fd.scratch()),
        scan_mse,
        median,
        sharp: scan_mse <= SHARP_RATIO * median,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slips_count_the_moves_that_follow_a_hold() {
        // Slides from the start, holds, moves twice (one slip), holds, moves: two slips.
        assert_eq!(slips(&[0.0, 1.0, 1.0, 1.0, 2.0, 3.0, 3.0, 4.0]), 2);
        // Sliding from the first sample without ever holding is no slip.
        assert_eq!(slips(&[0.0, 1.0, 2.0, 3.0]), 0);
        // Held throughout.
        assert_eq!(slips(&[5.0; 10]), 0);
        assert_eq!(slips(&[]), 0);
        assert_eq!(slips(&[1.0, 1.0]), 0);
        // Eq 1 on a ramp of unit steps up to 20 and back down, band 3, from 0: the stem
        // jumps to the OP once it is more than 3 away and sticks again, so it slips at the
        // OP values 4, 8, 12, 16, 20 on the way up and 16, 12, 8, 4 on the way down.
        let op: Vec<f64> = (0..40)
            .map(|i| if i < 20 { i as f64 } else { 40.0 - i as f64 })
            .collect();
        assert_eq!(slips(&stem_from(&op, 3.0, 0.0)), 9);
        // A band of 15: one slip up (at 16), none on the way down to 1 (within 15 of 16).
        assert_eq!(slips(&stem_from(&op, 15.0, 0.0)), 1);
        // A band wider than the whole travel holds the stem throughout.
        assert_eq!(slips(&stem_from(&op, 30.0, 0.0)), 0);
    }
}
