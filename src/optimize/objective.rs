//! The rollout objective: scenarios, the evaluator, and the scalarised problems the argmin
//! solvers minimise (`CostFunction` implementations).

use std::sync::Mutex;

use argmin::core::{CostFunction, Error as ArgminError};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{ScenarioError, SimError};
use crate::metrics::Metrics;
use crate::optimize::OptimizeConfig;
use crate::problem::{KnockerSetting, LoopConfig};
use crate::sim::{Exogenous, Isa, Prepared};

/// One scenario: a variant of the loop (band scale, asymmetric) with one noise seed,
/// simulated once up to the switch-on time.
#[derive(Debug)]
pub struct Scenario {
    /// Description.
    pub label: String,
    /// Noise seed.
    pub seed: u64,
    /// Band scale factor.
    pub band_scale: f64,
    /// Whether this is the asymmetric variant.
    pub asymmetric: bool,
    /// The loop variant.
    pub cfg: LoopConfig,
    prepared: Prepared,
    /// Knocker-off metrics.
    pub baseline: Metrics,
}

/// Feasibility of an evaluated setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Scored on every scenario, within the limits.
    Ok,
    /// A rollout diverged (the message says which scenario and when).
    Diverged(String),
    /// The compensated output sat at a limit too often.
    Saturated,
    /// Above the user's reversal-rate limit.
    OverWearLimit,
}

/// A setting scored on all scenarios.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// The setting.
    pub setting: KnockerSetting,
    /// Pooled ISE ratio over the scenarios: `sum ISE_knocker / sum ISE_PI` (the ratio of
    /// the mean ISEs: the expected variability relative to the knocker-off loop, which the
    /// hourly cost is linear in; a geometric mean of per-scenario ratios is dominated by the
    /// rare scenarios where the knocker parks the stem and the ratio falls a hundredfold).
    pub ise_ratio: f64,
    /// Mean stem reversals per hour.
    pub reversals_per_hour: f64,
    /// Mean stem travel per hour (% of span per hour).
    pub travel_per_hour: f64,
    /// Pulse energy `a * tau` (% x time units).
    pub energy: f64,
    /// Mean share of scored samples at an output limit.
    pub saturated_fraction: f64,
    /// Feasibility.
    pub status: Status,
    /// Order of evaluation (0-based).
    pub index: usize,
}

impl Evaluation {
    /// Objective vector `[ise_ratio, reversals_per_hour, energy]` when feasible.
    pub fn objectives(&self) -> Option<[f64; 3]> {
        (self.status == Status::Ok).then_some([
            self.ise_ratio,
            self.reversals_per_hour,
            self.energy,
        ])
    }
}

/// Scores settings on a fixed set of scenarios (common random numbers across settings).
#[derive(Debug)]
pub struct Evaluator {
    /// Scenarios.
    pub scenarios: Vec<Scenario>,
    /// Optimiser configuration.
    pub oc: OptimizeConfig,
    /// Seconds per time unit.
    pub unit_seconds: f64,
}

impl Evaluator {
    /// Build the scenarios of `oc` for `cfg` (seeds x band scales, plus the asymmetric
    /// variant) and simulate each up to switch-on, with its knocker-off baseline.
    pub fn new(cfg: &LoopConfig, oc: &OptimizeConfig) -> Result<Evaluator, SimError> {
        Self::for_seeds(cfg, oc, &oc.seeds)
    }

    /// The same scenario variants as [`Evaluator::new`] with other noise `seeds` (the
    /// validation scenarios).
    pub fn for_seeds(
        cfg: &LoopConfig,
        oc: &OptimizeConfig,
        seeds: &[u64],
    ) -> Result<Evaluator, SimError> {
        let mut variants = Vec::new();
        for &k in &oc.band_scale {
            let mut c = cfg.clone();
            c.valve = cfg.valve.scaled(k);
            variants.push((k, false, c));
        }
        if oc.asymmetric
            && let Some(v) = cfg.valve.asymmetric_variant()
        {
            let mut c = cfg.clone();
            c.valve = v;
            variants.push((1.0, true, c));
        }
        let jobs: Vec<(u64, f64, bool, LoopConfig)> = variants
            .iter()
            .flat_map(|(k, asym, c)| seeds.iter().map(move |&s| (s, *k, *asym, c.clone())))
            .collect();
        let scenarios: Result<Vec<Scenario>, SimError> = jobs
            .into_par_iter()
            .map(|(seed, k, asym, c)| {
                let exo = Exogenous::new(&c, seed);
                let prepared = Prepared::new(&c, &exo)?;
                let baseline = Metrics::from_stats(&prepared.run(None)?, &c, None);
                Ok(Scenario {
                    label: format!(
                        "seed {seed}, band x{k}{}",
                        if asym {
                            ", asymmetric (d_down = 0.9 d)"
                        } else {
                            ""
                        }
                    ),
                    seed,
                    band_scale: k,
                    asymmetric: asym,
                    cfg: c,
                    prepared,
                    baseline,
                })
            })
            .collect();
        Ok(Evaluator {
            scenarios: scenarios?,
            oc: oc.clone(),
            unit_seconds: cfg.timing.time_unit.seconds(),
        })
    }

