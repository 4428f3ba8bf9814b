//! `report.html` of an optimisation run: the data of the `front` page
//! (README "The interactive report") and the short traces it shows.

use rayon::prelude::*;
use serde::Serialize;

use super::objective::{Evaluator, Status};
use super::run::OptimizeRun;
use super::validate::{Figures, Spread};
use crate::problem::KnockerSetting;
use crate::sim::{Exogenous, Trace, rollout};

/// Samples drawn per trace at most (longer windows are drawn every `stride`-th sample).
const TRACE_POINTS: usize = 400;

/// PV, PI output and stem of one rollout over the trace window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Signals {
    /// Measured PV.
    pub pv: Vec<f64>,
    /// PI output (% of span), before the knocker's pulses.
    pub op: Vec<f64>,
    /// Stem position (% of span).
    pub stem: Vec<f64>,
}

/// Short traces of the validated front members and marked settings against the knocker-off
/// loop, on the first validation scenario with the nominal band (the same noise for all): the last three
/// knocker-off limit-cycle periods of the scored window (at least 200 samples, at most
/// 2,400), every `stride`-th sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Traces {
    /// The scenario (seed, band scale).
    pub scenario: String,
    /// Time (time units) of the drawn samples.
    pub t: Vec<f64>,
    /// Every how many samples one is drawn.
    pub stride: usize,
    /// The knocker-off loop.
    pub off: Signals,
    /// Position in the candidates -> signals.
    pub members: std::collections::BTreeMap<String, Signals>,
}

/// The traces of `settings` (position in the candidates, setting) on the first scenario of
/// `val`; None when a rollout fails (the page then shows none).
pub(crate) fn traces(val: &Evaluator, settings: &[(usize, KnockerSetting)]) -> Option<Traces> {
    // The nominal band (scale 1, symmetric) when the scenarios have it.
    let sc = val
        .scenarios
        .iter()
        .find(|s| s.band_scale == 1.0 && !s.asymmetric)
        .or(val.scenarios.first())?;
    let cfg = &sc.cfg;
    let tm = &cfg.timing;
    let scored = tm.n_steps.saturating_sub(tm.k_score);
    let periods = (sc.baseline.reversals as f64 / 2.0).max(1.0);
    let want = (3.0 * scored as f64 / periods).round() as usize;
    let len = want
        .clamp(200, 2400)
        .min(tm.n_steps.saturating_sub(tm.k_on))
        .max(1);
    let k0 = tm.n_steps - len;
    let stride = len.div_ceil(TRACE_POINTS).max(1);
    let exo = Exogenous::new(cfg, sc.seed);
    let one = |s: Option<KnockerSetting>| -> Option<Signals> {
        // Only the drawn samples are kept (not the whole rollout, up to 200,000 samples).
        let mut tr = Trace::window(cfg, k0, stride);
        rollout(cfg, &exo, s, &mut tr).ok()?;
        // Rounded to 1e-4 (units of the signal): the page stays small.
        let pick = |v: &[f64]| v.iter().map(|x| (x * 1e4).round() / 1e4).collect();
        Some(Signals {
            pv: pick(&tr.pv),
            op: pick(&tr.op),
            stem: pick(&tr.stem),
        })
    };
    let off = one(None)?;
    let members: Option<Vec<(String, Signals)>> = settings
        .par_iter()
        .map(|&(k, s)| one(Some(s)).map(|x| (k.to_string(), x)))
        .collect();
    Some(Traces {
        scenario: format!("validation {}", sc.label),
        t: (k0..tm.n_steps)
            .step_by(stride)
            .map(|k| k as f64 * tm.h)
            .collect(),
        stride,
        off,
        members: members?.into_iter().collect(),
    })
}

#[derive(Serialize)]
struct Fig {
    mean: Option<f64>,
    p10: Option<f64>,
    p90: Option<f64>,
    ci90: [Option<f64>; 2],
}

