//! The windows of issue 17's simulated stick-slip study: one definition, included by path
//! in `examples/estimate_accuracy.rs` (`-- stick-slip`), `tests/estimate_accuracy.rs` and
//! `benches/estimate.rs`, so that the tests and the bench run the windows the study reports.
// Each includer uses part of it.
#![allow(dead_code)]

use std::path::Path;

use knockopt::estimate::data::LoopData;
use knockopt::problem::{
    DisturbanceEntry, ProblemFile, RawDisturbance, RawNoise, RawSetpoint, RawSetpointStep, RawValve,
};
use knockopt::sim::{Exogenous, Trace, rollout};

/// A study window: the kept samples and the simulated stem at them.
pub struct StudyWindow {
    /// Every `q`-th sample of the run's last 3/4 (as a historian keeps them).
    pub data: LoopData,
    /// The simulated stem at the same samples (% of span).
    pub stem: Vec<f64>,
}

/// `samples` kept samples of the bundled problem `file` (`problems/`) with the knocker off:
/// eq 1 band `d` (% of span), measurement noise `nx` times the file's with seed
/// `100 + seed`, an AR(1) load at the process input (std 2 %, correlation time 150 kept
/// samples), a set-point step of `sp_step` at 70 % of the run; the run is `4/3` of the
/// window at the full rate (`q` samples per kept one), the first quarter dropped.
/// The study's cases: `first-order.toml` (a flow loop) with `q` = 2 and a step of 0.4,
/// `level-d4.toml` with `q` = 4 and a step of 2.
pub fn study_window(
    file: &str,
    q: usize,
    sp_step: f64,
    d: f64,
    seed: u64,
    samples: usize,
    nx: f64,
) -> StudyWindow {
    study_window_valve(
        file,
        q,
        sp_step,
        RawValve::OneParameter { d },
        seed,
        samples,
        nx,
    )
}

/// [`study_window`] with any valve model in place of eq 1.
pub fn study_window_valve(
    file: &str,
    q: usize,
    sp_step: f64,
    valve: RawValve,
    seed: u64,
    samples: usize,
    nx: f64,
) -> StudyWindow {
    study_window_edited(file, q, sp_step, seed, samples, nx, |raw| raw.valve = valve)
}

/// The study's flow window (`first-order.toml`, `q` = 2, a set-point step of 0.4, 750
/// samples) with eq 1 band `d` under the PI tuning `kc`, `ti` (the tunings of
/// `estimate_accuracy -- stick-slip --tunings`).
pub fn flow_window_retuned(kc: f64, ti: f64, d: f64, seed: u64, nx: f64) -> StudyWindow {
    study_window_edited("first-order.toml", 2, 0.4, seed, 750, nx, |p| {
        p.valve = RawValve::OneParameter { d };
        p.controller.kc = kc;
        p.controller.ti = Some(ti);
    })
}

/// [`study_window`] with the set-point step replaced by a ramp of the same size: the set
/// point moves by `sp_step` over 30 % of the run, from 50 % to 80 % of it, one step per
/// sample at the full rate (a digital controller's set point is sampled), so that the
/// controller ramps the OP through the stem's band as an operator's ramp does (issue 17's
/// "set-point ramps"; `estimate_accuracy -- stick-slip --ramps`); 750 samples.
pub fn study_window_ramp(
    file: &str,
    q: usize,
    sp_step: f64,
    d: f64,
    seed: u64,
    nx: f64,
) -> StudyWindow {
    build(file, q, sp_step, true, seed, 750, nx, |raw| {
        raw.valve = RawValve::OneParameter { d }
    })
}

/// [`study_window`] with the bundled problem edited by `edit` (its valve, its controller)
/// before the study's load, noise and set-point step are set; the valve is the file's
/// unless `edit` sets it.
pub fn study_window_edited(
    file: &str,
    q: usize,
    sp_step: f64,
    seed: u64,
    samples: usize,
    nx: f64,
    edit: impl FnOnce(&mut ProblemFile),
) -> StudyWindow {
    build(file, q, sp_step, false, seed, samples, nx, edit)
}

#[allow(clippy::too_many_arguments)]
fn build(
    file: &str,
    q: usize,
    sp_step: f64,
    ramp: bool,
    seed: u64,
    samples: usize,
    nx: f64,
    edit: impl FnOnce(&mut ProblemFile),
) -> StudyWindow {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(file);
    let mut raw = ProblemFile::read(&p).expect("bundled problem");
    raw.knocker = None;
    let h = raw.timing.h;
    raw.timing.duration = (samples * q * 4 / 3) as f64 * h;
    raw.timing.knocker_on = raw.timing.duration - 10.0 * h;
    raw.timing.settle = 0.0;
    edit(&mut raw);
    let noise = raw.noise.clone().unwrap_or_default();
    raw.noise = Some(RawNoise {
        std: noise.std * nx,
        seed: 100 + seed,
    });
    raw.disturbances = vec![RawDisturbance::Ar1 {
        at: DisturbanceEntry::Input,
        std: 2.0,
        tc: 150.0 * q as f64 * h,
    }];
    let sp0 = raw.setpoint.as_ref().and_then(|s| s.value).unwrap_or(0.0);
    let steps = if ramp {
        // On whole samples (the problem check requires it).
        let k0 = (0.5 * raw.timing.duration / h).round() as usize;
        let k1 = (0.8 * raw.timing.duration / h).round() as usize;
        (k0 + 1..=k1)
            .map(|k| RawSetpointStep {
                t: k as f64 * h,
                value: sp0 + sp_step * (k - k0) as f64 / (k1 - k0) as f64,
            })
            .collect()
    } else {
        vec![RawSetpointStep {
            // On a whole sample (the problem check requires it).
            t: (0.7 * raw.timing.duration / h).round() * h,
            value: sp0 + sp_step,
        }]
    };
    raw.setpoint = Some(RawSetpoint {
        value: Some(sp0),
        steps,
    });
    let cfg = raw.check(&p).expect("valid study problem");
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).expect("rollout");
    let n = tr.t.len();
    StudyWindow {
        data: LoopData::from_trace(&tr, cfg.timing.h, true)
            .slice(n / 4, n)
            .every_nth(q),
        stem: tr.stem[n / 4..n].iter().step_by(q).copied().collect(),
    }
}
