//! Out-of-sample validation of a search's front.
//!
//! The search sees only the training scenarios; settings chosen there fit those noise
//! sequences. [`validate`] re-simulates the candidates (the training front and the next
//! non-dominated layers, so that a setting narrowly beaten on training noise gets its chance,
//! and the marked settings: the paper's heuristic and Hägglund's defaults) on validation
//! scenarios whose seeds the search never saw, and reports for each the validation ISE ratio
//! (pooled: total knocker ISE over total knocker-off ISE), the reversal and travel rates (arithmetic), their 10th-90th
//! percentiles over the scenarios and a 90 % bootstrap interval of the mean.
//!
//! The validated front keeps every candidate that no other candidate dominates *beyond the
//! noise* of the validation scenarios: a dominance on validation means drops a setting only
//! when, in the ISE ratio and in the reversal rate, the paired per-scenario differences
//! (both settings ran on the same noise) clear [`NOISE_Z`] standard errors. With 16
//! validation seeds a setting that was lucky on them otherwise dominates its robust
//! neighbours: without the margin the front kept 77 % of the candidates that 64 fresh seeds
//! find non-dominated, with it 99.3 % (README, "Validation"). A confirmed setting that is
//! dominated on means says so in its note. Candidates off the front stay listed as "not
//! confirmed" with the reason. The knee is chosen on validation figures among the members
//! no other member dominates on means; the cost-weighted pick over the whole front (on
//! pooled figures a member dominated on means is never the cheaper; on worst-band figures
//! it can be).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::error::ScenarioError;
use crate::metrics::{Metrics, percentile};
use crate::optimize::objective::{Evaluation, Evaluator, Status};
use crate::optimize::pareto::{
    dominates, hypervolume_3d, knee, log_ise_hypervolume, non_dominated,
};
use crate::optimize::search::{Costs, SearchResult};
use crate::problem::KnockerSetting;

/// Mean and spread of one figure over the validation scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Mean (geometric for ISE ratios, arithmetic for rates).
    pub mean: f64,
    /// 10th percentile over the scenarios.
    pub p10: f64,
    /// 90th percentile over the scenarios.
    pub p90: f64,
    /// 90 % bootstrap interval of the mean (5th and 95th percentiles of 1000 resamples of
    /// the scenarios, drawn from a fixed seed).
    pub ci90: [f64; 2],
}

/// A setting's figures on the validation scenarios.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figures {
    /// `ISE_knocker / ISE_PI`: `mean` is the pooled ratio `sum ISE_knocker / sum ISE_PI`
    /// over the validation scenarios (the expected variability of the next hour relative to
    /// the knocker-off loop), its interval resamples scenarios; p10/p90 are percentiles of
    /// the per-scenario ratios.
    pub ise_ratio: Spread,
    /// Geometric mean of the per-scenario ratios (for comparison: dominated by the rare
    /// scenarios where the knocker parks the stem and the ratio falls a hundredfold).
    pub ise_ratio_geometric: f64,
    /// Stem reversals per hour.
    pub reversals_per_hour: Spread,
    /// Stem travel per hour (% of span per hour).
    pub travel_per_hour: Spread,
    /// Stem reversals counted over all validation scenarios.
    pub reversal_events: u64,
    /// Pulse energy `a * tau` (exact, % x time units).
    pub energy: f64,
    /// Feasibility on the validation scenarios.
    pub status: Status,
    /// The same figures per loop variant (band scale, asymmetric), in the order of the
    /// scenarios: what the setting gives if the band is that one. Empty when the scenarios
    /// hold one variant or a scenario failed.
    pub by_variant: Vec<VariantFigures>,
    /// Per-scenario `(ISE, reversals per hour)` in the order of the scenarios, for paired
    /// comparisons of two settings on the same noise (empty when a scenario failed; not
    /// written to `result.json`).
    #[serde(skip)]
    pub per_scenario: Vec<(f64, f64)>,
}

/// A setting's figures on the scenarios of one loop variant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantFigures {
    /// Band scale factor of the variant.
    pub band_scale: f64,
    /// Whether it is the asymmetric variant.
    pub asymmetric: bool,
    /// Pooled `ISE_knocker / ISE_PI` over its scenarios.
    pub ise_ratio: f64,
    /// Mean stem reversals per hour over its scenarios.
    pub reversals_per_hour: f64,
}

