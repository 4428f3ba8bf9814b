//! The optimiser: archive, hypervolume, QP subproblem, search behaviour and bad bounds.

mod common;

use common::load_with;
use knockopt::optimize::objective::{Evaluator, Status};
use knockopt::optimize::pareto::{
    Archive, dominates, hypervolume_2d, hypervolume_3d, hypervolume_contributions, knee,
    non_dominated,
};
use knockopt::optimize::search::{Costs, Pick, SearchOptions, optimize, pick};
use knockopt::optimize::subproblem::{ChebyshevCone, Quadratic, QuadraticTerm, fit_quadratic};
use knockopt::optimize::{OptimizeConfig, RawOptimize};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

fn brute_front(pts: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let mut v: Vec<[f64; 3]> = pts
        .iter()
        .filter(|p| !pts.iter().any(|q| dominates(q, p)))
        .copied()
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v.dedup();
    v
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 100, rng_seed: proptest::test_runner::RngSeed::Fixed(2), ..ProptestConfig::default() })]

    #[test]
    fn archive_equals_brute_force_front(
        pts in proptest::collection::vec((0u8..8, 0u8..8, 0u8..8), 1..60)
    ) {
        let pts: Vec<[f64; 3]> = pts.iter().map(|&(a, b, c)| [a as f64, b as f64, c as f64]).collect();
        let mut ar = Archive::new();
        for (i, p) in pts.iter().enumerate() {
            ar.insert(*p, i);
        }
        let mut got = ar.points();
        got.sort_by(|a, b| a.partial_cmp(b).unwrap());
        prop_assert_eq!(&got, &brute_front(&pts));
        // No member dominates another; every offered point is a member or dominated/equal.
        for a in ar.points() {
            for b in ar.points() {
                prop_assert!(!dominates(&a, &b));
            }
        }
        for p in &pts {
            prop_assert!(ar.points().iter().any(|q| q == p || dominates(q, p)));
        }
        let mut nd: Vec<[f64; 3]> = non_dominated(&pts).into_iter().map(|i| pts[i]).collect();
        nd.sort_by(|a, b| a.partial_cmp(b).unwrap());
        prop_assert_eq!(nd, brute_front(&pts));
    }

    #[test]
    fn hypervolume_is_monotone_when_a_point_is_added(
        pts in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 1..30),
        extra in (0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0)
    ) {
        let p: Vec<[f64; 3]> = pts.iter().map(|&(a, b, c)| [a, b, c]).collect();
        let r = [1.0, 1.0, 1.0];
        let hv = hypervolume_3d(&p, r);
        let mut q = p.clone();
        q.push([extra.0, extra.1, extra.2]);
        prop_assert!(hypervolume_3d(&q, r) >= hv - 1e-12);
        // Dominated points add nothing.
        let front: Vec<[f64; 3]> = non_dominated(&p).into_iter().map(|i| p[i]).collect();
        prop_assert!((hypervolume_3d(&front, r) - hv).abs() < 1e-12);
    }
}

#[test]
fn hypervolume_contributions_hand_computed() {
    // Against (1, 1, 1): A = (0, 0.5, 0) and B = (0.5, 0, 0) each dominate 0.5, their
    // boxes overlap in [0.5, 1] x [0.5, 1] x [0, 1] = 0.25, so each has 0.25 of its own;
    // C = (0.2, 0.2, 0.5) adds [0.2, 0.5] x [0.2, 0.5] x [0.5, 1] = 0.045 that neither
    // covers, and takes [0.2, 0.5] x [0.5, 1] x [0.5, 1] = 0.075 from A's own share (and
    // the mirror image from B's): 0.175 each; D = (0.6, 0.6, 0.6), dominated by C, adds
    // nothing.
    let pts = [
        [0.0, 0.5, 0.0],
        [0.5, 0.0, 0.0],
        [0.2, 0.2, 0.5],
        [0.6, 0.6, 0.6],
    ];
    let c = hypervolume_contributions(&pts, [1.0; 3]);
    for (got, want) in c.iter().zip([0.175, 0.175, 0.045, 0.0]) {
        assert!((got - want).abs() < 1e-12, "{c:?}");
    }
    assert!(hypervolume_contributions(&[], [1.0; 3]).is_empty());
}

