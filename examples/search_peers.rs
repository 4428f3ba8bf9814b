//! Our search against peers on the same evaluator, budget and fresh seeds (issue 14's
//! setup): `problems/third-order-sp1.toml`, 4 training seeds. For budgets 100, 200, 500 and
//! 2000 and 10 optimiser seeds each:
//! - **ours**: `optimize::run` (the reported front is the validated one; its training front
//!   is judged as well);
//! - **NSGA-II** from the `heuropt` crate (dev-dependency) with SBX crossover (eta 15) and
//!   polynomial mutation (eta 20, probability 1/3) on `(ln a, tau, hk)`, `tau` and `hk`
//!   rounded to whole samples, `hk` lifted to `tau + 1` and `a` capped as our box does;
//!   population 20 and 50 (generations = budget / population - 1; every call counts against
//!   the budget, duplicates included, as heuropt counts them). Its front is the
//!   non-dominated set of every setting it evaluated (an archive: kinder to it than its final
//!   population);
//! - **random search**: uniform (tau, hk) pairs x log-uniform amplitudes;
//! - the **reference**: every (tau, hk) pair of the box x 200 log-spaced amplitudes.
//!
//! Every front is re-simulated on 16 fresh noise seeds (neither training, validation nor
//! hold-out) and scored by the log-ISE hypervolume `(ln ISE ratio, reversals/h, energy)`
//! against `(0, the box's largest wear, the box's largest energy)`.
//!
//! `cargo run --release --example search_peers` (about 15 minutes on 2 cores; `-- --quick`
//! for 3 optimiser seeds, budgets 100 and 500, 50 amplitudes; environment `SEED0`,
//! `NSEEDS`, `FRESH0` and `NFRESH` move the optimiser and fresh noise seeds for a held-out
//! check).

mod common;

use std::path::Path;
use std::sync::Mutex;

use common::{Study, env_u64, fresh_hv, front_of, mean_sd, run_at, validated_front};
use heuropt::prelude::*;
use knockopt::optimize::objective::Evaluator;
use knockopt::optimize::pareto::non_dominated;
use knockopt::optimize::search::random_search;
use knockopt::problem::{KnockerSetting, load};

/// The knocker box seen by NSGA-II: `(ln a, tau, hk)` continuous, decoded to a setting.
struct Knock<'a> {
    ev: &'a Evaluator,
    /// Every setting evaluated with its training objectives (None: not feasible).
    seen: Mutex<Vec<(KnockerSetting, Option<[f64; 3]>)>>,
}

impl Knock<'_> {
    fn bounds(&self) -> Vec<(f64, f64)> {
        let oc = &self.ev.oc;
        vec![
            (oc.a_min.ln(), oc.a_max.ln()),
            (oc.tau_min as f64 - 0.499, oc.tau_max as f64 + 0.499),
            (oc.hk_min as f64 - 0.499, oc.hk_max as f64 + 0.499),
        ]
    }

    fn decode(&self, x: &[f64]) -> KnockerSetting {
        let oc = &self.ev.oc;
        let tau = (x[1].round() as u32).clamp(oc.tau_min, oc.tau_max);
        let hk = (x[2].round() as u32).clamp(oc.hk_min.max(tau + 1), oc.hk_max);
        let a = x[0].exp().clamp(oc.a_min, oc.a_cap(tau).max(oc.a_min));
        KnockerSetting { a, tau, hk }
    }
}

impl Problem for Knock<'_> {
    type Decision = Vec<f64>;
    fn objectives(&self) -> ObjectiveSpace {
        ObjectiveSpace::new(vec![
            Objective::minimize("ln ISE ratio"),
            Objective::minimize("reversals per hour"),
            Objective::minimize("energy"),
        ])
    }
    fn evaluate(&self, x: &Vec<f64>) -> heuropt::prelude::Evaluation {
        let s = self.decode(x);
        let e = self.ev.evaluate(s, 0).objectives();
        self.seen.lock().unwrap().push((s, e));
        match e {
            Some(o) => heuropt::prelude::Evaluation::new(vec![o[0].ln(), o[1], o[2]]),
            None => heuropt::prelude::Evaluation::constrained(vec![1e3, 1e9, 1e9], 1.0),
        }
    }
}