impl Figures {
    /// Objective vector `[ise_ratio, reversals_per_hour, energy]` when feasible.
    pub fn objectives(&self) -> Option<[f64; 3]> {
        (self.status == Status::Ok).then_some([
            self.ise_ratio.mean,
            self.reversals_per_hour.mean,
            self.energy,
        ])
    }
}

/// One validated setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// Index of the setting in the search's evaluations.
    pub index: usize,
    /// The setting.
    pub setting: KnockerSetting,
    /// Whether it is on the training front.
    pub training_front: bool,
    /// Its training figures (the search's evaluation).
    pub training: Evaluation,
    /// Its validation figures.
    pub validation: Figures,
    /// Its figures on the hold-out seeds (the marked settings only: knee, pick, heuristic,
    /// Hägglund's defaults); chosen on validation figures, reported on these.
    pub holdout: Option<Figures>,
    /// On the validated front.
    pub confirmed: bool,
    /// Why it is not confirmed; for a confirmed setting that another dominates on validation
    /// means within the noise, which one (None for the others).
    pub note: Option<String>,
}

/// A validation scenario's knocker-off figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioSummary {
    /// Description.
    pub label: String,
    /// Noise seed.
    pub seed: u64,
    /// Knocker-off ISE.
    pub knocker_off_ise: f64,
    /// Knocker-off reversals per hour.
    pub knocker_off_reversals_per_hour: f64,
    /// Knocker-off stem reversals in the scored window.
    pub knocker_off_reversals: u64,
    /// Knocker-off limit-cycle periods in the scored window (half the reversals).
    pub periods: f64,
    /// Scored window (hours).
    pub window_hours: f64,
}

impl ScenarioSummary {
    /// The summaries of an evaluator's scenarios.
    pub fn of(ev: &Evaluator) -> Vec<ScenarioSummary> {
        ev.scenarios
            .iter()
            .map(|s| ScenarioSummary {
                label: s.label.clone(),
                seed: s.seed,
                knocker_off_ise: s.baseline.ise,
                knocker_off_reversals_per_hour: s.baseline.reversals_per_hour,
                knocker_off_reversals: s.baseline.reversals,
                periods: s.baseline.reversals as f64 / 2.0,
                window_hours: s.baseline.window_hours,
            })
            .collect()
    }
}

/// The validation of a search.
#[derive(Debug, Clone, Serialize)]
pub struct Validation {
    /// Validation seeds.
    pub seeds: Vec<u64>,
    /// Hold-out seeds.
    pub holdout_seeds: Vec<u64>,
    /// Mean knocker-off reversal rate on the hold-out scenarios.
    pub holdout_baseline_reversals_per_hour: f64,
    /// Validation scenarios with their knocker-off figures.
    pub scenarios: Vec<ScenarioSummary>,
    /// Every validated setting.
    pub candidates: Vec<Candidate>,
    /// Positions in `candidates` of the validated front, sorted by validation ISE ratio.
    pub front: Vec<usize>,
    /// Position of the knee of the validated front.
    pub knee: Option<usize>,
    /// Position of the paper's heuristic.
    pub heuristic: Option<usize>,
    /// Position of Hägglund's defaults.
    pub hagglund: Option<usize>,
    /// Mean knocker-off reversal rate on the validation scenarios.
    pub baseline_reversals_per_hour: f64,
    /// Hypervolume of the validated front (same reference as the search's).
    pub hypervolume: f64,
    /// The same on the log ISE scale ([`crate::optimize::pareto::log_ise_hypervolume`]).
    pub log_hypervolume: f64,
    /// Rollouts spent on validation (candidates x scenarios, plus the knocker-off runs).
    pub rollouts: usize,
    /// Standard errors a dominance had to clear to drop a setting (see [`NOISE_Z`]).
    pub dominance_z: f64,
}

/// How many non-dominated layers of the training evaluations are validated by default.
pub const DEFAULT_LAYERS: usize = 2;
/// Most candidates validated (the training front is always validated whole).
pub const MAX_CANDIDATES: usize = 400;