#[test]
fn hypervolume_hand_computed_cases() {
    // 2-D: points (1,3), (2,2), (3,1) against (4,4): 3 + 2 + 1 = 6.
    assert_eq!(
        hypervolume_2d(&[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]], [4.0, 4.0]),
        6.0
    );
    // A dominated point and one outside the reference add nothing.
    assert_eq!(
        hypervolume_2d(
            &[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [3.0, 3.0], [5.0, 0.0]],
            [4.0, 4.0]
        ),
        6.0
    );
    // 3-D: one point (1,1,1) against (2,3,4): 1 * 2 * 3.
    assert_eq!(hypervolume_3d(&[[1.0, 1.0, 1.0]], [2.0, 3.0, 4.0]), 6.0);
    // Two boxes [0,2]x[0,1]x[0,1] and [0,1]x[0,2]x[0,2] in [0,2]^3 ref (2,2,2):
    // p = (0,1,1) -> 2*1*1 = 2; q = (1,0,0) -> 1*2*2 = 4; overlap [1,2]x[1,2]x[1,2] = 1.
    let hv = hypervolume_3d(&[[0.0, 1.0, 1.0], [1.0, 0.0, 0.0]], [2.0, 2.0, 2.0]);
    assert!((hv - 5.0).abs() < 1e-12, "{hv}");
    assert_eq!(hypervolume_3d(&[], [1.0, 1.0, 1.0]), 0.0);
}

#[test]
fn hypervolume_agrees_with_monte_carlo() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let pts: Vec<[f64; 3]> = (0..25)
        .map(|_| {
            // points near the simplex a + b + c = 1 so that many are non-dominated
            let a: f64 = rng.random();
            let b: f64 = rng.random::<f64>() * (1.0 - a);
            [a, b, (1.0 - a - b) * rng.random_range(0.8..1.0)]
        })
        .collect();
    let r = [1.0, 1.0, 1.0];
    let exact = hypervolume_3d(&pts, r);
    let n = 400_000;
    let mut hit = 0;
    for _ in 0..n {
        let x = [
            rng.random::<f64>(),
            rng.random::<f64>(),
            rng.random::<f64>(),
        ];
        if pts
            .iter()
            .any(|p| p[0] <= x[0] && p[1] <= x[1] && p[2] <= x[2])
        {
            hit += 1;
        }
    }
    let mc = hit as f64 / n as f64;
    let se = (mc * (1.0 - mc) / n as f64).sqrt();
    assert!(
        (exact - mc).abs() < 4.0 * se,
        "exact {exact}, Monte Carlo {mc} +- {se}"
    );
}

#[test]
fn knee_is_the_balanced_point() {
    let pts = [
        [0.0, 1.0, 1.0],
        [1.0, 0.0, 1.0],
        [0.3, 0.3, 0.3],
        [1.0, 1.0, 0.0],
    ];
    assert_eq!(knee(&pts), Some(2));
    assert_eq!(knee(&[]), None);
}

/// `min 1/2 x'Px + q'x` under the constraints, as a one-term Chebyshev cone program (at
/// clarabel's default tolerances the minimiser is accurate to about 1e-4 in this epigraph
/// form, ample for a search that rounds `tau` and `hk` to whole samples).
struct Qp {
    p: DMatrix<f64>,
    q: DVector<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    g: Vec<Vec<f64>>,
    h: Vec<f64>,
    trust: Option<(Vec<f64>, f64)>,
}

impl Qp {
    fn solve(&self) -> Result<Vec<f64>, knockopt::optimize::subproblem::QpError> {
        ChebyshevCone {
            quadratic: vec![QuadraticTerm {
                model: Quadratic {
                    z0: vec![0.0; self.lower.len()],
                    c: 0.0,
                    g: self.q.clone(),
                    h: self.p.clone(),
                },
                weight: 1.0,
                ideal: 0.0,
            }],
            exponential: vec![],
            exp_quadratic: vec![],
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            g: self.g.clone(),
            h: self.h.clone(),
            trust: self.trust.clone(),
        }
        .solve()
        .map(|(z, _)| z)
    }
}

fn qp(p: &[f64], q: &[f64], lower: &[f64], upper: &[f64]) -> Qp {
    let n = q.len();
    Qp {
        p: DMatrix::from_row_slice(n, n, p),
        q: DVector::from_row_slice(q),
        lower: lower.to_vec(),
        upper: upper.to_vec(),
        g: vec![],
        h: vec![],
        trust: None,
    }
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
}

