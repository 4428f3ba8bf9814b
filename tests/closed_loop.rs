//! Closed-loop behaviour of the bundled paper cases.

mod common;

use common::{PAPER_CASES, load_with};
use knockopt::heuristic;
use knockopt::metrics::{Metrics, evaluate, stem_motion};
use knockopt::problem::{RawNoise, RawValve};
use knockopt::sim::{Exogenous, NoTrace, Trace, rollout};

fn peak_to_peak(v: &[f64]) -> f64 {
    let (lo, hi) = v
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    hi - lo
}

#[test]
fn pi_without_stiction_settles_on_set_point() {
    for name in PAPER_CASES {
        let cfg = load_with(name, |p| {
            p.valve = RawValve::Linear;
            p.noise = Some(RawNoise { std: 0.0, seed: 0 });
            p.knocker = None;
            p.disturbances.clear();
        });
        let exo = Exogenous::new(&cfg, 0);
        let mut tr = Trace::for_config(&cfg);
        rollout(&cfg, &exo, None, &mut tr).unwrap();
        let n = tr.t.len();
        let tail = n - n / 5;
        let scale = peak_to_peak(&tr.pv_true[..n / 5]).max(1e-3);
        for k in tail..n {
            let e = (tr.sp[k] - tr.pv_true[k]).abs();
            assert!(
                e < 1e-4 * scale,
                "{name}: error {e} at sample {k} (scale {scale})"
            );
        }
        // No limit cycle: in the last fifth the stem creeps by less than 1e-5 % per sample.
        let tail_motion = stem_motion(&tr.stem[tail..], tr.stem[tail - 1], 1e-5);
        assert_eq!(
            tail_motion.moves, 0,
            "{name}: stem still moving: {tail_motion:?}"
        );
    }
}

#[test]
fn stiction_gives_a_sustained_limit_cycle_in_every_paper_case() {
    for name in PAPER_CASES {
        let cfg = load_with(name, |_| {});
        let exo = Exogenous::new(&cfg, cfg.seed);
        let mut tr = Trace::for_config(&cfg);
        rollout(&cfg, &exo, None, &mut tr).unwrap();
        // Knocker off: compare the two halves of the second half of the run.
        let n = tr.t.len();
        let (a, b, c) = (n / 2, 3 * n / 4, n);
        let err = |r: std::ops::Range<usize>| -> Vec<f64> {
            r.map(|k| tr.sp[k] - tr.pv_true[k]).collect()
        };
        let (p1, p2) = (peak_to_peak(&err(a..b)), peak_to_peak(&err(b..c)));
        let m1 = stem_motion(&tr.stem[a..b], tr.stem[a - 1], 0.0);
        let m2 = stem_motion(&tr.stem[b..c], tr.stem[b - 1], 0.0);
        // At least three full cycles over the second half, reversing in both quarters.
        assert!(
            m1.reversals >= 1 && m2.reversals >= 1 && m1.reversals + m2.reversals >= 6,
            "{name}: reversals {m1:?} {m2:?}"
        );
        assert!(
            p2 > 0.5 * p1 && p2 > 0.0,
            "{name}: oscillation decays: {p1} -> {p2}"
        );
        // The oscillation is far above the noise: a limit cycle, not noise.
        assert!(
            p2 > 6.0 * cfg.noise_std,
            "{name}: amplitude {p2} vs noise {}",
            cfg.noise_std
        );
    }
}

#[test]
fn heuristic_knocker_reduces_level_ise_at_least_threefold() {
    let cfg = load_with("level-d4.toml", |_| {});
    let s = heuristic::paper_setting(cfg.knocker.d_estimate);
    assert_eq!((s.a, s.tau, s.hk), (2.0, 2, 5));
    let c = evaluate(&cfg, &Exogenous::new(&cfg, cfg.seed), Some(s)).unwrap();
    assert!(c.ise_reduction >= 3.0, "ISE reduction {}", c.ise_reduction);
    // It costs wear: far more reversals than the knocker-off limit cycle.
    assert!(c.knocker.reversals > 5 * c.baseline.reversals);
}

