//! The problem file as written: the serde schema of every section (unchecked; see
//! [`ProblemFile::check`] for the validation).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::TimeUnit;
use crate::error::ProblemError;

/// A problem file as written (unchecked). See README for an annotated example.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// Short name of the loop.
    #[serde(default)]
    pub name: Option<String>,
    /// Free text: where the case comes from and the interpretations chosen.
    #[serde(default)]
    pub description: Option<String>,
    /// Sampling, duration, knocker switch-on and scoring window.
    pub timing: RawTiming,
    /// The process.
    pub process: RawProcess,
    /// The PI controller.
    pub controller: RawController,
    /// The valve (stiction model).
    pub valve: RawValve,
    /// The knocker settings; absent means no knocker.
    #[serde(default)]
    pub knocker: Option<RawKnocker>,
    /// Set point schedule; absent means constant at the process operating point.
    #[serde(default)]
    pub setpoint: Option<RawSetpoint>,
    /// Disturbances.
    #[serde(default)]
    pub disturbances: Vec<RawDisturbance>,
    /// Measurement noise.
    #[serde(default)]
    pub noise: Option<RawNoise>,
    /// Scoring options.
    #[serde(default)]
    pub metrics: Option<RawMetrics>,
    /// Optimiser bounds, limits, scenarios and budget (see `knockopt optimize`).
    #[serde(default)]
    pub optimize: Option<RawOptimize>,
}

/// Timing section.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTiming {
    /// Sampling time `h` (time units).
    pub h: f64,
    /// Length of the run (time units); a whole number of samples.
    pub duration: f64,
    /// Time at which the knocker switches on (time units; whole samples).
    pub knocker_on: f64,
    /// Settling period after switch-on excluded from scoring (time units; whole samples).
    #[serde(default)]
    pub settle: f64,
    /// Unit of every time in the file.
    #[serde(default)]
    pub time_unit: TimeUnit,
}

/// Process section.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RawProcess {
    /// Linear transfer function `num(s)/den(s)` with optional dead time, in deviation form
    /// around the operating point `(u0, y0)`: `pv = y0 + G(s) (stem - u0)`.
    Lti {
        /// Numerator coefficients, descending powers of `s`.
        num: Vec<f64>,
        /// Denominator coefficients, descending powers of `s`.
        den: Vec<f64>,
        /// Dead time (time units), any non-negative value (fractional samples are exact).
        #[serde(default)]
        dead_time: f64,
        /// Valve position at the operating point (% of span).
        #[serde(default = "default_u0")]
        u0: f64,
        /// Process variable at the operating point (PV units).
        #[serde(default)]
        y0: f64,
        /// PV unit, for reports.
        #[serde(default)]
        pv_unit: Option<String>,
    },
    /// Luyben's jacketed exothermic CSTR (paper appendix, eqs 5-9, Table 4) with its
    /// proportional level controller; the valve sets the coolant flow.
    Cstr {
        /// Coolant flow at 100% stem (ft3/h); the valve is linear: `Fj = span * stem / 100`.
        #[serde(default = "default_coolant_span")]
        coolant_span: f64,
        /// Level controller gain `Kv` (1/h); 0 removes the level loop (open-loop volume).
        #[serde(default = "default_kv")]
        kv: f64,
        /// RK4 sub-steps per sample.
        #[serde(default = "default_cstr_substeps")]
        substeps: u32,
        /// Feed concentration (mol/ft3), default Table 4.
        #[serde(default)]
        ca0: Option<f64>,
        /// Feed temperature (°R), default Table 4.
        #[serde(default)]
        t0: Option<f64>,
    },
}

fn default_u0() -> f64 {
    50.0
}
fn default_coolant_span() -> f64 {
    100.0
}
fn default_kv() -> f64 {
    10.0
}
fn default_cstr_substeps() -> u32 {
    10
}