/// 90 % bootstrap interval of the statistic `stat` of `n` scenarios: its 5th and 95th
/// percentiles over resamples (index sets drawn with replacement from a fixed seed).
fn bootstrap90(n: usize, stat: impl Fn(&[usize]) -> f64) -> [f64; 2] {
    let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
    let mut draws = vec![0usize; n];
    let mut stats: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            draws.iter_mut().for_each(|d| *d = rng.random_range(0..n));
            stat(&draws)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    [percentile(&stats, 0.05), percentile(&stats, 0.95)]
}

/// `mean` with the 10th and 90th percentiles of the per-scenario `values` and the interval.
fn spread_of(mean: f64, values: &[f64], ci90: [f64; 2]) -> Spread {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    Spread {
        mean,
        p10: percentile(&s, 0.1),
        p90: percentile(&s, 0.9),
        ci90,
    }
}

/// Arithmetic mean and spread of `v`.
fn spread(v: &[f64]) -> Spread {
    let mean_of = |idx: &[usize]| idx.iter().map(|&i| v[i]).sum::<f64>() / idx.len() as f64;
    let all: Vec<usize> = (0..v.len()).collect();
    spread_of(mean_of(&all), v, bootstrap90(v.len(), mean_of))
}

/// The pooled ratio of `(knocker, baseline)` ISE pairs with the percentiles of the
/// per-scenario `ratios` and a bootstrap interval of the pooled ratio.
fn pooled_spread(pairs: &[(f64, f64)], ratios: &[f64]) -> Spread {
    let pool = |idx: &[usize]| {
        let (k, b) = idx
            .iter()
            .fold((0.0, 0.0), |(k, b), &i| (k + pairs[i].0, b + pairs[i].1));
        crate::metrics::ratio(k, b)
    };
    let all: Vec<usize> = (0..pairs.len()).collect();
    spread_of(pool(&all), ratios, bootstrap90(pairs.len(), pool))
}

/// Seed of the bootstrap resampling (fixed: the intervals are deterministic).
const BOOTSTRAP_SEED: u64 = 0x6b6e_6f63_6b6f_7074;
/// Bootstrap resamples per interval.
const BOOTSTRAP_RESAMPLES: usize = 1000;

/// Figures of setting `s` from its per-scenario results on `ev`.
pub fn figures(
    ev: &Evaluator,
    s: KnockerSetting,
    per: &[Result<Metrics, ScenarioError>],
) -> Figures {
    let e = ev.combine(s, 0, per);
    let ok: Vec<(&Metrics, f64)> = per
        .iter()
        .zip(&ev.scenarios)
        .filter_map(|(r, sc)| {
            r.as_ref()
                .ok()
                .map(|m| (m, crate::metrics::ratio(m.ise, sc.baseline.ise)))
        })
        .collect();
    let nan = Spread {
        mean: f64::MAX,
        p10: f64::MAX,
        p90: f64::MAX,
        ci90: [f64::MAX; 2],
    };
    if ok.len() != per.len() {
        return Figures {
            ise_ratio: nan,
            ise_ratio_geometric: f64::MAX,
            reversals_per_hour: nan,
            travel_per_hour: nan,
            reversal_events: 0,
            energy: e.energy,
            status: e.status,
            by_variant: Vec::new(),
            per_scenario: Vec::new(),
        };
    }
    // The variants in the order of the scenarios, each pooled over its own scenarios.
    let key = |sc: &super::objective::Scenario| (sc.band_scale, sc.asymmetric);
    let mut by_variant: Vec<VariantFigures> = Vec::new();
    for sc in &ev.scenarios {
        if by_variant
            .iter()
            .any(|v| (v.band_scale, v.asymmetric) == key(sc))
        {
            continue;
        }
        let (mut ik, mut ib, mut rev, mut n) = (0.0, 0.0, 0.0, 0usize);
        for (x, o) in ok.iter().zip(&ev.scenarios) {
            if key(o) == key(sc) {
                ik += x.0.ise;
                ib += o.baseline.ise;
                rev += x.0.reversals_per_hour;
                n += 1;
            }
        }
        by_variant.push(VariantFigures {
            band_scale: sc.band_scale,
            asymmetric: sc.asymmetric,
            ise_ratio: crate::metrics::ratio(ik, ib),
            reversals_per_hour: rev / n as f64,
        });
    }
    if by_variant.len() < 2 {
        by_variant.clear();
    }
    let ise: Vec<f64> = ok.iter().map(|x| x.1).collect();
    let rev: Vec<f64> = ok.iter().map(|x| x.0.reversals_per_hour).collect();
    let tr: Vec<f64> = ok.iter().map(|x| x.0.travel_per_hour).collect();
    let pairs: Vec<(f64, f64)> = ok
        .iter()
        .zip(&ev.scenarios)
        .map(|(x, sc)| (x.0.ise, sc.baseline.ise))
        .collect();
    Figures {
        ise_ratio: pooled_spread(&pairs, &ise),
        ise_ratio_geometric: (ise.iter().map(|x| x.ln()).sum::<f64>() / ise.len() as f64).exp(),
        reversals_per_hour: spread(&rev),
        travel_per_hour: spread(&tr),
        reversal_events: ok.iter().map(|x| x.0.reversals).sum(),
        energy: e.energy,
        status: e.status,
        by_variant,
        per_scenario: ok
            .iter()
            .map(|x| (x.0.ise, x.0.reversals_per_hour))
            .collect(),
    }
}

