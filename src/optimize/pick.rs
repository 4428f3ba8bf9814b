//! The cost-weighted pick: the user's trade between valve wear and output quality
//! ([`Costs`]) and the front member (or the knocker-off loop) it recommends.

use serde::Serialize;

use super::objective::Evaluation;
use super::search::SearchResult;

/// What a user's costs recommend.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Pick {
    /// The knocker with the setting at this index of the evaluations.
    Knocker(usize),
    /// No knocker: cheaper than every setting on the front.
    Off,
}

/// The user's trade: the cost of valve wear and the value of output quality. Default: no
/// costs (wear free, no quality value): the knee is the recommendation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Costs {
    /// Cost of 1000 stem reversals (currency).
    pub per_1000_reversals: f64,
    /// Cost per hour of the output variability of the knocker-off loop (currency per hour);
    /// a setting costs `variability_per_hour * ISE_knocker / ISE_PI`.
    pub variability_per_hour: Option<f64>,
    /// Alternatively a budget: the best ISE ratio with at most this many reversals per hour.
    pub max_reversals_per_hour: Option<f64>,
    /// Judge each validated setting at its costliest band scenario rather than on the
    /// figures pooled over the scenarios (with a budget: its largest reversal rate and its
    /// largest ISE ratio over the band scenarios): a pick that holds whichever of the
    /// scenarios' bands the valve has. Only differs where the scenarios hold more than one
    /// band (`[optimize] band_scale`, tune's band spread). Default false (pooled).
    pub worst_band: bool,
}

impl Costs {
    /// Hourly cost (wear + variability) of a loop at `reversals_per_hour` with ISE ratio
    /// `ise_ratio` against the knocker-off loop (the knocker-off loop itself: ratio 1).
    pub fn hourly(&self, reversals_per_hour: f64, ise_ratio: f64) -> f64 {
        self.per_1000_reversals * reversals_per_hour / 1000.0
            + self.variability_per_hour.unwrap_or(0.0) * ise_ratio
    }
}

/// Hourly cost of an evaluation under `c` (wear + variability).
pub fn hourly_cost(e: &Evaluation, c: &Costs) -> f64 {
    c.hourly(e.reversals_per_hour, e.ise_ratio)
}

/// The cost-weighted pick among the front (and the knocker-off loop).
pub fn pick(r: &SearchResult, c: &Costs) -> Pick {
    if let Some(budget) = c.max_reversals_per_hour {
        return r
            .front
            .iter()
            .copied()
            .filter(|&i| r.evaluations[i].reversals_per_hour <= budget)
            .min_by(|&a, &b| {
                r.evaluations[a]
                    .ise_ratio
                    .total_cmp(&r.evaluations[b].ise_ratio)
            })
            .map_or(Pick::Off, Pick::Knocker);
    }
    let off = c.hourly(r.baseline_reversals_per_hour, 1.0);
    let best = r.front.iter().copied().min_by(|&a, &b| {
        hourly_cost(&r.evaluations[a], c).total_cmp(&hourly_cost(&r.evaluations[b], c))
    });
    match best {
        Some(i) if hourly_cost(&r.evaluations[i], c) < off => Pick::Knocker(i),
        _ => Pick::Off,
    }
}