#[test]
fn pulse_count_energy_and_reversals_known_by_hand() {
    let cfg = load_with("level-d4.toml", |_| {});
    // h = 0.5 s, knocker on at sample 1800, scored from 1900 (settle 50 s) to 3600,
    // hk = 5 samples: pulses start at 1900, 1905, ..., 3595 -> (3600 - 1900) / 5 = 340.
    let s = cfg.knocker.setting.unwrap();
    assert_eq!((s.tau, s.hk), (2, 5));
    let exo = Exogenous::new(&cfg, cfg.seed);
    let mut tr = Trace::for_config(&cfg);
    let st = rollout(&cfg, &exo, Some(s), &mut tr).unwrap();
    let m = Metrics::from_stats(&st, &cfg, Some(s));
    assert_eq!(m.pulses, 340);
    assert_eq!(m.pulse_energy, 2.0 * 2.0 * 0.5); // a = 2%, tau = 2 samples of 0.5 s
    // The energy against the simulated pulse train itself: the knocker's part of the
    // compensated output, |u_compensated - op| h, summed over the scored window (OP stays
    // far from the 0/100 % limits here, so no pulse is clipped), is pulses x a tau h.
    let k0 = cfg.timing.k_score;
    assert!(tr.op[k0..].iter().all(|u| (5.0..95.0).contains(u)));
    let train: f64 = tr.u_compensated[k0..]
        .iter()
        .zip(&tr.op[k0..])
        .map(|(uc, u)| (uc - u).abs() * 0.5)
        .sum();
    assert!(
        (train - 340.0 * 2.0).abs() < 1e-9,
        "pulse train energy {train}, 340 pulses x 2 %s expected"
    );
    assert_eq!(m.samples, 1700);
    assert!((m.window_hours - 850.0 / 3600.0).abs() < 1e-15);
    // The rollout's on-the-fly counts equal a recount from the recorded stem.
    let k = cfg.timing.k_score;
    let re = stem_motion(&tr.stem[k..], tr.stem[k - 1], 0.0);
    let before = stem_motion(&tr.stem[..k], cfg.controller.bias, 0.0);
    // The rollout carries the last move direction into the window; the recount starts
    // fresh, so they differ at most by the first move.
    assert!(m.reversals == re.reversals || m.reversals == re.reversals + 1);
    assert_eq!(m.moves, re.moves);
    assert!((m.travel - re.travel).abs() < 1e-9);
    assert!(before.moves > 0);
    assert!(m.reversals <= m.moves && m.moves <= m.samples);
}

#[test]
fn stem_motion_on_a_hand_made_sequence() {
    // 0 -> 1 -> 1 -> 3 -> 2 -> 2 -> 2.5 -> 0: moves +1, +2, -1, +0.5, -2.5
    let m = stem_motion(&[1.0, 1.0, 3.0, 2.0, 2.0, 2.5, 0.0], 0.0, 0.0);
    assert_eq!(m.moves, 5);
    assert_eq!(m.reversals, 3); // + + - + -  -> changes at -1, +0.5, -2.5
    assert_eq!(m.travel, 7.0);
    assert_eq!(m.net, 0.0);
    // With a 0.6 move threshold the +0.5 step is skipped: + + - -  -> one reversal.
    let m = stem_motion(&[1.0, 1.0, 3.0, 2.0, 2.0, 2.5, 0.0], 0.0, 0.6);
    assert_eq!((m.moves, m.reversals), (4, 1));
}

#[test]
fn same_seed_is_bit_identical_and_seeds_differ() {
    for name in ["third-order.toml", "cstr-d4.toml", "foptd-physical.toml"] {
        let cfg = load_with(name, |_| {});
        let s = cfg.knocker.setting;
        let run = |seed| {
            let exo = Exogenous::new(&cfg, seed);
            let mut tr = Trace::for_config(&cfg);
            let st = rollout(&cfg, &exo, s, &mut tr).unwrap();
            (st, tr)
        };
        let (s1, t1) = run(7);
        let (s2, t2) = run(7);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&t1.pv), bits(&t2.pv), "{name}");
        assert_eq!(bits(&t1.stem), bits(&t2.stem), "{name}");
        assert_eq!(s1.sum_e2.to_bits(), s2.sum_e2.to_bits());
        assert_eq!(s1, s2);
        let (s3, _) = run(8);
        assert_ne!(s1.sum_e2, s3.sum_e2, "{name}: seed has no effect");
    }
}

