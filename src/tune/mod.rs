//! From plant data to a loop problem: the paper's framework end to end (its Figure 13:
//! detect, quantify, set the knocker, switch it on), with the Pareto optimiser in place of
//! the fixed heuristic. This module builds the problem; `knockopt tune` runs the optimiser
//! on it.
//!
//! Every step that is an assumption about the plant is recorded in
//! [`TuneProblem::assumptions`] and printed with the result.

pub mod run;

pub use run::{Setting, TuneSettings, Tuned, run};

use serde::Serialize;

use crate::estimate::data::LoopData;
use crate::estimate::{Estimate, Verdict};
use crate::optimize::RawOptimize;
use crate::problem::{
    Action, AntiWindup, ProblemFile, RawController, RawKnocker, RawNoise, RawProcess, RawSetpoint,
    RawSetpointStep, RawTiming, RawValve, TimeUnit,
};

/// A PI controller identified from data (or given by the user).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PiEstimate {
    /// Gain magnitude (% of span per PV unit).
    pub kc: f64,
    /// Integral time (time units of the data).
    pub ti: f64,
    /// Action.
    pub action: Action,
    /// Share of the OP increments the PI law explains (1 = exact); NaN when given.
    pub r2: f64,
    /// The identified form and execution period in samples (None when given).
    pub form: Option<(PiForm, usize)>,
}

/// The R² a PI law must reach on the OP increments to be accepted.
pub const PI_MIN_R2: f64 = 0.9;

/// How the identified controller is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PiForm {
    /// Velocity form with a forward-rectangle integral: `du_k = Kc de_k + Kc (h/Ti) e_{k-1}`
    /// (the simulator's own).
    Forward,
    /// Velocity form with a backward-rectangle integral: `du_k = Kc de_k + Kc (h/Ti) e_k`.
    Backward,
}

/// One PI law fitted to the data: its form, how often the controller executes (in samples
/// of the data), and the fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PiFit {
    /// The form.
    pub form: PiForm,
    /// Controller execution period in samples of the data (1: every sample).
    pub every: usize,
    /// Share of the OP increments explained.
    pub r2: f64,
    /// Signed proportional coefficient (positive: reverse action).
    pub th1: f64,
    /// Integral time (time units), from the fit.
    pub ti: f64,
}

impl PiFit {
    /// A usable PI: non-zero gain and a finite positive integral time.
    pub fn is_valid(&self) -> bool {
        self.th1 != 0.0 && self.ti.is_finite() && self.ti > 0.0
    }
}