/// Evaluate `settings` on every scenario of `ev` (in parallel over settings x scenarios;
/// the result does not depend on the thread count).
pub fn evaluate_all(ev: &Evaluator, settings: &[KnockerSetting]) -> Vec<Figures> {
    ev.run_all(settings)
        .iter()
        .zip(settings)
        .map(|(per, s)| figures(ev, *s, per))
        .collect()
}

/// The first `layers` non-dominated layers of the feasible training evaluations that the
/// knocker-off loop does not dominate (layer 1 is the training front), at most
/// `max(front, cap)` settings, as indices into `r.evaluations`.
fn layered_candidates(r: &SearchResult, layers: usize, cap: usize) -> Vec<usize> {
    let mut out: Vec<usize> = r.front.clone();
    let off = [1.0, r.baseline_reversals_per_hour, 0.0];
    let mut rest: Vec<(usize, [f64; 3])> = r
        .evaluations
        .iter()
        .filter(|e| !r.front.contains(&e.index))
        .filter_map(|e| e.objectives().map(|f| (e.index, f)))
        .filter(|(_, f)| !dominates(&off, f))
        .collect();
    for _ in 1..layers {
        if rest.is_empty() || out.len() >= cap {
            break;
        }
        let pts: Vec<[f64; 3]> = rest.iter().map(|p| p.1).collect();
        let nd = non_dominated(&pts);
        let mut layer: Vec<usize> = nd.iter().map(|&i| rest[i].0).collect();
        layer.sort_by(|&a, &b| {
            r.evaluations[a]
                .ise_ratio
                .total_cmp(&r.evaluations[b].ise_ratio)
                .then(a.cmp(&b))
        });
        layer.truncate(cap.saturating_sub(out.len()));
        out.extend(&layer);
        rest.retain(|p| !layer.contains(&p.0));
    }
    out
}

