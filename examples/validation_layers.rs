//! How many non-dominated layers of the training evaluations to validate
//! (`OptimizeSettings::layers`, default 2): the reported (validated) front's hypervolume on
//! 16 fresh noise seeds, per budget and layer count, on the problem and reference of
//! `search_peers` (`problems/third-order-sp1.toml`; the enumeration of every pair x 200
//! amplitudes on the training seeds, re-simulated on the fresh seeds).
//!
//! `cargo run --release --example validation_layers` (about 3 minutes on 2 cores).

mod common;

use std::path::Path;

use common::{Study, fresh_hv, mean_sd, validated_front};
use knockopt::load;

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/third-order-sp1.toml");
    let cfg = load(&path).unwrap();
    let fresh_seeds: Vec<u64> = (2_000_000..2_000_016).collect();
    let study = Study::new(&cfg, 200, &fresh_seeds);
    let en_hv = study.enumeration_hv;
    println!(
        "| budget | layers | validated settings (mean) | fresh HV, % of the reference (mean ± std) | wall s per run (mean) |"
    );
    println!("|---|---|---|---|---|");
    for budget in [200usize, 500] {
        for layers in [1usize, 2, 3, 4] {
            let (mut hv, mut n, mut secs) = (Vec::new(), 0usize, 0.0);
            for seed in 0..10u64 {
                let s = knockopt::optimize::run::OptimizeSettings {
                    overrides: knockopt::optimize::RawOptimize {
                        budget: Some(budget),
                        seed: Some(seed),
                        ..Default::default()
                    },
                    layers,
                    ..Default::default()
                };
                let r = knockopt::optimize::run::run(&cfg, &s).unwrap();
                n += r.validation.candidates.len();
                secs += r.seconds;
                hv.push(
                    100.0 * fresh_hv(&study.fresh, &validated_front(&r), study.reference) / en_hv,
                );
            }
            let (m, sd) = mean_sd(&hv);
            println!(
                "| {budget} | {layers} | {:.0} | {m:.2} ± {sd:.2} | {:.2} |",
                n as f64 / 10.0,
                secs / 10.0
            );
        }
    }
}