/// NSGA-II at `budget` evaluations with population `pop`; the training front's settings.
fn nsga2(ev: &Evaluator, budget: usize, pop: usize, seed: u64) -> Vec<KnockerSetting> {
    let k = Knock {
        ev,
        seen: Mutex::new(Vec::new()),
    };
    let b = k.bounds();
    let mut opt = Nsga2::new(
        Nsga2Config {
            population_size: pop,
            generations: budget / pop - 1,
            seed,
        },
        RealBounds::new(b.clone()),
        CompositeVariation {
            crossover: SimulatedBinaryCrossover::new(b.clone(), 15.0, 0.5),
            mutation: PolynomialMutation::new(b, 20.0, 1.0 / 3.0),
        },
    );
    let r = opt.run(&k);
    assert_eq!(r.evaluations, budget);
    let seen = k.seen.into_inner().unwrap();
    let ok: Vec<(KnockerSetting, [f64; 3])> = seen
        .into_iter()
        .filter_map(|(s, e)| e.map(|o| (s, o)))
        .collect();
    let pts: Vec<[f64; 3]> = ok.iter().map(|p| p.1).collect();
    non_dominated(&pts).into_iter().map(|i| ok[i].0).collect()
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/third-order-sp1.toml");
    let cfg = load(&path).unwrap();
    let budgets: Vec<usize> = if quick {
        vec![100, 500]
    } else {
        vec![100, 200, 500, 2000]
    };
    // `SEED0` / `NSEEDS` move the optimiser seeds (ours, NSGA-II's and random search's),
    // `FRESH0` / `NFRESH` the fresh noise seeds the fronts are judged on: a held-out check,
    // e.g. `SEED0=200 FRESH0=5000000`.
    let s0 = env_u64("SEED0", 0);
    let seeds: Vec<u64> = (s0..s0 + env_u64("NSEEDS", if quick { 3 } else { 10 })).collect();
    let n_a = if quick { 50 } else { 200 };
    let f0 = env_u64("FRESH0", 2_000_000);
    let n_fresh = env_u64("NFRESH", 16);
    let fresh_seeds: Vec<u64> = (f0..f0 + n_fresh).collect();
    let study = Study::new(&cfg, n_a, &fresh_seeds);
    let (fresh, reference, train) = (&study.fresh, study.reference, &study.train);
    let (en, en_hv) = (&study.enumeration, study.enumeration_hv);
    println!(
        "reference front: {} evaluations, front {} points, fresh HV {en_hv:.2}",
        en.evaluations.len(),
        en.front.len()
    );
    println!("| method | budget | fresh HV (mean ± std) | % of the reference | worst run (%) |");
    println!("|---|---|---|---|---|");
    let row = |name: &str, b: usize, hv: &[f64]| {
        let (m, sd) = mean_sd(hv);
        let worst = hv.iter().cloned().fold(f64::INFINITY, f64::min);
        println!(
            "| {name} | {b} | {m:.1} ± {sd:.1} | {:.2} | {:.2} |",
            100.0 * m / en_hv,
            100.0 * worst / en_hv
        );
    };
    for &b in &budgets {
        let (mut ours, mut ours_train, mut rnd) = (vec![], vec![], vec![]);
        let (mut ns20, mut ns50) = (vec![], vec![]);
        for &seed in &seeds {
            let r = run_at(&cfg, b, Some(seed), None);
            assert_eq!(r.window.samples, study.base.window.samples);
            ours.push(fresh_hv(fresh, &validated_front(&r), reference));
            ours_train.push(fresh_hv(fresh, &front_of(&r.search), reference));
            rnd.push(fresh_hv(
                fresh,
                &front_of(&random_search(train, b, seed)),
                reference,
            ));
            ns20.push(fresh_hv(fresh, &nsga2(train, b, 20, seed), reference));
            ns50.push(fresh_hv(fresh, &nsga2(train, b, 50, seed), reference));
        }
        row("ours (reported, validated front)", b, &ours);
        row("ours (training front)", b, &ours_train);
        row("NSGA-II (heuropt), population 20", b, &ns20);
        row("NSGA-II (heuropt), population 50", b, &ns50);
        row("random search", b, &rnd);
    }
    println!(
        "(mean ± std over {} optimiser seeds from {s0}; {n_fresh} fresh noise seeds {f0}..{})",
        seeds.len(),
        f0 + n_fresh - 1
    );
}