/// Validate the search result `r` on the validation scenarios `val` (see the module doc);
/// `layers` non-dominated layers of the training evaluations are candidates, and a
/// candidate leaves the front only when another dominates it by `z` standard errors
/// ([`NOISE_Z`] by default; see [`crate::optimize::run::OptimizeSettings::dominance_z`]).
pub fn validate(
    r: &SearchResult,
    val: &Evaluator,
    layers: usize,
    z: f64,
    reference: [f64; 3],
) -> Validation {
    let mut idx = layered_candidates(r, layers.max(1), MAX_CANDIDATES);
    for m in [r.heuristic, r.hagglund].into_iter().flatten() {
        if !idx.contains(&m) {
            idx.push(m);
        }
    }
    let settings: Vec<KnockerSetting> = idx.iter().map(|&i| r.evaluations[i].setting).collect();
    let figs = evaluate_all(val, &settings);
    let mut cands: Vec<Candidate> = idx
        .iter()
        .zip(figs)
        .map(|(&i, f)| Candidate {
            index: i,
            setting: r.evaluations[i].setting,
            training_front: r.front.contains(&i),
            training: r.evaluations[i].clone(),
            validation: f,
            holdout: None,
            confirmed: false,
            note: None,
        })
        .collect();
    let base_rev = val.baseline_reversals_per_hour();
    let off = [1.0, base_rev, 0.0];
    let feas: Vec<(usize, [f64; 3])> = cands
        .iter()
        .enumerate()
        .filter_map(|(k, c)| c.validation.objectives().map(|f| (k, f)))
        .collect();
    let base_ise: Vec<f64> = val.scenarios.iter().map(|s| s.baseline.ise).collect();
    // For each candidate, the evaluation index of a candidate dominating it beyond the
    // noise, and of one dominating it on validation means.
    let mut by_noise: Vec<Option<usize>> = vec![None; cands.len()];
    let mut on_means: Vec<Option<usize>> = vec![None; cands.len()];
    for &(k, f) in &feas {
        on_means[k] = feas
            .iter()
            .find(|(j, g)| *j != k && dominates(g, &f))
            .map(|&(j, _)| cands[j].index);
        if on_means[k].is_some() {
            by_noise[k] = feas
                .iter()
                .find(|&&(j, _)| {
                    j != k
                        && dominates_beyond_noise(
                            &cands[j].validation,
                            &cands[k].validation,
                            &base_ise,
                            z,
                        )
                })
                .map(|&(j, _)| cands[j].index);
        }
    }
    let mut front: Vec<usize> = feas
        .iter()
        .filter(|(_, f)| !dominates(&off, f))
        .filter(|&&(k, _)| by_noise[k].is_none())
        .map(|&(k, _)| k)
        .collect();
    front.sort_by(|&a, &b| {
        cands[a]
            .validation
            .ise_ratio
            .mean
            .total_cmp(&cands[b].validation.ise_ratio.mean)
            .then(a.cmp(&b))
    });
    let n_val = val.scenarios.len();
    for k in 0..cands.len() {
        let f = cands[k].validation.objectives();
        if front.contains(&k) {
            cands[k].confirmed = true;
            cands[k].note = on_means[k].map(|j| {
                format!(
                    "dominated on validation means by evaluation {j}, within the noise of the {n_val} validation scenarios"
                )
            });
            continue;
        }
        cands[k].note = Some(match f {
            None => format!("infeasible on validation: {:?}", cands[k].validation.status),
            Some(f) if dominates(&off, &f) => {
                "dominated by the knocker-off loop on validation".to_string()
            }
            Some(_) => match by_noise[k] {
                Some(j) => format!(
                    "dominated on validation by evaluation {j} beyond the noise of the {n_val} validation scenarios"
                ),
                None => "dominated on validation".to_string(),
            },
        });
    }
    // The knee is chosen among the members no other candidate dominates on validation
    // means (a member within the noise of its dominator is never the better knee, and it
    // would stretch the normalisation). Dominance is transitive, so a candidate dominated
    // on means is also dominated by a front member: these are the front's members without
    // a dominator on means.
    let strict: Vec<usize> = front
        .iter()
        .copied()
        .filter(|&k| on_means[k].is_none())
        .collect();
    let fpts: Vec<[f64; 3]> = front
        .iter()
        .filter_map(|&k| cands[k].validation.objectives())
        .collect();
    let hv = hypervolume_3d(&fpts, reference);
    let log_hv = log_ise_hypervolume(&fpts, reference);
    let spts: Vec<[f64; 3]> = strict
        .iter()
        .filter_map(|&k| cands[k].validation.objectives())
        .collect();
    let kn = knee(&spts).map(|i| strict[i]);
    let pos = |m: Option<usize>| m.and_then(|i| cands.iter().position(|c| c.index == i));
    Validation {
        seeds: Vec::new(),
        holdout_seeds: Vec::new(),
        holdout_baseline_reversals_per_hour: f64::NAN,
        scenarios: ScenarioSummary::of(val),
        knee: kn,
        heuristic: pos(r.heuristic),
        hagglund: pos(r.hagglund),
        rollouts: settings.len() * val.scenarios.len() + val.scenarios.len(),
        candidates: cands,
        front,
        baseline_reversals_per_hour: base_rev,
        hypervolume: hv,
        log_hypervolume: log_hv,
        dominance_z: z,
    }
}

