//! Out-of-sample validation of the optimiser (issue 12), through the public API.

use std::path::Path;

use knockopt::error::OptimizeError;
use knockopt::metrics::evaluate;
use knockopt::optimize::RawOptimize;
use knockopt::optimize::pareto::dominates;
use knockopt::optimize::run::{OptimizeRun, OptimizeSettings, run};
use knockopt::problem::load;
use knockopt::sim::Exogenous;

fn level() -> knockopt::LoopConfig {
    load(Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/level-d4.toml")).unwrap()
}

fn settings(raw: RawOptimize) -> OptimizeSettings {
    OptimizeSettings {
        overrides: raw,
        ..OptimizeSettings::default()
    }
}

#[test]
fn training_validation_and_holdout_seeds_are_disjoint_by_default() {
    let cfg = level();
    let oc = settings(RawOptimize::default()).check(&cfg).unwrap();
    assert_eq!(
        oc.seeds,
        vec![1, 2, 3, 4],
        "4 training seeds from the problem's seed 1"
    );
    assert_eq!(oc.validation_seeds.len(), 16);
    assert_eq!(oc.holdout_seeds.len(), 64);
    for s in &oc.validation_seeds {
        assert!(
            !oc.seeds.contains(s),
            "validation seed {s} is a training seed"
        );
    }
    for s in &oc.holdout_seeds {
        assert!(!oc.seeds.contains(s) && !oc.validation_seeds.contains(s));
    }
    // Seeds near u64::MAX wrap and still avoid the training seeds.
    let oc = settings(RawOptimize {
        seeds: Some(vec![u64::MAX - 1, u64::MAX, 0]),
        ..Default::default()
    })
    .check(&cfg)
    .unwrap();
    assert!(oc.validation_seeds.iter().all(|s| !oc.seeds.contains(s)));
}

#[test]
fn overlapping_validation_seeds_are_refused_with_the_field() {
    let cfg = level();
    let e = settings(RawOptimize {
        seeds: Some(vec![0, 1, 2]),
        validation_seeds: Some(vec![2, 3]),
        ..Default::default()
    })
    .check(&cfg)
    .unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, OptimizeError::Invalid(_)) && msg.contains("optimize.validation_seeds"),
        "{msg}"
    );
    assert!(msg.contains("seed 2 is also a training seed"), "{msg}");
    let e = settings(RawOptimize {
        seeds: Some(vec![0, 1]),
        validation_seeds: Some(vec![5, 6]),
        holdout_seeds: Some(vec![6, 7]),
        ..Default::default()
    })
    .check(&cfg)
    .unwrap_err();
    assert!(e.to_string().contains("optimize.holdout_seeds"), "{e}");
}

#[test]
fn the_scored_window_is_lengthened_to_hold_30_periods_or_warned_about() {
    let cfg = level();
    let r = run(
        &cfg,
        &settings(RawOptimize {
            budget: Some(30),
            ..Default::default()
        }),
    )
    .unwrap();
    // The problem's own window holds about 6 knocker-off cycles (README, issue 12).
    assert!(r.window.problem_periods < 10.0, "{:?}", r.window);
    assert!(r.window.lengthened && r.window.samples > 3 * r.window.problem_samples);
    let mut med: Vec<f64> = r.training.iter().map(|s| s.periods).collect();
    med.sort_by(f64::total_cmp);
    assert!(med[med.len() / 2] >= 30.0, "median periods {med:?}");
    // Each scenario's own window is the lengthened one.
    for s in r.training.iter().chain(&r.validation.scenarios) {
        assert!((s.window_hours - r.window.hours).abs() < 1e-9);
    }
    // min_periods = 0 keeps the problem's duration and says so.
    let r = run(
        &cfg,
        &settings(RawOptimize {
            budget: Some(30),
            min_periods: Some(0.0),
            ..Default::default()
        }),
    )
    .unwrap();
    assert!(!r.window.lengthened);
    assert_eq!(r.window.samples, r.window.problem_samples);
    assert!(
        r.warnings.iter().any(|w| w.contains("fewer than 30")),
        "{:?}",
        r.warnings
    );
    assert!(
        r.to_string()
            .contains("warning: the problem's scored window")
    );
}

