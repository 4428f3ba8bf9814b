//! Does judging a setting at its costliest band scenario (`Costs::worst_band`,
//! `--worst-band`) pay on the loop itself? For bundled loops, `optimize::run` with band
//! scenarios 0.8, 1 and 1.2 times the problem's band (budget 300, costs 10 per hour of
//! knocker-off variability and 0.5 per 1000 reversals): the pooled pick and the worst-band
//! pick of the same validated front, each re-simulated with the simulator alone
//! (`metrics::evaluate`) on the run's scored window at true bands 0.8, 0.9, 1, 1.1 and 1.2
//! times the problem's, on 32 noise seeds no run used (1,000,000 and up). Printed: each
//! pick's hourly cost at every true band, its mean and worst over the five.
//!
//! `cargo run --release --example worst_band` (about a minute on 2 cores).

use std::path::Path;

use knockopt::metrics::evaluate;
use knockopt::optimize::run::{OptimizeSettings, run};
use knockopt::optimize::search::Costs;
use knockopt::optimize::validate;
use knockopt::problem::{KnockerSetting, LoopConfig, RawOptimize, load};
use knockopt::sim::Exogenous;

const FRESH: u64 = 1_000_000;
const N_FRESH: u64 = 32;
const TRUE_BANDS: [f64; 5] = [0.8, 0.9, 1.0, 1.1, 1.2];

/// Hourly cost of `s` on `cfg` with its band scaled by `k`, over the fresh seeds.
fn cost_at(cfg: &LoopConfig, s: KnockerSetting, k: f64, c: &Costs) -> f64 {
    let mut cb = cfg.clone();
    cb.valve = cfg.valve.scaled(k);
    let (mut ik, mut ib, mut rev) = (0.0, 0.0, 0.0);
    for seed in FRESH..FRESH + N_FRESH {
        let m = evaluate(&cb, &Exogenous::new(&cb, seed), Some(s)).unwrap();
        ik += m.knocker.ise;
        ib += m.baseline.ise;
        rev += m.knocker.reversals_per_hour;
    }
    c.hourly(rev / N_FRESH as f64, ik / ib)
}

fn main() {
    let costs = Costs {
        per_1000_reversals: 0.5,
        variability_per_hour: Some(10.0),
        max_reversals_per_hour: None,
        worst_band: false,
    };
    let worst = Costs {
        worst_band: true,
        ..costs
    };
    print!("| loop | rule | pick (a %, tau, hk samples) |");
    for k in TRUE_BANDS {
        print!(" true band x{k} |");
    }
    println!(" mean | worst |");
    println!("|---|---|---|{}---|---|", "---|".repeat(TRUE_BANDS.len()));
    let (mut sum_p, mut sum_w, mut n_better, mut n) = (0.0, 0.0, 0, 0);
    for name in [
        "level-d4",
        "level-d6",
        "first-order",
        "third-order",
        "cstr-d4",
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("problems/{name}.toml"));
        let cfg = load(&path).unwrap();
        let s = OptimizeSettings {
            overrides: RawOptimize {
                band_scale: Some(vec![0.8, 1.0, 1.2]),
                budget: Some(300),
                ..RawOptimize::default()
            },
            costs,
            source: path.display().to_string(),
            ..OptimizeSettings::default()
        };
        let r = run(&cfg, &s).unwrap();
        let mut cw = cfg.clone();
        cw.timing.n_steps = cw.timing.k_score + r.window.samples;
        let mut means = [0.0; 2];
        for (j, (rule, c)) in [("pooled", &costs), ("worst band", &worst)]
            .into_iter()
            .enumerate()
        {
            let Some(k) = validate::pick(&r.validation, c) else {
                println!("| {name} | {rule} | knocker off | |");
                continue;
            };
            let set = r.validation.candidates[k].setting;
            let per: Vec<f64> = TRUE_BANDS
                .iter()
                .map(|&b| cost_at(&cw, set, b, &costs))
                .collect();
            let mean = per.iter().sum::<f64>() / per.len() as f64;
            let max = per.iter().copied().fold(f64::MIN, f64::max);
            means[j] = mean;
            print!(
                "| {name} | {rule} | {:.3}, {}, {} |",
                set.a, set.tau, set.hk
            );
            for p in &per {
                print!(" {p:.4} |");
            }
            println!(" {mean:.4} | {max:.4} |");
        }
        sum_p += means[0];
        sum_w += means[1];
        n_better += (means[1] < means[0]) as usize;
        n += 1;
    }
    println!(
        "\nmean over the loops of the mean cost: pooled {:.4}/h, worst band {:.4}/h; worst band cheaper on {n_better} of {n} loops",
        sum_p / n as f64,
        sum_w / n as f64
    );
}