#[test]
fn qp_box_constraints_active_and_inactive() {
    let inf = f64::INFINITY;
    // min (x-1)^2 + (y+2)^2: unconstrained minimiser (1, -2).
    let p = [2.0, 0.0, 0.0, 2.0];
    let q = [-2.0, 4.0];
    let x = qp(&p, &q, &[-inf, -inf], &[inf, inf]).solve().unwrap();
    assert!(close(&x, &[1.0, -2.0], 2e-4), "{x:?}");
    // Inactive box.
    let x = qp(&p, &q, &[-5.0, -5.0], &[5.0, 5.0]).solve().unwrap();
    assert!(close(&x, &[1.0, -2.0], 2e-4), "{x:?}");
    // Active box: y >= -1, x <= 0.5 -> (0.5, -1).
    let x = qp(&p, &q, &[-5.0, -1.0], &[0.5, 5.0]).solve().unwrap();
    assert!(close(&x, &[0.5, -1.0], 2e-4), "{x:?}");
}

#[test]
fn qp_linear_constraint_active_and_inactive() {
    let inf = f64::INFINITY;
    // min x^2 + y^2 - 2x - 2y  (minimiser (1,1)) s.t. x + y <= 1 -> (0.5, 0.5).
    let mut pr = qp(
        &[2.0, 0.0, 0.0, 2.0],
        &[-2.0, -2.0],
        &[-inf, -inf],
        &[inf, inf],
    );
    pr.g = vec![vec![1.0, 1.0]];
    pr.h = vec![1.0];
    let x = pr.solve().unwrap();
    assert!(close(&x, &[0.5, 0.5], 2e-4), "{x:?}");
    pr.h = vec![3.0];
    let x = pr.solve().unwrap();
    assert!(close(&x, &[1.0, 1.0], 2e-4), "{x:?}");
}

#[test]
fn qp_trust_region_cone_active_and_inactive() {
    let inf = f64::INFINITY;
    // Linear objective min x + y within ||x - (0,0)|| <= 1 -> -(1,1)/sqrt 2.
    let mut pr = qp(&[0.0; 4], &[1.0, 1.0], &[-inf, -inf], &[inf, inf]);
    pr.trust = Some((vec![0.0, 0.0], 1.0));
    let x = pr.solve().unwrap();
    let s = -1.0 / 2f64.sqrt();
    assert!(close(&x, &[s, s], 2e-4), "{x:?}");
    // Quadratic with minimiser (0.2, 0.1) inside a radius-1 region: cone inactive.
    let mut pr = qp(
        &[2.0, 0.0, 0.0, 2.0],
        &[-0.4, -0.2],
        &[-inf, -inf],
        &[inf, inf],
    );
    pr.trust = Some((vec![0.0, 0.0], 1.0));
    let x = pr.solve().unwrap();
    assert!(close(&x, &[0.2, 0.1], 2e-4), "{x:?}");
    // Cone and box together: min x + y, radius 1 around (0,0), x >= -0.2 -> (-0.2, -sqrt(0.96)).
    let mut pr = qp(&[0.0; 4], &[1.0, 1.0], &[-0.2, -inf], &[inf, inf]);
    pr.trust = Some((vec![0.0, 0.0], 1.0));
    let x = pr.solve().unwrap();
    assert!(close(&x, &[-0.2, -(0.96f64).sqrt()], 2e-4), "{x:?}");
    // Dimension errors are reported, not panics.
    let mut bad = qp(&[1.0, 0.0, 0.0, 1.0], &[1.0, 1.0], &[0.0, 0.0], &[1.0, 1.0]);
    bad.p = DMatrix::identity(3, 3);
    assert!(bad.solve().is_err());
    let mut bad = qp(&[1.0, 0.0, 0.0, 1.0], &[1.0, 1.0], &[0.0, 0.0], &[1.0, 1.0]);
    bad.lower = vec![0.0];
    assert!(bad.solve().is_err());
}