    /// Mean knocker-off reversal rate over the scenarios.
    pub fn baseline_reversals_per_hour(&self) -> f64 {
        self.scenarios
            .iter()
            .map(|s| s.baseline.reversals_per_hour)
            .sum::<f64>()
            / self.scenarios.len() as f64
    }

    /// Score `s` on scenario `i` alone.
    pub(crate) fn run_one(&self, i: usize, s: KnockerSetting) -> Result<Metrics, ScenarioError> {
        let sc = &self.scenarios[i];
        sc.prepared
            .run(Some(s))
            .map(|st| Metrics::from_stats(&st, &sc.cfg, Some(s)))
            .map_err(|e| ScenarioError {
                scenario: sc.label.clone(),
                source: e,
            })
    }

    /// Score every setting of `settings` on scenario `i`, in SIMD lanes (bit-identical to
    /// [`Self::run_one`] for each).
    pub(crate) fn run_many(
        &self,
        i: usize,
        settings: &[KnockerSetting],
    ) -> Vec<Result<Metrics, ScenarioError>> {
        let sc = &self.scenarios[i];
        let opt: Vec<Option<KnockerSetting>> = settings.iter().map(|s| Some(*s)).collect();
        sc.prepared
            .run_many(&opt, Isa::detect())
            .into_iter()
            .zip(settings)
            .map(|(r, s)| {
                r.map(|st| Metrics::from_stats(&st, &sc.cfg, Some(*s)))
                    .map_err(|e| ScenarioError {
                        scenario: sc.label.clone(),
                        source: e,
                    })
            })
            .collect()
    }

    /// Per setting, its results on every scenario (in scenario order): the settings in SIMD
    /// lanes, scenarios and lane groups in parallel.
    pub(crate) fn run_all(
        &self,
        settings: &[KnockerSetting],
    ) -> Vec<Vec<Result<Metrics, ScenarioError>>> {
        let per: Vec<Vec<Result<Metrics, ScenarioError>>> = (0..self.scenarios.len())
            .into_par_iter()
            .map(|i| self.run_many(i, settings))
            .collect();
        let mut by_setting: Vec<Vec<Result<Metrics, ScenarioError>>> = (0..settings.len())
            .map(|_| Vec::with_capacity(per.len()))
            .collect();
        for scenario in per {
            for (j, r) in scenario.into_iter().enumerate() {
                by_setting[j].push(r);
            }
        }
        by_setting
    }

    /// [`Self::evaluate`] for many settings at once (in lanes; each result identical to
    /// `evaluate(settings[j], index)`).
    pub fn evaluate_many(&self, settings: &[KnockerSetting], index: usize) -> Vec<Evaluation> {
        self.run_all(settings)
            .iter()
            .zip(settings)
            .map(|(per, s)| self.combine(*s, index, per))
            .collect()
    }

    /// Score `s` on every scenario (in parallel), combine, and classify.
    pub fn evaluate(&self, s: KnockerSetting, index: usize) -> Evaluation {
        let per: Vec<Result<Metrics, ScenarioError>> = (0..self.scenarios.len())
            .into_par_iter()
            .map(|i| self.run_one(i, s))
            .collect();
        self.combine(s, index, &per)
    }

    /// Combine per-scenario results (in scenario order) into one classified evaluation.
    pub fn combine(
        &self,
        s: KnockerSetting,
        index: usize,
        per: &[Result<Metrics, ScenarioError>],
    ) -> Evaluation {
        let energy = s.energy(self.oc.h);
        let (mut ise_k, mut ise_b) = (0.0, 0.0);
        let (mut rev, mut travel, mut sat) = (0.0, 0.0, 0.0);
        let mut status = Status::Ok;
        for (r, sc) in per.iter().zip(&self.scenarios) {
            match r {
                Ok(m) => {
                    ise_k += m.ise;
                    ise_b += sc.baseline.ise;
                    rev += m.reversals_per_hour;
                    travel += m.travel_per_hour;
                    sat += m.saturated_fraction;
                }
                Err(e) => {
                    if status == Status::Ok {
                        status = Status::Diverged(e.to_string());
                    }
                }
            }
        }
        let n = self.scenarios.len() as f64;
        let mut ev = Evaluation {
            setting: s,
            ise_ratio: crate::metrics::ratio(ise_k, ise_b),
            reversals_per_hour: rev / n,
            travel_per_hour: travel / n,
            energy,
            saturated_fraction: sat / n,
            status,
            index,
        };
        if ev.status == Status::Ok {
            if !ev.ise_ratio.is_finite() {
                ev.status = Status::Diverged("ISE ratio is not finite".into());
            } else if ev.saturated_fraction > self.oc.max_saturation {
                ev.status = Status::Saturated;
            } else if self
                .oc
                .max_reversals_per_hour
                .is_some_and(|r| ev.reversals_per_hour > r)
            {
                ev.status = Status::OverWearLimit;
            }
        }
        if ev.status != Status::Ok {
            // Never NaN in the output: non-finite numbers become +inf-free sentinels.
            for v in [
                &mut ev.ise_ratio,
                &mut ev.reversals_per_hour,
                &mut ev.travel_per_hour,
            ] {
                if !v.is_finite() {
                    *v = f64::MAX;
                }
            }
        }
        ev
    }
}