/// Pooled ISE ratio, mean reversal rate and energy of `k`'s setting on the validation
/// seeds, and per seed `(knocker ISE, knocker-off ISE, reversals per hour)`, simulated
/// independently of the optimiser's code.
fn resimulate(r: &OptimizeRun, cfg: &knockopt::LoopConfig, k: usize) -> ([f64; 3], Vec<[f64; 3]>) {
    let mut cw = cfg.clone();
    cw.timing.n_steps = cw.timing.k_score + r.window.samples;
    let s = r.candidate(k).setting;
    let per: Vec<[f64; 3]> = r
        .optimizer
        .validation_seeds
        .iter()
        .map(|&seed| {
            // The optimiser scores the setting regardless of the logic switch; level-d4's
            // band (4 %) is above the cutoff, so `evaluate` applies it too.
            let c = evaluate(&cw, &Exogenous::new(&cw, seed), Some(s)).unwrap();
            [c.knocker.ise, c.baseline.ise, c.knocker.reversals_per_hour]
        })
        .collect();
    let n = per.len() as f64;
    let sum = |i: usize| per.iter().map(|p| p[i]).sum::<f64>();
    (
        [
            sum(0) / sum(1),
            sum(2) / n,
            s.a * s.tau as f64 * cfg.timing.h,
        ],
        per,
    )
}

/// Whether the paired per-seed differences `k - j` clear 2 standard errors of their mean in
/// the ISE ratio (scaled by the mean knocker-off ISE) and in the reversal rate.
fn clears_two_standard_errors(j: &[[f64; 3]], k: &[[f64; 3]]) -> bool {
    let n = j.len() as f64;
    let scale = j.iter().map(|p| p[1]).sum::<f64>() / n;
    let clears = |d: Vec<f64>| {
        let m = d.iter().sum::<f64>() / n;
        let var = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
        m >= 2.0 * (var / n).sqrt()
    };
    clears(
        j.iter()
            .zip(k)
            .map(|(a, b)| (b[0] - a[0]) / scale)
            .collect(),
    ) && clears(j.iter().zip(k).map(|(a, b)| b[2] - a[2]).collect())
}

/// The evaluation index a note names after `prefix`.
fn named(note: &str, prefix: &str) -> Option<usize> {
    note.strip_prefix(prefix)?
        .split_whitespace()
        .next()?
        .trim_end_matches(',')
        .parse()
        .ok()
}

#[test]
fn a_setting_good_on_one_training_seed_only_is_not_confirmed() {
    let cfg = level();
    // One training seed and the problem's short window: the search fits that one noise
    // sequence (issue 12's measurement). The quadratic model's front of this run holds
    // members the validation seeds reject; the default model's (gp) front of the same run
    // had none that validation rejected, so the test pins the model whose front it checks.
    let r = run(
        &cfg,
        &settings(RawOptimize {
            budget: Some(150),
            seeds: Some(vec![1]),
            min_periods: Some(0.0),
            qp_model: Some(knockopt::problem::QpModel::Quadratic),
            ..Default::default()
        }),
    )
    .unwrap();
    let v = &r.validation;
    assert_eq!(v.dominance_z, 2.0);
    let not_confirmed: Vec<usize> = (0..v.candidates.len())
        .filter(|&k| v.candidates[k].training_front && !v.candidates[k].confirmed)
        .collect();
    assert!(
        !not_confirmed.is_empty(),
        "every training-front member was confirmed on 16 fresh seeds"
    );
    let position = |j: usize| v.candidates.iter().position(|c| c.index == j).unwrap();
    // Each not-confirmed training-front member is dominated on the validation seeds beyond
    // their noise: check a few against independent re-simulations.
    let mut checked = 0;
    for &k in not_confirmed.iter().take(3) {
        let note = v.candidates[k].note.clone().unwrap_or_default();
        let (fk, pk) = resimulate(&r, &cfg, k);
        if let Some(j) = named(&note, "dominated on validation by evaluation ") {
            assert!(
                note.contains("beyond the noise of the 16 validation scenarios"),
                "{note}"
            );
            let (fj, pj) = resimulate(&r, &cfg, position(j));
            assert!(
                dominates(&fj, &fk),
                "{fj:?} does not dominate {fk:?} ({note})"
            );
            assert!(
                clears_two_standard_errors(&pj, &pk),
                "{note}: within the noise"
            );
            checked += 1;
        } else {
            // Dominated by the knocker-off loop or infeasible: its ISE ratio is no better
            // than 1 at more wear, or it failed.
            assert!(
                note.contains("knocker-off") || note.contains("infeasible"),
                "{note}"
            );
        }
    }
    assert!(checked > 0, "no dominance claim was checked");
    // Confirmed members dominated on validation means say by whom; the dominance is within
    // the noise (independent re-simulation).
    let within: Vec<usize> = (0..v.candidates.len())
        .filter(|&k| v.candidates[k].confirmed && v.candidates[k].note.is_some())
        .collect();
    assert!(
        !within.is_empty(),
        "no confirmed member was dominated on means"
    );
    for &k in within.iter().take(3) {
        let note = v.candidates[k].note.clone().unwrap();
        let j = named(&note, "dominated on validation means by evaluation ").expect(&note);
        assert!(
            note.ends_with("within the noise of the 16 validation scenarios"),
            "{note}"
        );
        let (fk, pk) = resimulate(&r, &cfg, k);
        let (fj, pj) = resimulate(&r, &cfg, position(j));
        assert!(
            dominates(&fj, &fk),
            "{fj:?} does not dominate {fk:?} ({note})"
        );
        assert!(
            !clears_two_standard_errors(&pj, &pk),
            "{note}: beyond the noise"
        );
    }
    // The report and front.csv say so.
    let text = r.to_string();
    assert!(text.contains("not confirmed"));
    assert!(text.contains(&format!(
        "{} of the front dominated on validation means but within 2 standard errors",
        within.len()
    )));
    assert!(r.front_csv().contains(",not confirmed,"));
}