#[test]
fn quadratic_fit_recovers_a_known_quadratic() {
    let f = |z: &[f64]| {
        1.0 + 2.0 * z[0] - z[1] + 1.5 * z[0] * z[0] + 0.5 * z[0] * z[1] + 2.0 * z[1] * z[1]
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let s: Vec<(Vec<f64>, f64)> = (0..30)
        .map(|_| {
            let z = vec![rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let v = f(&z);
            (z, v)
        })
        .collect();
    let m = fit_quadratic(&s, &[0.0, 0.0]).unwrap();
    assert!((m.c - 1.0).abs() < 1e-6);
    assert!((m.g[0] - 2.0).abs() < 1e-6 && (m.g[1] + 1.0).abs() < 1e-6);
    assert!((m.h[(0, 0)] - 3.0).abs() < 1e-6 && (m.h[(0, 1)] - 0.5).abs() < 1e-6);
    assert!((m.h[(1, 1)] - 4.0).abs() < 1e-6);
    assert!((m.eval(&[0.3, -0.4]) - f(&[0.3, -0.4])).abs() < 1e-6);
    assert!(fit_quadratic(&s[..5], &[0.0, 0.0]).is_none());
}

fn third_order_oc(budget: usize, seed: u64) -> (knockopt::LoopConfig, OptimizeConfig) {
    let cfg = load_with("third-order.toml", |_| {});
    let raw = RawOptimize {
        seeds: Some(vec![0, 1]),
        budget: Some(budget),
        seed: Some(seed),
        ..Default::default()
    };
    let oc = OptimizeConfig::check(&raw, &cfg).unwrap();
    (cfg, oc)
}

#[test]
fn front_strictly_dominates_the_heuristic_and_is_reproducible() {
    let (cfg, oc) = third_order_oc(150, 3);
    let ev = Evaluator::new(&cfg, &oc).unwrap();
    let r = optimize(&ev, &SearchOptions::default());
    let h = &r.evaluations[r.heuristic.expect("heuristic evaluated")];
    assert_eq!((h.setting.a, h.setting.tau, h.setting.hk), (0.1, 2, 5));
    let hf = h.objectives().unwrap();
    // The heuristic is evaluated and archived, so "on or dominated by the front" would
    // hold by construction; the search must find a setting that strictly dominates it.
    assert!(
        r.front.iter().any(|&i| {
            let f = r.evaluations[i].objectives().unwrap();
            dominates(&f, &hf) && f != hf
        }),
        "no front member dominates the heuristic {hf:?}"
    );
    assert_eq!(r.evaluations.len(), 150);
    // The front is non-dominated and every feasible evaluation is dominated by or on it.
    let fp: Vec<[f64; 3]> = r
        .front
        .iter()
        .map(|&i| r.evaluations[i].objectives().unwrap())
        .collect();
    for a in &fp {
        for b in &fp {
            assert!(!dominates(a, b));
        }
    }
    // Same seed, same front, whatever the thread count.
    let r2 = optimize_on_threads(&cfg, &oc, 1);
    assert_eq!(
        serde_json::to_string(&r).unwrap(),
        serde_json::to_string(&r2).unwrap()
    );
    assert!(r.hypervolume > 0.0);
    assert!(r.solver_iterations > 0, "argmin solvers ran no iteration");
    // A different optimiser seed explores differently.
    let (_, oc3) = third_order_oc(150, 4);
    let r3 = optimize(
        &Evaluator::new(&cfg, &oc3).unwrap(),
        &SearchOptions::default(),
    );
    assert_ne!(
        serde_json::to_string(&r.evaluations).unwrap(),
        serde_json::to_string(&r3.evaluations).unwrap()
    );
}

#[test]
fn search_beats_random_search_at_equal_budget() {
    let (cfg, oc) = third_order_oc(200, 0);
    let ev = Evaluator::new(&cfg, &oc).unwrap();
    let ours = optimize(&ev, &SearchOptions::default()).hypervolume;
    let mut wins = 0;
    for s in 0..3 {
        let rnd = knockopt::optimize::search::random_search(&ev, 200, 100 + s).hypervolume;
        if ours > rnd {
            wins += 1;
        }
    }
    assert_eq!(wins, 3, "random search matched the optimiser");
}

#[test]
fn limits_are_respected() {
    let cfg = load_with("third-order.toml", |_| {});
    let raw = RawOptimize {
        seeds: Some(vec![0]),
        budget: Some(120),
        max_energy: Some(0.01),
        max_reversals_per_hour: Some(3000.0),
        a_max: Some(0.25),
        ..Default::default()
    };
    let oc = OptimizeConfig::check(&raw, &cfg).unwrap();
    let r = optimize(
        &Evaluator::new(&cfg, &oc).unwrap(),
        &SearchOptions::default(),
    );
    for e in &r.evaluations {
        assert!(e.setting.a <= 0.25 + 1e-12);
        assert!(e.energy <= 0.01 * (1.0 + 1e-9), "{e:?}");
        assert!(e.setting.tau < e.setting.hk);
    }
    for &i in &r.front {
        assert!(r.evaluations[i].reversals_per_hour <= 3000.0);
    }
    assert!(
        r.evaluations
            .iter()
            .any(|e| e.status == Status::OverWearLimit)
    );
}

#[test]
fn cost_weighted_pick_follows_the_costs() {
    let (cfg, oc) = third_order_oc(150, 1);
    let r = optimize(
        &Evaluator::new(&cfg, &oc).unwrap(),
        &SearchOptions::default(),
    );
    // Quality is worth a lot and wear costs nothing: the best ISE on the front.
    let p = pick(
        &r,
        &Costs {
            per_1000_reversals: 0.0,
            variability_per_hour: Some(100.0),
            max_reversals_per_hour: None,
            worst_band: false,
        },
    );
    let best = r.front[0];
    assert_eq!(p, Pick::Knocker(best));
    // Wear is expensive and quality worth nothing: the least wear, knocker off included.
    let p = pick(
        &r,
        &Costs {
            per_1000_reversals: 10.0,
            variability_per_hour: Some(0.0),
            max_reversals_per_hour: None,
            worst_band: false,
        },
    );
    let least = r
        .front
        .iter()
        .map(|&i| r.evaluations[i].reversals_per_hour)
        .fold(f64::MAX, f64::min);
    match p {
        Pick::Off => assert!(r.baseline_reversals_per_hour <= least),
        Pick::Knocker(i) => {
            assert_eq!(r.evaluations[i].reversals_per_hour, least);
            assert!(least < r.baseline_reversals_per_hour);
        }
    }
    // With a zero reversal budget nothing fits: no knocker.
    let p = pick(
        &r,
        &Costs {
            per_1000_reversals: 0.0,
            variability_per_hour: None,
            max_reversals_per_hour: Some(0.0),
            worst_band: false,
        },
    );
    assert_eq!(p, Pick::Off);
    // A reversal budget: the best ISE ratio within it.
    let b = 2.0 * r.baseline_reversals_per_hour;
    let p = pick(
        &r,
        &Costs {
            per_1000_reversals: 0.0,
            variability_per_hour: None,
            max_reversals_per_hour: Some(b),
            worst_band: false,
        },
    );
    if let Pick::Knocker(i) = p {
        let e = &r.evaluations[i];
        assert!(e.reversals_per_hour <= b);
        for &j in &r.front {
            if r.evaluations[j].reversals_per_hour <= b {
                assert!(r.evaluations[j].ise_ratio >= e.ise_ratio);
            }
        }
    }
}

#[test]
fn bad_bounds_get_clear_errors() {
    let cfg = load_with("third-order.toml", |_| {});
    let check = |raw: RawOptimize| OptimizeConfig::check(&raw, &cfg).unwrap_err();
    let e = check(RawOptimize {
        a_min: Some(0.5),
        a_max: Some(0.1),
        ..Default::default()
    });
    assert!(
        e.iter()
            .any(|i| i.field == "optimize.a_max" && i.message.contains("empty")),
        "{e:?}"
    );
    let e = check(RawOptimize {
        tau_min: Some(6),
        hk_max: Some(5),
        hk_min: Some(2),
        ..Default::default()
    });
    assert!(
        e.iter()
            .any(|i| i.field == "optimize.tau_min" && i.message.contains("tau < hk")),
        "{e:?}"
    );
    let e = check(RawOptimize {
        hk_min: Some(1),
        ..Default::default()
    });
    assert!(e.iter().any(|i| i.field == "optimize.hk_min"), "{e:?}");
    let e = check(RawOptimize {
        max_energy: Some(1e-9),
        ..Default::default()
    });
    assert!(
        e.iter()
            .any(|i| i.field == "optimize.max_energy" && i.message.contains("no setting fits")),
        "{e:?}"
    );
    let e = check(RawOptimize {
        band_scale: Some(vec![0.8, -1.0]),
        ..Default::default()
    });
    assert!(
        e.iter().any(|i| i.field == "optimize.band_scale[1]"),
        "{e:?}"
    );
    let e = check(RawOptimize {
        budget: Some(3),
        ..Default::default()
    });
    assert!(e.iter().any(|i| i.field == "optimize.budget"), "{e:?}");
    let e = check(RawOptimize {
        a_max: Some(f64::NAN),
        ..Default::default()
    });
    assert!(e.iter().any(|i| i.field == "optimize.a_max"), "{e:?}");
    // The asymmetric scenario needs an eq 1 valve.
    let phys = load_with("foptd-physical.toml", |_| {});
    let e = OptimizeConfig::check(
        &RawOptimize {
            asymmetric: Some(true),
            ..Default::default()
        },
        &phys,
    )
    .unwrap_err();
    assert!(e.iter().any(|i| i.field == "optimize.asymmetric"), "{e:?}");
}

#[test]
fn scenarios_cover_seeds_bands_and_asymmetry() {
    let cfg = load_with("level-d4.toml", |_| {});
    let raw = RawOptimize {
        seeds: Some(vec![1, 2]),
        band_scale: Some(vec![0.8, 1.0, 1.2]),
        asymmetric: Some(true),
        budget: Some(10),
        ..Default::default()
    };
    let oc = OptimizeConfig::check(&raw, &cfg).unwrap();
    let ev = Evaluator::new(&cfg, &oc).unwrap();
    assert_eq!(ev.scenarios.len(), 2 * 3 + 2);
    let bands: Vec<f64> = ev
        .scenarios
        .iter()
        .map(|s| s.cfg.valve.nominal_band())
        .collect();
    assert!(bands.iter().any(|b| (b - 3.2).abs() < 1e-12));
    assert!(bands.iter().any(|b| (b - 4.8).abs() < 1e-12));
    assert!(ev.scenarios.iter().any(|s| s.asymmetric));
    // Averaging is over the scenarios in any order: the same evaluation when reversed.
    let s = knockopt::KnockerSetting::new(2.0, 2, 5).unwrap();
    let e1 = ev.evaluate(s, 0);
    let mut ev2 = Evaluator::new(&cfg, &oc).unwrap();
    ev2.scenarios.reverse();
    let e2 = ev2.evaluate(s, 0);
    assert!((e1.ise_ratio - e2.ise_ratio).abs() <= 1e-12 * e1.ise_ratio);
    assert!((e1.reversals_per_hour - e2.reversals_per_hour).abs() <= 1e-9 * e1.reversals_per_hour);
}

#[test]
fn tight_budgets_end_cleanly() {
    // Regression: with a few evaluations left, a subproblem's cap is reached inside a
    // solver; that must end the subproblem, not panic.
    for b in [10usize, 23, 37, 61, 97] {
        let (cfg, oc) = third_order_oc(b, 5);
        let r = optimize(
            &Evaluator::new(&cfg, &oc).unwrap(),
            &SearchOptions::default(),
        );
        assert_eq!(r.evaluations.len(), b);
    }
}

#[test]
fn phases_switch_off_and_their_budget_goes_to_the_others() {
    use knockopt::problem::SearchPhase;
    let cfg = load_with("third-order.toml", |_| {});
    let run = |phases: Option<Vec<SearchPhase>>| {
        let raw = RawOptimize {
            seeds: Some(vec![0, 1]),
            budget: Some(120),
            phases,
            ..Default::default()
        };
        let oc = OptimizeConfig::check(&raw, &cfg).unwrap();
        optimize(
            &Evaluator::new(&cfg, &oc).unwrap(),
            &SearchOptions::default(),
        )
    };
    let all = run(None);
    assert_eq!(
        run(Some(SearchPhase::ALL.to_vec())).evaluations,
        all.evaluations
    );
    // No argmin phase: no solver iteration, and still the whole budget spent.
    let no_argmin = run(Some(vec![SearchPhase::Qp, SearchPhase::Refine]));
    assert_eq!(no_argmin.solver_iterations, 0);
    assert_eq!(no_argmin.evaluations.len(), 120);
    assert!(all.solver_iterations > 0);
    // Each phase left out changes the search (so each one does something here).
    for p in SearchPhase::ALL {
        let rest: Vec<SearchPhase> = SearchPhase::ALL.into_iter().filter(|q| *q != p).collect();
        let r = run(Some(rest));
        assert_eq!(r.evaluations.len(), 120, "{p:?} off");
        assert_ne!(r.evaluations, all.evaluations, "{p:?} off changed nothing");
    }
    // None at all: the initial design and space-filling points only.
    let none = run(Some(vec![]));
    assert_eq!((none.evaluations.len(), none.solver_iterations), (120, 0));
    // A phase named twice is refused with the field; the file and flag names parse.
    let raw = RawOptimize {
        phases: Some(vec![SearchPhase::Qp, SearchPhase::Qp]),
        ..Default::default()
    };
    let e = OptimizeConfig::check(&raw, &cfg).unwrap_err();
    assert_eq!(e[0].field, "optimize.phases");
    assert_eq!(SearchPhase::parse(" refine"), Some(SearchPhase::Refine));
    assert_eq!(SearchPhase::parse("simplex"), None);
    let f: knockopt::problem::RawOptimize =
        toml::from_str("phases = [\"brent\", \"refine\"]").unwrap();
    assert_eq!(
        f.phases,
        Some(vec![SearchPhase::Brent, SearchPhase::Refine])
    );
    // Nelder-Mead was removed (it added nothing measurable): a file naming it is refused,
    // and the message says what is allowed.
    let e = toml::from_str::<knockopt::problem::RawOptimize>("phases = [\"nelder_mead\"]")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("nelder_mead") && e.contains("brent") && e.contains("refine"),
        "{e}"
    );
    assert!(toml::from_str::<knockopt::problem::RawOptimize>("phases = [\"simplex\"]").is_err());
}

/// The search on a rayon pool of `threads` threads.
fn optimize_on_threads(
    cfg: &knockopt::LoopConfig,
    oc: &OptimizeConfig,
    threads: usize,
) -> knockopt::optimize::search::SearchResult {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| optimize(&Evaluator::new(cfg, oc).unwrap(), &SearchOptions::default()))
}