/// Controller action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// Output rises when PV falls below SP (`e = sp - pv`).
    #[default]
    Reverse,
    /// Output rises when PV rises above SP (`e = pv - sp`).
    Direct,
}

/// Anti-windup scheme.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindup {
    /// Freeze the integral while the output is saturated and the error drives it further.
    #[default]
    Conditional,
    /// Back-calculation with tracking time `tt`.
    BackCalculation,
}

/// How the PI's integral term is discretised (the choices of a discrete PID block in common
/// simulation tools), with `I` the integral term in % of span, `e` the error and `h` the
/// sampling time; the output is `u_k = bias + Kc e_k + I_k` with
/// - `forward` (forward Euler, the default): `I_k = I_{k-1} + Kc (h/Ti) e_{k-1}` (the
///   integral seen at step `k` holds the errors up to `k - 1`),
/// - `backward` (backward Euler): `I_k = I_{k-1} + Kc (h/Ti) e_k`,
/// - `trapezoidal` (Tustin): `I_k = I_{k-1} + Kc (h/Ti) (e_k + e_{k-1}) / 2`.
///
/// All three tend to the continuous PI as `h/Ti -> 0`; at `h/Ti` near 1 they differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Integration {
    /// Forward Euler (the form used before this option existed).
    #[default]
    Forward,
    /// Backward Euler.
    Backward,
    /// Trapezoidal (Tustin).
    Trapezoidal,
}

impl Integration {
    /// The name used in problem files.
    pub fn name(self) -> &'static str {
        match self {
            Integration::Forward => "forward",
            Integration::Backward => "backward",
            Integration::Trapezoidal => "trapezoidal",
        }
    }
}

/// PI controller section (position form).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawController {
    /// Proportional gain (% of span per PV unit), > 0; the sign is set by `action`.
    pub kc: f64,
    /// Integral (reset) time, time units; absent means P-only.
    #[serde(default)]
    pub ti: Option<f64>,
    /// Direct or reverse action.
    #[serde(default)]
    pub action: Action,
    /// Output bias (%); default the process operating point `u0`.
    #[serde(default)]
    pub bias: Option<f64>,
    /// Lower output limit (%).
    #[serde(default)]
    pub op_min: Option<f64>,
    /// Upper output limit (%).
    #[serde(default)]
    pub op_max: Option<f64>,
    /// Anti-windup scheme.
    #[serde(default)]
    pub anti_windup: AntiWindup,
    /// Tracking time for back-calculation (time units); default `ti`.
    #[serde(default)]
    pub tt: Option<f64>,
    /// Discretisation of the integral: `forward` (default), `backward` or `trapezoidal`
    /// (see [`Integration`]).
    #[serde(default)]
    pub integration: Integration,
}

/// Valve section: the stiction model between compensated output and process.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum RawValve {
    /// No stiction (stem = compensated output).
    Linear,
    /// Eq 1: the stem holds while `|u - x| <= d`, otherwise jumps to `u`.
    OneParameter {
        /// Band `d` (% of span).
        d: f64,
    },
    /// Eq 4: separate bands for upward and downward moves.
    Asymmetric {
        /// Band for upward moves `d1` (%).
        d_up: f64,
        /// Band for downward moves `d2` (%).
        d_down: f64,
    },
    /// Eq 1 with a band that changes in time (schedule and/or drift) or along the stroke.
    TimeVarying {
        /// Band when no schedule or stroke profile is given (%).
        #[serde(default)]
        d0: Option<f64>,
        /// Drift of the band (% per time unit), added to the base band.
        #[serde(default)]
        drift: f64,
        /// Piecewise-linear schedule `[[t, d], ...]` (time units, %), held constant outside.
        #[serde(default)]
        schedule: Vec<[f64; 2]>,
        /// Piecewise-linear band along the stroke `[[x, d], ...]` (% stem, %), wear profile.
        #[serde(default)]
        stroke: Vec<[f64; 2]>,
    },
    /// Kano et al. (2004) two-parameter model: `s` = deadband + stickband, `j` = slip jump.
    Kano {
        /// `S` (%).
        s: f64,
        /// `J` (%).
        j: f64,
    },
    /// Eqs 2-3: stem mass, spring, diaphragm, Coulomb/static/viscous friction with Stribeck.
    /// Parameters in SI units (kg, N/m, m^2, N, N s/m, m/s); the stem position is read in %
    /// of span with the force `Sa * u` (u in %), so the static gain `Sa/k` maps % to %.
    Physical {
        /// Stem mass m (kg).
        m: f64,
        /// Spring constant k (N/m).
        k: f64,
        /// Diaphragm area Sa (m^2).
        sa: f64,
        /// Viscous friction Fv (N s/m).
        fv: f64,
        /// Static friction Fs (N).
        fs: f64,
        /// Coulomb friction Fc (N).
        fc: f64,
        /// Stribeck velocity vs.
        vs: f64,
        /// Stribeck exponent delta (default 2).
        #[serde(default = "default_delta")]
        delta: f64,
        /// Integration sub-steps per sample (default 100).
        #[serde(default = "default_valve_substeps")]
        substeps: u32,
    },
}

