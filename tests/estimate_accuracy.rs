//! Estimation on simulated loops with a known band, on stiction-free oscillating loops,
//! on the ISDB loops (which must be present), and `knockopt estimate` end to end.
//!
//! The bands below are the cases the estimator gets right today; the full accuracy table
//! (and how far it is from issue 5's targets) comes from
//! `cargo run --release --example estimate_accuracy` and is in README.

mod common;
#[path = "common/study_window.rs"]
mod study_window;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::load_with;
use knockopt::estimate::data::{LoadOptions, LoopData, load, split_quoted};
use knockopt::estimate::hammerstein::{self, FitData};
use knockopt::estimate::oscillation;
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::valve_fit::{self, ValveFit};
use knockopt::estimate::{
    Insufficient, LIMIT_CYCLE_CYCLES, LIMIT_CYCLE_PERIODS, Verdict, estimate,
};
use knockopt::problem::{RawDisturbance, RawNoise, RawValve};
use knockopt::sim::{Exogenous, Trace, rollout};

fn simulate(file: &str, valve: RawValve, noise_x: f64, sine: Option<f64>) -> LoopData {
    simulate_for(file, valve, noise_x, sine, None)
}

fn simulate_for(
    file: &str,
    valve: RawValve,
    noise_x: f64,
    sine: Option<f64>,
    duration: Option<f64>,
) -> LoopData {
    let cfg = load_with(file, |p| {
        p.knocker = None;
        if let Some(t) = duration {
            p.timing.duration = t;
            p.timing.knocker_on = 0.9 * t;
        }
        p.valve = valve;
        let n = p.noise.clone().unwrap_or_default();
        p.noise = Some(RawNoise {
            std: n.std * noise_x,
            seed: n.seed + 3,
        });
        if let Some(period) = sine {
            p.disturbances.push(RawDisturbance::sine(1.0, period));
        }
    });
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
    let n = tr.t.len();
    LoopData::from_trace(&tr, cfg.timing.h, true).slice(n / 4, n)
}

#[test]
fn known_bands_are_recovered_within_15_percent_on_first_order_foptd_and_level() {
    for (file, lt) in [
        ("first-order.toml", LoopType::Flow),
        ("foptd-physical.toml", LoopType::Temperature),
        ("level-d4.toml", LoopType::Level),
    ] {
        for d in [2.0, 6.0] {
            let data = simulate(file, RawValve::OneParameter { d }, 1.0, None);
            let e = estimate(&data, lt, 0.5);
            let got = e.d.unwrap_or(f64::NAN);
            assert!(
                matches!(e.verdict, Verdict::Stiction { .. }) && (got - d).abs() <= 0.15 * d,
                "{file} d = {d}: {:?} (shape {:?}, model {:?})",
                e.verdict,
                e.shape.as_ref().map(|s| s.d),
                e.model.as_ref().map(|m| m.d)
            );
        }
    }
}

/// Proportional-dominated tunings of the flow loop (`first-order.toml` with `kc` = 5, the
/// loop gain 2; `ti` = 5 s, and `ti` = 1e6 s, a P-only controller) in the study's windows
/// (a drifting load, a set-point step, 750 samples): the bands 2 and 4 % are found
/// within 20 % and the good valve is not flagged. Under such tunings the load moves the PV
/// while the stem is stuck and the proportional action carries the OP across the band,
/// so the OP is nearly the same-sample image of the error (of a P-only controller,
/// exactly). The unmirrored-travel rule of the thirty-third session overruled every
/// one of these findings (ISDB PAP4, a stiction-free loop whose OP is the image of its PV,
/// had been its reason) and was withdrawn for it (README "Tight tuning and P-only
/// control").
#[test]
fn proportional_dominated_sticky_loops_under_a_drifting_load_keep_their_finding() {
    for ti in [5.0, 1e6] {
        for d in [0.0, 2.0, 4.0] {
            let mut right = 0;
            let mut found = Vec::new();
            for seed in 0..6 {
                let w = study_window::flow_window_retuned(5.0, ti, d, seed, 1.0).data;
                let e = estimate(&w, LoopType::Flow, 0.5);
                if d == 0.0 {
                    assert!(
                        !e.stiction(),
                        "ti = {ti}, good valve, seed {seed}: {:?}",
                        e.verdict
                    );
                } else {
                    let b = e.d.unwrap_or(f64::NAN);
                    right += (e.stiction() && (b - d).abs() <= 0.2 * d) as usize;
                    found.push(b);
                }
            }
            if d > 0.0 {
                assert!(
                    right >= 5,
                    "ti = {ti}, d = {d}: {right} of 6 within 20 %: {found:?}"
                );
            }
        }
    }
}

/// Good valves of the flow loop under proportional-dominated tunings at noise x 3 whose
/// eq 1 fit found a band with a stem that slips once in the window (a held stem and one
/// step fit the noisy PV better than a linear valve): flagged as stiction before
/// `MIN_MODEL_SLIPS`, now insufficient evidence with the reason.
#[test]
fn a_valve_model_whose_own_stem_barely_slips_is_no_stiction_finding() {
    for ti in [50.0, 1e6] {
        let w = study_window::flow_window_retuned(5.0, ti, 0.0, 11, 3.0);
        let e = estimate(&w.data, LoopType::Flow, 0.5);
        assert!(
            !e.stiction(),
            "ti = {ti}: {:?} by {:?}",
            e.verdict,
            e.detected_by
        );
        let held = e.held_stem.expect("the eq 1 finding set aside");
        assert_eq!(held.model, "eq 1");
        assert!(held.slips < knockopt::estimate::MIN_MODEL_SLIPS, "{held:?}");
        assert_eq!(
            e.verdict,
            Verdict::InsufficientEvidence {
                reason: knockopt::estimate::Insufficient::HeldStem
            }
        );
        // The eq 1 fit itself still says stiction: the rule, not the fit, decides.
        assert!(e.model.as_ref().is_some_and(|m| m.stiction));
    }
}

/// A no-stiction verdict states its reach, half the OP's travel: every eq 1 stem of a band
/// below it moves in the window, from any start within the band around the first OP (so a
/// sticky valve of such a band shows itself), while a valve of the study's 8 % band whose
/// stem never moves in the window (the flow loop at `kc` 2, `ti` 50 s) gets a reach below
/// its band, so its "no stiction" does not claim to rule that band out.
#[test]
fn a_no_stiction_verdict_rules_out_only_bands_below_half_the_op_travel() {
    let mut held_throughout = 0;
    for seed in 0..6 {
        for (d, nx) in [(0.0, 1.0), (8.0, 1.0)] {
            let w = study_window::flow_window_retuned(2.0, 50.0, d, seed, nx);
            let e = estimate(&w.data, LoopType::Flow, 0.5);
            if e.verdict != Verdict::NoStiction {
                assert!(e.ruled_out_below.is_none());
                continue;
            }
            let reach = e
                .ruled_out_below
                .expect("a no-stiction verdict has a reach");
            assert!(
                (reach - 0.5 * e.op_travel).abs() <= 1e-12,
                "{reach} {}",
                e.op_travel
            );
            let b = 0.99 * reach;
            let u0 = w.data.op[0];
            for k in 0..=20 {
                let x0 = u0 - b + 2.0 * b * k as f64 / 20.0;
                let stem = hammerstein::StemModel::eq1(b, x0).stem(&w.data.op);
                assert!(
                    stem.windows(2).any(|p| p[0] != p[1]),
                    "seed {seed}, d = {d}: a band of {b} from {x0} holds the stem throughout"
                );
            }
            if d > 0.0 && w.stem.windows(2).all(|p| p[0] == p[1]) {
                held_throughout += 1;
                assert!(reach < d, "seed {seed}: reach {reach} against the band {d}");
            }
        }
    }
    assert!(
        held_throughout >= 4,
        "{held_throughout} windows held throughout"
    );
}