#[test]
fn qp_models_change_the_steps_deterministically() {
    use knockopt::problem::QpModel;
    let cfg = load_with("third-order.toml", |_| {});
    let run = |m: Option<QpModel>, threads: usize| {
        let raw = RawOptimize {
            seeds: Some(vec![0, 1]),
            budget: Some(120),
            qp_model: m,
            ..Default::default()
        };
        optimize_on_threads(&cfg, &OptimizeConfig::check(&raw, &cfg).unwrap(), threads)
    };
    let json = |r: &knockopt::optimize::search::SearchResult| serde_json::to_string(r).unwrap();
    // The default is the Gaussian processes.
    let gp = run(None, 2);
    assert_eq!(json(&run(Some(QpModel::Gp), 2)), json(&gp));
    assert_eq!(
        json(&run(None, 1)),
        json(&gp),
        "the default with one thread"
    );
    for m in [QpModel::Quadratic, QpModel::Random] {
        let r = run(Some(m), 2);
        assert_eq!(r.evaluations.len(), 120, "{m:?}");
        // Another model places other steps, and the same ones with any thread count.
        assert_ne!(r.evaluations, gp.evaluations, "{m:?} changed nothing");
        assert_eq!(json(&run(Some(m), 1)), json(&r), "{m:?} with one thread");
    }
    // The names parse in problem files; an unknown one is refused with those allowed.
    let f: RawOptimize = toml::from_str("qp_model = \"gp\"").unwrap();
    assert_eq!(f.qp_model, Some(QpModel::Gp));
    assert_eq!(QpModel::parse(" random"), Some(QpModel::Random));
    let e = toml::from_str::<RawOptimize>("qp_model = \"kriging\"")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("kriging")
            && e.contains("quadratic")
            && e.contains("gp")
            && e.contains("random"),
        "{e}"
    );
}