fn default_delta() -> f64 {
    2.0
}
fn default_valve_substeps() -> u32 {
    100
}

/// Knocker section.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawKnocker {
    /// Pulse amplitude `a` (% of span).
    #[serde(default)]
    pub a: f64,
    /// Pulse width in time units (a whole multiple of `h`); or give `tau_samples`.
    #[serde(default)]
    pub tau: Option<f64>,
    /// Pulse width in samples.
    #[serde(default)]
    pub tau_samples: Option<u32>,
    /// Time between pulse starts in time units (multiple of `h`); or give `hk_samples`.
    #[serde(default)]
    pub hk: Option<f64>,
    /// Time between pulse starts in samples.
    #[serde(default)]
    pub hk_samples: Option<u32>,
    /// Samples in the least-squares slope window that sets the pulse sign (default 5).
    #[serde(default)]
    pub slope_window: Option<u32>,
    /// Stiction estimate (%) for the logic switch and the heuristic; default the valve's band.
    #[serde(default)]
    pub d_estimate: Option<f64>,
    /// Cutoff (%) below which the logic switch applies no pulses (default 0.5).
    #[serde(default)]
    pub cutoff: Option<f64>,
}

/// Set point section.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawSetpoint {
    /// Initial set point (PV units); default the process operating point.
    #[serde(default)]
    pub value: Option<f64>,
    /// Steps: at time `t` the set point becomes `value`.
    #[serde(default)]
    pub steps: Vec<RawSetpointStep>,
}

/// One set point change.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSetpointStep {
    /// Time (time units).
    pub t: f64,
    /// New set point (PV units).
    pub value: f64,
}

/// Where a disturbance enters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DisturbanceEntry {
    /// Added to the process output (PV units).
    #[default]
    Output,
    /// Added to the stem position at the process input (% of span).
    Input,
}

/// One disturbance.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RawDisturbance {
    /// A step of `magnitude` at time `t`.
    Step {
        /// Entry point.
        #[serde(default)]
        at: DisturbanceEntry,
        /// Time of the step.
        t: f64,
        /// Size of the step.
        magnitude: f64,
    },
    /// `amplitude * sin(2 pi (t - start) / period + phase)` from `start` on.
    Sine {
        /// Entry point.
        #[serde(default)]
        at: DisturbanceEntry,
        /// Amplitude.
        amplitude: f64,
        /// Period (time units).
        period: f64,
        /// Phase (rad).
        #[serde(default)]
        phase: f64,
        /// Start time.
        #[serde(default)]
        start: f64,
    },
    /// Stationary first-order autoregressive (low-pass) random load, std `std`, correlation
    /// time `tc`; its random stream is derived from the noise seed and its index.
    Ar1 {
        /// Entry point.
        #[serde(default)]
        at: DisturbanceEntry,
        /// Standard deviation.
        std: f64,
        /// Correlation time (time units).
        tc: f64,
    },
}