/// The asymmetric (eq 4) and Kano fits on simulated data, at the library level: with
/// asymmetric bands the limit cycle is irregular (up-jumps of `d_up`, one or two down-jumps
/// of `d_down`), so `estimate` itself stops at the oscillation gate for these records.
fn valve_fits(file: &str, valve: RawValve) -> [ValveFit; 2] {
    let data = simulate(file, valve, 1.0, None);
    let eo = oscillation::detect(&data.error(), data.ts);
    let fd = FitData::new(&data.op, &data.pv, Some(eo.period / data.ts));
    let m = hammerstein::estimate_with(&fd);
    valve_fit::fit(&fd, &m).expect("an identified model with a band")
}

#[test]
fn asymmetric_bands_are_recovered_and_supported() {
    // The paper's asymmetric experiment: d1 = 4 (up), d2 = 3.6 (down), on the level loop;
    // and the same bands on the first-order loop.
    for file in ["level-d4.toml", "first-order.toml"] {
        let [a, k] = valve_fits(
            file,
            RawValve::Asymmetric {
                d_up: 4.0,
                d_down: 3.6,
            },
        );
        let (du, dd) = a.params;
        assert!(
            (du - 4.0).abs() <= 0.4 && (dd - 3.6).abs() <= 0.36 && du > dd && a.supported,
            "{file}: {a:?}"
        );
        assert!(
            a.mse <= k.mse,
            "{file}: asymmetric fits better than Kano: {a:?} {k:?}"
        );
    }
}

#[test]
fn kano_parameters_are_recovered_and_supported() {
    for (s, j) in [(4.0, 2.0), (4.0, 0.5)] {
        let [_, k] = valve_fits("foptd-physical.toml", RawValve::Kano { s, j });
        let (fs, fj) = k.params;
        assert!(
            (fs - s).abs() <= 0.1 * s && (fj - j).abs() <= 0.1 * s && k.supported,
            "S = {s}, J = {j}: {k:?}"
        );
    }
}

#[test]
fn two_parameter_models_are_not_supported_on_eq_1_data() {
    for file in ["first-order.toml", "foptd-physical.toml", "level-d4.toml"] {
        let fits = valve_fits(file, RawValve::OneParameter { d: 4.0 });
        for f in &fits {
            assert!(!f.supported, "{file}: {f:?}");
        }
        // Eq 1 is nested in eq 4: the asymmetric fit is never worse.
        assert!(
            fits[0].mse <= fits[0].mse_one_parameter,
            "{file}: {:?}",
            fits[0]
        );
    }
    // `estimate` runs them when it finds stiction.
    let e = estimate(
        &simulate(
            "first-order.toml",
            RawValve::OneParameter { d: 4.0 },
            1.0,
            None,
        ),
        LoopType::Flow,
        0.5,
    );
    assert!(e.stiction() && e.valve_fits.is_some(), "{:?}", e.verdict);
}

#[test]
fn the_fine_scan_finds_the_band_of_the_slow_third_order_loop() {
    // Sinusoidal signals (harmonic distortion 0.01-0.02) and a spike-shaped eq 1 optimum:
    // the grid alone lands 1.5-2x off and the sinusoidal rule overrules it; the fine scan
    // finds the spike, which the rule then respects.
    for d in [2.0, 4.0] {
        let data = simulate("third-order.toml", RawValve::OneParameter { d }, 2.0, None);
        let e = estimate(&data, LoopType::Temperature, 0.5);
        let got = e.d.unwrap_or(f64::NAN);
        let m = e.model.as_ref().expect("model-based result");
        assert!(
            matches!(e.verdict, Verdict::Stiction { .. })
                && (got - d).abs() <= 0.05 * d
                && m.sharpened,
            "d = {d}: {:?}, model {:?}, sharp {:?}",
            e.verdict,
            m.d,
            m.sharp
        );
        // Without the extended stage (`--quick`) there is no scan, and on this oscillating
        // window no one-step fit either, although the paper's methods find no band (the
        // sinusoidal rule overrules them) and the OP travels: the quick stage is the
        // paper's methods (README "Speed": 4x the cost on 10,000 samples with the fit).
        let q = knockopt::estimate::estimate_with(&data, LoopType::Temperature, 0.5, false);
        assert!(
            q.model
                .as_ref()
                .is_some_and(|m| m.sharp.is_none() && !m.sharpened)
        );
        assert!(q.quick && !e.quick && q.d.is_none() && q.one_step.is_none());
        assert!(q.op_travel >= 20.0 * q.stick_slip.op_noise);
    }
}

#[test]
fn sinusoidal_disturbance_and_aggressive_tuning_are_not_stiction() {
    for (file, lt, period) in [
        ("first-order.toml", LoopType::Flow, 0.5),
        ("foptd-physical.toml", LoopType::Temperature, 40.0),
        ("third-order.toml", LoopType::Temperature, 40.0),
        ("level-d4.toml", LoopType::Level, 150.0),
    ] {
        let data = simulate(file, RawValve::Linear, 1.0, Some(period));
        let e = estimate(&data, lt, 0.5);
        assert!(
            !e.stiction(),
            "{file}: {:?} by {:?}",
            e.verdict,
            e.detected_by
        );
    }
    // A level loop with 4x the PI gain and no stiction: noise-driven cycles.
    let cfg = load_with("level-d4.toml", |p| {
        p.knocker = None;
        p.valve = RawValve::Linear;
        p.controller.kc *= 4.0;
    });
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
    let n = tr.t.len();
    let data = LoopData::from_trace(&tr, cfg.timing.h, true).slice(n / 4, n);
    let e = estimate(&data, LoopType::Level, 0.5);
    assert!(!e.stiction(), "{:?} by {:?}", e.verdict, e.detected_by);
}

/// Issue 17's simulated window on the level pilot plant: 750 samples, every 4th of the
/// simulation (as a historian keeps them), a drifting input load (AR(1), std 2 %, correlation
/// 150 window samples), a set-point step of 2 at 70 % of the run, eq 1 band `d` (0: a linear
/// valve), noise seed `seed` (as in `examples/estimate_accuracy.rs -- stick-slip`).
fn level_window(d: f64, seed: u64) -> LoopData {
    study_window("level-d4.toml", 4, 2.0, d, seed)
}

/// The study's window of `file`, every `q`-th sample, set-point step `sp_step` (flow loop:
/// `first-order.toml`, q = 2, step 0.4).
fn study_window(file: &str, q: usize, sp_step: f64, d: f64, seed: u64) -> LoopData {
    study_window::study_window(file, q, sp_step, d, seed, 750, 1.0).data
}

/// [`study_window`] with the measurement noise `nx` times the problem file's.
fn study_window_noisy(file: &str, q: usize, sp_step: f64, d: f64, nx: f64, seed: u64) -> LoopData {
    study_window::study_window(file, q, sp_step, d, seed, 750, nx).data
}

#[test]
fn on_a_flow_window_the_band_is_read_from_slip_to_slip_where_the_methods_misread_it() {
    // Flow windows of the study with a 4 % band (noise seeds 100, 101 and 105) on which the
    // oscillation methods (or a supported two-parameter valve fit) find stiction but read
    // the band 0.14-0.85 of the true one; the episodes read it from slip to slip.
    for seed in [0, 1, 5] {
        let e = estimate(
            &study_window("first-order.toml", 2, 0.4, 4.0, seed),
            LoopType::Flow,
            0.5,
        );
        let methods: Vec<f64> = [
            e.shape.as_ref().filter(|s| s.stiction).map(|s| s.d),
            e.model.as_ref().filter(|m| m.stiction).map(|m| m.d),
        ]
        .into_iter()
        .flatten()
        .chain(
            e.valve_fits
                .iter()
                .flatten()
                .filter(|f| f.supported)
                .map(|f| f.equivalent_band()),
        )
        .collect();
        assert!(
            methods.iter().any(|b| (b - 4.0).abs() > 0.5),
            "seed {seed}: the methods read {methods:?}, nothing to correct"
        );
        assert!(e.band_from_slips, "seed {seed}: {:?}", e.detected_by);
        assert_eq!(e.detected_by.last(), Some(&"stick-slip"));
        let d = e.d.unwrap();
        assert!((d - 4.0).abs() <= 0.2, "seed {seed}: band {d}");
        assert!(matches!(e.verdict, Verdict::Stiction { .. }));
    }
}