#[test]
fn zero_amplitude_knocker_equals_knocker_off_bit_for_bit() {
    for name in [
        "level-d4.toml",
        "foptd-physical.toml",
        "level-asymmetric.toml",
    ] {
        let cfg = load_with(name, |_| {});
        let exo = Exogenous::new(&cfg, cfg.seed);
        let mut s = cfg.knocker.setting.unwrap();
        s.a = 0.0;
        let mut t_on = Trace::for_config(&cfg);
        let mut t_off = Trace::for_config(&cfg);
        let on = rollout(&cfg, &exo, Some(s), &mut t_on).unwrap();
        let off = rollout(&cfg, &exo, None, &mut t_off).unwrap();
        assert_eq!(t_on.stem, t_off.stem, "{name}");
        assert_eq!(on.sum_e2.to_bits(), off.sum_e2.to_bits(), "{name}");
        assert_eq!(on.reversals, off.reversals);
    }
}

#[test]
fn logic_switch_suppresses_pulses_below_cutoff() {
    let cfg = load_with("level-d4.toml", |p| {
        p.knocker.as_mut().unwrap().d_estimate = Some(0.3);
    });
    assert!(!cfg.knocker.switch_on());
    let exo = Exogenous::new(&cfg, 1);
    let c = evaluate(&cfg, &exo, cfg.knocker.setting).unwrap();
    assert!(c.setting.is_none());
    // The knocker figures are those of an independent knocker-off rollout...
    let mut t_off = Trace::for_config(&cfg);
    let off = rollout(&cfg, &exo, None, &mut t_off).unwrap();
    assert_eq!(c.knocker.ise, off.sum_e2 * cfg.timing.h);
    assert_eq!(c.knocker.reversals, off.reversals);
    assert_eq!(c.ise_reduction, 1.0);
    // ... and the same setting above the cutoff does change the loop (so the comparison
    // above can tell the switch apart from a no-op knocker).
    let on_cfg = load_with("level-d4.toml", |_| {});
    assert!(on_cfg.knocker.switch_on());
    let c_on = evaluate(&on_cfg, &exo, on_cfg.knocker.setting).unwrap();
    assert!(c_on.setting.is_some());
    assert_ne!(c_on.knocker.reversals, off.reversals);
    assert!(c_on.ise_reduction != 1.0);
}

#[test]
fn unstable_loop_reports_divergence_not_nan() {
    use knockopt::problem::RawProcess;
    let cfg = load_with("first-order.toml", |p| {
        // Pole at s = +1 with so little control authority (0.01 per %) that the saturated
        // PI can hold |y| < 0.5 at most: the set point step of 0.1 plus noise pushes it out.
        p.process = RawProcess::Lti {
            num: vec![0.01],
            den: vec![1.0, -1.0],
            dead_time: 0.0,
            u0: 50.0,
            y0: 0.0,
            pv_unit: None,
        };
    });
    let err = rollout(&cfg, &Exogenous::new(&cfg, 0), None, &mut NoTrace).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("diverged"), "{msg}");
    let e = evaluate(&cfg, &Exogenous::new(&cfg, 0), cfg.knocker.setting);
    assert!(e.is_err());
}

#[test]
fn integrating_process_loop_limit_cycles_and_knocker_helps() {
    let cfg = load_with("integrating-level.toml", |_| {});
    let c = evaluate(&cfg, &Exogenous::new(&cfg, cfg.seed), cfg.knocker.setting).unwrap();
    assert!(c.baseline.reversals >= 4, "{:?}", c.baseline);
    assert!(c.ise_reduction > 1.0);
    assert!(c.knocker.ise.is_finite());
}

