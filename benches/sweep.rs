//! The 288-point sweep of the paper's CSTR study, run on the third-order problem (20,000
//! samples per point), on all cores (rayon). Throughput is in evaluations (grid points):
//! the sweep as `knockopt sweep` runs it, the same points as full rollouts one after another,
//! and in SIMD lanes on each instruction set the CPU has (full rollouts and shared prefix).

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use knockopt::problem::load;
use knockopt::sim::{BatchOptions, Isa, rollout_batch};
use knockopt::sweep::{Grid, run};

fn benches(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/third-order.toml");
    let cfg = load(&path).unwrap();
    assert_eq!(cfg.timing.n_steps, 20_000);
    // a: 8 amplitudes from 0.25 d to 2 d; tau 1..8, hk 2..9 samples: 8 x 36 = 288 valid points.
    let d = cfg.knocker.d_estimate;
    let grid = Grid {
        a: (1..=8).map(|i| d * 0.25 * i as f64).collect(),
        tau: (1..=8).collect(),
        hk: (2..=9).collect(),
    };
    assert_eq!(grid.settings().0.len(), 288);
    let mut g = c.benchmark_group("sweep");
    g.throughput(Throughput::Elements(288));
    g.sample_size(10);
    g.bench_function("third-order-288", |b| {
        b.iter(|| std::hint::black_box(run(&cfg, &grid, &[cfg.seed], &|| {}).unwrap()))
    });
    // For comparison: the same 288 points as independent full rollouts (no shared prefix),
    // one after another (no lanes) ...
    let settings = grid.settings().0;
    let exo = knockopt::sim::Exogenous::new(&cfg, cfg.seed);
    g.bench_function("third-order-288-unshared", |b| {
        use rayon::prelude::*;
        b.iter(|| {
            let r: Vec<_> = settings
                .par_iter()
                .map(|s| {
                    knockopt::sim::rollout(&cfg, &exo, Some(*s), &mut knockopt::sim::NoTrace)
                        .unwrap()
                })
                .collect();
            std::hint::black_box(r)
        })
    });
    // ... and in lanes on each instruction set this CPU has, full rollouts and with the
    // shared knocker-off prefix.
    let opt: Vec<_> = settings.iter().map(|s| Some(*s)).collect();
    for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
        if !isa.available() {
            continue;
        }
        for share_prefix in [false, true] {
            let label = format!(
                "third-order-288-lanes-{}-{}",
                isa.name(),
                if share_prefix { "shared" } else { "full" }
            );
            let opts = BatchOptions { share_prefix, isa };
            g.bench_function(label, |b| {
                b.iter(|| std::hint::black_box(rollout_batch(&cfg, &exo, &opt, opts, &|| {})))
            });
        }
    }
    g.finish();
    // The full `optimize` job at budget 500 with noise averaged over 4 seeds (scenario
    // set-up included), as `knockopt optimize problems/third-order.toml` runs it.
    let mut g = c.benchmark_group("optimize");
    g.sample_size(10);
    let oc =
        knockopt::optimize::OptimizeConfig::check(cfg.optimize.as_ref().unwrap(), &cfg).unwrap();
    assert_eq!((oc.budget, oc.seeds.len()), (500, 4));
    g.bench_function("third-order-budget-500", |b| {
        b.iter(|| {
            let ev = knockopt::optimize::objective::Evaluator::new(&cfg, &oc).unwrap();
            std::hint::black_box(knockopt::optimize::search::optimize(
                &ev,
                &Default::default(),
            ))
        })
    });
    g.finish();
}

criterion_group!(sweep_benches, benches);
criterion_main!(sweep_benches);