#[test]
fn a_load_moving_the_flow_pv_while_the_stem_holds_is_taken_out_of_the_episodes() {
    // Study windows (`cargo run --release --example estimate_accuracy -- stick-slip`) on
    // which the plain episodes made a finding but read the band 0.29 (d = 2, noise x 3,
    // noise seed 104) and 0.32 of it (d = 8, noise x 1, noise seed 103): the load moved the
    // PV while the stem held, cutting the flat stuck phases short. Read against the PV's
    // trend ([`knockopt::estimate::stickslip::TREND_SAMPLES`]) both are within 5 %.
    for (d, nx, seed) in [(2.0, 3.0, 4), (8.0, 1.0, 3)] {
        let e = estimate(
            &study_window_noisy("first-order.toml", 2, 0.4, d, nx, seed),
            LoopType::Flow,
            0.5,
        );
        assert!(
            e.stick_slip.detrended,
            "d {d} seed {seed}: {:?}",
            e.stick_slip
        );
        assert_eq!(
            e.detected_by.last(),
            Some(&"stick-slip"),
            "d {d} seed {seed}"
        );
        let b = e.d.unwrap();
        assert!((b - d).abs() <= 0.05 * d, "d {d} seed {seed}: band {b}");
    }
}

#[test]
fn a_good_flow_valve_under_a_drifting_load_is_not_flagged_for_the_loads_moves() {
    // Linear valves on the study's flow loop at noise x 1 (noise seeds 100-105): the
    // drifting load moves the PV over 3 samples by 2.2-2.9 times what the noise alone
    // would, and three of these six windows (101, 102, 103) showed such moves as slips
    // after an OP ramp (stiction, bands 0.7-4.2 %) before a jump had to stand out of the
    // PV's own moves (`stickslip::JUMP_SPREADS`).
    for seed in 0..6 {
        let e = estimate(
            &study_window("first-order.toml", 2, 0.4, 0.0, seed),
            LoopType::Flow,
            0.5,
        );
        assert!(!e.stiction(), "seed {seed}: {:?}", e.verdict);
        assert!(
            e.stick_slip.episodes.len() < e.stick_slip.needed,
            "seed {seed}: {:?}",
            e.stick_slip.episodes
        );
    }
}

#[test]
fn under_a_set_point_ramp_flow_bands_are_read_and_good_flow_valves_are_not_flagged() {
    // Issue 17's "set-point ramps": the study's flow windows with the set-point step
    // replaced by a ramp of the same size over 30 % of the run
    // (`estimate_accuracy -- stick-slip --ramps`, development seeds 100-105). The
    // controller ramps the OP through the band, the textbook stick-slip picture; with
    // bands of 2 and 4 % every window reads its band within 20 %, and no good valve (noise
    // x 1 and x 3) gets a stiction verdict.
    for seed in 0..6 {
        for d in [2.0, 4.0] {
            let w = study_window::study_window_ramp("first-order.toml", 2, 0.4, d, seed, 1.0);
            let e = estimate(&w.data, LoopType::Flow, 0.5);
            let b = e.d.unwrap_or(f64::NAN);
            assert!(
                e.stiction() && (b - d).abs() <= 0.2 * d,
                "d {d} seed {seed}: {:?}, band {b}",
                e.verdict
            );
        }
        for nx in [1.0, 3.0] {
            let w = study_window::study_window_ramp("first-order.toml", 2, 0.4, 0.0, seed, nx);
            let e = estimate(&w.data, LoopType::Flow, 0.5);
            assert!(
                !e.stiction(),
                "noise x {nx} seed {seed}: {:?} by {:?}",
                e.verdict,
                e.detected_by
            );
        }
    }
}

#[test]
fn a_good_level_valve_s_damped_answer_to_a_ramp_is_not_a_limit_cycle() {
    // The study's level window under a set-point ramp (`-- stick-slip --ramps`, noise
    // seed 104) with a good valve: error and OP each oscillate regularly at one period
    // for 3 cycles, the damped answer of PI control of an integrating process to the ramp,
    // and the oscillation methods find a band. A limit cycle of the level rule needs
    // LIMIT_CYCLE_CYCLES (4) cycles, so that finding, with a PV slope too noisy to show a
    // slip and no episode, is insufficient evidence (it was a 3.6 % band before).
    let w = study_window::study_window_ramp("level-d4.toml", 4, 2.0, 0.0, 4, 1.0);
    let e = estimate(&w.data, LoopType::Level, 0.5);
    let (eo, oo) = (&e.error_oscillation, &e.op_oscillation);
    assert!(eo.regular && oo.regular, "{eo:?} {oo:?}");
    assert!(eo.period.max(oo.period) <= LIMIT_CYCLE_PERIODS * eo.period.min(oo.period));
    assert!(eo.cycles.min(oo.cycles) < LIMIT_CYCLE_CYCLES);
    assert!(
        e.model.as_ref().is_some_and(|m| m.stiction),
        "the oscillation methods find no band here: nothing to set aside"
    );
    assert!(e.unseen_slips);
    assert_eq!(
        e.verdict,
        Verdict::InsufficientEvidence {
            reason: Insufficient::UnseenSlips
        }
    );
}

#[test]
fn a_level_window_whose_slope_shows_no_slip_gets_no_stiction_finding_from_its_shape() {
    use knockopt::estimate::Insufficient;
    // Linear valves that the oscillation methods call sticky (noise seeds 100, 108 and 110
    // of the study): no regular limit cycle, the PV slope moves less than RESOLVE_SIGMAS
    // of its noise and holds no episode, so the finding is set aside. (Seed 109's OP and
    // error oscillate regularly: the model's finding stands there, a false flag.)
    for seed in [0, 8, 10] {
        let e = estimate(&level_window(0.0, seed), LoopType::Level, 0.5);
        let methods = e.shape.as_ref().is_some_and(|s| s.stiction)
            || e.model.as_ref().is_some_and(|m| m.stiction);
        assert!(
            methods,
            "seed {seed}: the methods found nothing to set aside"
        );
        assert!(e.unseen_slips, "seed {seed}: {:?}", e.verdict);
        assert_eq!(
            e.verdict,
            Verdict::InsufficientEvidence {
                reason: Insufficient::UnseenSlips
            },
            "seed {seed}"
        );
        assert!(e.stick_slip.episodes.is_empty() && !e.stick_slip.resolves());
    }
    // A band of 8 % on the same plant shows its slips: still stiction, band within 20 %.
    for seed in [0, 2, 3] {
        let e = estimate(&level_window(8.0, seed), LoopType::Level, 0.5);
        assert!(!e.unseen_slips, "seed {seed}");
        let got = e.d.unwrap_or(f64::NAN);
        assert!(
            e.stiction() && (got - 8.0).abs() <= 1.6,
            "seed {seed}: {:?}",
            e.verdict
        );
    }
}

