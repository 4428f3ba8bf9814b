//! Problem files: the serde schema of a loop (unchecked), and its validation into a typed,
//! checked [`LoopConfig`] that the simulator accepts.
//!
//! Units: valve signals (controller output, compensated output, stem) in % of span; time in
//! the problem's `timing.time_unit` (seconds unless stated); the process variable in the
//! process's own engineering unit. `tau` and `hk` are whole numbers of samples.

//!
//! Layout: [`schema`] (the file as written, serde), `check` (one validation function per
//! section), `describe` (the checked loop in words), and here the checked types.

mod check;
mod describe;
pub mod schema;
pub mod seeds;

pub use check::whole_samples;
pub use schema::*;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ProblemError, SampleTimeError, ValueError};
use crate::linear::Lti;

/// Default stiction cutoff (% of span) below which the paper's logic switch applies no pulses.
pub const DEFAULT_CUTOFF: f64 = 0.5;

/// Largest controller gain `[controller] kc` accepted (% of span per PV unit). The
/// gains of the bundled loops are 0.1-10; a PV scaled in small units can need more, but
/// beyond 1e6 % per unit any error above 1e-4 units already slams the OP from one limit to
/// the other at every sample, which no real loop runs on (a gain of 1e300 was accepted
/// before, and simulated as such).
pub const MAX_KC: f64 = 1e6;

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
        if !Self::amplitude_valid(a) {
            return Err(ValueError::new(
                "a",
                format!(
                    "must be a finite amplitude in [0, 100] (% of span; larger pulses are clipped to the output range, so their energy would be misreported), got {}",
                    crate::fmt::Exact(a)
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

    /// Whether `a` is an amplitude [`KnockerSetting::new`] accepts: finite, in [0, 100] %
    /// of span.
    pub fn amplitude_valid(a: f64) -> bool {
        a.is_finite() && (0.0..=100.0).contains(&a)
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
