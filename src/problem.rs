//! Problem files: the serde schema of a loop (unchecked), and its validation into a typed,
//! checked [`LoopConfig`] that the simulator accepts.
//!
//! Units: valve signals (controller output, compensated output, stem) in % of span; time in
//! the problem's `timing.time_unit` (seconds unless stated); the process variable in the
//! process's own engineering unit. `tau` and `hk` are whole numbers of samples.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{FieldIssue, ProblemError, SampleTimeError, ValueError};
use crate::linear::Lti;

/// Default stiction cutoff (% of span) below which the paper's logic switch applies no pulses.
pub const DEFAULT_CUTOFF: f64 = 0.5;

/// Unit of time used throughout one problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TimeUnit {
    /// Seconds.
    #[default]
    S,
    /// Minutes.
    Min,
    /// Hours.
    H,
}

impl TimeUnit {
    /// Seconds in one unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Min => 60.0,
            TimeUnit::H => 3600.0,
        }
    }
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::S => "s",
            TimeUnit::Min => "min",
            TimeUnit::H => "h",
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Unchecked schema
// ---------------------------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------------------------
// Checked configuration
// ---------------------------------------------------------------------------------------------

/// Validated timing, in samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// Sampling time (time units).
    pub h: f64,
    /// Number of samples.
    pub n_steps: usize,
    /// First sample with the knocker on.
    pub k_on: usize,
    /// First scored sample (`k_on` + settling samples).
    pub k_score: usize,
    /// Time unit.
    pub time_unit: TimeUnit,
}

impl Timing {
    /// Length of the scoring window in hours.
    pub fn window_hours(&self) -> f64 {
        (self.n_steps - self.k_score) as f64 * self.h * self.time_unit.seconds() / 3600.0
    }
}

/// Validated process.
#[derive(Debug, Clone)]
pub enum ProcessConfig {
    /// Discretised LTI process.
    Lti(Lti),
    /// The CSTR.
    Cstr(CstrParams),
}

/// Validated PI controller.
#[derive(Debug, Clone, PartialEq)]
pub struct PiConfig {
    /// Gain, > 0.
    pub kc: f64,
    /// Integral time, `None` for P-only.
    pub ti: Option<f64>,
    /// Action.
    pub action: Action,
    /// Bias (%).
    pub bias: f64,
    /// Output limits (%).
    pub op_min: f64,
    /// Output limits (%).
    pub op_max: f64,
    /// Anti-windup.
    pub anti_windup: AntiWindup,
    /// Tracking time (time units) for back-calculation.
    pub tt: f64,
    /// Discretisation of the integral.
    pub integration: Integration,
}

/// Validated valve model.
#[derive(Debug, Clone, PartialEq)]
pub enum ValveConfig {
    /// No stiction.
    Linear,
    /// Eq 1.
    OneParameter {
        /// Band.
        d: f64,
    },
    /// Eq 4.
    Asymmetric {
        /// Up band.
        d_up: f64,
        /// Down band.
        d_down: f64,
    },
    /// Time/stroke varying eq 1.
    TimeVarying {
        /// Base band.
        d0: f64,
        /// Drift per time unit.
        drift: f64,
        /// Schedule (sorted by t).
        schedule: Vec<[f64; 2]>,
        /// Stroke profile (sorted by x).
        stroke: Vec<[f64; 2]>,
    },
    /// Kano S/J model.
    Kano {
        /// S.
        s: f64,
        /// J.
        j: f64,
    },
    /// Physical model.
    Physical(PhysicalValveParams),
}

/// Parameters of the physical valve (eqs 2-3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicalValveParams {
    /// Mass (kg).
    pub m: f64,
    /// Spring (N/m).
    pub k: f64,
    /// Diaphragm area (m^2).
    pub sa: f64,
    /// Viscous friction.
    pub fv: f64,
    /// Static friction.
    pub fs: f64,
    /// Coulomb friction.
    pub fc: f64,
    /// Stribeck velocity.
    pub vs: f64,
    /// Stribeck exponent.
    pub delta: f64,
    /// Sub-steps per sample.
    pub substeps: u32,
}