fn fig(s: &Spread) -> Fig {
    let f = crate::output::finite;
    Fig {
        mean: f(s.mean),
        p10: f(s.p10),
        p90: f(s.p90),
        ci90: [f(s.ci90[0]), f(s.ci90[1])],
    }
}

#[derive(Serialize)]
struct Figs {
    ise: Fig,
    rev: Fig,
}

fn figs(f: &Figures) -> Figs {
    Figs {
        ise: fig(&f.ise_ratio),
        rev: fig(&f.reversals_per_hour),
    }
}

#[derive(Serialize)]
struct Train {
    ise: Option<f64>,
    rev: Option<f64>,
}

#[derive(Serialize)]
struct Cand {
    k: usize,
    a: f64,
    tau: u32,
    hk: u32,
    tau_t: f64,
    hk_t: f64,
    energy: f64,
    front: bool,
    ok: bool,
    val_status: String,
    note: Option<String>,
    marks: Vec<String>,
    train: Train,
    val: Figs,
    hold: Option<Figs>,
}

#[derive(Serialize)]
struct Seeds {
    training: usize,
    validation: usize,
    holdout: usize,
}

#[derive(Serialize)]
struct Costs {
    variability_per_hour: Option<f64>,
    per_1000_reversals: f64,
    max_reversals_per_hour: Option<f64>,
    worst_band: bool,
}

#[derive(Serialize)]
struct Page<'a> {
    kind: &'static str,
    software: &'a str,
    problem: &'a str,
    #[serde(rename = "loop")]
    loop_name: &'a str,
    time_unit: &'a str,
    h: f64,
    seeds: Seeds,
    off_reversals_per_hour: f64,
    costs: Costs,
    pick: Option<usize>,
    recommended: Option<usize>,
    front: &'a [usize],
    candidates: Vec<Cand>,
    traces: Option<&'a Traces>,
}

/// Write `report.html` of `r` to `path`.
pub(crate) fn write(
    r: &OptimizeRun,
    path: &std::path::Path,
) -> Result<(), crate::error::OutputError> {
    let v = &r.validation;
    let marks = r.marks();
    let f = crate::output::finite;
    let candidates = v
        .candidates
        .iter()
        .enumerate()
        .map(|(k, c)| Cand {
            k,
            a: c.setting.a,
            tau: c.setting.tau,
            hk: c.setting.hk,
            tau_t: c.setting.tau as f64 * r.h,
            hk_t: c.setting.hk as f64 * r.h,
            energy: c.validation.energy,
            front: v.front.contains(&k),
            ok: c.validation.status == Status::Ok,
            val_status: format!("{:?}", c.validation.status),
            note: c.note.clone(),
            marks: marks
                .iter()
                .filter(|(i, _)| *i == k)
                .map(|(_, l)| l.clone())
                .collect(),
            train: Train {
                ise: f(c.training.ise_ratio).filter(|x| *x != f64::MAX),
                rev: f(c.training.reversals_per_hour).filter(|x| *x != f64::MAX),
            },
            val: figs(&c.validation),
            hold: c.holdout.as_ref().map(figs),
        })
        .collect();
    let page = Page {
        kind: "front",
        software: &r.software,
        problem: &r.problem,
        loop_name: &r.loop_name,
        time_unit: &r.time_unit,
        h: r.h,
        seeds: Seeds {
            training: r.training.len(),
            validation: v.scenarios.len(),
            holdout: v.holdout_seeds.len(),
        },
        off_reversals_per_hour: v.baseline_reversals_per_hour,
        costs: Costs {
            variability_per_hour: r.costs.variability_per_hour,
            per_1000_reversals: r.costs.per_1000_reversals,
            max_reversals_per_hour: r.costs.max_reversals_per_hour,
            worst_band: r.costs.worst_band,
        },
        pick: r.pick,
        recommended: r.recommended(),
        front: &v.front,
        candidates,
        traces: r.traces.as_ref(),
    };
    crate::output::html::write_page(
        path,
        &format!("{}: validated Pareto front (knockopt)", r.loop_name),
        &page,
    )
}
