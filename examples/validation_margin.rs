//! How wide a margin should a dominance on validation clear before it drops a setting?
//! (`OptimizeSettings::dominance_z`, default `validate::NOISE_Z`.) On
//! `problems/third-order-sp1.toml` at budgets 200 and 500, for optimiser seeds `SEED0..`
//! (`NSEEDS`, default 10 from 0; the default margin was chosen on seeds 10-29), each margin
//! validates the same search. Every validated candidate is then re-simulated on 64 fresh
//! noise seeds (4,000,000-63: neither training, validation nor hold-out), and the candidates
//! that no other candidate dominates on those fresh means are taken as the truth. Per run:
//! the validated front's size, how many truly non-dominated candidates it keeps (recall) and
//! how many of its members are truly non-dominated (precision), and the fresh log-ISE
//! hypervolume of the front in % of that of all candidates (100 % is the most a filter of
//! these candidates can give). Candidates dominated by the knocker-off loop or infeasible on
//! validation are left out (every margin drops them).
//!
//! `cargo run --release --example validation_margin` (about 4 minutes on 2 cores).

mod common;

use std::path::Path;

use common::{env_u64, fresh_evaluator, mean_sd};
use knockopt::optimize::pareto::{hypervolume_3d, non_dominated};
use knockopt::optimize::run::{OptimizeSettings, run};
use knockopt::optimize::validate::evaluate_all;
use knockopt::problem::load;

fn main() {
    let cfg =
        load(Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/third-order-sp1.toml")).unwrap();
    let s0 = env_u64("SEED0", 0);
    let seeds: Vec<u64> = (s0..s0 + env_u64("NSEEDS", 10)).collect();
    let fresh_seeds: Vec<u64> = (4_000_000..4_000_064).collect();
    let margins = [0.0, 1.0, 2.0, 10.0];
    println!(
        "| budget | margin (standard errors) | validated front (settings) | recall | precision | fresh HV, % of all candidates' (min) |"
    );
    println!("|---|---|---|---|---|---|");
    for budget in [200usize, 500] {
        // Per margin: sizes, recall, precision and HV share per run.
        let mut rows: Vec<[Vec<f64>; 4]> = vec![Default::default(); margins.len()];
        for &seed in &seeds {
            let runs: Vec<_> = margins
                .iter()
                .map(|&z| {
                    let mut s = OptimizeSettings::default();
                    s.overrides.budget = Some(budget);
                    s.overrides.seed = Some(seed);
                    s.dominance_z = z;
                    run(&cfg, &s).unwrap()
                })
                .collect();
            // The same search and candidates under every margin.
            let c0 = &runs[0].validation.candidates;
            for r in &runs[1..] {
                assert_eq!(r.validation.candidates.len(), c0.len());
            }
            let (fresh, reference) = fresh_evaluator(&cfg, &runs[0], &fresh_seeds);
            let settings: Vec<_> = c0.iter().map(|c| c.setting).collect();
            let figs = evaluate_all(&fresh, &settings);
            // Candidates every margin judges: feasible and not dominated by knocker-off.
            let judged: Vec<usize> = (0..c0.len())
                .filter(|&k| {
                    c0[k].validation.objectives().is_some()
                        && !c0[k]
                            .note
                            .as_deref()
                            .is_some_and(|n| n.contains("knocker-off"))
                        && figs[k].objectives().is_some()
                })
                .collect();
            let pts: Vec<[f64; 3]> = judged
                .iter()
                .map(|&k| figs[k].objectives().unwrap())
                .collect();
            let truth: Vec<usize> = non_dominated(&pts).into_iter().map(|i| judged[i]).collect();
            let hv = |ks: &[usize]| {
                let p: Vec<[f64; 3]> = ks
                    .iter()
                    .filter_map(|&k| figs[k].objectives())
                    .map(|o| [o[0].ln(), o[1], o[2]])
                    .collect();
                let nd: Vec<[f64; 3]> = non_dominated(&p).into_iter().map(|i| p[i]).collect();
                hypervolume_3d(&nd, reference)
            };
            let all_hv = hv(&judged);
            for (row, r) in rows.iter_mut().zip(&runs) {
                let front: Vec<usize> = judged
                    .iter()
                    .copied()
                    .filter(|&k| r.validation.candidates[k].confirmed)
                    .collect();
                let tp = front.iter().filter(|k| truth.contains(k)).count() as f64;
                row[0].push(front.len() as f64);
                row[1].push(tp / truth.len() as f64);
                row[2].push(tp / front.len().max(1) as f64);
                row[3].push(100.0 * hv(&front) / all_hv);
            }
        }
        for (z, row) in margins.iter().zip(&rows) {
            let min = row[3].iter().copied().fold(f64::MAX, f64::min);
            println!(
                "| {budget} | {z} | {:.0} | {:.3} | {:.3} | {:.2} ({min:.2}) |",
                mean_sd(&row[0]).0,
                mean_sd(&row[1]).0,
                mean_sd(&row[2]).0,
                mean_sd(&row[3]).0
            );
        }
    }
    println!(
        "(mean over {} optimiser seeds from {s0}; truth and hypervolume on 64 fresh noise seeds 4000000..4000063)",
        seeds.len()
    );
}
