//! Metrics of a rollout over the scoring window, and the comparison with the knocker-off
//! run on the same exogenous signals (common random numbers).

use serde::Serialize;

use crate::error::SimError;
use crate::problem::{KnockerSetting, LoopConfig};
use crate::sim::closed_loop::{NoTrace, RolloutStats, effective_setting, rollout};
use crate::sim::noise::Exogenous;

/// Metrics of one rollout over the scoring window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Integral of the squared true error (PV units^2 x time units).
    pub ise: f64,
    /// Integral of the absolute true error (PV units x time units).
    pub iae: f64,
    /// Stem reversals (sign changes of the stem increment).
    pub reversals: u64,
    /// Reversals per hour.
    pub reversals_per_hour: f64,
    /// Samples in which the stem moved.
    pub moves: u64,
    /// Stem travel, sum of |increments| (% of span).
    pub travel: f64,
    /// Travel per hour (% of span per hour).
    pub travel_per_hour: f64,
    /// Net stem displacement over the window (%).
    pub net_displacement: f64,
    /// Variance of the true PV (PV units^2).
    pub pv_variance: f64,
    /// Variance of the PI output (%^2).
    pub op_variance: f64,
    /// Share of scored samples with the compensated output at a limit.
    pub saturated_fraction: f64,
    /// Pulses started in the window.
    pub pulses: u64,
    /// Pulse energy `a * tau` (% x time units); 0 with the knocker off.
    pub pulse_energy: f64,
    /// Scored samples.
    pub samples: u64,
    /// Window length (hours).
    pub window_hours: f64,
}

impl Metrics {
    /// From raw sums, the problem's timing and the knocker setting used.
    pub fn from_stats(
        st: &RolloutStats,
        cfg: &LoopConfig,
        setting: Option<KnockerSetting>,
    ) -> Self {
        let h = cfg.timing.h;
        let n = st.n.max(1) as f64;
        let hours = cfg.timing.window_hours();
        let var = |s: f64, s2: f64| ((s2 - s * s / n) / n).max(0.0);
        Metrics {
            ise: st.sum_e2 * h,
            iae: st.sum_abs_e * h,
            reversals: st.reversals,
            reversals_per_hour: st.reversals as f64 / hours,
            moves: st.moves,
            travel: st.travel,
            travel_per_hour: st.travel / hours,
            net_displacement: st.net_displacement,
            pv_variance: var(st.sum_pv, st.sum_pv2),
            op_variance: var(st.sum_op, st.sum_op2),
            saturated_fraction: st.saturated as f64 / n,
            pulses: st.pulses,
            pulse_energy: setting.map_or(0.0, |s| s.energy(h)),
            samples: st.n,
            window_hours: hours,
        }
    }
}

/// A knocker rollout beside the knocker-off rollout of the same scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Comparison {
    /// The setting simulated (None when the logic switch or the user turned it off).
    pub setting: Option<KnockerSetting>,
    /// With the knocker.
    pub knocker: Metrics,
    /// Knocker off (PI only).
    pub baseline: Metrics,
    /// ISE reduction ratio `ISE_PI / ISE_knocker` (the paper's figure; > 1 is better).
    pub ise_reduction: f64,
    /// `ISE_knocker / ISE_PI` (the optimiser's first objective; < 1 is better).
    pub ise_ratio: f64,
    /// `IAE_knocker / IAE_PI`.
    pub iae_ratio: f64,
}

/// Ratio `num / den` with `0/0 = 1` and `x/0 = inf` (an ISE ratio against a knocker-off
/// loop with no error: no change is 1, any error is infinitely worse).
pub fn ratio(num: f64, den: f64) -> f64 {
    if den == 0.0 {
        if num == 0.0 { 1.0 } else { f64::INFINITY }
    } else {
        num / den
    }
}

/// Build a comparison from two metric sets.
pub fn compare(setting: Option<KnockerSetting>, knocker: Metrics, baseline: Metrics) -> Comparison {
    Comparison {
        setting,
        knocker,
        baseline,
        ise_reduction: ratio(baseline.ise, knocker.ise),
        ise_ratio: ratio(knocker.ise, baseline.ise),
        iae_ratio: ratio(knocker.iae, baseline.iae),
    }
}

/// Simulate `setting` (after the logic switch) and the knocker-off loop on `exo`.
pub fn evaluate(
    cfg: &LoopConfig,
    exo: &Exogenous,
    setting: Option<KnockerSetting>,
) -> Result<Comparison, SimError> {
    let eff = effective_setting(cfg, setting);
    let base = rollout(cfg, exo, None, &mut NoTrace)?;
    let base_m = Metrics::from_stats(&base, cfg, None);
    let on_m = match eff {
        Some(_) => Metrics::from_stats(&rollout(cfg, exo, eff, &mut NoTrace)?, cfg, eff),
        None => base_m,
    };
    Ok(compare(eff, on_m, base_m))
}

/// Stem motion of a sequence of positions: what the rollout accumulates, for a recorded
/// stem trace. `x_start` is the position before the first sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct StemMotion {
    /// Sign changes of the increment, increments with `|dx| <= min_move` skipped.
    pub reversals: u64,
    /// Increments with `|dx| > min_move`.
    pub moves: u64,
    /// Sum of `|dx|`.
    pub travel: f64,
    /// Last position minus `x_start`.
    pub net: f64,
}

/// Count reversals, moves and travel of `stem` (see [`StemMotion`]).
pub fn stem_motion(stem: &[f64], x_start: f64, min_move: f64) -> StemMotion {
    let mut m = StemMotion::default();
    let mut prev = x_start;
    let mut last = 0.0f64;
    for &x in stem {
        let dx = x - prev;
        prev = x;
        m.travel += dx.abs();
        if dx.abs() > min_move {
            m.moves += 1;
            if dx * last < 0.0 {
                m.reversals += 1;
            }
            last = dx;
        }
    }
    m.net = prev - x_start;
    m
}

/// The `p`-quantile of `sorted` (ascending), interpolating linearly between order
/// statistics; NaN if empty. The spreads of validation and of sweeps both use it.
pub(crate) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let x = p * (sorted.len() - 1) as f64;
    let i = x.floor() as usize;
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + (sorted[j] - sorted[i]) * (x - i as f64)
}