impl RawDisturbance {
    /// A sine of `amplitude` and `period` (time units) at the default entry, from t = 0.
    pub fn sine(amplitude: f64, period: f64) -> Self {
        RawDisturbance::Sine {
            at: DisturbanceEntry::default(),
            amplitude,
            period,
            phase: 0.0,
            start: 0.0,
        }
    }
}

/// Measurement noise section.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    /// Standard deviation of white Gaussian noise on the measured PV (PV units).
    #[serde(default)]
    pub std: f64,
    /// Seed of every random input of the problem.
    #[serde(default)]
    pub seed: u64,
}

/// Scoring options.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawMetrics {
    /// Stem increments with `|dx| <= min_move` (%) count as no move (default 0).
    #[serde(default)]
    pub min_move: Option<f64>,
    /// `|pv - y0|` above this bound counts as divergence (default 1e6).
    #[serde(default)]
    pub divergence_limit: Option<f64>,
}

impl ProblemFile {
    /// Parse TOML text; `path` is used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ProblemError> {
        toml::from_str(text).map_err(|e| ProblemError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })
    }

    /// Read and parse a file.
    pub fn read(path: &Path) -> Result<Self, ProblemError> {
        let text = std::fs::read_to_string(path).map_err(|e| ProblemError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Self::from_toml(&text, path)
    }
}

/// The `[optimize]` section of a problem file, as written (all optional).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawOptimize {
    /// Smallest amplitude (%); default `0.05 d`.
    pub a_min: Option<f64>,
    /// Largest amplitude (%); default `2 d` (large pulses can evacuate the actuator).
    pub a_max: Option<f64>,
    /// Smallest pulse width (samples); default 1.
    pub tau_min: Option<u32>,
    /// Largest pulse width (samples); default 10.
    pub tau_max: Option<u32>,
    /// Smallest period (samples); default 2.
    pub hk_min: Option<u32>,
    /// Largest period (samples); default 20.
    pub hk_max: Option<u32>,
    /// Largest pulse energy `a * tau` (% x time units); default none.
    pub max_energy: Option<f64>,
    /// Largest acceptable stem reversal rate (per hour); default none.
    pub max_reversals_per_hour: Option<f64>,
    /// Noise seeds of the training scenarios (the search sees only these); default 4 seeds
    /// from the problem's seed on (`seed, seed + 1, seed + 2, seed + 3`).
    pub seeds: Option<Vec<u64>>,
    /// Noise seeds of the validation scenarios, disjoint from the training seeds (never seen
    /// by the search; every reported figure comes from them); default the 16 smallest seeds
    /// above the largest training seed.
    pub validation_seeds: Option<Vec<u64>>,
    /// Noise seeds of the hold-out scenarios, disjoint from both: the settings chosen on
    /// validation figures (knee, pick) and the baselines are re-simulated on them, so their
    /// reported figures carry no selection bias; default the 64 seeds above the largest
    /// validation seed.
    pub holdout_seeds: Option<Vec<u64>>,
    /// Smallest number of knocker-off limit-cycle periods the scored window must hold; the
    /// run is lengthened (after the problem's scored window) to reach it. Default 30; 0
    /// keeps the problem's duration (with a warning when it holds fewer than 30).
    pub min_periods: Option<f64>,
    /// Largest scored window in samples when lengthening (default 200,000).
    pub max_window_samples: Option<usize>,
    /// Band scale factors of the scenarios (e.g. `[0.8, 1.0, 1.2]`); default `[1.0]`.
    pub band_scale: Option<Vec<f64>>,
    /// Add the asymmetric variant (eq 4, `d_down = 0.9 d`) of an eq 1 valve.
    pub asymmetric: Option<bool>,
    /// Evaluation budget (settings scored on all scenarios); default 500.
    pub budget: Option<usize>,
    /// Seed of the optimiser's own random choices; default 0.
    pub seed: Option<u64>,
    /// Hypervolume reference point `[ise_ratio, reversals_per_hour, energy]`.
    pub reference: Option<[f64; 3]>,
    /// Share of scored samples at an output limit above which a setting is infeasible
    /// (default 0.05).
    pub max_saturation: Option<f64>,
    /// The search phases that run (default all four, [`SearchPhase`]); a round phase left
    /// out gives its budget to the others. The initial design (heuristic, Hägglund, Latin hypercube) always
    /// runs; with no phase the rest of the budget is filled with space-filling points.
    pub phases: Option<Vec<SearchPhase>>,
    /// The model the cone programs' steps come from (default `gp`); see [`QpModel`].
    pub qp_model: Option<QpModel>,
}

