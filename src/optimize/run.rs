//! One optimisation run as a library call: window sizing, the search on the training
//! scenarios, validation on scenarios the search never saw, knee and pick on validation
//! figures, and the report ([`std::fmt::Display`]) and output files ([`OptimizeRun::write_dir`]).
//!
//! ```no_run
//! use knockopt::optimize::run::{OptimizeSettings, run};
//!
//! let cfg = knockopt::load("problems/level-d4.toml").unwrap();
//! let r = run(&cfg, &OptimizeSettings::default()).unwrap();
//! println!("{r}");
//! if let Some(k) = r.recommended() {
//!     let c = &r.validation.candidates[k];
//!     println!("recommended a = {} %: validated ISE ratio {}", c.setting.a, c.validation.ise_ratio.mean);
//! }
//! ```

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::error::OptimizeError;
use crate::optimize::OptimizeConfig;
use crate::optimize::figure::front_figure;
use crate::optimize::objective::{Evaluation, Evaluator, Status};
use crate::optimize::search::{Costs, SearchOptions, SearchResult, optimize};
use crate::optimize::validate::{self, Candidate, ScenarioSummary, Validation};
use crate::optimize::window::{WindowReport, size_window};
use crate::output::plot::{Format, save};
use crate::output::{write_atomic, write_json};
use crate::problem::LoopConfig;

pub use super::settings::{MAX_TIME_LIMIT, OptimizeSettings, check_costs};

/// Rollouts spent, by purpose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Accounting {
    /// Settings the search evaluated (its budget).
    pub search_evaluations: usize,
    /// Their rollouts (evaluations x training scenarios).
    pub search_rollouts: usize,
    /// Knocker-off rollouts: window sizing, training and validation baselines.
    pub baseline_rollouts: usize,
    /// Settings validated.
    pub validated_settings: usize,
    /// Validation rollouts (settings x validation scenarios).
    pub validation_rollouts: usize,
    /// Hold-out rollouts (marked settings x hold-out scenarios).
    pub holdout_rollouts: usize,
}

/// What the recommendation of a run rests on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// The cost-weighted pick (a quality value or a reversal budget was given).
    CostWeightedPick,
    /// The knee of the validated front (no quality value given).
    Knee,
}

/// A finished run.
#[derive(Debug, Clone, Serialize)]
pub struct OptimizeRun {
    /// Software and version.
    pub software: String,
    /// The problem's source.
    pub problem: String,
    /// Loop name.
    pub loop_name: String,
    /// Time unit.
    pub time_unit: String,
    /// Sampling time.
    pub h: f64,
    /// The checked optimiser configuration (seeds, box, budget).
    pub optimizer: OptimizeConfig,
    /// The costs.
    pub costs: Costs,
    /// The scored window.
    pub window: WindowReport,
    /// Training scenarios with their knocker-off figures.
    pub training: Vec<ScenarioSummary>,
    /// The search on the training scenarios.
    pub search: SearchResult,
    /// The validation.
    pub validation: Validation,
    /// Cost-weighted pick (position in `validation.candidates`). None under
    /// [`Rule::CostWeightedPick`]: the knocker-off loop is cheaper than every validated
    /// setting; under [`Rule::Knee`] (no value of quality and no reversal budget given) no
    /// pick is made.
    pub pick: Option<usize>,
    /// The rule behind [`OptimizeRun::recommended`].
    pub rule: Rule,
    /// Rollouts by purpose.
    pub accounting: Accounting,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Wall time (seconds).
    pub seconds: f64,
    /// The reference enumeration, when asked for
    /// ([`OptimizeSettings::reference_amplitudes`]).
    pub reference_front: Option<ReferenceFront>,
    /// Print every validated front member (else at most 25 rows).
    #[serde(skip)]
    pub full: bool,
    /// Short traces of the validated front and the marked settings against the knocker-off
    /// loop on the first validation scenario, for `report.html` (not in `result.json`).
    #[serde(skip)]
    pub traces: Option<crate::optimize::html::Traces>,
}