#[test]
fn log_ise_hypervolume_by_hand() {
    use knockopt::optimize::pareto::log_ise_hypervolume;
    // One point halving the ISE: ln 2 x (20 - 10) x (2 - 1).
    let one = log_ise_hypervolume(&[[0.5, 10.0, 1.0]], [1.0, 20.0, 2.0]);
    assert!((one - std::f64::consts::LN_2 * 10.0).abs() < 1e-12, "{one}");
    // A point quartering it adds as much again as the halving did (log scale), a
    // dominated point and one above the reference add nothing.
    let two = log_ise_hypervolume(
        &[
            [0.25, 10.0, 1.0],
            [0.5, 10.0, 1.0],
            [0.6, 15.0, 1.5],
            [1.5, 1.0, 0.1],
        ],
        [1.0, 20.0, 2.0],
    );
    assert!(
        (two - 2.0 * std::f64::consts::LN_2 * 10.0).abs() < 1e-12,
        "{two}"
    );
}

#[test]
fn the_reference_enumeration_reports_the_gap_and_its_limits_are_checked() {
    use knockopt::optimize::run::{OptimizeSettings, run};
    let (cfg, _) = third_order_oc(60, 0);
    let mut s = OptimizeSettings {
        overrides: RawOptimize {
            budget: Some(60),
            tau_max: Some(3),
            hk_max: Some(6),
            ..Default::default()
        },
        reference_amplitudes: Some(30),
        ..OptimizeSettings::default()
    };
    let r = run(&cfg, &s).unwrap();
    let rf = r.reference_front.as_ref().unwrap();
    // 3 + 3 + 2 + ... pairs: (1, 2..6), (2, 3..6), (3, 4..6) = 5 + 4 + 3 = 12 pairs.
    assert_eq!(rf.evaluations, 12 * 30);
    assert!(rf.log_hypervolume > 0.0 && rf.log_hypervolume.is_finite());
    let gap = 100.0 * (rf.log_hypervolume - r.search.log_hypervolume) / rf.log_hypervolume;
    assert!((gap - rf.gap_percent).abs() < 1e-9);
    assert!((-5.0..50.0).contains(&rf.gap_percent), "{}", rf.gap_percent);
    let text = r.to_string();
    assert!(
        text.contains("reference enumeration") && text.contains("% below it"),
        "{text}"
    );
    for bad in [1, 1001] {
        s.reference_amplitudes = Some(bad);
        let e = run(&cfg, &s).unwrap_err().to_string();
        assert!(e.contains("reference_amplitudes"), "{e}");
    }
}

