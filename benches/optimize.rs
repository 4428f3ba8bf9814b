//! One optimisation run with validation (issue 12: the default run at budget 500 stays under
//! 2 s wall on 2 cores): window sizing, the search on 4 training seeds, validation of the
//! front layers on 16 seeds and the hold-out re-simulation of knee, pick and baselines on 64.
//! `cargo bench --bench optimize`.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use knockopt::optimize::run::{OptimizeSettings, run};
use knockopt::optimize::search::Costs;
use knockopt::problem::load;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("optimize_budget_500_validated");
    g.sample_size(10);
    for name in ["level-d4", "third-order", "first-order"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("problems/{name}.toml"));
        let cfg = load(&path).unwrap();
        let s = OptimizeSettings {
            costs: Costs {
                per_1000_reversals: 0.5,
                variability_per_hour: Some(10.0),
                max_reversals_per_hour: None,
                worst_band: false,
            },
            ..OptimizeSettings::default()
        };
        g.bench_function(name, |b| b.iter(|| run(&cfg, &s).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