#[test]
fn input_and_output_disturbances_enter_where_they_say() {
    use knockopt::problem::{DisturbanceEntry, RawDisturbance};
    // Linear valve, no noise: a constant output disturbance of +1 is rejected by the PI
    // (integral action), a sine on the output is seen in the PV at its period.
    let base = |d: Vec<RawDisturbance>| {
        load_with("level-d4.toml", move |p| {
            p.valve = RawValve::Linear;
            p.noise = Some(RawNoise { std: 0.0, seed: 0 });
            p.disturbances = d;
            p.knocker = None;
        })
    };
    let cfg = base(vec![RawDisturbance::Step {
        at: DisturbanceEntry::Output,
        t: 1000.0,
        magnitude: 1.0,
    }]);
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, 0), None, &mut tr).unwrap();
    assert!(
        (tr.pv_true[2000] - tr.sp[2000] - 1.0).abs() < 0.05,
        "step seen at once"
    );
    let last = tr.t.len() - 1;
    assert!(
        (tr.pv_true[last] - tr.sp[last]).abs() < 1e-3,
        "step rejected"
    );
    // Input step: the stem (controller output) must move by about -1 to cancel a +1% load.
    let cfg = base(vec![RawDisturbance::Step {
        at: DisturbanceEntry::Input,
        t: 1000.0,
        magnitude: 1.0,
    }]);
    let mut tr2 = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, 0), None, &mut tr2).unwrap();
    let before = tr2.stem[1999];
    assert!((tr2.stem[last] - (before - 1.0)).abs() < 1e-3);
}

/// A windowed trace keeps exactly the samples `from, from + stride, ...` of the full one.
#[test]
fn a_windowed_trace_is_the_full_trace_subsampled() {
    let cfg = load_with("third-order.toml", |_| {});
    let exo = Exogenous::new(&cfg, cfg.seed);
    let setting = cfg.knocker.setting;
    let mut full = Trace::for_config(&cfg);
    rollout(&cfg, &exo, setting, &mut full).unwrap();
    let n = cfg.timing.n_steps;
    assert_eq!(full.t.len(), n);
    for (from, stride) in [(0, 1), (n - 2400, 6), (n - 7, 3), (n - 1, 1), (n, 4)] {
        let mut w = Trace::window(&cfg, from, stride);
        rollout(&cfg, &exo, setting, &mut w).unwrap();
        let sub = |v: &[f64]| -> Vec<f64> { v[from..].iter().step_by(stride).copied().collect() };
        assert_eq!(w.t, sub(&full.t), "from {from}, stride {stride}");
        assert_eq!(w.pv, sub(&full.pv));
        assert_eq!(w.pv_true, sub(&full.pv_true));
        assert_eq!(w.sp, sub(&full.sp));
        assert_eq!(w.op, sub(&full.op));
        assert_eq!(w.u_compensated, sub(&full.u_compensated));
        assert_eq!(w.stem, sub(&full.stem));
        assert_eq!(w.t.len(), (n - from).div_ceil(stride));
    }
}

/// A recorder of the caller's own goes through `Recorder::rollout_into`'s default (the
/// simulation generic over the recorder), the library's `Trace` through its own concrete
/// override; both must see the same samples and return the same figures.
#[test]
fn a_recorder_of_ones_own_sees_what_trace_records() {
    use knockopt::sim::Recorder;
    #[derive(Default)]
    struct Mine {
        op: Vec<f64>,
        uc: Vec<f64>,
        stem: Vec<f64>,
    }
    impl Recorder for Mine {
        fn record(&mut self, _: usize, _: &Exogenous, _: f64, op: f64, uc: f64, stem: f64) {
            self.op.push(op);
            self.uc.push(uc);
            self.stem.push(stem);
        }
    }
    for name in ["first-order.toml", "level-d4.toml", "cstr-d4.toml"] {
        let cfg = load_with(name, |_| {});
        let exo = Exogenous::new(&cfg, cfg.seed);
        let setting = Some(heuristic::paper_setting(cfg.knocker.d_estimate));
        let mut tr = Trace::for_config(&cfg);
        let a = rollout(&cfg, &exo, setting, &mut tr).unwrap();
        let mut mine = Mine::default();
        let b = rollout(&cfg, &exo, setting, &mut mine).unwrap();
        let c = rollout(&cfg, &exo, setting, &mut NoTrace).unwrap();
        assert!(a.pulses > 0, "{name}: the knocker never pulsed");
        assert_eq!(a, b, "{name}");
        assert_eq!(a, c, "{name}");
        assert_eq!(tr.op, mine.op, "{name}");
        assert_eq!(tr.u_compensated, mine.uc, "{name}");
        assert_eq!(tr.stem, mine.stem, "{name}");
        assert_eq!(mine.stem.len(), cfg.timing.n_steps, "{name}");
    }
}