#[test]
fn harmonic_distortion_of_sine_triangle_and_square() {
    use knockopt::estimate::oscillation::distortion;
    let p = 100.0;
    let sine: Vec<f64> = (0..2000)
        .map(|k| (std::f64::consts::TAU * k as f64 / p).sin())
        .collect();
    let tri: Vec<f64> = (0..2000)
        .map(|k| {
            let q = (k as f64 / p + 0.25).rem_euclid(1.0);
            if q < 0.5 {
                4.0 * q - 1.0
            } else {
                3.0 - 4.0 * q
            }
        })
        .collect();
    let square: Vec<f64> = sine.iter().map(|v| v.signum()).collect();
    // Fourier series up to the 7th harmonic: triangle sqrt(sum 1/k^4, k = 3, 5, 7) = 0.1198,
    // square sqrt(sum 1/k^2, k = 3, 5, 7) = 0.4141.
    assert!(distortion(&sine, p) < 1e-3);
    let (t, q) = (distortion(&tri, p), distortion(&square, p));
    assert!((t - 0.1198).abs() < 0.005, "{t}");
    assert!((q - 0.4141).abs() < 0.02, "{q}");
}

fn knockopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knockopt"))
}

fn real_loops() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real-loops");
    assert!(
        dir.join("metadata.csv").is_file(),
        "the real-loop data are missing: expected {} (the ISDB loops beside the checkout); \
         this test does not pass without them",
        dir.display()
    );
    dir
}

