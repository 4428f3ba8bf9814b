//! From plant data to a loop problem: the paper's framework end to end (its Figure 13:
//! detect, quantify, set the knocker, switch it on), with the Pareto optimiser in place of
//! the fixed heuristic. This module builds the problem; `knockopt tune` runs the optimiser
//! on it.
//!
//! Every step that is an assumption about the plant is recorded in
//! [`TuneProblem::assumptions`] and printed with the result.

pub mod demo;
pub mod run;

pub use demo::{Demo, DemoSettings};
pub use run::{Setting, TuneSettings, Tuned, run};

use serde::Serialize;

use crate::estimate::data::LoopData;
use crate::estimate::{Estimate, Verdict};
use crate::optimize::RawOptimize;
use crate::problem::{
    Action, AntiWindup, DisturbanceEntry, ProblemFile, RawController, RawDisturbance, RawKnocker,
    RawNoise, RawProcess, RawSetpoint, RawSetpointStep, RawTiming, RawValve, TimeUnit,
};

pub use crate::estimate::ident::foptd::*;
pub use crate::estimate::ident::pi::*;

/// Sharpen the band with the process: eq 1 puts the stem on a lattice of OP values that
/// the band and the start shift for the whole record, so the stem of the true band (and
/// start) explains the PV far better than any other (on the level loop with a true 6%:
/// simulated-PV MSE 0.027 at 5.998 against 2.5-3.5 elsewhere in 5.2-6.5). Bands from
/// `0.88 d` to `1.12 d` in steps of 0.1%, each with 9 starts, are scored by a coarse FOPTD
/// fit (6 time constants, 3 delays) on block means of 4 samples; the best is accepted only
/// if its MSE is below a fifth of the median over the scan (a sharp match, not noise), and
/// then fitted on the full grid. Returns `(band, process, mse)`.
pub(crate) fn refine_band(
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
pub(crate) fn stem_tracking(op: &[f64], d: f64) -> Vec<f64> {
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

/// White measurement-noise level of a PV record: `std(diff(pv)) / sqrt(2)` (the signal
/// itself changes little from one sample to the next, so the differences are noise),
/// computed on the samples where neither the PV nor the OP jumps by more than 3 of their
/// median absolute differences (stem jumps are not noise).
pub(crate) fn noise_level(pv: &[f64]) -> f64 {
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
    /// process fit (`refine_band`).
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

/// The band to compensate: the stiction verdict's `d`, or why there is nothing to do.
fn band_to_compensate(est: &Estimate) -> Result<f64, NoTune> {
    match est.verdict {
        Verdict::Stiction { d } => Ok(d),
        Verdict::StictionBelowCutoff { d } => Err(NoTune::NoCompensation(format!(
            "stiction band {d:.3}% is below the cutoff {}%: no compensation (the paper's logic switch)",
            est.cutoff
        ))),
        Verdict::NoStiction => Err(NoTune::NoCompensation(format!(
            "no stiction detected: no compensation recommended; {}",
            est.reach().unwrap_or_default()
        ))),
        Verdict::InsufficientEvidence { reason } => Err(NoTune::NoCompensation(format!(
            "insufficient evidence in the data ({}): no stiction verdict, no compensation",
            reason.describe()
        ))),
    }
}

/// The reduced process fitted from the data at the band `d` (sharpened by the fit when it
/// is sharp): the process, the band used, and the assumptions made.
fn fit_process(
    data: &LoopData,
    est: &Estimate,
    d: f64,
    assumptions: &mut Vec<String>,
) -> Result<(ReducedProcess, f64), NoTune> {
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
    Ok((proc, d))
}

/// The controller: as given (`kc` and `ti`), or identified from the data; whether it was
/// identified. `d` is the band, for the heuristic-only outcome when no PI is found.
fn controller(
    data: &LoopData,
    o: &TuneOptions,
    d: f64,
    proc: &ReducedProcess,
    assumptions: &mut Vec<String>,
) -> Result<(PiEstimate, bool), NoTune> {
    Ok(match (o.kc, o.ti) {
        (Some(kc), Some(ti)) => {
            let action = o.action.unwrap_or(if proc.gain >= 0.0 {
                Action::Reverse
            } else {
                Action::Direct
            });
            assumptions.push(format!(
                "controller: PI Kc = {}, Ti = {} as given, {action:?} action{}",
                crate::fmt::Exact(kc),
                crate::fmt::Exact(ti),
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
    })
}

/// Build the tuning problem from the data and its estimate.
pub fn build_problem(
    data: &LoopData,
    est: &Estimate,
    o: &TuneOptions,
) -> Result<TuneProblem, NoTune> {
    let d = band_to_compensate(est)?;
    let mut assumptions = Vec::new();
    let d_estimated = d;
    let (proc, d) = fit_process(data, est, d, &mut assumptions)?;
    let (pi, pi_identified) = controller(data, o, d, &proc, &mut assumptions)?;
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
    let oscillating = est.error_oscillation.regular || est.op_oscillation.regular;
    assumptions.push(if oscillating {
        format!(
            "run: {n} samples of {ts} (30 observed periods of {period:.3}), knocker on at {knocker_on}, scored after a settling time of {settle}; operating point OP {op_mean:.3}%, PV {pv_mean:.4}; a set-point step of half the observed PV peak-to-peak ({:.4}) at 10 samples starts the limit cycle",
            0.5 * pv_p2p
        )
    } else {
        format!(
            "run: {n} samples of {ts} (no oscillation observed: 30 x 1000 samples), knocker on at {knocker_on}, scored after a settling time of {settle}; operating point OP {op_mean:.3}%, PV {pv_mean:.4}"
        )
    });
    // Without a regular oscillation (a stick-slip finding) nothing in the loop would move
    // the stem: an input load like the one the controller followed in the window (an AR(1)
    // with the OP's standard deviation and a correlation time of a quarter of the window)
    // makes the simulated loop stick and slip as the data did.
    let disturbances = if oscillating {
        vec![]
    } else {
        let op_std = crate::estimate::oscillation::std(&data.op);
        let tc = 0.25 * data.op.len() as f64 * ts;
        assumptions.push(format!(
            "load: no regular oscillation in the data (the band is from stick-slip episodes), so an AR(1) load at the process input, std {op_std:.4} % (the OP's over the window) and correlation time {tc:.1}, moves the stem as the window's load did"
        ));
        vec![RawDisturbance::Ar1 {
            at: DisturbanceEntry::Input,
            std: op_std,
            tc,
        }]
    };
    let (num, den) = if proc.integrating {
        (vec![proc.gain], vec![1.0, 0.0])
    } else {
        (vec![proc.gain], vec![proc.time_constant, 1.0])
    };
    let problem = ProblemFile {
        name: Some(o.name.clone()),
        description: Some(format!(
            "Built by `knockopt tune` from {} ({} samples, ts = {}). Assumptions:\n- {}",
            data.path.display(),
            data.pv.len(),
            crate::fmt::Exact(ts),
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
        disturbances,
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