/// Normalisation and weights of a weighted Chebyshev scalarisation of the three objectives:
/// `max_i w_i (f_i - z_i) / s_i` with `f_1 = ln(ISE ratio)`, `f_2` = reversals per hour,
/// `f_3` = energy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Chebyshev {
    /// Weights.
    pub w: [f64; 3],
    /// Ideal point (in the transformed objectives).
    pub z: [f64; 3],
    /// Scales.
    pub s: [f64; 3],
}

/// Penalty of an infeasible evaluation in any scalarisation.
pub(crate) const INFEASIBLE: f64 = 1e6;

impl Chebyshev {
    /// Transformed objective vector.
    pub(crate) fn transform(f: &[f64; 3]) -> [f64; 3] {
        [f[0].ln(), f[1], f[2]]
    }
    /// Scalarised value of an evaluation.
    pub fn value(&self, e: &Evaluation) -> f64 {
        match e.objectives() {
            Some(f) => {
                let t = Self::transform(&f);
                (0..3)
                    .map(|i| self.w[i] * (t[i] - self.z[i]) / self.s[i])
                    .fold(f64::MIN, f64::max)
            }
            None => INFEASIBLE,
        }
    }
}

/// Thread-safe log of the evaluations a solver made (with a read-only cache of earlier ones).
#[derive(Debug)]
pub(crate) struct EvalLog<'a> {
    ev: &'a Evaluator,
    known: &'a std::collections::BTreeMap<(u64, u32, u32), Evaluation>,
    /// New evaluations in order.
    pub new: Mutex<Vec<Evaluation>>,
    /// Most new evaluations allowed.
    pub cap: usize,
}

/// Cache key of a setting.
pub(crate) fn key(s: &KnockerSetting) -> (u64, u32, u32) {
    (s.a.to_bits(), s.tau, s.hk)
}

impl<'a> EvalLog<'a> {
    /// A log over `known` evaluations, allowed `cap` new ones.
    pub fn new(
        ev: &'a Evaluator,
        known: &'a std::collections::BTreeMap<(u64, u32, u32), Evaluation>,
        cap: usize,
    ) -> Self {
        EvalLog {
            ev,
            known,
            new: Mutex::new(Vec::new()),
            cap,
        }
    }
    /// Evaluate (or look up) `s`; None when the cap is reached.
    pub fn get(&self, s: KnockerSetting) -> Option<Evaluation> {
        let k = key(&s);
        if let Some(e) = self.known.get(&k) {
            return Some(e.clone());
        }
        {
            let new = self.new.lock().ok()?;
            if let Some(e) = new.iter().find(|e| key(&e.setting) == k) {
                return Some(e.clone());
            }
            if new.len() >= self.cap {
                return None;
            }
        }
        let e = self.ev.evaluate(s, usize::MAX);
        self.new.lock().ok()?.push(e.clone());
        Some(e)
    }
    /// The new evaluations.
    pub(crate) fn into_new(self) -> Vec<Evaluation> {
        self.new.into_inner().unwrap_or_default()
    }
}

/// argmin problem: the Chebyshev value as a function of `ln a` at fixed `tau`, `hk`
/// (for Brent's method on the amplitude).
#[derive(Debug)]
pub(crate) struct AmplitudeProblem<'a> {
    /// Evaluations.
    pub log: &'a EvalLog<'a>,
    /// Scalarisation.
    pub cheb: Chebyshev,
    /// Pulse width.
    pub tau: u32,
    /// Period.
    pub hk: u32,
}

impl CostFunction for AmplitudeProblem<'_> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, ln_a: &f64) -> Result<f64, ArgminError> {
        let s = KnockerSetting {
            a: ln_a.exp(),
            tau: self.tau,
            hk: self.hk,
        };
        // When the subproblem's budget is spent, report the infeasibility penalty instead
        // of an error; max_iters ends the solver.
        Ok(self.log.get(s).map_or(INFEASIBLE, |e| self.cheb.value(&e)))
    }
}