/// The metadata row and the estimate (loop type from the metadata, cutoff 0.5) of every
/// shared window whose file is under `folder`.
fn estimated(folder: &str) -> Vec<(Vec<String>, knockopt::estimate::Estimate)> {
    let dir = real_loops();
    let meta = std::fs::read_to_string(dir.join("metadata.csv")).unwrap();
    meta.lines()
        .skip(1)
        .map(split_quoted)
        .filter(|f| f[2].starts_with(folder))
        .map(|f| {
            let data = load(&dir.join(&f[2]), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{}: {e}", f[2]));
            let e = estimate(&data, LoopType::from_code(&f[10]), 0.5);
            (f, e)
        })
        .collect()
}

/// Needs `../shared/data/real-loops` beside the checkout: ignored by README's test command
/// (which must pass on a fresh machine with only the repository) and run by `.ci/run` with
/// `cargo test --release --test estimate_accuracy -- --ignored`.
#[test]
#[ignore = "needs ../shared/data/real-loops; run by .ci/run with --ignored"]
fn isdb_loops_load_and_detection_beats_the_measured_floor() {
    let mut n = 0;
    let mut right = 0;
    let mut wrong = Vec::new();
    for (f, e) in estimated("isdb/") {
        n += 1;
        if e.stiction() == (f[13] == "stiction") {
            right += 1;
        } else {
            wrong.push(f[1].clone());
        }
    }
    assert_eq!(n, 14, "expected the 14 ISDB loops of metadata.csv");
    // Issue 5 asks for 12 of 14, issue 17 for 13 (measured 12, README: PAP4 and CHEM11).
    assert!(right >= 12, "{right} of 14 right; wrong: {wrong:?}");
}

/// The 24 StictionGPT dev windows (751 samples at 10 s, refinery and chemical plant
/// historians; 8 labelled stiction, most of them without a regular oscillation): issue 17's
/// targets, balanced accuracy at least 0.8 with at most 25 % insufficient evidence
/// (measured: 20 of 24, 0.81, 2 insufficient; README). Also checks the stick-slip evidence
/// is what decides the level windows of 2411LIC30501, which do not oscillate.
#[test]
#[ignore = "needs ../shared/data/real-loops; run by .ci/run with --ignored"]
fn dev_windows_get_verdicts_with_the_target_balanced_accuracy() {
    use knockopt::estimate::Verdict;
    let (mut tp, mut p, mut tn, mut n, mut insufficient) = (0, 0, 0, 0, 0);
    let mut by_stick_slip = 0;
    for (f, e) in estimated("stictiongpt_dev/") {
        let truth = f[13] == "stiction";
        if truth {
            p += 1;
            tp += e.stiction() as usize;
        } else {
            n += 1;
            tn += (!e.stiction()) as usize;
        }
        insufficient += matches!(e.verdict, Verdict::InsufficientEvidence { .. }) as usize;
        if f[1] == "2411LIC30501" && e.detected_by == ["stick-slip"] {
            by_stick_slip += 1;
            assert!(e.interval.is_some() && e.stick_slip.episodes.len() >= 2);
        }
    }
    assert_eq!(
        (p, n),
        (8, 16),
        "expected 8 + 16 dev windows in metadata.csv"
    );
    let balanced = 0.5 * (tp as f64 / p as f64 + tn as f64 / n as f64);
    assert!(
        balanced >= 0.8 && insufficient * 4 <= p + n,
        "balanced accuracy {balanced:.2} (stiction {tp}/{p}, no stiction {tn}/{n}), {insufficient} insufficient"
    );
    assert!(
        by_stick_slip >= 3,
        "{by_stick_slip} LIC30501 windows by stick-slip"
    );
}

/// `tune` on a dev window that does not oscillate (2411LIC30501, stiction by stick-slip
/// alone): the built loop carries an input load so that the knocker-off loop sticks and
/// slips as the data did (without it the simulated loop rests and every ISE ratio is
/// meaningless), and the heuristic then reduces the variability.
#[test]
#[ignore = "needs ../shared/data/real-loops; run by .ci/run with --ignored"]
fn tune_on_a_stick_slip_window_simulates_a_loop_that_sticks() {
    let dir = tempfile::tempdir().unwrap();
    let out = knockopt()
        .arg("tune")
        .arg(real_loops().join("stictiongpt_dev/2411LIC30501_1019_0009.csv"))
        .args(["--loop-type", "level", "--budget", "100", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let so = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{so}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(so.contains("(by stick-slip)"), "{so}");
    let problem = std::fs::read_to_string(dir.path().join("problem.toml")).unwrap();
    assert!(problem.contains("kind = \"ar1\"") && problem.contains("at = \"input\""));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("tune.json")).unwrap())
            .unwrap();
    let off = v["knocker_off_reversals_per_hour"].as_f64().unwrap();
    assert!(off > 1.0, "knocker-off reversals {off}/h");
    let heuristic = v["settings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["role"] == "heuristic")
        .unwrap();
    let r = heuristic["ise_ratio"].as_f64().unwrap();
    assert!(r < 1.0, "heuristic ISE ratio {r}");
}

#[test]
fn estimate_cli_prints_the_evidence_and_writes_json_and_a_plot() {
    let data = simulate_for(
        "level-d4.toml",
        RawValve::OneParameter { d: 6.0 },
        1.0,
        None,
        Some(7200.0),
    );
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("level.csv");
    // Historian-style export: own column names, `;` separated, decimal commas.
    let mut text = String::from("time;setpoint;level;valve\n");
    for i in 0..data.pv.len() {
        text.push_str(
            &format!(
                "{};{};{};{}\n",
                data.t[i],
                data.sp.as_ref().unwrap()[i],
                data.pv[i],
                data.op[i]
            )
            .replace('.', ","),
        );
    }
    std::fs::write(&csv, text).unwrap();
    let json = dir.path().join("e.json");
    let plot = dir.path().join("e.svg");
    let out = knockopt()
        .args(["estimate", csv.to_str().unwrap(), "--loop-type", "level"])
        .args(["--columns", "time,setpoint,level,valve"])
        .arg("--json")
        .arg(&json)
        .arg("--plot")
        .arg(&plot)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for want in [
        "oscillation (error)",
        "shape-based:",
        "model-based: d = ",
        "Asymmetric valve fit: d_up = ",
        "Kano valve fit: S = ",
        "verdict: STICTION",
    ] {
        assert!(s.contains(want), "missing '{want}' in\n{s}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let d = v["d"].as_f64().unwrap();
    assert!((d - 6.0).abs() <= 0.9, "d = {d}");
    // Eq 1 data: neither two-parameter model is supported over eq 1.
    let fits = v["valve_fits"].as_array().expect("valve_fits in the JSON");
    assert_eq!(fits.len(), 2);
    for f in fits {
        assert_eq!(f["supported"], serde_json::Value::Bool(false), "{f}");
    }
    assert!(v["model"]["curve"].as_array().unwrap().len() > 30);
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("MSE against the band") && svg.contains("phase plot"));
    // A window with too few samples is refused with a message, not an answer.
    let out = knockopt()
        .args([
            "estimate",
            csv.to_str().unwrap(),
            "--columns",
            "time,setpoint,level,valve",
        ])
        .args(["--from", "1e9"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("level.csv"), "{e}");
}

/// `estimate` (cutoff 0.5) in a pool of `threads` threads.
fn with_threads(threads: usize, data: &LoopData, lt: LoopType) -> knockopt::estimate::Estimate {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| estimate(data, lt, 0.5))
}

/// The estimate (grid, fine scan, valve fits, all parallel) is bit-identical with one
/// thread and with several: serialised with every float's shortest round-trip digits.
#[test]
fn estimate_is_identical_with_one_thread_and_with_three() {
    let data = simulate(
        "first-order.toml",
        RawValve::OneParameter { d: 6.0 },
        1.0,
        None,
    );
    let (one, three) = (
        with_threads(1, &data, LoopType::Flow),
        with_threads(3, &data, LoopType::Flow),
    );
    assert!(
        one.stiction() && one.valve_fits.is_some(),
        "{:?}",
        one.verdict
    );
    assert_eq!(
        serde_json::to_string(&one).unwrap(),
        serde_json::to_string(&three).unwrap()
    );
}

#[test]
fn a_sticky_flow_window_without_enough_episodes_is_found_by_the_one_step_fit() {
    // Flow windows of the study (noise x 1; seed 100 at 1 %, 101 and 102 at 8 %) on which
    // neither the oscillation methods nor the stick-slip episodes (0, 1 and 1 of them) find
    // a band, and eq 1 fitted by one-step prediction does, within 20 % (0.99, 0.94 and
    // 0.98 of it when written), its interval around it. Seed 101 at 8 % now reads 0.86
    // through a sampled OP (gain 188 against eq 1's 170 at 0.94), and its likelihood
    // interval (6.20 .. 7.58, the error floor included) misses the band: the interval's
    // coverage is judged over the study's findings in
    // `a_finding_s_range_is_at_least_the_error_floor_and_covers_the_band`.
    for (d, seed) in [(1.0, 0), (8.0, 1), (8.0, 2)] {
        let e = estimate(
            &study_window("first-order.toml", 2, 0.4, d, seed),
            LoopType::Flow,
            0.5,
        );
        let f = e.one_step.as_ref().expect("the one-step fit ran");
        assert_eq!(e.detected_by, ["model (one-step eq 1 fit)"], "{d} {seed}");
        assert!(e.stick_slip.episodes.len() < e.stick_slip.needed);
        assert!(f.supported && f.aic_gain >= knockopt::estimate::one_step::MARGIN);
        let got = e.d.unwrap_or(f64::NAN);
        assert!((got - d).abs() <= 0.2 * d, "{d} {seed}: {got}");
        // The fit's likelihood interval, widened to the error floor.
        let (lo, hi) = e.interval.expect("a range");
        assert!(lo <= f.interval.0 && f.interval.1 <= hi, "{lo} .. {hi}");
        let floor = knockopt::estimate::BAND_ERROR_FLOOR;
        assert!(lo <= got * (1.0 - floor) + 1e-12 && got * (1.0 + floor) - 1e-12 <= hi);
        if f.delta == 0.0 {
            assert!(lo <= d && d <= hi, "{d} outside {lo} .. {hi}");
        } else {
            assert_eq!((d, seed), (8.0, 1), "{f:?}");
        }
        assert!(f.interval.0 < got && got < f.interval.1, "{:?}", f.interval);
        assert!(matches!(e.verdict, Verdict::Stiction { .. }));
        assert!(!e.quick);
    }
    // The quick stage (`--quick`) runs no fit beyond the paper's on a window that passes
    // as regularly oscillating, as this one does, and says so.
    let data = study_window("first-order.toml", 2, 0.4, 1.0, 0);
    let q = knockopt::estimate::estimate_with(&data, LoopType::Flow, 0.5, false);
    assert!(q.error_oscillation.regular || q.op_oscillation.regular);
    assert!(q.quick && q.one_step.is_none(), "{:?}", q.one_step);
    assert!(!q.detected_by.contains(&"model (one-step eq 1 fit)"));
    let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &data, &q);
    assert!(
        text.contains("quick: the paper's two methods and the stick-slip pass only"),
        "{text}"
    );
    // The fit scores its bands in parallel: the same result with one thread and three
    // (the same window).
    let (one, three) = (
        with_threads(1, &data, LoopType::Flow),
        with_threads(3, &data, LoopType::Flow),
    );
    assert!(one.one_step.is_some());
    assert_eq!(
        serde_json::to_string(&one).unwrap(),
        serde_json::to_string(&three).unwrap()
    );
}

/// A stiction verdict found by the one-step eq 1 fit alone, whose text says `phrase`.
fn assert_found_by_the_one_step_fit(
    e: &knockopt::estimate::Estimate,
    data: &LoopData,
    phrase: &str,
    ctx: &str,
) {
    assert_eq!(e.detected_by, ["model (one-step eq 1 fit)"], "{ctx}");
    assert!(matches!(e.verdict, Verdict::Stiction { .. }), "{ctx}");
    let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), data, e);
    assert!(text.contains(phrase), "{ctx}: {text}");
}
#[test]
fn the_one_step_fit_on_block_means_finds_bands_the_window_as_it_is_does_not_support() {
    // Flow windows of the study at 1 %, noise x 3, on which no other method finds a band
    // and the one-step fit on the window as it is falls short of the margin (gains 29 and
    // 26 when written: the measurement noise enters the ARX's equation error twice); on
    // block means of 2 and 3 samples it is supported (41.7 and 31.0) within 20 % of the
    // band, and the first supported decimation is the one kept and printed.
    for (d, nx, seed) in [(1.0, 3.0, 24), (1.0, 3.0, 27)] {
        let data = study_window_noisy("first-order.toml", 2, 0.4, d, nx, seed);
        let e = estimate(&data, LoopType::Flow, 0.5);
        let undecimated = knockopt::estimate::one_step::fit(
            &knockopt::estimate::one_step::prepare(&data.op, &data.pv, 1),
            e.stick_slip.op_noise,
        )
        .expect("a fit on the window as it is");
        assert!(!undecimated.supported, "{d} {nx} {seed}: {undecimated:?}");
        let f = e.one_step.as_ref().expect("the one-step fit ran");
        assert!(f.decimation > 1 && f.supported, "{d} {nx} {seed}: {f:?}");
        // The first supported decimation is kept: none before it is supported.
        for q in knockopt::estimate::one_step::DECIMATIONS
            .into_iter()
            .take_while(|&q| q < f.decimation)
        {
            let g = knockopt::estimate::one_step::fit(
                &knockopt::estimate::one_step::prepare(&data.op, &data.pv, q),
                e.stick_slip.op_noise,
            );
            assert!(g.as_ref().is_none_or(|g| !g.supported), "{q}: {g:?}");
        }
        assert!(f.aic_gain >= knockopt::estimate::one_step::MARGIN);
        assert!((f.d - d).abs() <= 0.2 * d, "{d} {nx} {seed}: {f:?}");
        let ctx = format!("{d} {nx} {seed}");
        let block_means = format!("on block means of {} samples", f.decimation);
        assert_found_by_the_one_step_fit(&e, &data, &block_means, &ctx);
    }
    // The good flow valve under the same load and noise stays below the margin at every
    // decimation (no stiction finding).
    for nx in [1.0, 3.0] {
        for seed in 0..3 {
            let data = study_window_noisy("first-order.toml", 2, 0.4, 0.0, nx, seed);
            let e = estimate(&data, LoopType::Flow, 0.5);
            assert!(
                !matches!(e.verdict, Verdict::Stiction { .. }),
                "{nx} {seed}"
            );
            if let Some(f) = &e.one_step {
                assert!(!f.supported, "{nx} {seed}: {f:?}");
            }
        }
    }
}

