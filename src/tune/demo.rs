//! The demo: the whole framework on a bundled level loop, in seconds, and the one check a
//! simulation allows and a plant does not (the recommendation tried on the true loop).
//!
//! 1. Two hours of knocker-off "plant data" from the paper's level pilot plant with a 6 %
//!    band (`problems/level-d6.toml`), written as a historian CSV.
//! 2. [`crate::tune::run()`] on that CSV: estimate the band, identify the process, build the
//!    loop, optimise, validate, write the report.
//! 3. The recommendation re-simulated on the true loop, on the same hold-out seeds as the
//!    prediction and scored from the same point after switch-on over the same length; beside
//!    it the built loop at the estimated band alone (the prediction pools its band
//!    scenarios, the true loop has one band; what is left between the two is model error:
//!    estimated band and noise, FOPTD fit, identified PI); and the true loop's own single
//!    seed (the further gap is the noise of one window).

use std::path::{Path, PathBuf};

use crate::error::{DemoError, ValueError};
use crate::estimate::shape::LoopType;
use crate::estimate::workflow::DataSettings;
use crate::metrics::evaluate;
use crate::optimize::search::Costs;
use crate::output::write_atomic;
use crate::problem::{KnockerSetting, LoopConfig, ProblemFile};
use crate::sim::figure::trace_csv;
use crate::sim::{Exogenous, Trace, rollout};

use super::{TuneSettings, Tuned};

/// The bundled plant: the paper's level pilot plant with a 6% band.
pub const PLANT: &str = include_str!("../../problems/level-d6.toml");
/// Where [`PLANT`] comes from, as named in messages.
const PLANT_SOURCE: &str = "problems/level-d6.toml (bundled)";

/// Settings of the demo.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoSettings {
    /// Output directory (created): `plant-data.csv` and the tuning's files. Default
    /// `knockopt-demo`.
    pub out: PathBuf,
    /// Optimiser budget (evaluations). Default 300.
    pub budget: usize,
}

impl Default for DemoSettings {
    fn default() -> Self {
        Self {
            out: PathBuf::from("knockopt-demo"),
            budget: 300,
        }
    }
}

impl DemoSettings {
    /// The tuning the demo runs on `csv`: level loop, quality valued at 10 per hour of
    /// unit ISE ratio, 0.5 per 1,000 reversals.
    pub fn tune_settings(&self, csv: &Path) -> TuneSettings {
        TuneSettings {
            data: DataSettings {
                loop_type: LoopType::Level,
                ..DataSettings::new(csv)
            },
            costs: Costs {
                per_1000_reversals: 0.5,
                variability_per_hour: Some(10.0),
                max_reversals_per_hour: None,
                worst_band: false,
            },
            budget: self.budget,
            out: self.out.clone(),
            ..TuneSettings::new(csv)
        }
    }

    /// Refuses an empty output path; the budget is checked by the tuning.
    pub fn check(&self) -> Result<(), DemoError> {
        if self.out.as_os_str().is_empty() {
            return Err(ValueError::new("out", "must name a directory, got an empty path").into());
        }
        Ok(())
    }
}

/// The recommendation tried on the true loop.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueLoopCheck {
    /// What the setting is ("cost-weighted pick", "knee").
    pub role: String,
    /// Hold-out seeds of the prediction, reused on the true loop.
    pub seeds: usize,
    /// Pooled `ISE_knocker / ISE_PI` on the true loop over those seeds.
    pub ise_ratio: f64,
    /// The prediction's figure.
    pub predicted_ise_ratio: f64,
    /// Mean reversals per hour on the true loop.
    pub reversals_per_hour: f64,
    /// The prediction's figure.
    pub predicted_reversals_per_hour: f64,
    /// Seconds from the knocker's switch-on to the first scored sample, the prediction's
    /// (the switch-on transient counts the same in both).
    pub settle_seconds: f64,
    /// The built loop at the estimated band alone (the prediction pools its band
    /// scenarios), same seeds and window: pooled ISE ratio and mean reversals per hour.
    /// None when the tuning built no loop.
    pub model_at_band: Option<(f64, f64)>,
    /// The true loop's own seed.
    pub own_seed: u64,
    /// Its scored window (hours).
    pub own_window_hours: f64,
    /// `ISE_knocker / ISE_PI` on that one window.
    pub own_ise_ratio: f64,
    /// Reversals per hour on that one window.
    pub own_reversals_per_hour: f64,
}

/// A finished demo; `Display` is its account.
#[derive(Debug, Clone)]
pub struct Demo {
    /// The plant-data CSV written.
    pub csv: PathBuf,
    /// The tuning of it.
    pub tuned: Tuned,
    /// The recommendation on the true loop (None: nothing recommended).
    pub check: Option<TrueLoopCheck>,
    /// The command-line equivalent of the tuning, as printed.
    pub command: String,
}

/// Two hours of the sticky loop at h = 0.5 s, knocker off, as a historian would have it.
pub fn plant_data(s: &DemoSettings) -> Result<PathBuf, DemoError> {
    s.check()?;
    crate::output::create_dir(&s.out)?;
    let src = Path::new(PLANT_SOURCE);
    let mut raw = ProblemFile::from_toml(PLANT, src)?;
    raw.knocker = None;
    raw.timing.duration = 7200.0;
    raw.timing.knocker_on = 7000.0;
    let cfg = raw.check(src)?;
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr)?;
    let csv = s.out.join("plant-data.csv");
    write_atomic(&csv, trace_csv(&tr).as_bytes())?;
    Ok(csv)
}