/// Every `(tau, hk)` pair of the box x `amplitudes` log-spaced amplitudes on the training
/// scenarios: the front a search of unlimited budget would find at that resolution.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceFront {
    /// Amplitudes per pair.
    pub amplitudes: usize,
    /// Evaluations it took.
    pub evaluations: usize,
    /// Its front's size.
    pub front: usize,
    /// Its log-ISE hypervolume (the search's reference point).
    pub log_hypervolume: f64,
    /// The search's training front's log-ISE hypervolume below it, in % of it (negative:
    /// the search found more than the grid).
    pub gap_percent: f64,
}

/// Run the optimisation of `cfg` (see the module doc).
pub fn run(cfg: &LoopConfig, s: &OptimizeSettings) -> Result<OptimizeRun, OptimizeError> {
    run_with_progress(cfg, s, &|_| {})
}

/// [`run`] with a progress callback (search evaluations done so far).
pub fn run_with_progress(
    cfg: &LoopConfig,
    s: &OptimizeSettings,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<OptimizeRun, OptimizeError> {
    let t0 = Instant::now();
    let oc = s.check(cfg)?;
    let (cfg_w, window) = size_window(cfg, &oc)?;
    let ev = Evaluator::new(&cfg_w, &oc)?;
    let val = Evaluator::for_seeds(&cfg_w, &oc, &oc.validation_seeds)?;
    let r = optimize(
        &ev,
        &SearchOptions {
            time_limit: s.time_limit.map(Duration::from_secs_f64),
            progress,
        },
    );
    let reference_front = s.reference_amplitudes.map(|n| {
        let en = crate::optimize::search::enumerate(&ev, n);
        let gap = 100.0 * (en.log_hypervolume - r.log_hypervolume) / en.log_hypervolume;
        ReferenceFront {
            amplitudes: n,
            evaluations: en.evaluations.len(),
            front: en.front.len(),
            log_hypervolume: en.log_hypervolume,
            gap_percent: gap,
        }
    });
    let reference = oc.reference_point(cfg.timing.time_unit.seconds());
    let mut v = validate::validate(&r, &val, s.layers, s.dominance_z, reference);
    v.seeds = oc.validation_seeds.clone();
    let rule = if s.costs.variability_per_hour.is_some() || s.costs.max_reversals_per_hour.is_some()
    {
        Rule::CostWeightedPick
    } else {
        Rule::Knee
    };
    // Without a value of quality or a reversal budget there is nothing to weigh wear
    // against: no pick is made (with no costs at all every setting would cost 0/h, and the
    // knocker-off loop would "win" the tie).
    let pick = match rule {
        Rule::CostWeightedPick => validate::pick(&v, &s.costs),
        Rule::Knee => None,
    };
    // The settings chosen on validation figures (and the baselines) on the hold-out seeds.
    let hold = Evaluator::for_seeds(&cfg_w, &oc, &oc.holdout_seeds)?;
    let mut marked: Vec<usize> = [v.knee, pick, v.heuristic, v.hagglund]
        .into_iter()
        .flatten()
        .collect();
    marked.sort_unstable();
    marked.dedup();
    let hs: Vec<_> = marked.iter().map(|&k| v.candidates[k].setting).collect();
    for (k, f) in marked.iter().zip(validate::evaluate_all(&hold, &hs)) {
        v.candidates[*k].holdout = Some(f);
    }
    v.holdout_seeds = oc.holdout_seeds.clone();
    let mut traced: Vec<usize> = v
        .front
        .iter()
        .copied()
        .chain(marked.iter().copied())
        .collect();
    traced.sort_unstable();
    traced.dedup();
    let traced: Vec<_> = traced
        .into_iter()
        .map(|k| (k, v.candidates[k].setting))
        .collect();
    let traces = crate::optimize::html::traces(&val, &traced);
    v.holdout_baseline_reversals_per_hour = hold.baseline_reversals_per_hour();
    let mut warnings = window.warnings.clone();
    let training = ScenarioSummary::of(&ev);
    let thin = training
        .iter()
        .chain(&v.scenarios)
        .map(|x| x.periods)
        .fold(f64::INFINITY, f64::min);
    if thin < crate::optimize::window::THIN_PERIODS / 2.0 && window.warnings.is_empty() {
        warnings.push(format!(
            "a scenario's scored window holds only {thin} knocker-off periods: its reversal rates rest on few events"
        ));
    }
    if r.timed_out {
        warnings.push(
            "the search was stopped by the time limit: results depend on the machine's speed"
                .into(),
        );
    }
    let accounting = Accounting {
        search_evaluations: r.evaluations.len(),
        search_rollouts: r.evaluations.len() * ev.scenarios.len(),
        baseline_rollouts: oc_seeds_rounds(&window, oc.seeds.len())
            + ev.scenarios.len()
            + val.scenarios.len()
            + hold.scenarios.len(),
        validated_settings: v.candidates.len(),
        validation_rollouts: v.candidates.len() * val.scenarios.len(),
        holdout_rollouts: marked.len() * hold.scenarios.len(),
    };
    Ok(OptimizeRun {
        software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
        problem: s.source.clone(),
        loop_name: cfg.name.clone(),
        time_unit: cfg.timing.time_unit.name().to_string(),
        h: cfg.timing.h,
        optimizer: oc,
        costs: s.costs,
        window,
        training,
        search: r,
        validation: v,
        pick,
        rule,
        accounting,
        warnings,
        seconds: t0.elapsed().as_secs_f64(),
        reference_front,
        full: false,
        traces,
    })
}

/// Knocker-off rollouts of the window sizing: one per training seed and measuring round.
fn oc_seeds_rounds(w: &WindowReport, seeds: usize) -> usize {
    seeds * (1 + w.rounds)
}

impl OptimizeRun {
    /// What the recommendation rests on, in words for summaries: "validated: ..." with
    /// the rule and the hold-out seeds, or "none: ..." with the reason.
    pub fn basis(&self) -> String {
        match (self.recommended(), self.rule) {
            (Some(_), Rule::CostWeightedPick) => format!(
                "validated: cost-weighted pick, figures on {} hold-out seeds",
                self.optimizer.holdout_seeds.len()
            ),
            (Some(_), Rule::Knee) => format!(
                "validated: knee (no quality value given), figures on {} hold-out seeds",
                self.optimizer.holdout_seeds.len()
            ),
            (None, _) if self.validation.front.is_empty() => format!(
                "none: no setting beats the knocker-off loop on validation{}",
                if self.window.problem_reversals == 0 {
                    " (the loop model shows no knocker-off limit cycle)"
                } else {
                    ""
                }
            ),
            (None, _) => {
                "none: knocker off is cheaper than every validated setting at the given costs"
                    .into()
            }
        }
    }

    /// The recommended setting (position in `validation.candidates`): the cost-weighted
    /// pick when a quality value or a reversal budget was given, else the knee of the
    /// validated front. None: no knocker.
    pub fn recommended(&self) -> Option<usize> {
        match self.rule {
            Rule::CostWeightedPick => self.pick,
            Rule::Knee => self.validation.knee,
        }
    }

    /// The candidate at position `k`.
    pub fn candidate(&self, k: usize) -> &Candidate {
        &self.validation.candidates[k]
    }

    /// The figures reported for candidate `k`: its hold-out figures where it has them (the
    /// marked settings), else its validation figures.
    pub fn reported(&self, k: usize) -> &validate::Figures {
        let c = self.candidate(k);
        c.holdout.as_ref().unwrap_or(&c.validation)
    }

    /// Whether the validation scenarios hold more than one loop variant (band scale or the
    /// asymmetric valve), so that figures come per band ([`validate::Figures::by_variant`]).
    pub(crate) fn banded(&self) -> bool {
        self.validation
            .candidates
            .iter()
            .any(|c| !c.validation.by_variant.is_empty())
    }

    /// Hourly cost of candidate `k` under the run's costs (its reported figures).
    pub fn hourly_cost(&self, k: usize) -> f64 {
        validate::hourly_cost(self.reported(k), &self.costs)
    }

    /// Labels of the marked candidates: position -> labels.
    pub fn marks(&self) -> Vec<(usize, String)> {
        let v = &self.validation;
        let mut m = Vec::new();
        if let Some(i) = v.heuristic {
            m.push((i, "paper heuristic".to_string()));
        }
        if let Some(i) = v.hagglund {
            m.push((i, "Hägglund defaults".to_string()));
        }
        if let Some(i) = v.knee {
            m.push((i, "knee".to_string()));
        }
        if let Some(i) = self.pick {
            m.push((i, "cost-weighted pick".to_string()));
        }
        m
    }

    /// The candidates in report order: validated front by validation ISE ratio, then the
    /// not-confirmed ones by validation ISE ratio.
    pub fn report_order(&self) -> Vec<usize> {
        let v = &self.validation;
        let mut rest: Vec<usize> = (0..v.candidates.len())
            .filter(|k| !v.front.contains(k))
            .collect();
        rest.sort_by(|&a, &b| {
            v.candidates[a]
                .validation
                .ise_ratio
                .mean
                .total_cmp(&v.candidates[b].validation.ise_ratio.mean)
                .then(a.cmp(&b))
        });
        v.front.iter().copied().chain(rest).collect()
    }

    /// `front.csv`: every validated candidate with training and validation figures.
    pub fn front_csv(&self) -> String {
        let h = self.h;
        let marks = self.marks();
        let mut s = String::from(
            "index,a,tau_samples,hk_samples,tau,hk,confirmed,training_front,train_ise_ratio,val_ise_ratio,val_ise_ratio_p10,val_ise_ratio_p90,val_ise_ratio_ci90_lo,val_ise_ratio_ci90_hi,train_reversals_per_hour,val_reversals_per_hour,val_reversals_per_hour_p10,val_reversals_per_hour_p90,val_reversals_per_hour_ci90_lo,val_reversals_per_hour_ci90_hi,train_travel_per_hour,val_travel_per_hour,val_travel_per_hour_p10,val_travel_per_hour_p90,energy,val_reversal_events,val_status,marks,note\n",
        );
        let num = csv_num;
        for k in self.report_order() {
            let c = self.candidate(k);
            let t = &c.training;
            let f = &c.validation;
            let labels: Vec<&str> = marks
                .iter()
                .filter(|(i, _)| *i == k)
                .map(|(_, l)| l.as_str())
                .collect();
            // mean, p10, p90 and (with `ci`) the interval of one validation figure.
            let sp = |x: &validate::Spread, ci: bool| {
                let mut v = vec![num(x.mean), num(x.p10), num(x.p90)];
                if ci {
                    v.extend([num(x.ci90[0]), num(x.ci90[1])]);
                }
                v.join(",")
            };
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                c.index,
                c.setting.a,
                c.setting.tau,
                c.setting.hk,
                c.setting.tau as f64 * h,
                c.setting.hk as f64 * h,
                if c.confirmed { "yes" } else { "not confirmed" },
                c.training_front,
                num(t.ise_ratio),
                sp(&f.ise_ratio, true),
                num(t.reversals_per_hour),
                sp(&f.reversals_per_hour, true),
                num(t.travel_per_hour),
                sp(&f.travel_per_hour, false),
                f.energy,
                f.reversal_events,
                status_text(&f.status),
                labels.join("; "),
                c.note.as_deref().unwrap_or("").replace(',', ";"),
            );
        }
        s
    }

    /// A search result whose evaluations are the validated candidates with their validation
    /// figures and whose front is the validated front (for the front figure).
    pub fn validated_view(&self) -> SearchResult {
        let v = &self.validation;
        let evaluations: Vec<Evaluation> = v
            .candidates
            .iter()
            .enumerate()
            .map(|(k, c)| Evaluation {
                setting: c.setting,
                ise_ratio: c.validation.ise_ratio.mean,
                reversals_per_hour: c.validation.reversals_per_hour.mean,
                travel_per_hour: c.validation.travel_per_hour.mean,
                energy: c.validation.energy,
                saturated_fraction: 0.0,
                status: c.validation.status.clone(),
                index: k,
            })
            .collect();
        SearchResult {
            evaluations,
            front: v.front.clone(),
            hypervolume: v.hypervolume,
            log_hypervolume: v.log_hypervolume,
            reference: self.search.reference,
            knee: v.knee,
            heuristic: v.heuristic,
            hagglund: v.hagglund,
            baseline_reversals_per_hour: v.baseline_reversals_per_hour,
            hv_by_budget: Vec::new(),
            timed_out: self.search.timed_out,
            solver_iterations: self.search.solver_iterations,
        }
    }

    /// Write `front.csv`, `evaluations.csv` (the search's training evaluations),
    /// `result.json`, the front figure (`front.svg` or `.png`) and `report.html`
    /// (README "The interactive report") into `dir`; returns the names written.
    pub fn write_dir(&self, dir: &Path, fmt: Format) -> Result<Vec<String>, OptimizeError> {
        crate::output::create_dir(dir)?;
        let w = |name: &str, text: String| write_atomic(&dir.join(name), text.as_bytes());
        w("front.csv", self.front_csv())?;
        let all: Vec<&Evaluation> = self.search.evaluations.iter().collect();
        w("evaluations.csv", evaluations_csv(&all, self.h))?;
        write_json(&dir.join("result.json"), self)?;
        let ext = fmt.ext();
        let fig = front_figure(
            &self.validated_view(),
            &self.loop_name,
            &self.time_unit,
            &self.marks(),
        );
        save(&fig, &dir.join(format!("front.{ext}")))?;
        crate::optimize::html::write(self, &dir.join("report.html"))?;
        Ok(vec![
            "front.csv".into(),
            "evaluations.csv".into(),
            "result.json".into(),
            format!("front.{ext}"),
            "report.html".into(),
        ])
    }
}

