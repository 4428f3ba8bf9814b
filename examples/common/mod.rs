//! Helpers shared by the search studies (`hv_by_budget`, `search_ablation`, `search_peers`).
// Each study uses some of these helpers (the module is compiled into each example).
#![allow(dead_code)]

use knockopt::optimize::objective::Evaluator;
use knockopt::optimize::pareto::{hypervolume_3d, non_dominated};
use knockopt::optimize::validate::evaluate_all;
use knockopt::problem::KnockerSetting;

/// The environment variable `name` as a number, or `default` when unset or not a number.
pub fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Mean and sample standard deviation.
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (m, s)
}

/// Hypervolume of the fresh figures of `settings` on the log ISE scale:
/// `(ln ISE ratio, reversals/h, energy)` against `reference`.
pub fn fresh_hv(fresh: &Evaluator, settings: &[KnockerSetting], reference: [f64; 3]) -> f64 {
    let figs = evaluate_all(fresh, settings);
    let pts: Vec<[f64; 3]> = figs
        .iter()
        .filter_map(|f| f.objectives())
        .map(|o| [o[0].ln(), o[1], o[2]])
        .collect();
    let nd: Vec<[f64; 3]> = non_dominated(&pts).into_iter().map(|i| pts[i]).collect();
    hypervolume_3d(&nd, reference)
}

/// An evaluator on `fresh_seeds` over the window of run `r` (the seeds checked to be none of
/// its training, validation or hold-out seeds), and the log-ISE hypervolume reference: ISE
/// axis from 0 (no improvement), wear and energy up to the box's largest (the run's
/// reference).
pub fn fresh_evaluator(
    cfg: &knockopt::LoopConfig,
    r: &knockopt::OptimizeRun,
    fresh_seeds: &[u64],
) -> (Evaluator, [f64; 3]) {
    let mut cw = cfg.clone();
    cw.timing.n_steps = cw.timing.k_score + r.window.samples;
    for f in fresh_seeds {
        assert!(
            !r.optimizer.seeds.contains(f)
                && !r.optimizer.validation_seeds.contains(f)
                && !r.optimizer.holdout_seeds.contains(f)
        );
    }
    let fresh = Evaluator::for_seeds(&cw, &r.optimizer, fresh_seeds).unwrap();
    let rp = r.search.reference;
    (fresh, [0.0, rp[1], rp[2]])
}

/// The settings of run `r`'s reported (validated) front.
pub fn validated_front(r: &knockopt::OptimizeRun) -> Vec<KnockerSetting> {
    r.validation
        .front
        .iter()
        .map(|&k| r.validation.candidates[k].setting)
        .collect()
}

/// `optimize::run` on `cfg` at `budget` with optimiser `seed` and `phases` (default when
/// None), everything else default.
pub fn run_at(
    cfg: &knockopt::LoopConfig,
    budget: usize,
    seed: Option<u64>,
    phases: Option<Vec<knockopt::problem::SearchPhase>>,
) -> knockopt::OptimizeRun {
    let s = knockopt::optimize::run::OptimizeSettings {
        overrides: knockopt::optimize::RawOptimize {
            budget: Some(budget),
            seed,
            phases,
            ..Default::default()
        },
        ..knockopt::optimize::run::OptimizeSettings::default()
    };
    knockopt::optimize::run::run(cfg, &s).unwrap()
}

/// The settings of a search result's front.
pub fn front_of(r: &knockopt::optimize::search::SearchResult) -> Vec<KnockerSetting> {
    r.front.iter().map(|&i| r.evaluations[i].setting).collect()
}

/// The common ground of the search studies: a default run's window (`base`), the fresh
/// evaluator with its log-ISE reference, the training evaluator on that window, and the
/// reference front (every pair x `n_a` amplitudes on the training seeds) with its fresh
/// hypervolume.
pub struct Study {
    /// A short default run (its window and scenarios).
    pub base: knockopt::OptimizeRun,
    /// The evaluator on the fresh seeds.
    pub fresh: Evaluator,
    /// The log-ISE hypervolume reference.
    pub reference: [f64; 3],
    /// The evaluator on the training seeds over the base window.
    pub train: Evaluator,
    /// The enumeration.
    pub enumeration: knockopt::optimize::search::SearchResult,
    /// The enumeration front's fresh hypervolume.
    pub enumeration_hv: f64,
}

impl Study {
    /// Set up on `cfg` with `n_a` amplitudes per pair and `fresh_seeds`.
    pub fn new(cfg: &knockopt::LoopConfig, n_a: usize, fresh_seeds: &[u64]) -> Study {
        let base = run_at(cfg, 10, None, None);
        let (fresh, reference) = fresh_evaluator(cfg, &base, fresh_seeds);
        let mut cw = cfg.clone();
        cw.timing.n_steps = cw.timing.k_score + base.window.samples;
        let train = Evaluator::for_seeds(&cw, &base.optimizer, &base.optimizer.seeds).unwrap();
        let enumeration = knockopt::optimize::search::enumerate(&train, n_a);
        let enumeration_hv = fresh_hv(&fresh, &front_of(&enumeration), reference);
        Study {
            base,
            fresh,
            reference,
            train,
            enumeration,
            enumeration_hv,
        }
    }
}
