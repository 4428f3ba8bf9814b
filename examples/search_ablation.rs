//! Which search phases carry weight? On `problems/third-order-sp1.toml` (issue 14's setup:
//! 4 training seeds), `optimize::run` at budgets 200 and 500 for 10 optimiser seeds with all
//! phases, with each phase switched off (`phases`, its budget going to the others), and
//! with none (the initial design plus space-filling points); rows 5 and 6 switch off the
//! gp surrogates' likelihood fits, then argmin's whole part (Brent and the fits).
//! Each run's reported front is re-simulated on 16 fresh noise seeds (neither training,
//! validation nor hold-out) and scored by the hypervolume of the fresh figures on a log ISE
//! scale, `(ln ISE ratio, reversals/h, energy)` against `(0, the box's largest wear, the
//! box's largest energy)`. The reference front: every (tau, hk) pair of the box x 200
//! log-spaced amplitudes, evaluated on the training seeds, its front re-simulated likewise.
//! A row's change against all phases is the mean ± standard error of the per-seed
//! differences (the same optimiser seed starts both runs from the same initial design), with
//! the number of seeds where all phases did better.
//!
//! `cargo run --release --example search_ablation` (about 2 minutes on 2 cores; `-- --quick`
//! for 3 optimiser seeds and 50 amplitudes, `-- --only 0,2` for rows 0 and 2 only;
//! environment `SEED0` and `FRESH0` move the optimiser seeds and the fresh noise seeds, for a
//! tuning set apart from the reported one: `SEED0=10 FRESH0=3000000`; `NSEEDS` sets the
//! number of optimiser seeds, `PROBLEM` another problem file, e.g.
//! `PROBLEM=problems/level-d4.toml NSEEDS=100 SEED0=100 ... -- --only 0,2`; `NFRESH` the
//! number of fresh seeds, default 16; `PER_SEED=1`
//! also prints each seed's figure to standard error; `QP_MODEL=quadratic` or `random` sets
//! the qp phase's model, `[optimize] qp_model`, default `gp`).

mod common;

use std::path::Path;

use common::{Study, env_u64, fresh_hv, front_of, mean_sd, run_at, validated_front};
use knockopt::problem::{QpModel, SearchPhase, load};

fn main() {
    use SearchPhase::*;
    let quick = std::env::args().any(|a| a == "--quick");
    // `PROBLEM` (a path from the crate's root) studies another problem, with its own
    // default optimiser settings.
    let problem = std::env::var("PROBLEM").unwrap_or("problems/third-order-sp1.toml".into());
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(&problem);
    let mut cfg = load(&path).unwrap();
    // `QP_MODEL=quadratic` (or `random`, `gp`): the qp phase's model (`[optimize] qp_model`).
    if let Ok(m) = std::env::var("QP_MODEL") {
        let m = QpModel::parse(&m).expect("QP_MODEL: one of quadratic, gp, random");
        cfg.optimize.get_or_insert_default().qp_model = Some(m);
    }
    let budgets = [200usize, 500];
    let s0 = env_u64("SEED0", 0);
    let seeds: Vec<u64> = (s0..s0 + env_u64("NSEEDS", if quick { 3 } else { 10 })).collect();
    let n_a = if quick { 50 } else { 200 };
    let f0 = env_u64("FRESH0", 2_000_000);
    let n_fresh = env_u64("NFRESH", 16);
    let fresh_seeds: Vec<u64> = (f0..f0 + n_fresh).collect();
    let configs: Vec<(&str, Vec<SearchPhase>)> = vec![
        ("all phases", SearchPhase::ALL.to_vec()),
        ("without Brent (argmin)", vec![Qp, Refine, Fit]),
        ("without the QPs (clarabel)", vec![Brent, Refine, Fit]),
        ("without the refinement", vec![Brent, Qp, Fit]),
        ("none (design + space filling)", vec![]),
        // The surrogates' likelihood fits are argmin's other part: without them the gp
        // surrogates keep their starting hyperparameters.
        ("without the fits (argmin)", vec![Brent, Qp, Refine]),
        ("without argmin (Brent and the fits)", vec![Qp, Refine]),
    ];
    // `--only 0,2`: just these rows of the table (for a quick comparison).
    let args: Vec<String> = std::env::args().collect();
    let only: Option<Vec<usize>> = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect());
    let configs: Vec<_> = configs
        .into_iter()
        .enumerate()
        .filter(|(i, _)| only.as_ref().is_none_or(|o| o.contains(i)))
        .map(|(_, c)| c)
        .collect();
    // The window and scenarios of a default run, the fresh evaluator and the reference.
    let study = Study::new(&cfg, n_a, &fresh_seeds);
    let (fresh, reference) = (&study.fresh, study.reference);
    let (en, en_hv) = (&study.enumeration, study.enumeration_hv);
    let en_front = front_of(en);
    println!(
        "{problem}: reference front {} evaluations ({} pairs x {n_a} amplitudes), front {} points, fresh HV {en_hv:.2}",
        en.evaluations.len(),
        en.evaluations.len() / n_a,
        en_front.len()
    );
    println!(
        "| phases | budget | fresh HV (mean ± std) | % of the reference | change against all phases (% of the reference, ± its standard error over the seeds) | seeds where all phases did better | argmin iterations | validated front (settings) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &b in &budgets {
        // The first row's per-seed figures, which every row is paired with.
        let mut all_hv: Option<Vec<f64>> = None;
        for (name, phases) in &configs {
            let (mut hv, mut iters, mut sizes) = (Vec::new(), Vec::new(), Vec::new());
            for &seed in &seeds {
                let r = run_at(&cfg, b, Some(seed), Some(phases.clone()));
                assert_eq!(r.window.samples, study.base.window.samples);
                let front = validated_front(&r);
                sizes.push(front.len() as f64);
                hv.push(fresh_hv(fresh, &front, reference));
                iters.push(r.search.solver_iterations as f64);
            }
            if std::env::var_os("PER_SEED").is_some() {
                // Each seed's fresh hypervolume, in % of the reference (to find outliers).
                let v: Vec<String> = seeds
                    .iter()
                    .zip(&hv)
                    .map(|(s, h)| format!("{s}: {:.2}", 100.0 * h / en_hv))
                    .collect();
                eprintln!("{name}, budget {b}: {}", v.join(", "));
            }
            let (m, sd) = mean_sd(&hv);
            let first = all_hv.is_none();
            // The same optimiser seed with and without the phase starts from the same
            // initial design: the per-seed difference removes that shared spread.
            let base = all_hv.get_or_insert_with(|| hv.clone());
            let diff: Vec<f64> = hv
                .iter()
                .zip(base.iter())
                .map(|(x, y)| 100.0 * (x - y) / en_hv)
                .collect();
            let (dm, dsd) = mean_sd(&diff);
            let better = hv.iter().zip(base.iter()).filter(|(x, y)| y > x).count();
            let (change, better) = if first {
                ("0".to_string(), "-".to_string())
            } else {
                (
                    format!("{dm:+.2} ± {:.2}", dsd / (diff.len() as f64).sqrt()),
                    format!("{better} of {}", diff.len()),
                )
            };
            println!(
                "| {name} | {b} | {m:.2} ± {sd:.2} | {:.2} | {change} | {better} | {:.0} | {:.0} |",
                100.0 * m / en_hv,
                mean_sd(&iters).0,
                mean_sd(&sizes).0
            );
        }
    }
    println!(
        "(mean ± std over {} optimiser seeds from {s0}; {n_fresh} fresh noise seeds {f0}..{})",
        seeds.len(),
        f0 + n_fresh - 1
    );
}
