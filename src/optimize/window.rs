//! Scored windows long enough to count.
//!
//! A reversal rate measured on a window that holds two or three limit cycles rests on a
//! handful of stem reversals, and a search scored on it fits the one noise sequence it saw.
//! Before a search, `size_window` runs the knocker-off loop on the problem's own window
//! for every training seed, counts its limit-cycle periods (half its stem reversals: an eq 1
//! stick-slip cycle reverses the stem once up and once down) and, when their median over
//! the seeds is below `min_periods`, lengthens the run after the problem's scored window so
//! that it holds them (10 % margin), up to `max_window_samples`; it measures again on the
//! longer window and repeats (at most 4 rounds), because the cycle's period varies with the
//! noise. The set-point steps, disturbances and switch-on time of the problem are kept; only
//! the steady stretch at the end grows.

use serde::Serialize;

use crate::error::SimError;
use crate::optimize::OptimizeConfig;
use crate::problem::LoopConfig;
use crate::sim::{Exogenous, NoTrace, rollout};

/// What `size_window` found and did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindowReport {
    /// Scored samples of the problem as written.
    pub problem_samples: usize,
    /// Scored samples used.
    pub samples: usize,
    /// Scored window used (hours).
    pub hours: f64,
    /// Scored window of the problem as written (hours).
    pub problem_hours: f64,
    /// Knocker-off stem reversals in the problem's own window (median over the training
    /// seeds).
    pub problem_reversals: u64,
    /// Knocker-off limit-cycle periods in the problem's own window (half the reversals,
    /// median over the training seeds).
    pub problem_periods: f64,
    /// The periods asked for (`min_periods`).
    pub min_periods: f64,
    /// Whether the run was lengthened.
    pub lengthened: bool,
    /// Measuring rounds spent lengthening.
    pub rounds: usize,
    /// Warnings (a window that still holds fewer periods than asked, and why).
    pub warnings: Vec<String>,
}

/// The periods below which a reversal rate is called thin in a warning.
pub(crate) const THIN_PERIODS: f64 = 30.0;

/// Size the scored window of `cfg` for the optimiser settings `oc` (see the module doc).
/// Returns the loop with its run lengthened (or unchanged) and what was done.
pub(crate) fn size_window(
    cfg: &LoopConfig,
    oc: &OptimizeConfig,
) -> Result<(LoopConfig, WindowReport), SimError> {
    let t = &cfg.timing;
    let scored = t.n_steps.saturating_sub(t.k_score);
    let hours = |n: usize| n as f64 * t.h * t.time_unit.seconds() / 3600.0;
    // Median knocker-off reversals over the training seeds on the window of `c` (the
    // cycle is irregular under noise: one seed's short window can hold a single cycle).
    let median_reversals = |c: &LoopConfig| -> Result<u64, SimError> {
        let mut v = Vec::with_capacity(oc.seeds.len());
        for &seed in &oc.seeds {
            let st = rollout(c, &Exogenous::new(c, seed), None, &mut NoTrace)?;
            v.push(st.reversals);
        }
        v.sort_unstable();
        Ok(v[(v.len() - 1) / 2])
    };
    let rev0 = median_reversals(cfg)?;
    let periods = rev0 as f64 / 2.0;
    let mut out = cfg.clone();
    let mut rep = WindowReport {
        problem_samples: scored,
        samples: scored,
        hours: hours(scored),
        problem_hours: hours(scored),
        problem_reversals: rev0,
        problem_periods: periods,
        min_periods: oc.min_periods,
        lengthened: false,
        rounds: 0,
        warnings: Vec::new(),
    };
    let want = if oc.min_periods > 0.0 {
        oc.min_periods
    } else {
        THIN_PERIODS
    };
    if periods >= want {
        return Ok((out, rep));
    }
    if oc.min_periods == 0.0 {
        rep.warnings.push(format!(
            "the problem's scored window ({} samples, {:.3} h) holds {periods} knocker-off limit-cycle periods ({} stem reversals) (median over the training seeds), fewer than {THIN_PERIODS}: reversal rates rest on few events (optimize.min_periods = 0 keeps the problem's duration)",
            scored,
            hours(scored),
            rev0
        ));
        return Ok((out, rep));
    }
    if rev0 < 2 {
        rep.warnings.push(format!(
            "the knocker-off loop shows no limit cycle in the scored window ({} stem reversals in {:.3} h (median over the training seeds)): the window was not lengthened and reversal rates rest on few events",
            rev0,
            hours(scored)
        ));
        return Ok((out, rep));
    }
    let mut cur_scored = scored;
    let mut cur_periods = periods;
    for round in 1..=4 {
        // At most 8 times longer per round: a first window dominated by the set-point
        // transient can hold far fewer cycles than the steady loop makes.
        let need =
            (cur_scored as f64 * (oc.min_periods / cur_periods.max(0.5) * 1.1).min(8.0)).ceil();
        let capped = need > oc.max_window_samples as f64;
        let new_scored = if capped {
            oc.max_window_samples.max(cur_scored)
        } else {
            (need as usize).max(cur_scored)
        };
        if new_scored > cur_scored {
            out.timing.n_steps = t.k_score + new_scored;
            cur_scored = new_scored;
            rep.lengthened = true;
        }
        rep.rounds = round;
        cur_periods = median_reversals(&out)? as f64 / 2.0;
        if capped && cur_periods < oc.min_periods {
            rep.warnings.push(format!(
                "the scored window would need {need} samples to hold {} knocker-off periods (median over the training seeds); capped at optimize.max_window_samples = {} ({} periods)",
                oc.min_periods, oc.max_window_samples, cur_periods
            ));
            break;
        }
        if cur_periods >= oc.min_periods {
            break;
        }
    }
    rep.samples = cur_scored;
    rep.hours = hours(cur_scored);
    Ok((out, rep))
}