impl ValveConfig {
    /// The band a user would call "the stiction" of this valve (% of span): `d` for eq 1,
    /// the larger band for eq 4, the largest band seen for a varying band, `S` for Kano, and
    /// for the physical valve `(Fs + Fc) / Sa`: the change of input a reversal needs to break
    /// away (the net force goes from about `+Fc`, where the stem stopped, to `-Fs`).
    pub fn nominal_band(&self) -> f64 {
        match self {
            ValveConfig::Linear => 0.0,
            ValveConfig::OneParameter { d } => *d,
            ValveConfig::Asymmetric { d_up, d_down } => d_up.max(*d_down),
            ValveConfig::TimeVarying {
                d0,
                schedule,
                stroke,
                ..
            } => {
                let mut m = *d0;
                for p in schedule.iter().chain(stroke.iter()) {
                    m = m.max(p[1]);
                }
                m
            }
            ValveConfig::Kano { s, .. } => *s,
            ValveConfig::Physical(p) => (p.fs + p.fc) / p.sa,
        }
    }

    /// The same valve with every band (or friction force) multiplied by `k > 0`.
    pub fn scaled(&self, k: f64) -> ValveConfig {
        match self {
            ValveConfig::Linear => ValveConfig::Linear,
            ValveConfig::OneParameter { d } => ValveConfig::OneParameter { d: d * k },
            ValveConfig::Asymmetric { d_up, d_down } => ValveConfig::Asymmetric {
                d_up: d_up * k,
                d_down: d_down * k,
            },
            ValveConfig::TimeVarying {
                d0,
                drift,
                schedule,
                stroke,
            } => ValveConfig::TimeVarying {
                d0: d0 * k,
                drift: drift * k,
                schedule: schedule.iter().map(|p| [p[0], p[1] * k]).collect(),
                stroke: stroke.iter().map(|p| [p[0], p[1] * k]).collect(),
            },
            ValveConfig::Kano { s, j } => ValveConfig::Kano { s: s * k, j: j * k },
            ValveConfig::Physical(p) => ValveConfig::Physical(PhysicalValveParams {
                fs: p.fs * k,
                fc: p.fc * k,
                ..*p
            }),
        }
    }

    /// The asymmetric variant of an eq 1 valve: `d_up = d`, `d_down = 0.9 d` (the paper's
    /// 4% / 3.6% ratio). None for other models.
    pub fn asymmetric_variant(&self) -> Option<ValveConfig> {
        match self {
            ValveConfig::OneParameter { d } => Some(ValveConfig::Asymmetric {
                d_up: *d,
                d_down: 0.9 * d,
            }),
            _ => None,
        }
    }

    /// Short description.
    pub fn describe(&self) -> String {
        match self {
            ValveConfig::Linear => "linear (no stiction)".into(),
            ValveConfig::OneParameter { d } => format!("one-parameter stiction (eq 1), d = {d}%"),
            ValveConfig::Asymmetric { d_up, d_down } => {
                format!("asymmetric stiction (eq 4), d_up = {d_up}%, d_down = {d_down}%")
            }
            ValveConfig::TimeVarying {
                d0,
                drift,
                schedule,
                stroke,
            } => format!(
                "time-varying eq 1: d0 = {d0}%, drift = {drift}%/time unit, {} schedule points, {} stroke points",
                schedule.len(),
                stroke.len()
            ),
            ValveConfig::Kano { s, j } => format!("Kano S/J model, S = {s}%, J = {j}%"),
            ValveConfig::Physical(p) => format!(
                "physical valve (eqs 2-3): m = {} kg, k = {} N/m, Sa = {} m2, Fv = {}, Fs = {} N, Fc = {} N, vs = {}, delta = {}, {} sub-steps",
                p.m, p.k, p.sa, p.fv, p.fs, p.fc, p.vs, p.delta, p.substeps
            ),
        }
    }
}

/// A knocker setting: amplitude in %, width and period in whole samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KnockerSetting {
    /// Amplitude `a` (% of span), >= 0.
    pub a: f64,
    /// Pulse width `tau` (samples), >= 1.
    pub tau: u32,
    /// Period `hk` (samples), > `tau`.
    pub hk: u32,
}

impl KnockerSetting {
    /// Check a setting: finite `a` in `[0, 100]` (% of span), `1 <= tau < hk`.
    pub fn new(a: f64, tau: u32, hk: u32) -> Result<Self, ValueError> {
        if !a.is_finite() || !(0.0..=100.0).contains(&a) {
            return Err(ValueError::new(
                "a",
                format!(
                    "must be a finite amplitude in [0, 100] (% of span; larger pulses are clipped to the output range, so their energy would be misreported), got {a}"
                ),
            ));
        }
        if tau < 1 {
            return Err(ValueError::new(
                "tau",
                format!("must be at least 1 sample, got {tau}"),
            ));
        }
        if tau >= hk {
            return Err(ValueError::new(
                "tau",
                format!(
                    "must be shorter than hk (tau < hk), got tau = {tau} samples, hk = {hk} samples"
                ),
            ));
        }
        Ok(KnockerSetting { a, tau, hk })
    }

