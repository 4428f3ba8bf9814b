//! Stiction estimation of one loop of 10,000 samples (issue 5: under 1 s): the paper's two
//! methods (`--quick`), and with the extended stage (fine eq 1 scan and two-parameter valve
//! fits) on top, the default; and a window that does not oscillate (issue 17: a good valve
//! under a drifting load), where the stick-slip search and the one-step eq 1 fit run.
//! `cargo bench --bench estimate`.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use knockopt::estimate::data::LoopData;
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::{estimate, estimate_with};
use knockopt::problem::{
    DisturbanceEntry, ProblemFile, RawDisturbance, RawNoise, RawSetpoint, RawSetpointStep, RawValve,
};
use knockopt::sim::{Exogenous, Trace, rollout};

fn data(file: &str, d: f64) -> LoopData {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(file);
    let mut raw = ProblemFile::read(&p).unwrap();
    raw.knocker = None;
    raw.valve = RawValve::OneParameter { d };
    raw.timing.duration = 12_000.0 * raw.timing.h;
    raw.timing.knocker_on = 0.99 * raw.timing.duration;
    raw.timing.settle = 0.0;
    let cfg = raw.check(&p).unwrap();
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
    LoopData::from_trace(&tr, cfg.timing.h, true).slice(2_000, 12_000)
}

/// 10,000 samples of the flow loop as in issue 17's study (`examples/estimate_accuracy.rs
/// -- stick-slip`) with a linear valve: an AR(1) input load, a set-point step, every 2nd
/// sample kept. (With a sticky valve a window this long holds a limit cycle.)
fn drifting() -> LoopData {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/first-order.toml");
    let mut raw = ProblemFile::read(&p).unwrap();
    raw.knocker = None;
    raw.valve = RawValve::Linear;
    let noise = raw.noise.clone().unwrap_or_default();
    raw.noise = Some(RawNoise {
        std: noise.std,
        seed: 303,
    });
    let h = raw.timing.h;
    raw.timing.duration = 2.0 * 10_000.0 * h;
    raw.timing.knocker_on = raw.timing.duration - 10.0 * h;
    raw.timing.settle = 0.0;
    raw.disturbances = vec![RawDisturbance::Ar1 {
        at: DisturbanceEntry::Input,
        std: 2.0,
        tc: 300.0 * h,
    }];
    let sp0 = raw.setpoint.as_ref().and_then(|s| s.value).unwrap_or(0.0);
    raw.setpoint = Some(RawSetpoint {
        value: Some(sp0),
        steps: vec![RawSetpointStep {
            t: 0.7 * raw.timing.duration,
            value: sp0 + 0.4,
        }],
    });
    let cfg = raw.check(&p).unwrap();
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
    LoopData::from_trace(&tr, cfg.timing.h, true).every_nth(2)
}

fn bench(c: &mut Criterion) {
    let cases = [
        ("third-order.toml", LoopType::Temperature, 4.0),
        ("first-order.toml", LoopType::Flow, 4.0),
        ("level-d4.toml", LoopType::Level, 4.0),
    ];
    let mut g = c.benchmark_group("estimate_10k_samples");
    g.sample_size(10);
    for (file, lt, d) in cases {
        let x = data(file, d);
        assert_eq!(x.pv.len(), 10_000);
        g.bench_function(file, |b| b.iter(|| estimate_with(&x, lt, 0.5, false)));
    }
    g.finish();
    let mut g = c.benchmark_group("estimate_10k_samples_extended");
    g.sample_size(10);
    for (file, lt, d) in cases {
        let x = data(file, d);
        g.bench_function(file, |b| b.iter(|| estimate(&x, lt, 0.5)));
    }
    let x = drifting();
    assert_eq!(x.pv.len(), 10_000);
    let e = estimate(&x, LoopType::Flow, 0.5);
    assert!(!e.stiction() && e.one_step.is_some(), "{:?}", e.verdict);
    g.bench_function("first-order.toml, no oscillation", |b| {
        b.iter(|| estimate(&x, LoopType::Flow, 0.5))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