#[test]
fn a_dominance_margin_of_zero_drops_every_member_dominated_on_means() {
    let cfg = level();
    let mut s = settings(RawOptimize {
        budget: Some(150),
        seeds: Some(vec![1]),
        min_periods: Some(0.0),
        ..Default::default()
    });
    s.dominance_z = 0.0;
    let r = run(&cfg, &s).unwrap();
    let v = &r.validation;
    let front: Vec<[f64; 3]> = v
        .front
        .iter()
        .map(|&k| v.candidates[k].validation.objectives().unwrap())
        .collect();
    for (a, fa) in front.iter().enumerate() {
        for fb in &front {
            assert!(!dominates(fb, fa), "front member {a} is dominated on means");
        }
    }
    assert!(
        v.candidates
            .iter()
            .all(|c| !c.confirmed || c.note.is_none())
    );
    // With the default margin the front is a superset of this one.
    let d = run(&cfg, &settings(s.overrides.clone())).unwrap();
    assert!(d.validation.front.len() > v.front.len());
    for &k in &v.front {
        assert!(d.validation.front.contains(&k));
    }
}

#[test]
fn a_dominance_margin_outside_0_to_10_is_refused_with_the_field() {
    for z in [-1.0, 10.5, f64::NAN] {
        let s = OptimizeSettings {
            dominance_z: z,
            ..OptimizeSettings::default()
        };
        let e = run(&level(), &s).unwrap_err().to_string();
        assert!(
            e.contains("dominance_z") && e.contains("from 0 to 10"),
            "{e}"
        );
    }
}

#[test]
fn knee_and_pick_are_chosen_on_validation_and_reported_on_holdout_seeds() {
    let cfg = level();
    let mut s = settings(RawOptimize {
        budget: Some(80),
        ..Default::default()
    });
    s.costs.variability_per_hour = Some(10.0);
    s.costs.per_1000_reversals = 0.5;
    let r = run(&cfg, &s).unwrap();
    let v = &r.validation;
    let knee = v.knee.expect("a knee");
    let pick = r.pick.expect("a pick at these costs");
    for k in [knee, pick] {
        assert!(
            v.front.contains(&k),
            "marked setting {k} is not on the validated front"
        );
        let h = v.candidates[k].holdout.as_ref().expect("hold-out figures");
        assert!(h.ise_ratio.mean > 0.0 && h.ise_ratio.mean < 1.0);
        assert!(h.ise_ratio.ci90[0] <= h.ise_ratio.mean && h.ise_ratio.mean <= h.ise_ratio.ci90[1]);
        assert!(h.ise_ratio.p10 <= h.ise_ratio.p90);
    }
    // The pick minimises the hourly cost on validation figures over the validated front.
    let cost = |k: usize| {
        let f = &v.candidates[k].validation;
        0.5 * f.reversals_per_hour.mean / 1000.0 + 10.0 * f.ise_ratio.mean
    };
    for &k in &v.front {
        assert!(cost(pick) <= cost(k) + 1e-12);
    }
    assert_eq!(r.recommended(), Some(pick));
    assert_eq!(r.accounting.validation_rollouts, v.candidates.len() * 16);
    assert_eq!(
        r.accounting.search_rollouts,
        r.accounting.search_evaluations * 4
    );
    let text = r.to_string();
    assert!(text.contains("hold-out seeds"), "{text}");
    assert!(text.contains("seeds: training 1..=4"), "{text}");
}

#[test]
fn a_run_is_bit_identical_with_one_and_two_threads() {
    let cfg = level();
    let s = settings(RawOptimize {
        budget: Some(60),
        ..Default::default()
    });
    let json = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut r = pool.install(|| run(&cfg, &s).unwrap());
        r.seconds = 0.0;
        serde_json::to_string(&r).unwrap()
    };
    assert_eq!(json(1), json(2));
}