    /// Pulse energy `a * tau` in % x time units.
    pub fn energy(&self, h: f64) -> f64 {
        self.a * self.tau as f64 * h
    }
}

/// Validated knocker configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct KnockerConfig {
    /// Setting from the file (None = no knocker in the file).
    pub setting: Option<KnockerSetting>,
    /// Slope window (samples, 2..=64).
    pub slope_window: u32,
    /// Stiction estimate the logic switch and heuristic use (%).
    pub d_estimate: f64,
    /// Cutoff (%).
    pub cutoff: f64,
}

impl KnockerConfig {
    /// Whether the paper's logic switch lets pulses through (`d_estimate >= cutoff`).
    pub fn switch_on(&self) -> bool {
        self.d_estimate >= self.cutoff
    }
}

/// Validated disturbance (times in samples or time units as noted).
#[derive(Debug, Clone, PartialEq)]
pub enum Disturbance {
    /// Step at sample `k`.
    Step {
        /// Entry.
        at: DisturbanceEntry,
        /// First sample affected.
        k: usize,
        /// Size.
        magnitude: f64,
    },
    /// Sine.
    Sine {
        /// Entry.
        at: DisturbanceEntry,
        /// Amplitude.
        amplitude: f64,
        /// Period (time units).
        period: f64,
        /// Phase (rad).
        phase: f64,
        /// Start (time units).
        start: f64,
    },
    /// AR(1).
    Ar1 {
        /// Entry.
        at: DisturbanceEntry,
        /// Std.
        std: f64,
        /// Correlation time.
        tc: f64,
    },
}

/// A validated loop problem, ready to simulate.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// The `[optimize]` section as written (checked by `optimize::OptimizeConfig::check`).
    pub optimize: Option<RawOptimize>,
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Timing.
    pub timing: Timing,
    /// Process.
    pub process: ProcessConfig,
    /// PV operating value.
    pub y0: f64,
    /// Valve operating point (%).
    pub u0: f64,
    /// PV unit.
    pub pv_unit: String,
    /// Controller.
    pub controller: PiConfig,
    /// Valve.
    pub valve: ValveConfig,
    /// Knocker.
    pub knocker: KnockerConfig,
    /// Initial set point.
    pub sp0: f64,
    /// Set point steps `(sample, value)` sorted.
    pub sp_steps: Vec<(usize, f64)>,
    /// Disturbances.
    pub disturbances: Vec<Disturbance>,
    /// Noise std.
    pub noise_std: f64,
    /// Seed.
    pub seed: u64,
    /// Minimum stem move (%).
    pub min_move: f64,
    /// Divergence bound on `|pv - y0|`.
    pub divergence_limit: f64,
}

