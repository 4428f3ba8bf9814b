//! The wear-aware multi-objective knocker optimiser.
//!
//! Decision variables: amplitude `a` (continuous, % of span), pulse width `tau` and period
//! `hk` (whole samples, `1 <= tau < hk`). Objectives, all minimised, averaged over scenarios:
//! `ISE_knocker / ISE_PI` (geometric mean), stem reversals per hour (mean), pulse energy
//! `a * tau` (% x time units). See [`search::optimize`].

pub mod figure;
pub(crate) mod gp;
pub mod html;
pub mod objective;
pub mod pareto;
pub mod pick;
pub mod report;
pub mod run;
pub mod search;
pub mod settings;
pub mod subproblem;
pub mod validate;
pub mod window;

use serde::Serialize;

use crate::error::FieldIssue;
use crate::fmt::Exact;
use crate::problem::{LoopConfig, QpModel, SearchPhase};

pub use crate::problem::RawOptimize;
pub use crate::problem::seeds::{
    DEFAULT_TRAINING_SEEDS, DEFAULT_VALIDATION_SEEDS, default_training_seeds,
    default_validation_seeds,
};

/// Largest evaluation budget (the front pass per round is quadratic in the archive).
pub const MAX_BUDGET: usize = 100_000;
/// An evaluation budget is 10 to [`MAX_BUDGET`] (the field `budget`).
pub fn check_budget(budget: usize) -> Result<(), crate::error::ValueError> {
    if (10..=MAX_BUDGET).contains(&budget) {
        Ok(())
    } else {
        Err(crate::error::ValueError::new(
            "budget",
            format!("must be 10 to {MAX_BUDGET} evaluations, got {budget}"),
        ))
    }
}

/// Most integer `(tau, hk)` pairs a box may hold.
pub const MAX_PAIRS: u64 = 1_000_000;
/// Default number of hold-out seeds.
pub const DEFAULT_HOLDOUT_SEEDS: usize = 64;
/// Largest component of a hypervolume reference (`[optimize] reference`, `--reference`):
/// the hypervolume is a product of three spans and must stay finite.
pub const MAX_REFERENCE: f64 = 1e100;
/// Default number of knocker-off limit-cycle periods a scored window must hold.
pub const DEFAULT_MIN_PERIODS: f64 = 30.0;
/// Default cap on a lengthened scored window (samples).
pub const DEFAULT_MAX_WINDOW_SAMPLES: usize = 200_000;
pub use crate::sim::SCENARIO_BYTES_PER_SAMPLE;
/// Largest memory the scenarios' input signals of one run may take (MB), checked with the
/// settings.
pub const MAX_SCENARIO_MEMORY_MB: f64 = 4096.0;

/// A seed list holds 1 to 1000 seeds, none twice (`noun` names the set in the message).
fn check_seed_list(bad: &mut impl FnMut(&str, String), field: &str, noun: &str, v: &[u64]) {
    if v.is_empty() || v.len() > 1000 {
        bad(
            field,
            format!("give 1 to 1000 {noun}seeds, got {}", v.len()),
        );
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(s) = v.iter().copied().find(|s| !seen.insert(*s)) {
        bad(field, format!("seed {s} is listed twice"));
    }
}

/// Validated optimiser configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptimizeConfig {
    /// Amplitude bounds (%).
    pub a_min: f64,
    /// Amplitude bounds (%).
    pub a_max: f64,
    /// Pulse width bounds (samples).
    pub tau_min: u32,
    /// Pulse width bounds (samples).
    pub tau_max: u32,
    /// Period bounds (samples).
    pub hk_min: u32,
    /// Period bounds (samples).
    pub hk_max: u32,
    /// Energy limit.
    pub max_energy: Option<f64>,
    /// Reversal-rate limit.
    pub max_reversals_per_hour: Option<f64>,
    /// Training scenario seeds.
    pub seeds: Vec<u64>,
    /// Validation scenario seeds (disjoint from `seeds`).
    pub validation_seeds: Vec<u64>,
    /// Hold-out scenario seeds (disjoint from both).
    pub holdout_seeds: Vec<u64>,
    /// Knocker-off limit-cycle periods the scored window must hold (0: the problem's window).
    pub min_periods: f64,
    /// Largest scored window (samples) when lengthening.
    pub max_window_samples: usize,
    /// Scenario band scales.
    pub band_scale: Vec<f64>,
    /// Asymmetric scenario.
    pub asymmetric: bool,
    /// Budget.
    pub budget: usize,
    /// Optimiser seed.
    pub seed: u64,
    /// Hypervolume reference (None: the default from the box).
    pub reference: Option<[f64; 3]>,
    /// Saturation limit.
    pub max_saturation: f64,
    /// The search phases that run, in round order with `fit` last (default all).
    pub phases: Vec<SearchPhase>,
    /// The model of the `qp` phase's steps.
    pub qp_model: QpModel,
    /// Sampling time (time units), for energies.
    pub h: f64,
}

