//! Stiction detection and quantification from routine operating data: oscillation
//! detection, the shape-based (DTW) and model-based (Hammerstein grid) methods of the paper,
//! and their combination.

pub mod data;
pub mod hammerstein;
pub mod oscillation;
pub mod shape;

use serde::Serialize;

use data::LoopData;
use hammerstein::ModelResult;
use oscillation::Oscillation;
use shape::{LoopType, ShapeResult};

/// The overall verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "verdict")]
pub enum Verdict {
    /// No regular oscillation: no stiction verdict is possible from these data.
    NoOscillation,
    /// The loop oscillates, but not in the way a sticky valve makes it.
    NoStiction,
    /// Stiction, but below the cutoff: no compensation.
    StictionBelowCutoff {
        /// Combined band.
        d: f64,
    },
    /// Stiction worth compensating.
    Stiction {
        /// Combined band.
        d: f64,
    },
}

/// Everything the estimation found.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// Verdict.
    pub verdict: Verdict,
    /// Combined band (mean of the methods that detect stiction), if any.
    pub d: Option<f64>,
    /// Relative disagreement `|d_shape - d_model| / mean` when both detect.
    pub disagreement: Option<f64>,
    /// Methods that detect stiction.
    pub detected_by: Vec<&'static str>,
    /// Oscillation of the control error (or mean-removed PV).
    pub error_oscillation: Oscillation,
    /// Oscillation of OP.
    pub op_oscillation: Oscillation,
    /// Shape-based result (None without a regular oscillation).
    pub shape: Option<ShapeResult>,
    /// Model-based result (None without a regular oscillation).
    pub model: Option<ModelResult>,
    /// Loop type used for the templates.
    pub loop_type: LoopType,
    /// Cutoff (%).
    pub cutoff: f64,
    /// Samples analysed.
    pub samples: usize,
    /// Sampling time.
    pub ts: f64,
    /// Whether a set point was available (else the mean-removed PV was used).
    pub had_setpoint: bool,
}

/// Run both methods on `data` and combine them.
pub fn estimate(data: &LoopData, loop_type: LoopType, cutoff: f64) -> Estimate {
    let err = data.error();
    let eo = oscillation::detect(&err, data.ts);
    let oo = oscillation::detect(&data.op, data.ts);
    let oscillating = eo.regular || oo.regular;
    let (shape, model) = if oscillating {
        let po = oscillation::detect(&data.pv, data.ts);
        let s = shape::analyse(&data.op, &data.pv, &oo.up, &po.up, loop_type);
        let period = if eo.period.is_finite() {
            Some(eo.period / data.ts)
        } else {
            None
        };
        let m = hammerstein::estimate(&data.op, &data.pv, period);
        (Some(s), Some(m))
    } else {
        (None, None)
    };
    let mut detected_by = Vec::new();
    let mut ds = Vec::new();
    if let Some(s) = &shape
        && s.stiction
    {
        detected_by.push("shape");
        ds.push(s.d);
    }
    if let Some(m) = &model
        && m.stiction
    {
        detected_by.push("model");
        ds.push(m.d);
    }
    let d = (!ds.is_empty()).then(|| ds.iter().sum::<f64>() / ds.len() as f64);
    let disagreement = (ds.len() == 2).then(|| (ds[0] - ds[1]).abs() / (0.5 * (ds[0] + ds[1])));
    let verdict = match (oscillating, d) {
        (false, _) => Verdict::NoOscillation,
        (true, None) => Verdict::NoStiction,
        (true, Some(d)) if d < cutoff => Verdict::StictionBelowCutoff { d },
        (true, Some(d)) => Verdict::Stiction { d },
    };
    Estimate {
        verdict,
        d,
        disagreement,
        detected_by,
        error_oscillation: eo,
        op_oscillation: oo,
        shape,
        model,
        loop_type,
        cutoff,
        samples: data.pv.len(),
        ts: data.ts,
        had_setpoint: data.sp.is_some(),
    }
}

impl Estimate {
    /// Whether stiction was detected (above or below the cutoff).
    pub fn stiction(&self) -> bool {
        matches!(
            self.verdict,
            Verdict::Stiction { .. } | Verdict::StictionBelowCutoff { .. }
        )
    }
}