/// Where the `qp` phase's trust-region steps come from (`[optimize] qp_model`,
/// `--qp-model`). README "Quality of the search" compares the three on three loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpModel {
    /// Least-squares quadratics of `ln` ISE ratio and `ln` reversal rate on the 15
    /// evaluations nearest the incumbent, in a clarabel cone program (the default until
    /// the forty-second session).
    Quadratic,
    /// Gaussian-process surrogates of the same two objectives on the 40 nearest
    /// evaluations (hyperparameters by argmin's Nelder-Mead on the marginal likelihood);
    /// the cone program takes the posterior mean's second-order Taylor model at the
    /// incumbent, and its step is kept 3 % in amplitude from the amplitudes evaluated at
    /// its pair (the default).
    #[default]
    Gp,
    /// No model, the peer the two are judged against: a uniform draw from the same trust
    /// region (rounded to integer `tau`, `hk`); no cone program.
    Random,
}

impl QpModel {
    /// Every model.
    pub const ALL: [QpModel; 3] = [QpModel::Quadratic, QpModel::Gp, QpModel::Random];

    /// The name used in problem files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            QpModel::Quadratic => "quadratic",
            QpModel::Gp => "gp",
            QpModel::Random => "random",
        }
    }

    /// Parse a name (surrounding blanks ignored).
    pub fn parse(s: &str) -> Option<QpModel> {
        let s = s.trim();
        QpModel::ALL.into_iter().find(|p| p.name() == s)
    }
}

/// One phase of the optimiser's search rounds (`[optimize] phases`, `--phases`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchPhase {
    /// argmin's Brent on `ln a` at the incumbent's `(tau, hk)`, one per Chebyshev weight.
    Brent,
    /// clarabel cone programs (Chebyshev scalarisation of local quadratic models and the exact energy, in a trust region), one per weight.
    Qp,
    /// Neighbourhood refinement of the front (amplitude +-10 %, tau +-1, hk +-1).
    Refine,
    /// argmin's Nelder-Mead fits of the Gaussian-process surrogates' hyperparameters on
    /// their marginal likelihood (`qp_model = "gp"`); switched off, the surrogates keep
    /// their starting hyperparameters. It spends no evaluations: off, it changes only the
    /// cone programs' steps. With `fit` and `brent` off, argmin does no work in the search.
    Fit,
}

impl SearchPhase {
    /// Every phase: the three round phases in the order a round runs them, then the
    /// surrogates' fits (run inside the `qp` phase).
    pub const ALL: [SearchPhase; 4] = [
        SearchPhase::Brent,
        SearchPhase::Qp,
        SearchPhase::Refine,
        SearchPhase::Fit,
    ];

    /// The name used in problem files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SearchPhase::Brent => "brent",
            SearchPhase::Qp => "qp",
            SearchPhase::Refine => "refine",
            SearchPhase::Fit => "fit",
        }
    }

    /// Parse a name (surrounding blanks ignored).
    pub fn parse(s: &str) -> Option<SearchPhase> {
        let s = s.trim();
        SearchPhase::ALL.into_iter().find(|p| p.name() == s)
    }
}