impl LoopConfig {
    /// Convert a time in the problem's unit to whole samples, if it is a whole multiple of h.
    pub fn samples_of(&self, t: f64) -> Result<u32, SampleTimeError> {
        whole_samples(t, self.timing.h).and_then(|n| {
            u32::try_from(n)
                .map_err(|_| SampleTimeError(format!("{t} is {n} samples, more than 2^32")))
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------------

struct Checker {
    issues: Vec<FieldIssue>,
}

impl Checker {
    fn push(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.issues.push(FieldIssue {
            field: field.into(),
            message: message.into(),
        });
    }
    /// Finite and within `[lo, hi]`; returns whether it passed.
    fn range(&mut self, field: &str, v: f64, lo: f64, hi: f64, what: &str) -> bool {
        if !v.is_finite() {
            self.push(field, format!("must be a finite number ({what}), got {v}"));
            false
        } else if v < lo || v > hi {
            self.push(field, format!("must be in [{lo}, {hi}] ({what}), got {v}"));
            false
        } else {
            true
        }
    }
    fn positive(&mut self, field: &str, v: f64, what: &str) -> bool {
        if !v.is_finite() || v <= 0.0 {
            self.push(
                field,
                format!("must be a finite number > 0 ({what}), got {v}"),
            );
            false
        } else {
            true
        }
    }
    fn nonneg(&mut self, field: &str, v: f64, what: &str) -> bool {
        if !v.is_finite() || v < 0.0 {
            self.push(
                field,
                format!("must be a finite number >= 0 ({what}), got {v}"),
            );
            false
        } else {
            true
        }
    }
}

/// `t / h` as a whole number of samples, or an error saying it is not one.
pub fn whole_samples(t: f64, h: f64) -> Result<u64, SampleTimeError> {
    if !t.is_finite() || t < 0.0 {
        return Err(SampleTimeError(format!(
            "must be a finite time >= 0, got {t}"
        )));
    }
    let n = t / h;
    let r = n.round();
    if (n - r).abs() > 1e-6 * r.max(1.0) {
        return Err(SampleTimeError(format!(
            "must be a whole multiple of the sampling time h = {h}, got {t} ({n:.4} samples)"
        )));
    }
    if r > 1e12 {
        return Err(SampleTimeError(format!("{t} is {r} samples, too many")));
    }
    Ok(r as u64)
}

fn check_points(c: &mut Checker, field: &str, pts: &[[f64; 2]], lo_x: f64) -> Vec<[f64; 2]> {
    let mut ok = true;
    for (i, p) in pts.iter().enumerate() {
        if !p[0].is_finite() || p[0] < lo_x {
            c.push(
                format!("{field}[{i}][0]"),
                format!("must be a finite number >= {lo_x}, got {}", p[0]),
            );
            ok = false;
        }
        if !p[1].is_finite() || p[1] < 0.0 || p[1] > 100.0 {
            c.push(
                format!("{field}[{i}][1]"),
                format!("band must be in [0, 100] (% of span), got {}", p[1]),
            );
            ok = false;
        }
        if i > 0 && p[0] <= pts[i - 1][0] {
            c.push(
                format!("{field}[{i}][0]"),
                format!(
                    "points must be strictly increasing in their first value, got {} after {}",
                    p[0],
                    pts[i - 1][0]
                ),
            );
            ok = false;
        }
    }
    if ok { pts.to_vec() } else { Vec::new() }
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

    /// Validate into a [`LoopConfig`]; every rejected field is reported at once.
    pub fn check(&self, path: &Path) -> Result<LoopConfig, ProblemError> {
        let mut c = Checker { issues: Vec::new() };
        let cfg = self.check_inner(&mut c);
        match cfg {
            Some(cfg) if c.issues.is_empty() => Ok(cfg),
            _ => Err(ProblemError::Invalid {
                path: path.to_path_buf(),
                issues: c.issues,
            }),
        }
    }

    fn check_inner(&self, c: &mut Checker) -> Option<LoopConfig> {
        // --- timing
        let t = &self.timing;
        let h_ok = c.positive("timing.h", t.h, "sampling time, time units");
        let mut n_steps = 0usize;
        let mut k_on = 0usize;
        let mut k_settle = 0usize;
        if h_ok {
            match whole_samples(t.duration, t.h) {
                Ok(n) if n >= 10 => n_steps = n as usize,
                Ok(n) => c.push(
                    "timing.duration",
                    format!("must be at least 10 samples, got {n}"),
                ),
                Err(e) => c.push("timing.duration", e),
            }
            if n_steps > 200_000_000 {
                c.push(
                    "timing.duration",
                    format!("at most 200,000,000 samples per rollout, got {n_steps}"),
                );
                n_steps = 0;
            }
            match whole_samples(t.knocker_on, t.h) {
                Ok(n) => k_on = n as usize,
                Err(e) => c.push("timing.knocker_on", e),
            }
            match whole_samples(t.settle, t.h) {
                Ok(n) => k_settle = n as usize,
                Err(e) => c.push("timing.settle", e),
            }
            if n_steps > 0 && k_on + k_settle + 1 >= n_steps {
                c.push(
                    "timing.knocker_on",
                    format!(
                        "knocker_on + settle ({} samples) must leave at least 2 scored samples before duration ({} samples)",
                        k_on + k_settle,
                        n_steps
                    ),
                );
            }
        }
        let h = t.h;
        let unit = t.time_unit;

        // --- process
        let (process, u0, y0, pv_unit) = match &self.process {
            RawProcess::Lti {
                num,
                den,
                dead_time,
                u0,
                y0,
                pv_unit,
            } => {
                c.range("process.u0", *u0, 0.0, 100.0, "% of span");
                c.range("process.y0", *y0, -1e12, 1e12, "PV units");
                let dt_ok = c.nonneg("process.dead_time", *dead_time, "time units");
                let lti = if h_ok && dt_ok {
                    match Lti::from_tf(num, den, *dead_time, h) {
                        Ok(l) => Some(l),
                        Err((field, msg)) => {
                            c.push(format!("process.{field}"), msg);
                            None
                        }
                    }
                } else {
                    None
                };
                (
                    lti.map(ProcessConfig::Lti),
                    *u0,
                    *y0,
                    pv_unit.clone().unwrap_or_default(),
                )
            }
            RawProcess::Cstr {
                coolant_span,
                kv,
                substeps,
                ca0,
                t0,
            } => {
                let mut p = CstrParams::luyben();
                c.positive("process.coolant_span", *coolant_span, "ft3/h at 100% stem");
                c.range("process.kv", *kv, 0.0, 1e6, "level controller gain, 1/h");
                if *substeps < 1 || *substeps > 10_000 {
                    c.push(
                        "process.substeps",
                        format!("must be in [1, 10000] RK4 sub-steps per sample, got {substeps}"),
                    );
                }
                if let Some(v) = ca0 {
                    c.positive("process.ca0", *v, "mol/ft3");
                    p.ca0 = *v;
                }
                if let Some(v) = t0 {
                    c.positive("process.t0", *v, "°R");
                    p.t0 = *v;
                }
                p.coolant_span = *coolant_span;
                p.kv = *kv;
                p.substeps = (*substeps).max(1);
                p.dt_h = h * unit.seconds() / 3600.0;
                let u0 = 100.0 * p.fjs / coolant_span.max(1e-12);
                if h_ok && u0 > 100.0 {
                    c.push(
                        "process.coolant_span",
                        format!(
                            "the steady coolant flow {} ft3/h must fit in the span, got span {}",
                            p.fjs, coolant_span
                        ),
                    );
                }
                (Some(ProcessConfig::Cstr(p)), u0, p.ts, "°R".to_string())
            }
        };

        // --- controller
        let k = &self.controller;
        c.positive(
            "controller.kc",
            k.kc,
            "% per PV unit; the sign comes from `action`",
        );
        if let Some(ti) = k.ti {
            c.positive("controller.ti", ti, "integral time, time units");
        }
        let op_min = k.op_min.unwrap_or(0.0);
        let op_max = k.op_max.unwrap_or(100.0);
        c.range("controller.op_min", op_min, -1e6, 1e6, "% of span");
        c.range("controller.op_max", op_max, -1e6, 1e6, "% of span");
        if op_min >= op_max {
            c.push(
                "controller.op_max",
                format!("must be greater than op_min ({op_min}), got {op_max}"),
            );
        }
        let bias = k.bias.unwrap_or(u0);
        c.range(
            "controller.bias",
            bias,
            op_min,
            op_max,
            "% of span, within the output limits",
        );
        let tt = match (k.anti_windup, k.tt, k.ti) {
            (AntiWindup::BackCalculation, Some(tt), _) => {
                c.positive("controller.tt", tt, "tracking time, time units");
                tt
            }
            (AntiWindup::BackCalculation, None, Some(ti)) => ti.max(h),
            _ => 1.0,
        };
        if k.anti_windup == AntiWindup::BackCalculation && k.ti.is_none() {
            c.push(
                "controller.anti_windup",
                "back_calculation needs an integral time `ti` (a P-only controller has no integral to wind up)",
            );
        }
        let controller = PiConfig {
            kc: k.kc,
            ti: k.ti,
            action: k.action,
            bias,
            op_min,
            op_max,
            anti_windup: k.anti_windup,
            tt,
            integration: k.integration,
        };

        // --- valve
        let band = |c: &mut Checker, f: &str, v: f64| c.range(f, v, 0.0, 100.0, "% of span");
        let valve = match &self.valve {
            RawValve::Linear => ValveConfig::Linear,
            RawValve::OneParameter { d } => {
                band(c, "valve.d", *d);
                ValveConfig::OneParameter { d: *d }
            }
            RawValve::Asymmetric { d_up, d_down } => {
                band(c, "valve.d_up", *d_up);
                band(c, "valve.d_down", *d_down);
                ValveConfig::Asymmetric {
                    d_up: *d_up,
                    d_down: *d_down,
                }
            }
            RawValve::TimeVarying {
                d0,
                drift,
                schedule,
                stroke,
            } => {
                let d0v = d0.unwrap_or(0.0);
                band(c, "valve.d0", d0v);
                c.range("valve.drift", *drift, -1e6, 1e6, "% per time unit");
                if d0.is_none() && schedule.is_empty() && stroke.is_empty() {
                    c.push(
                        "valve.d0",
                        "time_varying needs a band: give d0, a schedule [[t, d], ...] or a stroke profile [[x, d], ...]",
                    );
                }
                if !schedule.is_empty() && !stroke.is_empty() {
                    c.push(
                        "valve.stroke",
                        "give either a time schedule or a stroke profile, not both",
                    );
                }
                let schedule = check_points(c, "valve.schedule", schedule, 0.0);
                let stroke = check_points(c, "valve.stroke", stroke, -1e6);
                ValveConfig::TimeVarying {
                    d0: d0v,
                    drift: *drift,
                    schedule,
                    stroke,
                }
            }
            RawValve::Kano { s, j } => {
                band(c, "valve.s", *s);
                band(c, "valve.j", *j);
                ValveConfig::Kano { s: *s, j: *j }
            }
            RawValve::Physical {
                m,
                k,
                sa,
                fv,
                fs,
                fc,
                vs,
                delta,
                substeps,
            } => {
                c.positive("valve.m", *m, "stem mass, kg");
                c.positive("valve.k", *k, "spring constant, N/m");
                c.positive("valve.sa", *sa, "diaphragm area, m2");
                c.nonneg("valve.fv", *fv, "viscous friction, N s/m");
                c.nonneg("valve.fs", *fs, "static friction, N");
                c.nonneg("valve.fc", *fc, "Coulomb friction, N");
                if fc > fs {
                    c.push(
                        "valve.fc",
                        format!(
                            "Coulomb friction must not exceed static friction fs = {fs}, got {fc}"
                        ),
                    );
                }
                c.positive("valve.vs", *vs, "Stribeck velocity");
                c.range("valve.delta", *delta, 0.1, 10.0, "Stribeck exponent");
                if *substeps < 1 || *substeps > 100_000 {
                    c.push(
                        "valve.substeps",
                        format!("must be in [1, 100000] sub-steps per sample, got {substeps}"),
                    );
                }
                let p = PhysicalValveParams {
                    m: *m,
                    k: *k,
                    sa: *sa,
                    fv: *fv,
                    fs: *fs,
                    fc: *fc,
                    vs: *vs,
                    delta: *delta,
                    substeps: (*substeps).max(1),
                };
                // Explicit stability of the sub-step integration: omega * dt must be small.
                if h_ok && p.m > 0.0 && p.k > 0.0 {
                    let dt = h * unit.seconds() / p.substeps as f64;
                    let w = (p.k / p.m).sqrt();
                    let damp = p.fv / p.m;
                    if w * dt > 0.2 || damp * dt > 0.5 {
                        c.push(
                            "valve.substeps",
                            format!(
                                "too few sub-steps: the stem's natural frequency {w:.3} rad/s needs dt <= {:.3e} s, got {dt:.3e} s; raise substeps to at least {}",
                                0.2 / w,
                                ((h * unit.seconds()) * w / 0.2).ceil() as u64
                            ),
                        );
                    }
                }
                ValveConfig::Physical(p)
            }
        };

        // --- knocker
        let raw_k = self.knocker.clone().unwrap_or_default();
        let mut setting = None;
        if self.knocker.is_some() {
            let tau = samples_field(c, h_ok, h, "knocker.tau", raw_k.tau, raw_k.tau_samples);
            let hk = samples_field(c, h_ok, h, "knocker.hk", raw_k.hk, raw_k.hk_samples);
            c.range(
                "knocker.a",
                raw_k.a,
                0.0,
                100.0,
                "pulse amplitude, % of span",
            );
            if let (Some(tau), Some(hk)) = (tau, hk) {
                // `a` is reported above; here only the tau/hk relation.
                match KnockerSetting::new(0.0, tau, hk) {
                    Ok(_) if raw_k.a.is_finite() && raw_k.a >= 0.0 => {
                        setting = Some(KnockerSetting {
                            a: raw_k.a,
                            tau,
                            hk,
                        })
                    }
                    Ok(_) => {}
                    Err(e) => c.push(format!("knocker.{}", e.field), e.message),
                }
            }
        }
        let slope_window = raw_k.slope_window.unwrap_or(5);
        if !(2..=64).contains(&slope_window) {
            c.push(
                "knocker.slope_window",
                format!("must be in [2, 64] samples, got {slope_window}"),
            );
        }
        let d_estimate = raw_k.d_estimate.unwrap_or_else(|| valve.nominal_band());
        band(c, "knocker.d_estimate", d_estimate);
        let cutoff = raw_k.cutoff.unwrap_or(DEFAULT_CUTOFF);
        band(c, "knocker.cutoff", cutoff);
        let knocker = KnockerConfig {
            setting,
            slope_window,
            d_estimate,
            cutoff,
        };

        // --- set point
        let sp = self.setpoint.clone().unwrap_or_default();
        let sp0 = sp.value.unwrap_or(y0);
        c.range("setpoint.value", sp0, -1e12, 1e12, "PV units");
        let mut sp_steps = Vec::new();
        for (i, s) in sp.steps.iter().enumerate() {
            let f = format!("setpoint.steps[{i}].t");
            c.range(
                &format!("setpoint.steps[{i}].value"),
                s.value,
                -1e12,
                1e12,
                "PV units",
            );
            if h_ok {
                match whole_samples(s.t, h) {
                    Ok(k) => {
                        if let Some(&(prev, _)) = sp_steps.last()
                            && (k as usize) <= prev
                        {
                            c.push(&f, "set point steps must be in increasing time order");
                        }
                        sp_steps.push((k as usize, s.value));
                    }
                    Err(e) => c.push(&f, e),
                }
            }
        }

        // --- disturbances
        let mut disturbances = Vec::new();
        for (i, d) in self.disturbances.iter().enumerate() {
            let p = format!("disturbances[{i}]");
            match d {
                RawDisturbance::Step { at, t, magnitude } => {
                    c.range(&format!("{p}.magnitude"), *magnitude, -1e9, 1e9, "size");
                    if h_ok {
                        match whole_samples(*t, h) {
                            Ok(k) => disturbances.push(Disturbance::Step {
                                at: *at,
                                k: k as usize,
                                magnitude: *magnitude,
                            }),
                            Err(e) => c.push(format!("{p}.t"), e),
                        }
                    }
                }
                RawDisturbance::Sine {
                    at,
                    amplitude,
                    period,
                    phase,
                    start,
                } => {
                    c.range(&format!("{p}.amplitude"), *amplitude, -1e9, 1e9, "size");
                    c.positive(&format!("{p}.period"), *period, "time units");
                    c.range(&format!("{p}.phase"), *phase, -1e3, 1e3, "rad");
                    c.nonneg(&format!("{p}.start"), *start, "time units");
                    disturbances.push(Disturbance::Sine {
                        at: *at,
                        amplitude: *amplitude,
                        period: *period,
                        phase: *phase,
                        start: *start,
                    });
                }
                RawDisturbance::Ar1 { at, std, tc } => {
                    c.nonneg(&format!("{p}.std"), *std, "standard deviation");
                    c.positive(&format!("{p}.tc"), *tc, "correlation time, time units");
                    disturbances.push(Disturbance::Ar1 {
                        at: *at,
                        std: *std,
                        tc: *tc,
                    });
                }
            }
        }

        // --- noise and metrics
        let noise = self.noise.clone().unwrap_or_default();
        c.nonneg("noise.std", noise.std, "PV units");
        let m = self.metrics.clone().unwrap_or_default();
        let min_move = m.min_move.unwrap_or(0.0);
        c.range("metrics.min_move", min_move, 0.0, 100.0, "% of span");
        let divergence_limit = m.divergence_limit.unwrap_or(1e6);
        c.positive("metrics.divergence_limit", divergence_limit, "PV units");

        let timing = Timing {
            h,
            n_steps,
            k_on,
            k_score: k_on + k_settle,
            time_unit: unit,
        };
        Some(LoopConfig {
            optimize: self.optimize.clone(),
            name: self.name.clone().unwrap_or_else(|| "loop".into()),
            description: self.description.clone().unwrap_or_default(),
            timing,
            process: process?,
            y0,
            u0,
            pv_unit,
            controller,
            valve,
            knocker,
            sp0,
            sp_steps,
            disturbances,
            noise_std: noise.std,
            seed: noise.seed,
            min_move,
            divergence_limit,
        })
    }
}

fn samples_field(
    c: &mut Checker,
    h_ok: bool,
    h: f64,
    field: &str,
    time: Option<f64>,
    samples: Option<u32>,
) -> Option<u32> {
    match (time, samples) {
        (Some(_), Some(_)) => {
            c.push(
                field,
                format!("give either {field} (time units) or {field}_samples, not both"),
            );
            None
        }
        (None, None) => {
            c.push(
                field,
                format!("missing: give {field} (time units, a multiple of h) or {field}_samples"),
            );
            None
        }
        (None, Some(n)) => Some(n),
        (Some(t), None) => {
            if !h_ok {
                return None;
            }
            match whole_samples(t, h) {
                Ok(n) if n <= u32::MAX as u64 => Some(n as u32),
                Ok(n) => {
                    c.push(field, format!("{n} samples is too many"));
                    None
                }
                Err(e) => {
                    c.push(field, e);
                    None
                }
            }
        }
    }
}

/// Read, parse and validate a problem file.
pub fn load(path: impl AsRef<Path>) -> Result<LoopConfig, ProblemError> {
    let path = path.as_ref();
    ProblemFile::read(path)?.check(path)
}

/// Parse and validate problem text held in memory.
pub fn parse_str(text: &str) -> Result<LoopConfig, ProblemError> {
    let p = PathBuf::from("<memory>");
    ProblemFile::from_toml(text, &p)?.check(&p)
}

/// Parameters of Luyben's jacketed CSTR (paper Table 4), with the level P controller
/// `F = Fs - Kv (Vs - V)` and the coolant valve mapping `Fj = coolant_span * stem / 100`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CstrParams {
    /// Steady holdup (ft3).
    pub vs: f64,
    /// Jacket volume (ft3).
    pub vj: f64,
    /// Steady concentration (mol/ft3).
    pub cas: f64,
    /// Feed concentration (mol/ft3).
    pub ca0: f64,
    /// Feed temperature (°R).
    pub t0: f64,
    /// Steady reactor temperature (°R).
    pub ts: f64,
    /// Coolant inlet temperature (°R).
    pub tj0: f64,
    /// Steady jacket temperature (°R).
    pub tjs: f64,
    /// Feed flow (ft3/h).
    pub f0: f64,
    /// Steady coolant flow (ft3/h).
    pub fjs: f64,
    /// Activation energy (Btu/mol).
    pub e: f64,
    /// Pre-exponential factor (1/h).
    pub k0: f64,
    /// Heat of reaction -dH (Btu/mol).
    pub neg_dh: f64,
    /// Gas constant (Btu/mol/°R).
    pub r: f64,
    /// Heat transfer coefficient (Btu/h/ft2/°R).
    pub u: f64,
    /// Area (ft2).
    pub area: f64,
    /// Reactor heat capacity (Btu/lbm/°R).
    pub cp: f64,
    /// Coolant heat capacity (Btu/lbm/°R).
    pub cj: f64,
    /// Coolant density (lbm/ft3).
    pub rhoj: f64,
    /// Reactor density (lbm/ft3).
    pub rho: f64,
    /// Level controller gain (1/h).
    pub kv: f64,
    /// Coolant flow at 100% stem (ft3/h).
    pub coolant_span: f64,
    /// RK4 sub-steps per sample.
    pub substeps: u32,
    /// Sampling time in hours.
    pub dt_h: f64,
}

impl CstrParams {
    /// Table 4 of the paper (Luyben's values), span 100 ft3/h, Kv = 10, 10 sub-steps, h = 0.01 h.
    pub fn luyben() -> Self {
        CstrParams {
            vs: 48.0,
            vj: 3.85,
            cas: 0.245,
            ca0: 0.5,
            t0: 530.0,
            ts: 600.0,
            tj0: 530.0,
            tjs: 594.6,
            f0: 40.0,
            fjs: 49.9,
            e: 30000.0,
            k0: 7.08e10,
            neg_dh: 30000.0,
            r: 1.99,
            u: 150.0,
            area: 250.0,
            cp: 0.75,
            cj: 1.0,
            rhoj: 62.3,
            rho: 50.0,
            kv: 10.0,
            coolant_span: 100.0,
            substeps: 10,
            dt_h: 0.01,
        }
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
    /// reported figures carry no selection bias; default the 32 seeds above the largest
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
}