fn status_text(s: &Status) -> String {
    match s {
        Status::Ok => "ok".to_string(),
        Status::Diverged(m) => format!("diverged: {}", m.replace(',', ";")),
        Status::Saturated => "saturated".into(),
        Status::OverWearLimit => "over wear limit".into(),
    }
}

/// A CSV number cell: empty for the `f64::MAX` sentinel of an infeasible setting (and,
/// in `front.csv`, for a non-finite value).
fn csv_num(x: f64) -> String {
    if x == f64::MAX || !x.is_finite() {
        String::new()
    } else {
        x.to_string()
    }
}

/// The search's evaluations as CSV (training figures).
pub fn evaluations_csv(evs: &[&Evaluation], h: f64) -> String {
    let mut s = String::from(
        "index,a,tau_samples,hk_samples,tau,hk,ise_ratio,ise_reduction,reversals_per_hour,travel_per_hour,energy,saturated_fraction,status\n",
    );
    let num = csv_num;
    for e in evs {
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            e.index,
            e.setting.a,
            e.setting.tau,
            e.setting.hk,
            e.setting.tau as f64 * h,
            e.setting.hk as f64 * h,
            num(e.ise_ratio),
            num(1.0 / e.ise_ratio),
            num(e.reversals_per_hour),
            num(e.travel_per_hour),
            e.energy,
            e.saturated_fraction,
            status_text(&e.status)
        );
    }
    s
}
