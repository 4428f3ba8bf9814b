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
    /// Name of the problem's source in reports (a path).
    pub source: String,
}

impl Default for OptimizeSettings {
    fn default() -> Self {
        OptimizeSettings {
            overrides: RawOptimize::default(),
            costs: Costs {
                per_1000_reversals: 0.0,
                variability_per_hour: None,
                max_reversals_per_hour: None,
            },
            time_limit: None,
            layers: validate::DEFAULT_LAYERS,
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
            phases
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
                message: format!("must be a number of seconds in (0, {MAX_TIME_LIMIT}], got {t}"),
            });
        }
        if !(1..=20).contains(&self.layers) {
            return Err(OptimizeError::Option {
                field: "layers",
                message: format!("must be 1 to 20 layers, got {}", self.layers),
            });
        }
        Ok(oc)
    }
}

/// Check the costs: finite and `>= 0`.
pub fn check_costs(c: &Costs) -> Result<(), OptimizeError> {
    let bad = |field, x: f64| OptimizeError::Option {
        field,
        message: format!("must be a finite number >= 0, got {x}"),
    };
    if !c.per_1000_reversals.is_finite() || c.per_1000_reversals < 0.0 {
        return Err(bad("cost_per_1000_reversals", c.per_1000_reversals));
    }
    if let Some(v) = c.variability_per_hour
        && (!v.is_finite() || v < 0.0)
    {
        return Err(bad("variability_cost", v));
    }
    if let Some(v) = c.max_reversals_per_hour
        && (!v.is_finite() || v < 0.0)
    {
        return Err(bad("reversal_budget", v));
    }
    Ok(())
}