/// With a reversal budget and `worst_band`, the validated pick keeps every band scenario
/// within the budget and has the smallest worst-band ISE ratio of the front members that
/// do; without `worst_band` a member whose pooled rate fits but whose worst band does not
/// may be picked (it is, here: the pooled pick breaks the budget at some band).
#[test]
fn a_reversal_budget_with_worst_band_holds_at_every_band_scenario() {
    use knockopt::optimize::run::{OptimizeSettings, run};
    use knockopt::optimize::validate;
    let cfg = knockopt::problem::load(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/level-d6.toml"),
    )
    .unwrap();
    let s = OptimizeSettings {
        overrides: RawOptimize {
            band_scale: Some(vec![0.8, 1.0, 1.2]),
            budget: Some(150),
            ..RawOptimize::default()
        },
        ..OptimizeSettings::default()
    };
    let r = run(&cfg, &s).unwrap();
    let v = &r.validation;
    let budget = 300.0;
    let c = Costs {
        max_reversals_per_hour: Some(budget),
        worst_band: true,
        ..Costs::default()
    };
    let worst = |k: usize| {
        let b = &v.candidates[k].validation.by_variant;
        assert_eq!(b.len(), 3, "three band scenarios");
        (
            b.iter().map(|x| x.ise_ratio).fold(f64::MIN, f64::max),
            b.iter()
                .map(|x| x.reversals_per_hour)
                .fold(f64::MIN, f64::max),
        )
    };
    let k = validate::pick(v, &c).expect("a member within the budget at every band");
    assert!(worst(k).1 <= budget, "{:?}", worst(k));
    for &m in &v.front {
        if worst(m).1 <= budget {
            assert!(
                worst(k).0 <= worst(m).0,
                "member {m} {:?} beats the pick {:?}",
                worst(m),
                worst(k)
            );
        }
    }
    let pooled = validate::pick(
        v,
        &Costs {
            worst_band: false,
            ..c
        },
    )
    .unwrap();
    assert!(
        worst(pooled).1 > budget,
        "the pooled pick {:?} already holds at every band",
        worst(pooled)
    );
}