#[test]
fn the_one_step_scan_is_refined_around_several_coarse_bands() {
    // The study's flow window at 1 %, noise x 1, noise seed 104: the AIC's valley at the
    // band is narrower than the coarse scan's step, and refined around its single best
    // coarse band the fit read 2.00 (eq 1's lattice) with a gain of 38; refined around the
    // five best, 0.99 (gain 45 when written).
    let e = estimate(
        &study_window("first-order.toml", 2, 0.4, 1.0, 4),
        LoopType::Flow,
        0.5,
    );
    let f = e.one_step.as_ref().expect("the one-step fit ran");
    assert_eq!(e.detected_by, ["model (one-step eq 1 fit)"]);
    assert!(f.supported, "{f:?}");
    assert!((f.d - 1.0).abs() <= 0.05, "{f:?}");
    assert!(f.interval.0 <= 1.0 && 1.0 <= f.interval.1, "{f:?}");
}

/// The study's flow window (band `d`, noise `nx`, noise seed `100 + seed`) whose
/// stick-slip band the one-step fit, run as a check, replaced: the window, the estimate,
/// the fit and the replaced band.
fn replaced_by_the_fit(
    d: f64,
    nx: f64,
    seed: u64,
) -> (
    LoopData,
    knockopt::estimate::Estimate,
    knockopt::estimate::one_step::OneStepFit,
    f64,
) {
    let data = study_window_noisy("first-order.toml", 2, 0.4, d, nx, seed);
    let e = estimate(&data, LoopType::Flow, 0.5);
    let f = e.one_step.clone().expect("the one-step fit ran as a check");
    let replaced = e.slip_lattice.expect("the episodes' band replaced");
    assert_eq!(e.stick_slip.band, Some(replaced));
    (data, e, f, replaced)
}

#[test]
fn a_stick_slip_band_half_the_one_step_fit_gives_way_to_it() {
    // Study flow windows whose episodes read half the band (a spurious slip in the middle
    // of stuck phases): d = 8 at noise x 3 (noise seed 107: 0.51 of it when written) and
    // d = 4 at noise x 3 (noise seed 117: 0.51). The one-step fit, run as a check of the
    // episodes' band, is supported at 0.92 and 1.00 of it, and its band is reported.
    for (d, seed) in [(8.0, 7), (4.0, 17)] {
        let (data, e, f, replaced) = replaced_by_the_fit(d, 3.0, seed);
        assert!((replaced / d - 0.5).abs() <= 0.1, "{d} {seed}: {replaced}");
        assert_eq!(
            e.detected_by,
            ["stick-slip", "model (one-step eq 1 fit)"],
            "{d} {seed}"
        );
        assert_eq!(e.d, Some(f.d));
        assert!((f.d - d).abs() <= 0.2 * d, "{d} {seed}: {f:?}");
        let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &data, &e);
        assert!(text.contains("eq 1's lattice"), "{text}");
    }
    // Where the episodes read the band, the check leaves it (noise seed 102, d = 4, noise
    // x 1: episodes 0.98 of it, the fit supported at 0.99).
    let e = estimate(
        &study_window("first-order.toml", 2, 0.4, 4.0, 2),
        LoopType::Flow,
        0.5,
    );
    assert!(e.one_step.as_ref().is_some_and(|f| f.supported));
    assert_eq!(e.slip_lattice, None);
    assert_eq!(e.detected_by.last(), Some(&"stick-slip"));
    assert_eq!(e.d, e.stick_slip.band);
}

#[test]
fn a_finding_s_range_is_at_least_the_error_floor_and_covers_the_band() {
    // The study's flow windows (bands 1-8 %, noise x 1 and x 3, noise seeds 100-105): every
    // stiction finding's range reaches BAND_ERROR_FLOOR of its band either side, and among
    // the findings within 20 % of the band it covers the band in at least 90 % (36 of 37
    // when written; the readings' own spread alone 25 of 37).
    let floor = knockopt::estimate::BAND_ERROR_FLOOR;
    let (mut right, mut covered) = (0, 0);
    for d in [1.0, 2.0, 4.0, 8.0] {
        for nx in [1.0, 3.0] {
            for seed in 0..6 {
                let e = estimate(
                    &study_window_noisy("first-order.toml", 2, 0.4, d, nx, seed),
                    LoopType::Flow,
                    0.5,
                );
                let Some(b) = e.d.filter(|_| e.stiction()) else {
                    continue;
                };
                let (lo, hi) = e.interval.expect("a finding has a range");
                assert!(lo <= b * (1.0 - floor) + 1e-12 && b * (1.0 + floor) - 1e-12 <= hi);
                if (b - d).abs() <= 0.2 * d {
                    right += 1;
                    covered += (lo <= d && d <= hi) as usize;
                }
            }
        }
    }
    assert!(right >= 30, "{right}");
    assert!(10 * covered >= 9 * right, "{covered} of {right}");
}

#[test]
fn long_good_valve_windows_under_a_drifting_load_are_not_flagged() {
    // 10,000-sample windows of the study's loops with linear valves (noise seeds 300-311
    // flow, 300-305 level). Before two rules, 6 of 30 such flow windows (seeds 300-329) were
    // flagged by the model method with 1-3 stick-slip episodes, and level windows whose
    // error and OP each pass as regular at periods 3-7 times apart by the shape method.
    let flow: Vec<_> = (200..212)
        .map(|seed| {
            estimate(
                &study_window::study_window("first-order.toml", 2, 0.4, 0.0, seed, 10_000, 1.0)
                    .data,
                LoopType::Flow,
                0.5,
            )
        })
        .collect();
    // Seed 302's five chance episodes, one per 2,000 samples, make a finding (below the
    // cutoff): the rate rule's edge.
    assert!(flow.iter().filter(|e| e.stiction()).count() <= 1);
    // The methods' finding is overruled with fewer episodes than the window needs, not only
    // with none (seed 314: 3 episodes of the 5 needed).
    let e = estimate(
        &study_window::study_window("first-order.toml", 2, 0.4, 0.0, 214, 10_000, 1.0).data,
        LoopType::Flow,
        0.5,
    );
    assert!(e.model.as_ref().is_some_and(|m| m.stiction));
    assert!(!e.stiction() && e.no_slip_overrule, "{:?}", e.verdict);
    let n = e.stick_slip.episodes.len();
    assert!(n > 0 && n < e.stick_slip.needed, "{n} episodes");
    for seed in 200..206 {
        let e = estimate(
            &study_window::study_window("level-d4.toml", 4, 2.0, 0.0, seed, 10_000, 1.0).data,
            LoopType::Level,
            0.5,
        );
        assert!(!e.stiction(), "level seed {seed}: {:?}", e.verdict);
        if seed == 201 || seed == 203 {
            // Both regular, at periods 6.8 and 2.9 times apart: not one limit cycle.
            assert!(e.error_oscillation.regular && e.op_oscillation.regular);
            assert!(e.unseen_slips);
        }
    }
}

/// A valve that is mostly deadband (Kano `S` = 4, `J` = 0.5) on the study's flow window: no
/// stick-slip episode and no regular oscillation, so no two-parameter valve is fitted and
/// the verdict is "no stiction" (issue 17's limit, README "Two-parameter valves on windows
/// that do not oscillate"); the report says that such a valve is not ruled out. A
/// stiction-free loop under an external oscillation, whose two-parameter fits ran, carries
/// no such remark.
#[test]
fn a_no_stiction_verdict_without_an_oscillation_says_a_deadband_is_not_ruled_out() {
    let data = study_window::study_window_valve(
        "first-order.toml",
        2,
        0.4,
        RawValve::Kano { s: 4.0, j: 0.5 },
        0,
        750,
        1.0,
    )
    .data;
    let e = estimate(&data, LoopType::Flow, 0.5);
    assert_eq!(e.verdict, Verdict::NoStiction, "{:?}", e.detected_by);
    assert!(e.valve_fits.is_none());
    let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &data, &e);
    assert!(
        text.contains("deadband") && text.contains("where the eq 4 and Kano fits did not run"),
        "{text}"
    );

    let data = simulate("first-order.toml", RawValve::Linear, 1.0, Some(20.0));
    let e = estimate(&data, LoopType::Flow, 0.5);
    assert_eq!(e.verdict, Verdict::NoStiction, "{:?}", e.detected_by);
    assert!(e.valve_fits.is_some());
    let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &data, &e);
    assert!(!text.contains("deadband"), "{text}");
}

