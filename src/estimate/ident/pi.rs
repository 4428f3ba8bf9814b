//! The PI law of the data's controller, identified from OP and control error (position
//! and velocity forms, several decimations), with the integration form it implies.

use serde::Serialize;

use crate::estimate::data::LoopData;
use crate::problem::Action;

/// A PI controller identified from data (or given by the user).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PiEstimate {
    /// Gain magnitude (% of span per PV unit).
    pub kc: f64,
    /// Integral time (time units of the data).
    pub ti: f64,
    /// Action.
    pub action: Action,
    /// Share of the OP increments the PI law explains (1 = exact); NaN when given.
    pub r2: f64,
    /// The identified form and execution period in samples (None when given).
    pub form: Option<(PiForm, usize)>,
}

/// The R² a PI law must reach on the OP increments to be accepted.
pub const PI_MIN_R2: f64 = 0.9;

/// How the identified controller is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PiForm {
    /// Velocity form with a forward-rectangle integral: `du_k = Kc de_k + Kc (h/Ti) e_{k-1}`
    /// (the simulator's own).
    Forward,
    /// Velocity form with a backward-rectangle integral: `du_k = Kc de_k + Kc (h/Ti) e_k`.
    Backward,
}

/// One PI law fitted to the data: its form, how often the controller executes (in samples
/// of the data), and the fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PiFit {
    /// The form.
    pub form: PiForm,
    /// Controller execution period in samples of the data (1: every sample).
    pub every: usize,
    /// Share of the OP increments explained.
    pub r2: f64,
    /// Signed proportional coefficient (positive: reverse action).
    pub th1: f64,
    /// Integral time (time units), from the fit.
    pub ti: f64,
}

impl PiFit {
    /// A usable PI: non-zero gain and a finite positive integral time.
    pub fn is_valid(&self) -> bool {
        self.th1 != 0.0 && self.ti.is_finite() && self.ti > 0.0
    }
}

/// Fit the PI law of `form`, executing every `every` samples, to `data` by least squares on
/// the OP increments; None when the normal equations are singular.
pub(crate) fn fit_pi(data: &LoopData, form: PiForm, every: usize) -> Option<PiFit> {
    let e_full = data.error();
    let e: Vec<f64> = e_full.iter().step_by(every).copied().collect();
    let op: Vec<f64> = data.op.iter().step_by(every).copied().collect();
    let n = op.len();
    if n < 20 {
        return None;
    }
    let (mut s11, mut s12, mut s22, mut s1y, mut s2y, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 1..n {
        let x1 = e[k] - e[k - 1];
        let x2 = match form {
            PiForm::Forward => e[k - 1],
            PiForm::Backward => e[k],
        };
        let y = op[k] - op[k - 1];
        s11 += x1 * x1;
        s12 += x1 * x2;
        s22 += x2 * x2;
        s1y += x1 * y;
        s2y += x2 * y;
        syy += y * y;
    }
    let det = s11 * s22 - s12 * s12;
    if det.abs() <= 1e-12 * s11 * s22 || syy == 0.0 {
        return None;
    }
    let th1 = (s22 * s1y - s12 * s2y) / det;
    let th2 = (s11 * s2y - s12 * s1y) / det;
    let sse = syy - th1 * s1y - th2 * s2y;
    Some(PiFit {
        form,
        every,
        r2: 1.0 - sse / syy,
        th1,
        ti: th1 * data.ts * every as f64 / th2,
    })
}

/// The controller execution periods tried (samples of the data).
pub(crate) const PI_EVERY: [usize; 5] = [1, 2, 3, 5, 10];

/// Every PI form tried on `data` (forward and backward integral, executing every 1, 2, 3,
/// 5 or 10 samples), best R² first among the valid ones (gain non-zero, integral time
/// positive).
pub(crate) fn pi_fits(data: &LoopData) -> Vec<PiFit> {
    let mut v: Vec<PiFit> = PI_EVERY
        .iter()
        .flat_map(|&m| [PiForm::Forward, PiForm::Backward].map(|f| (f, m)))
        .filter_map(|(f, m)| fit_pi(data, f, m))
        .filter(|p| p.r2.is_finite())
        .collect();
    v.sort_by(|a, b| {
        b.is_valid()
            .cmp(&a.is_valid())
            .then(b.r2.total_cmp(&a.r2))
            .then(a.every.cmp(&b.every))
    });
    v
}

/// The simulator's integral form for an identified PI form (given PIs: the default).
pub(crate) fn pi_integration(form: Option<(PiForm, usize)>) -> crate::problem::Integration {
    match form {
        Some((PiForm::Backward, _)) => crate::problem::Integration::Backward,
        _ => crate::problem::Integration::Forward,
    }
}

/// Identify a PI law from the data (see `pi_fits`): the forward form at the data's rate
/// when it reaches `R² >= 0.9`, else the best-fitting other form that does (a slower
/// controller or a backward integral; the built problem then uses the identified integral
/// form, run every sample of the data: for a slower controller an approximation recorded in
/// the assumptions). `Err` carries
/// the best fit found when none reaches 0.9: the data's controller is then not a plain PI
/// (or is saturated, in manual, or has a filter) and the user must give it.
pub fn identify_pi(data: &LoopData) -> Result<PiEstimate, Option<PiFit>> {
    let fits = pi_fits(data);
    let good = |p: &&PiFit| p.is_valid() && p.r2 >= PI_MIN_R2;
    let plain = fits
        .iter()
        .filter(good)
        .find(|p| p.form == PiForm::Forward && p.every == 1);
    let best = plain.or_else(|| fits.iter().find(good));
    match best {
        Some(p) => Ok(PiEstimate {
            kc: p.th1.abs(),
            ti: p.ti,
            action: if p.th1 > 0.0 {
                Action::Reverse
            } else {
                Action::Direct
            },
            r2: p.r2,
            form: Some((p.form, p.every)),
        }),
        None => Err(fits.first().copied()),
    }
}