/// The whole demo: [`plant_data`], the tuning, [`true_loop_check`].
pub fn run(s: &DemoSettings) -> Result<Demo, DemoError> {
    let csv = plant_data(s)?;
    let tuned = crate::tune::run(&s.tune_settings(&csv))?;
    let check = true_loop_check(&tuned)?;
    Ok(Demo {
        command: format!(
            "knockopt tune {} --loop-type level --variability-cost 10 --cost-per-1000-reversals 0.5",
            csv.display()
        ),
        csv,
        tuned,
        check,
    })
}

/// The tuning's recommendation on the true loop (`problems/level-d6.toml`) on the
/// optimiser's scored window.
pub fn true_loop_check(t: &Tuned) -> Result<Option<TrueLoopCheck>, DemoError> {
    let Some(p) = &t.pick else {
        return Ok(None);
    };
    let src = Path::new(PLANT_SOURCE);
    let mut tw: LoopConfig = ProblemFile::from_toml(PLANT, src)?.check(src)?;
    let s = KnockerSetting {
        a: p.a,
        tau: p.tau_samples,
        hk: p.hk_samples,
    };
    // Scored as the prediction was: from the same point after switch-on (the true file's
    // own settling time would count another stretch of the switch-on transient, which at an
    // ISE ratio near 0.01 is a large share of the knocker's ISE), over the same length.
    let window = |c: &mut LoopConfig| {
        if let Some(m) = &t.model {
            c.timing.k_score = c.timing.k_on + (m.timing.k_score - m.timing.k_on);
        }
        if let Some(n) = t.window_samples {
            c.timing.n_steps = c.timing.k_score + n;
        }
    };
    window(&mut tw);
    let pooled = |c: &LoopConfig| -> Result<(f64, f64), DemoError> {
        let (mut ik, mut ib, mut rev) = (0.0, 0.0, 0.0);
        for &seed in &t.holdout_seeds {
            let r = evaluate(c, &Exogenous::new(c, seed), Some(s))?;
            ik += r.knocker.ise;
            ib += r.baseline.ise;
            rev += r.knocker.reversals_per_hour;
        }
        Ok((ik / ib, rev / t.holdout_seeds.len().max(1) as f64))
    };
    let (ise_ratio, reversals_per_hour) = pooled(&tw)?;
    let model_at_band = match &t.model {
        Some(m) => {
            let mut m = m.clone();
            window(&mut m);
            Some(pooled(&m)?)
        }
        None => None,
    };
    let one = evaluate(&tw, &Exogenous::new(&tw, tw.seed), Some(s))?;
    Ok(Some(TrueLoopCheck {
        role: p.role.to_string(),
        seeds: t.holdout_seeds.len(),
        ise_ratio,
        predicted_ise_ratio: p.ise_ratio,
        reversals_per_hour,
        predicted_reversals_per_hour: p.reversals_per_hour,
        settle_seconds: (tw.timing.k_score - tw.timing.k_on) as f64
            * tw.timing.h
            * tw.timing.time_unit.seconds(),
        model_at_band,
        own_seed: tw.seed,
        own_window_hours: one.knocker.window_hours,
        own_ise_ratio: one.ise_ratio,
        own_reversals_per_hour: one.knocker.reversals_per_hour,
    }))
}

/// `r - 1` in whole per cent with its sign (`+0` for a change that rounds to none).
fn pct(r: f64) -> String {
    let p = (100.0 * (r - 1.0)).round();
    format!("{:+.0}", if p == 0.0 { 0.0 } else { p })
}

impl std::fmt::Display for Demo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "knockopt demo: level loop (K = -4.5, T = 80 s, PI Kc = 0.88, Ti = 72.46 s, true band 6%),\n\
             2 h of knocker-off data at h = 0.5 s in {}\n",
            self.csv.display()
        )?;
        writeln!(f, "$ {}\n", self.command)?;
        write!(f, "{}", self.tuned)?;
        if let Some(c) = &self.check {
            writeln!(
                f,
                "\ncheck on the true loop (problems/level-d6.toml), on the {} hold-out seeds of the prediction, scored as it was (from {} s after switch-on): the {} gives ISE_knocker/ISE_PI = {:.4} (predicted {:.4}: {} %) at {:.0} reversals/h (predicted {:.0}: {} %)",
                c.seeds,
                c.settle_seconds,
                c.role,
                c.ise_ratio,
                c.predicted_ise_ratio,
                pct(c.ise_ratio / c.predicted_ise_ratio),
                c.reversals_per_hour,
                c.predicted_reversals_per_hour,
                pct(c.reversals_per_hour / c.predicted_reversals_per_hour)
            )?;
            if let Some((ise, rev)) = c.model_at_band {
                writeln!(
                    f,
                    "  the built loop at the estimated band alone (the prediction pools its band scenarios; the true loop has one band), same seeds: {ise:.4} at {rev:.0} reversals/h; the true loop against it, {} % and {} %, is the built loop's error (estimated band and noise, fitted process, identified PI)",
                    pct(c.ise_ratio / ise),
                    pct(c.reversals_per_hour / rev)
                )?;
            }
            writeln!(
                f,
                "  on the true loop's own seed {} alone (one {:.2} h window): {:.4} at {:.0} reversals/h (noise of one window: {} % on the ISE ratio against the {}-seed figure)",
                c.own_seed,
                c.own_window_hours,
                c.own_ise_ratio,
                c.own_reversals_per_hour,
                pct(c.own_ise_ratio / c.ise_ratio),
                c.seeds
            )?;
        }
        Ok(())
    }
}
