//! Settings of an optimisation run ([`OptimizeSettings`]): overrides of the problem's
//! `[optimize]` section, the user's costs, the time limit and the validated layers, with
//! documented defaults and a [`OptimizeSettings::check`] that names the field of a bad value.

use crate::error::OptimizeError;
use crate::optimize::search::Costs;
use crate::optimize::validate;
use crate::optimize::{OptimizeConfig, RawOptimize};
use crate::problem::LoopConfig;

/// Longest `time_limit` accepted (seconds; about 11.6 days).
pub const MAX_TIME_LIMIT: f64 = 1e6;

/// Settings of a run; every `Some` field of `overrides` replaces the problem's `[optimize]`
/// value.
#[derive(Debug, Clone)]
pub struct OptimizeSettings {
    /// Overrides of the problem's `[optimize]` section.
    pub overrides: RawOptimize,
    /// The user's costs (for the cost-weighted pick).
    pub costs: Costs,
    /// Stop starting new search batches after this many seconds (results then depend on the
    /// machine's speed); at most [`MAX_TIME_LIMIT`].
    pub time_limit: Option<f64>,
    /// Non-dominated layers of the training evaluations validated (default 2).
    pub layers: usize,
    /// Standard errors of the paired per-scenario difference that a dominance on validation
    /// means must clear, in the ISE ratio and in the reversal rate, before it drops a setting
    /// from the validated front (default [`validate::NOISE_Z`] = 2; 0 drops every setting
    /// dominated on validation means; 0 to [`MAX_DOMINANCE_Z`]).
    pub dominance_z: f64,
    /// Also enumerate every `(tau, hk)` pair of the box x this many log-spaced amplitudes on
    /// the training scenarios and report the front's log-ISE hypervolume gap to it (None,
    /// the default: no enumeration; 2 to [`MAX_REFERENCE_AMPLITUDES`], and at most
    /// [`MAX_REFERENCE_EVALUATIONS`] evaluations in all).
    pub reference_amplitudes: Option<usize>,
    /// Name of the problem's source in reports (a path).
    pub source: String,
}

/// Largest `dominance_z` accepted (at 10 practically every candidate is kept).
pub const MAX_DOMINANCE_Z: f64 = 10.0;
/// Most amplitudes per pair of the reference enumeration.
pub const MAX_REFERENCE_AMPLITUDES: usize = 1000;
/// Most evaluations of the reference enumeration (pairs x amplitudes).
pub const MAX_REFERENCE_EVALUATIONS: usize = 200_000;

impl Default for OptimizeSettings {
    fn default() -> Self {
        OptimizeSettings {
            overrides: RawOptimize::default(),
            costs: Costs {
                per_1000_reversals: 0.0,
                variability_per_hour: None,
                max_reversals_per_hour: None,
                worst_band: false,
            },
            time_limit: None,
            layers: validate::DEFAULT_LAYERS,
            dominance_z: validate::NOISE_Z,
            reference_amplitudes: None,
            source: "<memory>".into(),
        }
    }
}

macro_rules! overlay {
    ($dst:ident, $src:ident, $($f:ident),*) => {
        $( if $src.$f.is_some() { $dst.$f = $src.$f.clone(); } )*
    };
}

impl OptimizeSettings {
    /// The problem's `[optimize]` with the overrides applied.
    pub fn merged(&self, cfg: &LoopConfig) -> RawOptimize {
        let mut raw = cfg.optimize.clone().unwrap_or_default();
        let o = &self.overrides;
        overlay!(
            raw,
            o,
            a_min,
            a_max,
            tau_min,
            tau_max,
            hk_min,
            hk_max,
            max_energy,
            max_reversals_per_hour,
            seeds,
            validation_seeds,
            holdout_seeds,
            min_periods,
            max_window_samples,
            band_scale,
            asymmetric,
            budget,
            seed,
            reference,
            max_saturation,
            phases,
            qp_model
        );
        raw
    }

    /// Check the settings against `cfg`: the optimiser configuration, the costs and the
    /// time limit.
    pub fn check(&self, cfg: &LoopConfig) -> Result<OptimizeConfig, OptimizeError> {
        let oc = OptimizeConfig::check(&self.merged(cfg), cfg).map_err(OptimizeError::Invalid)?;
        check_costs(&self.costs)?;
        if let Some(t) = self.time_limit
            && (!t.is_finite() || t <= 0.0 || t > MAX_TIME_LIMIT)
        {
            return Err(OptimizeError::Option {
                field: "time_limit",
                message: format!(
                    "must be a number of seconds in (0, {MAX_TIME_LIMIT}], got {}",
                    crate::fmt::Exact(t)
                ),
            });
        }
        if !(1..=20).contains(&self.layers) {
            return Err(OptimizeError::Option {
                field: "layers",
                message: format!("must be 1 to 20 layers, got {}", self.layers),
            });
        }
        if !(0.0..=MAX_DOMINANCE_Z).contains(&self.dominance_z) {
            return Err(OptimizeError::Option {
                field: "dominance_z",
                message: format!(
                    "must be a number of standard errors from 0 to {MAX_DOMINANCE_Z}, got {}",
                    crate::fmt::Exact(self.dominance_z)
                ),
            });
        }
        if let Some(n) = self.reference_amplitudes {
            let pairs = oc.pairs().len();
            if !(2..=MAX_REFERENCE_AMPLITUDES).contains(&n) {
                return Err(OptimizeError::Option {
                    field: "reference_amplitudes",
                    message: format!(
                        "must be 2 to {MAX_REFERENCE_AMPLITUDES} amplitudes per (tau, hk) pair, got {n}"
                    ),
                });
            }
            if pairs.saturating_mul(n) > MAX_REFERENCE_EVALUATIONS {
                return Err(OptimizeError::Option {
                    field: "reference_amplitudes",
                    message: format!(
                        "{pairs} (tau, hk) pairs x {n} amplitudes = {} evaluations, more than {MAX_REFERENCE_EVALUATIONS}: give fewer amplitudes or a narrower box",
                        pairs.saturating_mul(n)
                    ),
                });
            }
        }
        Ok(oc)
    }
}

/// Check the costs: finite and `>= 0`.
pub fn check_costs(c: &Costs) -> Result<(), OptimizeError> {
    match costs_issue(c) {
        Some((field, message)) => Err(OptimizeError::Option { field, message }),
        None => Ok(()),
    }
}

/// The first cost that is not a finite number `>= 0`: its field and what is wrong.
pub(crate) fn costs_issue(c: &Costs) -> Option<(&'static str, String)> {
    let bad = |field, x: f64| {
        Some((
            field,
            format!("must be a finite number >= 0, got {}", crate::fmt::Exact(x)),
        ))
    };
    if !c.per_1000_reversals.is_finite() || c.per_1000_reversals < 0.0 {
        return bad("cost_per_1000_reversals", c.per_1000_reversals);
    }
    if let Some(v) = c.variability_per_hour
        && (!v.is_finite() || v < 0.0)
    {
        return bad("variability_cost", v);
    }
    if let Some(v) = c.max_reversals_per_hour
        && (!v.is_finite() || v < 0.0)
    {
        return bad("reversal_budget", v);
    }
    None
}
