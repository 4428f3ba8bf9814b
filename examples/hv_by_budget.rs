//! Does more search fit the training noise harder? On `problems/third-order-sp1.toml` (4
//! training seeds), `optimize::run` at budgets 100, 200, 500 and 2000 for 8 optimiser seeds;
//! each run's reported front (the validated front) and, for comparison, its training front
//! are re-simulated on 16 fresh noise seeds (neither training, validation nor hold-out) and
//! scored by the hypervolume of the fresh figures on a log ISE scale: objectives
//! `(ln ISE ratio, reversals/h, energy)` against the reference `(0, 2 x the knocker-off
//! reversal rate... capped by the box's largest wear, the box's largest energy)`.
//!
//! `cargo run --release --example hv_by_budget` (about 3 minutes on 2 cores).

mod common;

use std::path::Path;

use common::{fresh_evaluator, fresh_hv, mean_sd, run_at, validated_front};
use knockopt::problem::{KnockerSetting, load};

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/third-order-sp1.toml");
    let cfg = load(&path).unwrap();
    let budgets = [100usize, 200, 500, 2000];
    let seeds: Vec<u64> = (0..8).collect();
    let fresh_seeds: Vec<u64> = (2_000_000..2_000_016).collect();
    let mut rows = Vec::new();
    for &b in &budgets {
        let (mut hv_val, mut hv_train, mut n_front, mut secs) = (vec![], vec![], vec![], vec![]);
        for &seed in &seeds {
            let r = run_at(&cfg, b, Some(seed), None);
            // Log ISE axis from 0 (no improvement); wear up to the box's largest (two
            // reversals per shortest period); energy up to the box's largest.
            let (fresh, reference) = fresh_evaluator(&cfg, &r, &fresh_seeds);
            let val = validated_front(&r);
            let train: Vec<KnockerSetting> = r
                .search
                .front
                .iter()
                .map(|&i| r.search.evaluations[i].setting)
                .collect();
            hv_val.push(fresh_hv(&fresh, &val, reference));
            hv_train.push(fresh_hv(&fresh, &train, reference));
            n_front.push(val.len() as f64);
            secs.push(r.seconds);
        }
        rows.push((
            b,
            mean_sd(&hv_val),
            mean_sd(&hv_train),
            mean_sd(&n_front),
            mean_sd(&secs),
        ));
    }
    println!(
        "| budget | fresh HV of the reported (validated) front | fresh HV of the training front | validated front size | run seconds |"
    );
    println!("|---|---|---|---|---|");
    for (b, v, t, n, s) in rows {
        println!(
            "| {b} | {:.1} ± {:.1} | {:.1} ± {:.1} | {:.0} ± {:.0} | {:.2} ± {:.2} |",
            v.0, v.1, t.0, t.1, n.0, n.1, s.0, s.1
        );
    }
    println!("(mean ± std over 8 optimiser seeds; 16 fresh noise seeds 2000000..2000015)");
}
