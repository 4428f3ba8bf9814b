//! Quality of the Pareto search on the third-order problem with noise averaged over 4 seeds:
//! hypervolume against budget for our search, uniform random search, and a dense enumeration
//! (every integer (tau, hk) pair of the box x 200 amplitudes). Run with
//! `cargo bench --bench search_quality` (add `-- --quick` for 3 optimiser seeds and 50 amplitudes).

use std::path::Path;
use std::time::Instant;

use knockopt::optimize::objective::Evaluator;
use knockopt::optimize::pareto::hypervolume_3d;
use knockopt::optimize::search::{SearchOptions, enumerate, optimize, random_search};
use knockopt::optimize::{OptimizeConfig, RawOptimize};
use knockopt::problem::load;

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (m, s)
}

fn hv(r: &knockopt::optimize::search::SearchResult, reference: [f64; 3]) -> f64 {
    let pts: Vec<[f64; 3]> = r
        .front
        .iter()
        .filter_map(|&i| r.evaluations[i].objectives())
        .collect();
    hypervolume_3d(&pts, reference)
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/third-order.toml");
    let cfg = load(&path).unwrap();
    let budgets = [100usize, 250, 500, 1000, 2000];
    let runs = if quick { 3 } else { 10 };
    let n_a = if quick { 50 } else { 200 };
    let raw = RawOptimize {
        seeds: Some(vec![0, 1, 2, 3]),
        budget: Some(2000),
        ..Default::default()
    };
    let oc = OptimizeConfig::check(&raw, &cfg).unwrap();
    let ev = Evaluator::new(&cfg, &oc).unwrap();
    let t = Instant::now();
    let en = enumerate(&ev, n_a);
    println!(
        "enumeration: {} evaluations in {:.1} s, front {} points, HV {:.6e} (reference {:?})",
        en.evaluations.len(),
        t.elapsed().as_secs_f64(),
        en.front.len(),
        en.hypervolume,
        en.reference
    );
    // A tighter reference: the largest wear any enumerated setting showed.
    let max_wear = en
        .evaluations
        .iter()
        .filter_map(|e| e.objectives())
        .map(|f| f[1])
        .fold(0.0, f64::max);
    let tight = [1.0, max_wear, en.reference[2]];
    let en_tight = hv(&en, tight);
    println!("tight reference {tight:?}: enumeration HV {en_tight:.6e}");
    println!(
        "budget reference | ours mean (sd) | ours/enum (worst run) | random mean (sd) | random/enum | ours time (s)"
    );
    for &b in &budgets {
        let mut ours = Vec::new();
        let mut rnd = Vec::new();
        let mut secs = Vec::new();
        for s in 0..runs {
            let mut o = oc.clone();
            o.budget = b;
            o.seed = s as u64;
            let evb = Evaluator::new(&cfg, &o).unwrap();
            let t = Instant::now();
            let r = optimize(&evb, &SearchOptions::default());
            secs.push(t.elapsed().as_secs_f64());
            ours.push((r.hypervolume, hv(&r, tight)));
            let rr = random_search(&evb, b, 1000 + s as u64);
            rnd.push((rr.hypervolume, hv(&rr, tight)));
        }
        for (k, (name, e_hv)) in [("default", en.hypervolume), ("tight", en_tight)]
            .iter()
            .enumerate()
        {
            let o: Vec<f64> = ours
                .iter()
                .map(|p| if k == 0 { p.0 } else { p.1 })
                .collect();
            let r: Vec<f64> = rnd.iter().map(|p| if k == 0 { p.0 } else { p.1 }).collect();
            let (om, os) = mean_sd(&o);
            let (rm, rs) = mean_sd(&r);
            println!(
                "{b:>6} {name:>7} | {om:.6e} ({os:.2e}) | {:.4} (min {:.4}) | {rm:.6e} ({rs:.2e}) | {:.4} | {:.2}",
                om / e_hv,
                o.iter().cloned().fold(f64::MAX, f64::min) / e_hv,
                rm / e_hv,
                secs.iter().sum::<f64>() / secs.len() as f64
            );
        }
    }
}