/// Standard errors of the paired difference that a dominance on validation means must clear
/// in each simulated objective before it drops a setting (one-sided; 2 is about 98 % under
/// normal errors). Each setting is compared with every other candidate, and the best of
/// many neighbours is flattered by its luck on the validation seeds (the winner's curse), so
/// the margin is wider than a single comparison's. Measured in README ("Validation").
pub const NOISE_Z: f64 = 2.0;

/// Whether `j` dominates `k` beyond the noise of the validation scenarios: `j` dominates
/// `k` on validation means and, in each simulated objective (the pooled ISE ratio and the
/// reversal rate), the paired per-scenario differences `k - j` (both settings ran on the
/// same noise) have a mean at least `z` standard errors of that mean above zero. Energy is
/// exact and needs no margin. The ISE differences are scaled by the mean knocker-off ISE
/// `base_ise`, so that their mean is the difference of the pooled ratios.
fn dominates_beyond_noise(j: &Figures, k: &Figures, base_ise: &[f64], z: f64) -> bool {
    let (Some(fj), Some(fk)) = (j.objectives(), k.objectives()) else {
        return false;
    };
    let n = j.per_scenario.len();
    if !dominates(&fj, &fk) || n != k.per_scenario.len() || n != base_ise.len() || n < 2 {
        return false;
    }
    let scale = base_ise.iter().sum::<f64>() / n as f64;
    let clears = |d: &dyn Fn(usize) -> f64| {
        let mean = (0..n).map(d).sum::<f64>() / n as f64;
        let var = (0..n).map(|s| (d(s) - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        mean >= z * (var / n as f64).sqrt()
    };
    clears(&|s| (k.per_scenario[s].0 - j.per_scenario[s].0) / scale)
        && clears(&|s| k.per_scenario[s].1 - j.per_scenario[s].1)
}

/// Hourly cost of validation figures under `c`.
pub(crate) fn hourly_cost(f: &Figures, c: &Costs) -> f64 {
    if c.worst_band && !f.by_variant.is_empty() {
        return f
            .by_variant
            .iter()
            .map(|b| c.hourly(b.reversals_per_hour, b.ise_ratio))
            .fold(f64::MIN, f64::max);
    }
    c.hourly(f.reversals_per_hour.mean, f.ise_ratio.mean)
}

/// The ISE ratio and the reversal rate a reversal budget judges `f` by: the pooled ones, or
/// with [`Costs::worst_band`] the largest of each over the band scenarios.
fn budget_figures(f: &Figures, c: &Costs) -> (f64, f64) {
    if c.worst_band && !f.by_variant.is_empty() {
        let max =
            |g: fn(&VariantFigures) -> f64| f.by_variant.iter().map(g).fold(f64::MIN, f64::max);
        return (max(|b| b.ise_ratio), max(|b| b.reversals_per_hour));
    }
    (f.ise_ratio.mean, f.reversals_per_hour.mean)
}

/// The cost-weighted pick on the validated front (a position in `v.candidates`), or None
/// when the knocker-off loop is cheaper (or, with a reversal budget, nothing fits in it).
pub fn pick(v: &Validation, c: &Costs) -> Option<usize> {
    let fig = |k: usize| &v.candidates[k].validation;
    if let Some(budget) = c.max_reversals_per_hour {
        return v
            .front
            .iter()
            .copied()
            .filter(|&k| budget_figures(fig(k), c).1 <= budget)
            .min_by(|&a, &b| {
                budget_figures(fig(a), c)
                    .0
                    .total_cmp(&budget_figures(fig(b), c).0)
                    .then(a.cmp(&b))
            });
    }
    let off = c.hourly(v.baseline_reversals_per_hour, 1.0);
    v.front
        .iter()
        .copied()
        .min_by(|&a, &b| {
            hourly_cost(fig(a), c)
                .total_cmp(&hourly_cost(fig(b), c))
                .then(a.cmp(&b))
        })
        .filter(|&k| hourly_cost(fig(k), c) < off)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Figures from per-scenario ISE and reversal rates (knocker-off ISE 1 on each scenario).
    fn fig(ise: &[f64], rev: &[f64], energy: f64) -> Figures {
        let n = ise.len() as f64;
        let sp = |m: f64| Spread {
            mean: m,
            p10: m,
            p90: m,
            ci90: [m, m],
        };
        Figures {
            ise_ratio: sp(ise.iter().sum::<f64>() / n),
            ise_ratio_geometric: 0.0,
            reversals_per_hour: sp(rev.iter().sum::<f64>() / n),
            travel_per_hour: sp(0.0),
            reversal_events: 0,
            energy,
            status: Status::Ok,
            by_variant: Vec::new(),
            per_scenario: ise.iter().copied().zip(rev.iter().copied()).collect(),
        }
    }

    #[test]
    fn a_consistent_dominance_clears_the_margin_a_noisy_one_does_not() {
        let base = [1.0; 6];
        let rev = [50.0, 52.0, 48.0, 51.0, 49.0, 50.0];
        let rev_k: Vec<f64> = rev.iter().map(|r| r + 5.0).collect();
        let j = fig(&[0.10, 0.12, 0.08, 0.11, 0.09, 0.10], &rev, 1.0);
        // Worse by 0.02 on every scenario: the differences have no spread.
        let k = fig(&[0.12, 0.14, 0.10, 0.13, 0.11, 0.12], &rev_k, 1.5);
        assert!(dominates_beyond_noise(&j, &k, &base, 2.0));
        // Worse by 0.01 on average, but better on half the scenarios: mean 0.01, standard
        // error about 0.019.
        let noisy = fig(&[0.16, 0.06, 0.14, 0.07, 0.15, 0.08], &rev_k, 1.5);
        assert!(dominates(
            &j.objectives().unwrap(),
            &noisy.objectives().unwrap()
        ));
        assert!(!dominates_beyond_noise(&j, &noisy, &base, 2.0));
        assert!(!dominates_beyond_noise(&j, &noisy, &base, 1.0));
        // A margin of 0 drops it (any dominance on means).
        assert!(dominates_beyond_noise(&j, &noisy, &base, 0.0));
        // The margin applies to the reversal rate too.
        let rev_noisy = [60.0, 45.0, 58.0, 44.0, 59.0, 46.0];
        let k2 = fig(&[0.12, 0.14, 0.10, 0.13, 0.11, 0.12], &rev_noisy, 1.5);
        assert!(dominates(
            &j.objectives().unwrap(),
            &k2.objectives().unwrap()
        ));
        assert!(!dominates_beyond_noise(&j, &k2, &base, 2.0));
    }

    #[test]
    fn identical_simulated_figures_and_more_energy_are_dominated_at_any_margin() {
        let base = [2.0; 4];
        let ise = [0.3, 0.5, 0.2, 0.4];
        let rev = [10.0, 12.0, 9.0, 11.0];
        let j = fig(&ise, &rev, 1.0);
        let k = fig(&ise, &rev, 2.0);
        assert!(dominates_beyond_noise(
            &j,
            &k,
            &base,
            crate::optimize::settings::MAX_DOMINANCE_Z
        ));
        // Not the other way round, and not itself.
        assert!(!dominates_beyond_noise(&k, &j, &base, 0.0));
        assert!(!dominates_beyond_noise(&j, &j, &base, 0.0));
    }

    #[test]
    fn a_failed_scenario_or_a_length_mismatch_never_dominates() {
        let j = fig(&[0.1, 0.1], &[1.0, 1.0], 1.0);
        let mut k = fig(&[0.2, 0.2], &[2.0, 2.0], 2.0);
        assert!(dominates_beyond_noise(&j, &k, &[1.0, 1.0], 2.0));
        k.per_scenario.clear();
        assert!(!dominates_beyond_noise(&j, &k, &[1.0, 1.0], 2.0));
        assert!(!dominates_beyond_noise(&j, &j, &[1.0, 1.0, 1.0], 0.0));
    }
}
