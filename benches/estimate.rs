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
use knockopt::problem::{ProblemFile, RawValve};
use knockopt::sim::{Exogenous, Trace, rollout};

#[path = "../tests/common/study_window.rs"]
mod study_window;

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

/// A 10,000-sample window of issue 17's study (`examples/estimate_accuracy.rs --
/// stick-slip`, `tests/common/study_window.rs`) of the flow loop with a good valve (band
/// 0): an AR(1) input load, a set-point step, every 2nd sample kept, noise seed 303. (With
/// a sticky valve a window this long holds a limit cycle.)
fn drifting() -> LoopData {
    study_window::study_window("first-order.toml", 2, 0.4, 0.0, 203, 10_000, 1.0).data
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