impl OptimizeConfig {
    /// Check `raw` against the loop `cfg`; every problem is reported with its field.
    pub fn check(raw: &RawOptimize, cfg: &LoopConfig) -> Result<OptimizeConfig, Vec<FieldIssue>> {
        let mut issues = Vec::new();
        let mut bad = |f: &str, m: String| {
            issues.push(FieldIssue {
                field: format!("optimize.{f}"),
                message: m,
            })
        };
        let d = cfg.knocker.d_estimate;
        let h = cfg.timing.h;
        let a_min = raw.a_min.unwrap_or(0.05 * d);
        let a_max = raw.a_max.unwrap_or(2.0 * d);
        if !a_min.is_finite() || a_min <= 0.0 {
            bad(
                "a_min",
                format!(
                    "must be a finite amplitude > 0 (% of span), got {} (the default 0.05 d needs a stiction estimate d > 0)",
                    Exact(a_min)
                ),
            );
        }
        if !a_max.is_finite() || a_max > 100.0 {
            bad(
                "a_max",
                format!(
                    "must be a finite amplitude <= 100 (% of span), got {}",
                    Exact(a_max)
                ),
            );
        }
        if a_min.is_finite() && a_max.is_finite() && a_min > a_max {
            bad(
                "a_max",
                format!(
                    "the amplitude box is empty: a_min = {} > a_max = {}",
                    Exact(a_min),
                    Exact(a_max)
                ),
            );
        }
        let tau_min = raw.tau_min.unwrap_or(1);
        let tau_max = raw.tau_max.unwrap_or(10);
        let hk_min = raw.hk_min.unwrap_or(2);
        let hk_max = raw.hk_max.unwrap_or(20);
        if tau_min < 1 {
            bad(
                "tau_min",
                format!("must be at least 1 sample, got {tau_min}"),
            );
        }
        if tau_max < tau_min {
            bad(
                "tau_max",
                format!("the tau range is empty: tau_min = {tau_min} > tau_max = {tau_max}"),
            );
        }
        if hk_min < 2 {
            bad(
                "hk_min",
                format!("must be at least 2 samples (tau >= 1 and tau < hk), got {hk_min}"),
            );
        }
        if hk_max < hk_min {
            bad(
                "hk_max",
                format!("the hk range is empty: hk_min = {hk_min} > hk_max = {hk_max}"),
            );
        }
        if tau_min >= hk_max {
            bad(
                "tau_min",
                format!(
                    "no setting has tau < hk: tau_min = {tau_min} samples but hk_max = {hk_max} samples"
                ),
            );
        }
        if hk_max > 100_000 || tau_max > 100_000 {
            bad("hk_max", "tau and hk are limited to 100000 samples".into());
        } else if tau_max >= tau_min && hk_max >= hk_min {
            // Counted before any pair is built: the search enumerates them.
            let pairs: u64 = (tau_min..=tau_max)
                .map(|t| (hk_max as u64 + 1).saturating_sub(hk_min.max(t + 1) as u64))
                .sum();
            if pairs > MAX_PAIRS {
                bad(
                    "hk_max",
                    format!(
                        "the box holds {pairs} (tau, hk) pairs, more than {MAX_PAIRS}: narrow tau_max (now {tau_max}) or hk_max (now {hk_max})"
                    ),
                );
            }
        }
        if let Some(e) = raw.max_energy {
            if !e.is_finite() || e <= 0.0 {
                bad(
                    "max_energy",
                    format!(
                        "must be a finite energy > 0 (% x time units), got {}",
                        Exact(e)
                    ),
                );
            } else if a_min * tau_min as f64 * h > e {
                bad(
                    "max_energy",
                    format!(
                        "no setting fits: the smallest energy in the box is a_min * tau_min * h = {}, above max_energy = {}",
                        Exact(a_min * tau_min as f64 * h),
                        Exact(e)
                    ),
                );
            }
        }
        if let Some(r) = raw.max_reversals_per_hour
            && (!r.is_finite() || r <= 0.0)
        {
            bad(
                "max_reversals_per_hour",
                format!("must be a finite rate > 0, got {}", Exact(r)),
            );
        }
        let seeds = raw
            .seeds
            .clone()
            .unwrap_or_else(|| default_training_seeds(cfg.seed));
        check_seed_list(&mut bad, "seeds", "", &seeds);
        let validation_seeds = raw
            .validation_seeds
            .clone()
            .unwrap_or_else(|| default_validation_seeds(&seeds, DEFAULT_VALIDATION_SEEDS));
        check_seed_list(
            &mut bad,
            "validation_seeds",
            "validation ",
            &validation_seeds,
        );
        if let Some(s) = validation_seeds.iter().find(|s| seeds.contains(s)) {
            bad(
                "validation_seeds",
                format!(
                    "seed {s} is also a training seed: validation seeds must be disjoint from the training seeds (optimize.seeds = {seeds:?})"
                ),
            );
        }
        let both: Vec<u64> = seeds.iter().chain(&validation_seeds).copied().collect();
        let holdout_seeds = raw
            .holdout_seeds
            .clone()
            .unwrap_or_else(|| default_validation_seeds(&both, DEFAULT_HOLDOUT_SEEDS));
        check_seed_list(&mut bad, "holdout_seeds", "hold-out ", &holdout_seeds);
        if let Some(s) = holdout_seeds.iter().find(|s| both.contains(s)) {
            bad(
                "holdout_seeds",
                format!(
                    "seed {s} is also a training or validation seed: hold-out seeds must be disjoint from both"
                ),
            );
        }
        let min_periods = raw.min_periods.unwrap_or(DEFAULT_MIN_PERIODS);
        if !min_periods.is_finite() || !(0.0..=10_000.0).contains(&min_periods) {
            bad(
                "min_periods",
                format!(
                    "must be a number of periods in [0, 10000], got {}",
                    Exact(min_periods)
                ),
            );
        }
        let max_window_samples = raw.max_window_samples.unwrap_or(DEFAULT_MAX_WINDOW_SAMPLES);
        if !(100..=10_000_000).contains(&max_window_samples) {
            bad(
                "max_window_samples",
                format!("must be 100 to 10,000,000 samples, got {max_window_samples}"),
            );
        }
        let band_scale = raw.band_scale.clone().unwrap_or_else(|| vec![1.0]);
        if band_scale.is_empty() || band_scale.len() > 100 {
            bad(
                "band_scale",
                format!("give 1 to 100 scale factors, got {}", band_scale.len()),
            );
        }
        for (i, k) in band_scale.iter().enumerate() {
            if !k.is_finite() || *k <= 0.0 || *k > 10.0 {
                bad(
                    &format!("band_scale[{i}]"),
                    format!("must be in (0, 10], got {}", Exact(*k)),
                );
            } else if cfg.valve.scaled(*k).nominal_band() > 100.0 {
                bad(
                    &format!("band_scale[{i}]"),
                    format!("scales the band beyond 100% (factor {k})"),
                );
            }
        }
        let asymmetric = raw.asymmetric.unwrap_or(false);
        if asymmetric && cfg.valve.asymmetric_variant().is_none() {
            bad(
                "asymmetric",
                format!(
                    "the asymmetric scenario needs a one_parameter valve, the problem has: {}",
                    cfg.valve.describe()
                ),
            );
        }
        // Every scenario holds its input signals (set point, disturbances, noise and the two
        // references: SCENARIO_BYTES_PER_SAMPLE per sample) for the run: refused before they
        // are built when the seed sets times the valve variants would not fit.
        let variants = band_scale.len() + usize::from(asymmetric);
        let n_seeds = seeds.len() + validation_seeds.len() + holdout_seeds.len();
        let mb = (variants * n_seeds) as f64
            * cfg.timing.n_steps as f64
            * SCENARIO_BYTES_PER_SAMPLE as f64
            / 1e6;
        if mb > MAX_SCENARIO_MEMORY_MB {
            bad(
                "seeds",
                format!(
                    "{n_seeds} training, validation and hold-out seeds x {variants} valve variants (band_scale, asymmetric) = {} scenarios of {} samples would hold about {mb:.0} MB of input signals, more than {MAX_SCENARIO_MEMORY_MB} MB: use fewer seeds or band scales, or a shorter timing.duration",
                    variants * n_seeds,
                    cfg.timing.n_steps
                ),
            );
        }
        let budget = raw.budget.unwrap_or(500);
        if let Err(e) = check_budget(budget) {
            bad(&e.field, e.message);
        }
        // Bounded so that the hypervolume (a product of the three spans) stays finite: a
        // reference of 1e300 each gave "inf".
        if let Some(r) = raw.reference
            && r.iter().any(|x| !(*x > 0.0 && *x <= MAX_REFERENCE))
        {
            bad(
                "reference",
                format!(
                    "must be three numbers > 0 and at most {MAX_REFERENCE:e} (ISE ratio, reversals per hour, energy), got [{}]",
                    r.iter()
                        .map(|x| Exact(*x).to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            );
        }
        let max_saturation = raw.max_saturation.unwrap_or(0.05);
        if !(0.0..=1.0).contains(&max_saturation) {
            bad(
                "max_saturation",
                format!("must be a share in [0, 1], got {}", Exact(max_saturation)),
            );
        }
        let mut phases = raw.phases.clone().unwrap_or(SearchPhase::ALL.to_vec());
        phases.sort();
        if phases.windows(2).any(|w| w[0] == w[1]) {
            bad(
                "phases",
                format!(
                    "names a phase twice: {:?}",
                    raw.phases
                        .iter()
                        .flatten()
                        .map(|p| p.name())
                        .collect::<Vec<_>>()
                ),
            );
        }
        if !issues.is_empty() {
            return Err(issues);
        }
        Ok(OptimizeConfig {
            a_min,
            a_max,
            tau_min,
            tau_max,
            hk_min,
            hk_max,
            max_energy: raw.max_energy,
            max_reversals_per_hour: raw.max_reversals_per_hour,
            seeds,
            validation_seeds,
            holdout_seeds,
            min_periods,
            max_window_samples,
            band_scale,
            asymmetric,
            budget,
            seed: raw.seed.unwrap_or(0),
            reference: raw.reference,
            max_saturation,
            phases,
            qp_model: raw.qp_model.unwrap_or_default(),
            h,
        })
    }

    /// Whether search phase `p` runs.
    pub fn runs(&self, p: SearchPhase) -> bool {
        self.phases.contains(&p)
    }

    /// Whether `(a, tau, hk)` lies in the box and within the energy limit.
    pub fn contains(&self, a: f64, tau: u32, hk: u32) -> bool {
        a >= self.a_min * (1.0 - 1e-12)
            && a <= self.a_max * (1.0 + 1e-12)
            && (self.tau_min..=self.tau_max).contains(&tau)
            && (self.hk_min..=self.hk_max).contains(&hk)
            && tau < hk
            && self
                .max_energy
                .is_none_or(|e| a * tau as f64 * self.h <= e * (1.0 + 1e-12))
    }

    /// Every valid integer `(tau, hk)` pair of the box.
    pub fn pairs(&self) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        for tau in self.tau_min..=self.tau_max {
            for hk in self.hk_min.max(tau + 1)..=self.hk_max {
                if self
                    .max_energy
                    .is_none_or(|e| self.a_min * tau as f64 * self.h <= e)
                {
                    v.push((tau, hk));
                }
            }
        }
        v
    }

    /// Largest amplitude allowed at pulse width `tau` (box and energy limit).
    pub fn a_cap(&self, tau: u32) -> f64 {
        match self.max_energy {
            Some(e) => self.a_max.min(e / (tau as f64 * self.h)),
            None => self.a_max,
        }
    }

    /// The hypervolume reference point: the given one, or (1 = no ISE improvement, two
    /// reversals per shortest pulse period, the box's largest energy).
    pub fn reference_point(&self, time_unit_seconds: f64) -> [f64; 3] {
        self.reference.unwrap_or_else(|| {
            let wear = 2.0 * 3600.0 / (self.hk_min as f64 * self.h * time_unit_seconds);
            let energy = self
                .max_energy
                .unwrap_or(self.a_max * self.tau_max as f64 * self.h);
            [1.0, wear, energy]
        })
    }
}
