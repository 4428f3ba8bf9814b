//! Helpers shared by the search studies (`hv_by_budget`, `search_ablation`).

use knockopt::optimize::objective::Evaluator;
use knockopt::optimize::pareto::{hypervolume_3d, non_dominated};
use knockopt::optimize::validate::evaluate_all;
use knockopt::problem::KnockerSetting;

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
