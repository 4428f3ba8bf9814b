//! Do the optimiser's printed figures hold on the next hour? For the bundled level-d4,
//! first-order and third-order loops with their defaults (budget 500, costs 10 per hour of
//! knocker-off variability and 0.5 per 1000 reversals), the knee and the cost-weighted pick
//! are re-simulated on 64 noise seeds used by neither the training, the validation nor the hold-out set
//! (1,000,000 and up), on the run's scored window, with the simulator alone
//! (`metrics::evaluate`, not the optimiser's code), and compared with what the run printed:
//! the training figure the search saw and the hold-out figure it reports (knee and pick
//! are chosen on validation seeds, then re-simulated on 32 hold-out seeds). The ISE ratio
//! the product reports is pooled (total knocker ISE over total knocker-off ISE); the
//! geometric mean of the per-seed ratios is shown beside it.
//!
//! `cargo run --release --example validation_check` (about 10 s). Figures: geometric mean of
//! `ISE_knocker / ISE_PI` over the seeds, mean reversals per hour.

use std::path::Path;

use knockopt::metrics::evaluate;
use knockopt::optimize::run::{OptimizeSettings, run};
use knockopt::optimize::search::Costs;
use knockopt::problem::load;
use knockopt::sim::Exogenous;

const FRESH: u64 = 1_000_000;
const N_FRESH: u64 = 64;

fn main() {
    let only: Vec<String> = std::env::args().skip(1).collect();
    println!(
        "| loop | setting | train ISE ratio (pooled) | hold-out geometric-mean ISE ratio [p10-p90] | fresh geometric mean (64 seeds) | fresh/hold-out | train rev/h | hold-out rev/h | fresh rev/h | fresh/hold-out |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut worst: f64 = 0.0;
    let mut pooled = Vec::new();
    let mut worst_geo: f64 = 0.0;
    for name in ["level-d4", "first-order", "third-order"] {
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("problems/{name}.toml"));
        let cfg = load(&path).unwrap();
        let s = OptimizeSettings {
            costs: Costs {
                per_1000_reversals: 0.5,
                variability_per_hour: Some(10.0),
                max_reversals_per_hour: None,
                worst_band: false,
            },
            source: path.display().to_string(),
            ..OptimizeSettings::default()
        };
        let r = run(&cfg, &s).unwrap();
        let mut cw = cfg.clone();
        cw.timing.n_steps = cw.timing.k_score + r.window.samples;
        let used: Vec<u64> = r
            .optimizer
            .seeds
            .iter()
            .chain(&r.optimizer.validation_seeds)
            .chain(&r.optimizer.holdout_seeds)
            .copied()
            .collect();
        let marks = [("knee", r.validation.knee), ("pick", r.pick)];
        for (label, k) in marks {
            let Some(k) = k else {
                println!("| {name} | {label} | - | none | - | - | - | - | - | - |");
                continue;
            };
            let c = r.candidate(k);
            let mut logs = 0.0;
            let mut rev = 0.0;
            let (mut sk, mut sb) = (0.0, 0.0);
            for seed in FRESH..FRESH + N_FRESH {
                assert!(!used.contains(&seed));
                let cmp = evaluate(&cw, &Exogenous::new(&cw, seed), Some(c.setting)).unwrap();
                logs += cmp.ise_ratio.ln();
                rev += cmp.knocker.reversals_per_hour;
                sk += cmp.knocker.ise;
                sb += cmp.baseline.ise;
            }
            let fresh_ise = (logs / N_FRESH as f64).exp();
            let fresh_rev = rev / N_FRESH as f64;
            let v = c
                .holdout
                .as_ref()
                .expect("marked settings have hold-out figures");
            let qi = fresh_ise / v.ise_ratio_geometric;
            let qp = (sk / sb) / v.ise_ratio.mean;
            pooled.push(format!(
                "| {name} | {label} | {:.4} | {:.4} | {:.3} |",
                v.ise_ratio.mean,
                sk / sb,
                qp
            ));
            let qr = fresh_rev / v.reversals_per_hour.mean;
            worst = worst.max((qp - 1.0).abs()).max((qr - 1.0).abs());
            worst_geo = worst_geo.max((qi - 1.0).abs());
            println!(
                "| {name} | {label}: a = {:.3} %, tau {}, hk {} | {:.4} | {:.4} [{:.4}-{:.4}] | {:.4} | {:.3} | {:.1} | {:.1} [{:.0}-{:.0}] | {:.1} | {:.3} |",
                c.setting.a,
                c.setting.tau,
                c.setting.hk,
                c.training.ise_ratio,
                v.ise_ratio_geometric,
                v.ise_ratio.p10,
                v.ise_ratio.p90,
                fresh_ise,
                qi,
                c.training.reversals_per_hour,
                v.reversals_per_hour.mean,
                v.reversals_per_hour.p10,
                v.reversals_per_hour.p90,
                fresh_rev,
                qr
            );
        }
    }
    println!(
        "\n| loop | setting | hold-out pooled ISE ratio | fresh pooled | fresh/hold-out |\n|---|---|---|---|---|"
    );
    for l in &pooled {
        println!("{l}");
    }
    println!(
        "\nlargest deviation of a fresh figure from its hold-out figure (pooled ISE ratio, reversals/h): {:.1} %; of the geometric-mean ISE ratio: {:.1} %",
        100.0 * worst,
        100.0 * worst_geo
    );
}
