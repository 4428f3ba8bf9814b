//! Extreme but valid inputs: correct results or a clear refusal, never NaN or a panic.

mod common;

use common::load_with;
use knockopt::metrics::evaluate;
use knockopt::problem::{RawNoise, RawProcess, RawValve};
use knockopt::sim::process::Lti;
use knockopt::sim::{Exogenous, NoTrace, rollout};

#[test]
fn sampling_far_faster_and_far_slower_than_the_process() {
    // h = tau / 10000 and h = 10 tau: the ZOH is exact at both ends.
    for (h, n) in [(1e-5f64, 2000usize), (1.0, 50)] {
        let l = Lti::from_tf(&[0.4], &[0.1, 1.0], 0.0, h).unwrap();
        let y = l.step_response(n);
        for (k, v) in y.iter().enumerate() {
            let e = 0.4 * (1.0 - (-(k as f64) * h / 0.1).exp());
            assert!((v - e).abs() < 1e-12, "h = {h}, k = {k}: {v} vs {e}");
        }
    }
    // A closed loop sampled at 10x the level loop's time constant stays finite.
    let cfg = load_with("level-d4.toml", |p| {
        p.timing.h = 800.0;
        p.timing.duration = 800.0 * 400.0;
        p.timing.knocker_on = 800.0 * 200.0;
        p.timing.settle = 0.0;
        p.knocker.as_mut().unwrap().tau = Some(800.0);
        p.knocker.as_mut().unwrap().hk = Some(4000.0);
        p.setpoint.as_mut().unwrap().steps[0].t = 1600.0;
    });
    let c = evaluate(&cfg, &Exogenous::new(&cfg, 1), cfg.knocker.setting).unwrap();
    assert!(c.knocker.ise.is_finite() && c.baseline.ise.is_finite());
}

#[test]
fn bands_of_zero_and_fifty_percent() {
    for d in [0.0, 50.0] {
        let cfg = load_with("level-d4.toml", |p| {
            p.valve = RawValve::OneParameter { d };
            if let Some(k) = p.knocker.as_mut() {
                k.d_estimate = Some(d.max(1.0));
            }
        });
        let c = evaluate(&cfg, &Exogenous::new(&cfg, 1), cfg.knocker.setting).unwrap();
        for m in [&c.knocker, &c.baseline] {
            assert!(m.ise.is_finite() && m.ise >= 0.0, "d = {d}: {m:?}");
            assert!(m.reversals <= m.moves && m.moves <= m.samples);
            assert!(m.pv_variance.is_finite() && m.op_variance.is_finite());
        }
        assert!(
            c.ise_reduction.is_finite() && c.ise_reduction > 0.0,
            "d = {d}"
        );
    }
}

#[test]
fn integrating_process_with_tight_tuning() {
    let cfg = load_with("integrating-level.toml", |p| {
        p.controller.kc = 20.0;
        p.controller.ti = Some(10.0);
    });
    let c = evaluate(&cfg, &Exogenous::new(&cfg, 1), cfg.knocker.setting).unwrap();
    assert!(c.knocker.ise.is_finite() && c.baseline.ise.is_finite());
}

#[test]
fn cstr_without_temperature_control_leaves_its_unstable_steady_state() {
    // The CSTR's operating point is open-loop unstable (paper appendix): with an almost
    // inactive PI the reactor drifts to another steady state, tens of °R away, with finite
    // metrics; with a divergence bound tighter than that drift the rollout says so.
    let uncontrolled = |limit: Option<f64>| {
        load_with("cstr-d4.toml", move |p| {
            p.controller.kc = 1e-6;
            p.controller.ti = None;
            p.metrics = Some(knockopt::problem::RawMetrics {
                min_move: None,
                divergence_limit: limit,
            });
            p.noise = Some(RawNoise { std: 0.5, seed: 3 });
        })
    };
    let cfg = uncontrolled(None);
    let st = rollout(&cfg, &Exogenous::new(&cfg, 3), None, &mut NoTrace).unwrap();
    let mean_dev = st.sum_pv / st.n as f64;
    assert!(
        mean_dev.abs() > 20.0 && mean_dev.is_finite(),
        "mean deviation {mean_dev} °R"
    );
    let cfg = uncontrolled(Some(20.0));
    let e = rollout(&cfg, &Exogenous::new(&cfg, 3), None, &mut NoTrace).unwrap_err();
    assert!(e.to_string().contains("diverged"), "{e}");
    // Without the level controller (kv = 0) the holdup is constant: still a valid loop.
    let cfg = load_with("cstr-d4.toml", |p| {
        if let RawProcess::Cstr { kv, .. } = &mut p.process {
            *kv = 0.0;
        }
    });
    let c = evaluate(&cfg, &Exogenous::new(&cfg, 1), cfg.knocker.setting).unwrap();
    assert!(c.knocker.ise.is_finite());
}

#[test]
fn long_dead_time_and_high_order() {
    let cfg = load_with("third-order.toml", |p| {
        if let RawProcess::Lti { dead_time, den, .. } = &mut p.process {
            *dead_time = 25.37; // 253.7 samples, exact fraction
            *den = vec![
                48.0 * 5.0,
                48.0 + 44.0 * 5.0,
                44.0 + 12.0 * 5.0,
                12.0 + 5.0,
                1.0,
            ]; // x (5s+1)
        }
        p.controller.kc = 0.2;
    });
    let c = evaluate(&cfg, &Exogenous::new(&cfg, 1), cfg.knocker.setting).unwrap();
    assert!(c.knocker.ise.is_finite() && c.baseline.ise.is_finite());
}