#[test]
fn eq_1_through_a_sampled_op_reads_the_band_that_eq_1_on_the_kept_op_reads_short() {
    use knockopt::estimate::one_step::{fit_window, fit_window_with_shortfalls};
    // The study's level windows at 4 %, noise x 3 (every 4th sample kept: the stem slips
    // on OP excursions between the kept samples): eq 1 on the kept OP reads the band short
    // (0.41-0.88 of it on seeds 100-111 when written, a median error of 0.32), the sampled
    // form nearer it (0.41-1.10, 0.86-1.10 on 9 of the 12; a median error of 0.11).
    let (mut eq1_err, mut sampled_err) = (Vec::new(), Vec::new());
    for seed in 0..12 {
        let data = study_window_noisy("level-d4.toml", 4, 2.0, 4.0, 3.0, seed);
        let noise = estimate(&data, LoopType::Level, 0.5).stick_slip.op_noise;
        let a = fit_window_with_shortfalls(&data.op, &data.pv, noise, &[]).expect("a fit");
        let b = fit_window(&data.op, &data.pv, noise).expect("a fit");
        assert_eq!(a.delta, 0.0);
        eq1_err.push((a.d / 4.0 - 1.0).abs());
        sampled_err.push((b.d / 4.0 - 1.0).abs());
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[5] + v[6])
    };
    let (e, s) = (median(&mut eq1_err), median(&mut sampled_err));
    assert!(
        e >= 0.25 && s <= 0.12,
        "median errors: eq 1 {e}, sampled {s}"
    );
    // Windows where eq 1 on the kept OP is not supported, or reads the band more than
    // 15 % short, and the sampled form is supported within 20 % of the band: the finding
    // (the only one) is the sampled fit's, and the text says so.
    for (file, lt, q, sp, d, nx, seed) in [
        ("level-d4.toml", LoopType::Level, 4, 2.0, 4.0, 3.0, 2),
        ("level-d4.toml", LoopType::Level, 4, 2.0, 4.0, 3.0, 10),
        ("first-order.toml", LoopType::Flow, 2, 0.4, 1.0, 1.0, 19),
    ] {
        let data = study_window_noisy(file, q, sp, d, nx, seed);
        let e = estimate(&data, lt, 0.5);
        let noise = e.stick_slip.op_noise;
        let a = fit_window_with_shortfalls(&data.op, &data.pv, noise, &[]).expect("a fit");
        assert!(!a.supported || a.d < 0.85 * d, "{file} {seed}: {a:?}");
        let f = e.one_step.as_ref().expect("the one-step fit ran");
        assert!(f.supported && f.delta > 0.0, "{file} {seed}: {f:?}");
        assert!((f.d - d).abs() <= 0.2 * d, "{file} {seed}: {f:?}");
        assert!(f.interval.0 <= f.d && f.d <= f.interval.1, "{f:?}");
        let ctx = format!("{file} {seed}");
        assert_found_by_the_one_step_fit(&e, &data, "through a sampled OP", &ctx);
    }
    // Good valves of both loops at both noise levels: the sampled form is not supported.
    for (file, lt, q, sp) in [
        ("first-order.toml", LoopType::Flow, 2, 0.4),
        ("level-d4.toml", LoopType::Level, 4, 2.0),
    ] {
        for nx in [1.0, 3.0] {
            for seed in 0..4 {
                let data = study_window_noisy(file, q, sp, 0.0, nx, seed);
                let e = estimate(&data, lt, 0.5);
                let f = fit_window(&data.op, &data.pv, e.stick_slip.op_noise).expect("a fit");
                assert!(!f.supported, "{file} {nx} {seed}: {f:?}");
                assert!(!e.stiction(), "{file} {nx} {seed}");
            }
        }
    }
}

#[test]
fn a_stick_slip_band_a_whole_multiple_of_the_one_step_fit_gives_way_to_it_where_the_window_rejects_it()
 {
    use knockopt::estimate::one_step::{MARGIN, gain_at};
    // Study flow windows at 1 % whose episodes missed slips (noise seed 105 at noise x 1:
    // 2.07 of the band when written; seed 103 at noise x 3: 4.93): the one-step fit, run
    // as a check, is supported near the band, and the window rejects the episodes' band
    // against the fit's by the margin, so the fit's band is reported.
    for (nx, seed) in [(1.0, 5), (3.0, 3)] {
        let (data, e, f, replaced) = replaced_by_the_fit(1.0, nx, seed);
        let k = (replaced / f.d).round();
        assert!(
            k >= 2.0 && (replaced / (k * f.d) - 1.0).abs() <= 0.2,
            "{replaced} {f:?}"
        );
        let g = gain_at(
            &data.op,
            &data.pv,
            e.stick_slip.op_noise,
            f.decimation,
            replaced,
        )
        .expect("a gain at the episodes' band");
        assert!(f.aic_gain - g >= MARGIN, "{} against {g}", f.aic_gain);
        assert_eq!(
            e.detected_by,
            ["stick-slip", "model (one-step eq 1 fit)"],
            "{nx} {seed}"
        );
        assert_eq!(e.d, Some(f.d));
        assert!((f.d - 1.0).abs() <= 0.2, "{nx} {seed}: {f:?}");
        let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &data, &e);
        assert!(text.contains("eq 1's lattice"), "{text}");
    }
    // Episodes that are not at a whole multiple of the fit's band stand: a flow window at
    // 8 % (noise seed 101, noise x 3) whose fit reads 0.71 of the band and the episodes
    // 0.97 (a ratio of 1.37).
    let data = study_window_noisy("first-order.toml", 2, 0.4, 8.0, 3.0, 1);
    let e = estimate(&data, LoopType::Flow, 0.5);
    assert_eq!(e.slip_lattice, None);
    assert_eq!(e.d, e.stick_slip.band);
    assert!((e.d.unwrap() - 8.0).abs() <= 0.2 * 8.0);
}