/// Fit the PI law of `form`, executing every `every` samples, to `data` by least squares on
/// the OP increments; None when the normal equations are singular.
pub fn fit_pi(data: &LoopData, form: PiForm, every: usize) -> Option<PiFit> {
    let e_full = data.error();
    let e: Vec<f64> = e_full.iter().step_by(every).copied().collect();
    let op: Vec<f64> = data.op.iter().step_by(every).copied().collect();
    let n = op.len();
    if n < 20 {
        return None;
    }
    let (mut s11, mut s12, mut s22, mut s1y, mut s2y, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 1..n {
        let x1 = e[k] - e[k - 1];
        let x2 = match form {
            PiForm::Forward => e[k - 1],
            PiForm::Backward => e[k],
        };
        let y = op[k] - op[k - 1];
        s11 += x1 * x1;
        s12 += x1 * x2;
        s22 += x2 * x2;
        s1y += x1 * y;
        s2y += x2 * y;
        syy += y * y;
    }
    let det = s11 * s22 - s12 * s12;
    if det.abs() <= 1e-12 * s11 * s22 || syy == 0.0 {
        return None;
    }
    let th1 = (s22 * s1y - s12 * s2y) / det;
    let th2 = (s11 * s2y - s12 * s1y) / det;
    let sse = syy - th1 * s1y - th2 * s2y;
    Some(PiFit {
        form,
        every,
        r2: 1.0 - sse / syy,
        th1,
        ti: th1 * data.ts * every as f64 / th2,
    })
}

/// The controller execution periods tried (samples of the data).
pub const PI_EVERY: [usize; 5] = [1, 2, 3, 5, 10];

/// Every PI form tried on `data` (forward and backward integral, executing every 1, 2, 3,
/// 5 or 10 samples), best R² first among the valid ones (gain non-zero, integral time
/// positive).
pub fn pi_fits(data: &LoopData) -> Vec<PiFit> {
    let mut v: Vec<PiFit> = PI_EVERY
        .iter()
        .flat_map(|&m| [PiForm::Forward, PiForm::Backward].map(|f| (f, m)))
        .filter_map(|(f, m)| fit_pi(data, f, m))
        .filter(|p| p.r2.is_finite())
        .collect();
    v.sort_by(|a, b| {
        b.is_valid()
            .cmp(&a.is_valid())
            .then(b.r2.total_cmp(&a.r2))
            .then(a.every.cmp(&b.every))
    });
    v
}

/// The simulator's integral form for an identified PI form (given PIs: the default).
fn pi_integration(form: Option<(PiForm, usize)>) -> crate::problem::Integration {
    match form {
        Some((PiForm::Backward, _)) => crate::problem::Integration::Backward,
        _ => crate::problem::Integration::Forward,
    }
}

/// Identify a PI law from the data (see [`pi_fits`]): the forward form at the data's rate
/// when it reaches `R² >= 0.9`, else the best-fitting other form that does (a slower
/// controller or a backward integral; the built problem then uses the identified integral
/// form, run every sample of the data: for a slower controller an approximation recorded in
/// the assumptions). `Err` carries
/// the best fit found when none reaches 0.9: the data's controller is then not a plain PI
/// (or is saturated, in manual, or has a filter) and the user must give it.
pub fn identify_pi(data: &LoopData) -> Result<PiEstimate, Option<PiFit>> {
    let fits = pi_fits(data);
    let good = |p: &&PiFit| p.is_valid() && p.r2 >= PI_MIN_R2;
    let plain = fits
        .iter()
        .filter(good)
        .find(|p| p.form == PiForm::Forward && p.every == 1);
    let best = plain.or_else(|| fits.iter().find(good));
    match best {
        Some(p) => Ok(PiEstimate {
            kc: p.th1.abs(),
            ti: p.ti,
            action: if p.th1 > 0.0 {
                Action::Reverse
            } else {
                Action::Direct
            },
            r2: p.r2,
            form: Some((p.form, p.every)),
        }),
        None => Err(fits.first().copied()),
    }
}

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
fn fit_foptd_grid(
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

/// Sharpen the band with the process: eq 1 puts the stem on a lattice of OP values that
/// the band and the start shift for the whole record, so the stem of the true band (and
/// start) explains the PV far better than any other (on the level loop with a true 6%:
/// simulated-PV MSE 0.027 at 5.998 against 2.5-3.5 elsewhere in 5.2-6.5). Bands from
/// `0.88 d` to `1.12 d` in steps of 0.1%, each with 9 starts, are scored by a coarse FOPTD
/// fit (6 time constants, 3 delays) on block means of 4 samples; the best is accepted only
/// if its MSE is below a fifth of the median over the scan (a sharp match, not noise), and
/// then fitted on the full grid. Returns `(band, process, mse)`.
pub fn refine_band(
    op: &[f64],
    y: &[f64],
    ts: f64,
    d: f64,
    max_delay: usize,
) -> Option<(f64, ReducedProcess, f64)> {
    use crate::estimate::hammerstein::{decimate, stem_from};
    use rayon::prelude::*;
    const Q: usize = 4;
    let u0 = *op.first()?;
    let yq = decimate(y, Q);
    let bands: Vec<f64> = (0..=240).map(|i| d * (0.88 + 0.001 * i as f64)).collect();
    let scored: Vec<(f64, f64, f64)> = bands
        .par_iter()
        .map(|&dd| {
            (0..9)
                .map(|j| {
                    let x0 = u0 + dd * (-0.999 + 1.998 * j as f64 / 8.0);
                    let x = decimate(&stem_from(op, dd, x0), Q);
                    let m = fit_foptd_grid(&x, &yq, ts * Q as f64, max_delay / Q, 6, 3)
                        .map_or(f64::INFINITY, |f| f.1);
                    (m, dd, x0)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap_or((f64::INFINITY, dd, u0))
        })
        .collect();
    let mut ms: Vec<f64> = scored
        .iter()
        .map(|s| s.0)
        .filter(|m| m.is_finite())
        .collect();
    if ms.is_empty() {
        return None;
    }
    ms.sort_by(f64::total_cmp);
    let median = ms[ms.len() / 2];
    let (m, dd, _) = scored
        .iter()
        .copied()
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))?;
    if m >= 0.2 * median {
        return None;
    }
    let (p, mse) = fit_foptd_stem(op, y, ts, dd, max_delay)?;
    Some((dd, p, mse))
}

/// A stem that is continuous in the band, for fitting the process: it tracks the OP
/// while the OP moves on in one direction, and after a reversal sticks until the OP has
/// moved `d` back from it (eq 1's test), then tracks again. Eq 1 itself sticks again after
/// every slip, which puts its stem on a lattice of OP values that the band and the start
/// shift for the whole record; in a stiction limit cycle the slip turns the controller round
/// at once, so the two differ little, and this one does not depend on the start after the
/// first reversal (it starts tracking in the direction of the first move by more than `d`).
pub fn stem_tracking(op: &[f64], d: f64) -> Vec<f64> {
    let u0 = op.first().copied().unwrap_or(0.0);
    let mut dir: i8 = op
        .iter()
        .find(|&&u| (u - u0).abs() > d)
        .map_or(0, |&u| if u > u0 { 1 } else { -1 });
    let mut x = u0;
    op.iter()
        .map(|&u| {
            if (dir >= 0 && u > x) || (dir < 0 && u > x + d) {
                x = u;
                dir = 1;
            } else if (dir <= 0 && u < x) || (dir > 0 && u < x - d) {
                x = u;
                dir = -1;
            }
            x
        })
        .collect()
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

/// White measurement-noise level of a PV record: `std(diff(pv)) / sqrt(2)` (the signal
/// itself changes little from one sample to the next, so the differences are noise),
/// computed on the samples where neither the PV nor the OP jumps by more than 3 of their
/// median absolute differences (stem jumps are not noise).
pub fn noise_level(pv: &[f64]) -> f64 {
    let d: Vec<f64> = pv.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return 0.0;
    }
    let mut a: Vec<f64> = d.iter().map(|x| x.abs()).collect();
    a.sort_by(f64::total_cmp);
    let mad = a[a.len() / 2];
    let keep: Vec<f64> = d
        .iter()
        .copied()
        .filter(|x| x.abs() <= 3.0 * mad.max(1e-300) / 0.6745)
        .collect();
    let m = keep.iter().sum::<f64>() / keep.len().max(1) as f64;
    let v = keep.iter().map(|x| (x - m).powi(2)).sum::<f64>() / keep.len().max(1) as f64;
    (v / 2.0).sqrt()
}

/// Options of [`build_problem`].
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// PI gain magnitude from the user (else identified from the data).
    pub kc: Option<f64>,
    /// PI integral time from the user (time units of the data).
    pub ti: Option<f64>,
    /// Controller action from the user.
    pub action: Option<Action>,
    /// Optimiser budget.
    pub budget: usize,
    /// Noise seeds of the scenarios.
    pub seeds: Vec<u64>,
    /// Name of the loop (for reports).
    pub name: String,
}

/// The problem built from data, with the assumptions made.
#[derive(Debug, Clone, Serialize)]
pub struct TuneProblem {
    /// The loop problem (knocker = the paper's heuristic; `[optimize]` = the scenarios).
    pub problem: ProblemFile,
    /// The band of the problem (% of span): the estimate, or the estimate sharpened by the
    /// process fit ([`refine_band`]).
    pub band: f64,
    /// The combined estimate from [`crate::estimate::estimate`].
    pub band_estimated: f64,
    /// The controller used.
    pub pi: PiEstimate,
    /// Whether the controller was identified from the data (else given).
    pub pi_identified: bool,
    /// The reduced process.
    pub process: ReducedProcess,
    /// Band scales of the scenarios (`1 -+ spread`).
    pub band_scales: Vec<f64>,
    /// Noise std estimated from the data (PV units).
    pub noise_std: f64,
    /// Every assumption, in words.
    pub assumptions: Vec<String>,
}

/// Why no problem could be built, or why no compensation is recommended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "outcome", content = "reason", rename_all = "snake_case")]
pub enum NoTune {
    /// No compensation: a result (no stiction, no oscillation, or below the cutoff).
    NoCompensation(String),
    /// The data do not support a model (an error for the loop).
    Unsupported(String),
    /// A stiction verdict with the band `d`, but no loop model to optimise on (the reason
    /// says what is missing): the paper's heuristic is the recommendation.
    HeuristicOnly {
        /// The band (%).
        d: f64,
        /// What is missing.
        reason: String,
    },
}

/// Build the tuning problem from the data and its estimate.
pub fn build_problem(
    data: &LoopData,
    est: &Estimate,
    o: &TuneOptions,
) -> Result<TuneProblem, NoTune> {
    let d = match est.verdict {
        Verdict::Stiction { d } => d,
        Verdict::StictionBelowCutoff { d } => {
            return Err(NoTune::NoCompensation(format!(
                "stiction band {d:.3}% is below the cutoff {}%: no compensation (the paper's logic switch)",
                est.cutoff
            )));
        }
        Verdict::NoStiction => {
            return Err(NoTune::NoCompensation(
                "no stiction detected: no compensation recommended".into(),
            ));
        }
        Verdict::NoOscillation => {
            return Err(NoTune::NoCompensation(
                "no regular oscillation in the data: no stiction verdict, no compensation".into(),
            ));
        }
    };
    let mut assumptions = Vec::new();
    // The process is fitted as the simulator will use it: FOPTD (or an integrator) from the
    // eq 1 stem of the estimated band to the PV, delays up to a quarter of the period.
    let period_samples = est.error_oscillation.period.max(est.op_oscillation.period) / data.ts;
    let max_delay = if period_samples.is_finite() {
        (period_samples / 4.0) as usize
    } else {
        50
    };
    // Two stems of the band: eq 1 itself (start searched) and the tracking stem that does
    // not depend on the start; the better simulated-PV fit is kept.
    let d_estimated = d;
    let mut d = d;
    let mut refined = None;
    if let Some((dd, p, m)) = refine_band(&data.op, &data.pv, data.ts, d, max_delay) {
        assumptions.push(format!(
            "band: {d:.3}% from the estimate sharpened to {dd:.3}% by the process fit (the eq 1 stem of {dd:.3}% explains the PV with an MSE of {m:.4e}, below a fifth of the median over bands within 12%)"
        ));
        d = dd;
        refined = Some((p, m));
    }
    let eq1 = match refined {
        Some(r) => Some(r),
        None => fit_foptd_stem(&data.op, &data.pv, data.ts, d, max_delay),
    };
    let tracking = fit_foptd(&stem_tracking(&data.op, d), &data.pv, data.ts, max_delay);
    let (proc, mse, stem_kind) = match (eq1, tracking) {
        (Some(a), Some(b)) if a.1 <= b.1 => (a.0, a.1, "eq 1 stem (start searched)"),
        (_, Some(b)) => (b.0, b.1, "tracking stem"),
        (Some(a), None) => (a.0, a.1, "eq 1 stem (start searched)"),
        (None, None) => {
            return Err(NoTune::Unsupported(
                "no first-order-plus-dead-time model could be fitted".into(),
            ));
        }
    };
    assumptions.push(format!(
        "process: {} fitted (output error, simulated-PV MSE {:.4e} against a PV variance of {:.4e}) from the {stem_kind} of the band {d:.3}% to the PV",
        if proc.integrating {
            format!(
                "an integrator of rate {:.5} PV units per % per time unit with dead time {:.3}",
                proc.gain, proc.dead_time
            )
        } else {
            format!(
                "FOPTD with gain {:.4}, time constant {:.3}, dead time {:.3}",
                proc.gain, proc.time_constant, proc.dead_time
            )
        },
        mse,
        crate::estimate::oscillation::std(&data.pv).powi(2)
    ));
    let (pi, pi_identified) = match (o.kc, o.ti) {
        (Some(kc), Some(ti)) => {
            let action = o.action.unwrap_or(if proc.gain >= 0.0 {
                Action::Reverse
            } else {
                Action::Direct
            });
            assumptions.push(format!(
                "controller: PI Kc = {kc}, Ti = {ti} as given, {action:?} action{}",
                if o.action.is_none() {
                    " (from the sign of the identified process gain)"
                } else {
                    ""
                }
            ));
            (
                PiEstimate {
                    kc,
                    ti,
                    action,
                    r2: f64::NAN,
                    form: None,
                },
                false,
            )
        }
        (None, None) => {
            let p = identify_pi(data).map_err(|best| {
                let tried = match best {
                    Some(b) => format!(
                        "best of the forms tried (forward and backward integral, executing every {:?} samples): {:?} integral every {} sample(s), R² = {:.3}",
                        PI_EVERY, b.form, b.every, b.r2
                    ),
                    None => "no form could be fitted".into(),
                };
                NoTune::HeuristicOnly {
                    d,
                    reason: format!(
                        "the data's controller could not be identified as a PI (R² < {PI_MIN_R2} on the OP increments; {tried}): give kc and ti (TuneSettings kc/ti, a manifest's kc/ti columns, or --kc and --ti) to optimise"
                    ),
                }
            })?;
            let how = match p.form {
                Some((PiForm::Forward, 1)) | None => String::new(),
                Some((PiForm::Backward, 1)) => {
                    " in the backward-integral form (simulated with [controller] integration = \"backward\")".into()
                }
                Some((f, m)) => format!(
                    " in the {f:?}-integral form executing every {m} sample(s) of the data (the simulator runs it every sample with the {} integral: an approximation)",
                    pi_integration(Some((f, m))).name()
                ),
            };
            assumptions.push(format!(
                "controller: PI identified from the data (least squares on the OP increments, R² = {:.4}){how}: Kc = {:.4}, Ti = {:.3}, {:?} action — an assumption: the real controller may filter, limit or be a different form",
                p.r2, p.kc, p.ti, p.action
            ));
            (p, true)
        }
        _ => {
            return Err(NoTune::Unsupported(
                "give both kc and ti (--kc and --ti), or neither (then the PI is identified from the data)"
                    .into(),
            ));
        }
    };
    // Negative feedback needs the process gain sign to match the action.
    let loop_sign = proc.gain
        * match pi.action {
            Action::Reverse => 1.0,
            Action::Direct => -1.0,
        };
    if loop_sign <= 0.0 {
        return Err(NoTune::Unsupported(format!(
            "the identified process gain {:.4} and the {:?}-acting controller make positive feedback: the model is not credible",
            proc.gain, pi.action
        )));
    }
    let ts = data.ts;
    let noise_std = noise_level(&data.pv);
    assumptions.push(format!(
        "noise: white measurement noise of std {noise_std:.4} (PV units), from the sample-to-sample PV differences"
    ));
    let spread = est.disagreement.map_or(0.2, |x| (0.5 * x).clamp(0.1, 0.5));
    let band_scales = vec![1.0 - spread, 1.0, 1.0 + spread];
    assumptions.push(format!(
        "scenarios: the band {d:.3}% scaled by {:.2}, 1, {:.2} ({}), each with noise seeds {:?}",
        band_scales[0],
        band_scales[2],
        if est.disagreement.is_some() {
            "half the disagreement of the two methods, within 10-50%"
        } else {
            "one method only: an assumed 20% uncertainty"
        },
        o.seeds
    ));
    let period = est.error_oscillation.period.max(est.op_oscillation.period);
    let period = if period.is_finite() && period > 0.0 {
        period
    } else {
        1000.0 * ts
    };
    // 30 periods of the observed oscillation (at least 2,000 samples, at most 40,000),
    // the knocker on for the second half.
    let n = ((30.0 * period / ts).ceil() as usize).clamp(2_000, 40_000);
    let duration = n as f64 * ts;
    let knocker_on = (n / 2) as f64 * ts;
    let settle = ((period / ts).ceil() as usize).min(n / 8) as f64 * ts;
    let pv_mean = data.pv.iter().sum::<f64>() / data.pv.len() as f64;
    let op_mean_data = data.op.iter().sum::<f64>() / data.op.len() as f64;
    let (op_lo, op_hi) = data
        .op
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    // Mean-centred or offset OP (ISDB exports): the loop is tuned in deviation variables
    // around a nominal operating point, the OP range moved to sit centred on 50 %.
    let op_mean = if op_lo < 0.0 || op_hi > 100.0 {
        if op_hi - op_lo > 100.0 {
            return Err(NoTune::Unsupported(format!(
                "the OP spans {op_lo:.4} to {op_hi:.4}, more than 100 units: it is not in % of the valve span (rescale the OP to 0-100 %)"
            )));
        }
        let shift = 50.0 - 0.5 * (op_lo + op_hi);
        assumptions.push(format!(
            "operating point: the OP data run from {op_lo:.4} to {op_hi:.4} (mean-centred or offset, outside 0-100 %): tuned in deviation variables around a nominal OP of {:.3} % (the data's OP + {shift:.4}); the band and the knocker amplitudes are unchanged by the shift",
            op_mean_data + shift
        ));
        op_mean_data + shift
    } else {
        op_mean_data
    };
    let pv_p2p = est.error_oscillation.amplitude.max(1e-6);
    assumptions.push(format!(
        "run: {n} samples of {ts} (30 observed periods of {period:.3}), knocker on at {knocker_on}, scored after a settling time of {settle}; operating point OP {op_mean:.3}%, PV {pv_mean:.4}; a set-point step of half the observed PV peak-to-peak ({:.4}) at 10 samples starts the limit cycle",
        0.5 * pv_p2p
    ));
    let (num, den) = if proc.integrating {
        (vec![proc.gain], vec![1.0, 0.0])
    } else {
        (vec![proc.gain], vec![proc.time_constant, 1.0])
    };
    let problem = ProblemFile {
        name: Some(o.name.clone()),
        description: Some(format!(
            "Built by `knockopt tune` from {} ({} samples, ts = {ts}). Assumptions:\n- {}",
            data.path.display(),
            data.pv.len(),
            assumptions.join("\n- ")
        )),
        timing: RawTiming {
            h: ts,
            duration,
            knocker_on,
            settle,
            time_unit: TimeUnit::S,
        },
        process: RawProcess::Lti {
            num,
            den,
            dead_time: proc.dead_time,
            u0: op_mean,
            y0: pv_mean,
            pv_unit: None,
        },
        controller: RawController {
            kc: pi.kc,
            ti: Some(pi.ti),
            action: pi.action,
            bias: None,
            op_min: None,
            op_max: None,
            anti_windup: AntiWindup::default(),
            integration: pi_integration(pi.form),
            tt: None,
        },
        valve: RawValve::OneParameter { d },
        knocker: Some(RawKnocker {
            a: 0.5 * d,
            tau: None,
            tau_samples: Some(2),
            hk: None,
            hk_samples: Some(5),
            slope_window: None,
            d_estimate: Some(d),
            cutoff: Some(est.cutoff),
        }),
        setpoint: Some(RawSetpoint {
            value: Some(pv_mean),
            steps: vec![RawSetpointStep {
                t: 10.0 * ts,
                value: pv_mean + 0.5 * pv_p2p,
            }],
        }),
        disturbances: vec![],
        noise: Some(RawNoise {
            std: noise_std,
            seed: o.seeds.first().copied().unwrap_or(0),
        }),
        metrics: None,
        optimize: Some(RawOptimize {
            seeds: Some(o.seeds.clone()),
            band_scale: Some(band_scales.clone()),
            budget: Some(o.budget),
            ..RawOptimize::default()
        }),
    };
    Ok(TuneProblem {
        problem,
        band: d,
        band_estimated: d_estimated,
        pi,
        pi_identified,
        process: proc,
        band_scales,
        noise_std,
        assumptions,
    })
}
