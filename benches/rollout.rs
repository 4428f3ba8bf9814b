//! Closed-loop steps per second on one core (criterion). Each benchmark runs one full
//! knocker rollout (no trace) of a bundled problem; throughput is reported in samples
//! (closed-loop steps). The `-lanes-<isa>` rows run 16 settings of the same problem in SIMD
//! lanes on one thread, throughput in lane-steps (one setting's sample).

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use knockopt::problem::{KnockerSetting, ProblemFile, RawValve};
use knockopt::sim::{BatchOptions, Exogenous, Isa, NoTrace, rollout, rollout_batch};

fn bench_case(c: &mut Criterion, label: &str, file: &str, valve: Option<RawValve>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(file);
    let mut raw = ProblemFile::read(&path).expect("problem file");
    if let Some(v) = valve {
        raw.valve = v;
    }
    let cfg = raw.check(&path).expect("valid problem");
    let exo = Exogenous::new(&cfg, cfg.seed);
    let setting = cfg.knocker.setting;
    let mut g = c.benchmark_group("rollout");
    g.throughput(Throughput::Elements(cfg.timing.n_steps as u64));
    g.bench_function(label, |b| {
        b.iter(|| {
            std::hint::black_box(
                rollout(&cfg, std::hint::black_box(&exo), setting, &mut NoTrace).unwrap(),
            )
        })
    });
    // The same rollout in lanes: 16 settings (the setting with amplitudes from 0.5 to 1.25
    // of its own) stepped in lockstep on one core; throughput in lane-steps.
    let settings: Vec<_> = (0..16)
        .map(|i| {
            setting.map(|s| KnockerSetting {
                a: s.a * (0.5 + 0.05 * i as f64),
                ..s
            })
        })
        .collect();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    g.throughput(Throughput::Elements(16 * cfg.timing.n_steps as u64));
    for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
        if !isa.available() || setting.is_none() {
            continue;
        }
        let opts = BatchOptions {
            share_prefix: false,
            isa,
        };
        g.bench_function(format!("{label}-lanes-{}", isa.name()), |b| {
            b.iter(|| {
                one.install(|| {
                    std::hint::black_box(rollout_batch(&cfg, &exo, &settings, opts, &|| {}))
                })
            })
        });
    }
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_case(c, "first-order", "first-order.toml", None);
    bench_case(c, "third-order", "third-order.toml", None);
    bench_case(
        c,
        "foptd-one-parameter",
        "foptd-physical.toml",
        Some(RawValve::OneParameter { d: 0.22 }),
    );
    bench_case(c, "level-d4", "level-d4.toml", None);
    bench_case(c, "foptd-physical-valve", "foptd-physical.toml", None);
    bench_case(c, "cstr", "cstr-d4.toml", None);
}

criterion_group! {
    name = rollout_benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(rollout_benches);