/// A one-step fit short of the margin at every decimation stands where the fits on the
/// window as it is and on block means of 2 and 3 samples each gain
/// `one_step::AGREE_MIN_GAIN` and agree on the band (`one_step::decimations_agree`): the
/// study's flow windows at 1 %, noise x 3, seed 133 under the set-point step (gains 22.2,
/// 26.8 and 20.5 when written, the band 1.02 at all three) and seed 121 under the ramp
/// (21.3, 21.3 and 25.5, bands 1.00-1.04), where no decimation alone reached the margin
/// and nothing else read the band.
/// The good flow valves of the split check's test, whose fits gain 15-30, do not agree.
#[test]
fn a_fit_short_of_the_margin_stands_where_every_decimation_reads_the_band() {
    use knockopt::estimate::one_step::{AGREE_MIN_GAIN, AGREE_TOLERANCE, DECIMATIONS, MARGIN};
    let sticky = [
        study_window_noisy("first-order.toml", 2, 0.4, 1.0, 3.0, 33),
        study_window::study_window_ramp("first-order.toml", 2, 0.4, 1.0, 21, 3.0).data,
    ];
    for (i, data) in sticky.iter().enumerate() {
        let e = estimate(data, LoopType::Flow, 0.5);
        let f = e.one_step.as_ref().expect("the one-step fit ran");
        assert!(f.decimations_agree && f.supported, "{i}: {f:?}");
        assert!(f.aic_gain < MARGIN && f.split.is_none(), "{i}: {f:?}");
        assert_eq!(f.decimation_fits.len(), DECIMATIONS.len(), "{i}: {f:?}");
        for r in &f.decimation_fits {
            assert!(
                r.aic_gain >= AGREE_MIN_GAIN && r.aic_gain < MARGIN,
                "{i}: {r:?}"
            );
            assert!(
                (r.d / f.d - 1.0).abs() <= 2.0 * AGREE_TOLERANCE,
                "{i}: {r:?}"
            );
        }
        let got = e.d.unwrap_or(f64::NAN);
        assert!((got - 1.0).abs() <= 0.2, "{i}: {got}");
        assert_found_by_the_one_step_fit(&e, data, "agree: the fit is supported", "agreement");
    }
    for (nx, seed) in [(3.0, 29), (1.0, 20)] {
        let data = study_window_noisy("first-order.toml", 2, 0.4, 0.0, nx, seed);
        let e = estimate(&data, LoopType::Flow, 0.5);
        let f = e.one_step.as_ref().expect("the one-step fit ran");
        assert!(!f.decimation_fits.is_empty(), "{seed}: {f:?}");
        assert!(
            !f.decimations_agree && !f.supported && !e.stiction(),
            "{seed}: {f:?}"
        );
    }
}

/// A one-step fit short of the margin stands where the window, cut in two, reads the band
/// again in each half and each half's band predicts the other half
/// (`one_step::SplitCheck`): the study's flow window at 1 %, noise x 3, seed 111 (gain
/// 24.5; halves 1.02 and 1.04, held-out gains 17.3 and 5.5 when written). Two good flow
/// valves whose fits gain 15-30 fail it, one on each condition: seed 129 at noise x 3
/// (halves of 1.75 and 0.80 against 2.05, though each gains 8-11 on the other half) and
/// seed 120 at noise x 1 (halves that agree, 2.48 and 2.30 against 2.15, but one gains only
/// 4.9 on the other).
/// A good valve under P-only control (`kc` 5, seed 110, noise x 3), whose fit gains 24.3
/// and whose halves would pass, has the check withheld: its OP is the image of the error.
#[test]
fn a_fit_short_of_the_margin_stands_where_each_half_s_band_predicts_the_other_half() {
    use knockopt::estimate::one_step::{
        MARGIN, SPLIT_MARGIN, SPLIT_MAX_OP_ERROR_R2, SPLIT_MIN_GAIN, SPLIT_TOLERANCE,
    };
    let data = study_window_noisy("first-order.toml", 2, 0.4, 1.0, 3.0, 11);
    let e = estimate(&data, LoopType::Flow, 0.5);
    let f = e.one_step.as_ref().expect("the one-step fit ran");
    assert!(f.aic_gain >= SPLIT_MIN_GAIN && f.aic_gain < MARGIN, "{f:?}");
    let c = f.split.expect("the split check ran");
    assert!(c.passed && f.supported, "{c:?}");
    assert!(c.gain_first_on_second.min(c.gain_second_on_first) >= SPLIT_MARGIN);
    for b in [c.d_first, c.d_second] {
        assert!((b / f.d - 1.0).abs() <= SPLIT_TOLERANCE, "{c:?}");
    }
    assert!(e.op_error_r2 < SPLIT_MAX_OP_ERROR_R2, "{}", e.op_error_r2);
    let got = e.d.unwrap_or(f64::NAN);
    assert!((got - 1.0).abs() <= 0.2, "{got}");
    assert_found_by_the_one_step_fit(&e, &data, "-> passed: the fit is supported", "seed 11");
    // The good valves: each fails one condition, and is not flagged.
    for (nx, seed, agree) in [(3.0, 29, false), (1.0, 20, true)] {
        let data = study_window_noisy("first-order.toml", 2, 0.4, 0.0, nx, seed);
        let e = estimate(&data, LoopType::Flow, 0.5);
        let f = e.one_step.as_ref().expect("the one-step fit ran");
        let c = f.split.expect("the split check ran");
        assert!(!f.split_withheld, "{seed}: {f:?}");
        let near = |b: f64| (b / f.d - 1.0).abs() <= SPLIT_TOLERANCE;
        assert_eq!(near(c.d_first) && near(c.d_second), agree, "{seed}: {c:?}");
        let held_out = c.gain_first_on_second.min(c.gain_second_on_first);
        assert_eq!(held_out >= SPLIT_MARGIN, !agree, "{seed}: {c:?}");
        assert!(!c.passed && !f.supported && !e.stiction(), "{seed}: {c:?}");
    }
    // P-only: withheld, and not flagged.
    let w = study_window::flow_window_retuned(5.0, 1e6, 0.0, 10, 3.0);
    let e = estimate(&w.data, LoopType::Flow, 0.5);
    let f = e.one_step.as_ref().expect("the one-step fit ran");
    assert!(e.op_error_r2 >= SPLIT_MAX_OP_ERROR_R2, "{}", e.op_error_r2);
    assert!(
        f.split_eligible(e.stick_slip.op_noise) && f.split.is_none() && f.split_withheld,
        "{f:?}"
    );
    assert!(!e.stiction(), "{:?}", e.verdict);
    let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &w.data, &e);
    assert!(text.contains("split check withheld"), "{text}");
    // Run there, the check would pass: the withholding is what keeps the valve unflagged.
    let run = f
        .clone()
        .with_split(&w.data.op, &w.data.pv, e.stick_slip.op_noise);
    assert!(run.split.is_some_and(|c| c.passed), "{:?}", run.split);
}

#[test]
fn the_one_step_fit_refines_around_its_bands_submultiples() {
    // The study's flow window at 1 %, noise x 1, under a set-point ramp (noise seed 109):
    // the AIC's valley at the band is narrower than the coarse scan's step, which steps
    // over it (the coarse bands 0.957 and 1.053 gain 13 and 10), and the scan refined
    // around its best coarse bands read 2.00 (eq 1's lattice: every other slip, gain 37).
    // Refined around half of that, the fit reads 0.97 (gain 63 when written).
    let w = study_window::study_window_ramp("first-order.toml", 2, 0.4, 1.0, 9, 1.0);
    let e = estimate(&w.data, LoopType::Flow, 0.5);
    let f = e.one_step.as_ref().expect("the one-step fit ran");
    assert!(f.supported && f.aic_gain >= 50.0, "{f:?}");
    assert!((f.d - 1.0).abs() <= 0.1, "{f:?}");
    assert_eq!(e.d, Some(f.d));
    assert_eq!(e.detected_by, ["model (one-step eq 1 fit)"]);
}

#[test]
fn the_one_step_fit_runs_on_a_window_of_little_op_travel_where_nothing_else_finds_a_band() {
    // The study's level window at 4 %, noise x 3 (noise seed 101, step): the OP travels
    // 14.7 of its noise sigmas, short of the 15 the fit first needed; the fit, supported
    // where its decimations agree, reads 3.37 (0.84 of the band when written).
    let w = study_window::study_window("level-d4.toml", 4, 2.0, 4.0, 1, 750, 3.0);
    let e = estimate(&w.data, LoopType::Level, 0.5);
    let sigmas = e.op_travel / e.stick_slip.op_noise;
    use knockopt::estimate::one_step::{CHECK_MIN_OP_TRAVEL_SIGMAS, MIN_OP_TRAVEL_SIGMAS};
    assert!(
        (MIN_OP_TRAVEL_SIGMAS..CHECK_MIN_OP_TRAVEL_SIGMAS).contains(&sigmas),
        "{sigmas}"
    );
    assert_eq!(e.detected_by, ["model (one-step eq 1 fit)"]);
    assert!(e.d.is_some_and(|b| (b - 4.0).abs() <= 0.8), "{:?}", e.d);
}
