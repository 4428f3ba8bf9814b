//! The reproduction at reduced size: the paper's qualitative claims that our model supports.

mod common;

use std::path::Path;

use knockopt::reproduce::{Options, reproduce};

fn quick() -> knockopt::reproduce::Reproduction {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems");
    reproduce(
        &dir,
        &Options {
            seeds: vec![0, 1],
            quick: true,
            figures: None,
        },
    )
    .unwrap()
}

#[test]
fn reproduction_supports_the_papers_qualitative_claims() {
    let r = quick();
    let curve = |name: &str| r.curves.iter().find(|c| c.name.starts_with(name)).unwrap();
    // Local maximum of the ISE reduction near a = d/2 on the first-order loop (Fig 6) and
    // on the FOPTD loop with the physical valve (Fig 8).
    for name in ["first-order", "foptd-physical"] {
        let c = curve(name);
        assert!(
            c.local_max_near_half().is_some(),
            "{name}: no local maximum near d/2: {:?}",
            c.points
        );
    }
    // The steep rise at a = d/2 holds on every loop: ratio at 0.5d well above 0.4d.
    for c in &r.curves {
        let at = |x: f64| c.points.iter().find(|p| (p.0 - x).abs() < 1e-9).unwrap().1;
        assert!(
            at(0.5) > 1.2 * at(0.4),
            "{}: {} vs {}",
            c.name,
            at(0.5),
            at(0.4)
        );
        assert!(at(0.5) > 2.0 * at(0.1), "{}", c.name);
    }
    // Larger hk: fewer reversals (section 3.3), monotone over 3, 5, 10, 20 samples, and a
    // loss of ISE reduction from hk = 5 to 20.
    for e in &r.hk_effect {
        for w in e.points.windows(2) {
            assert!(
                w[1].1 < w[0].1,
                "{}: reversals not falling: {:?}",
                e.name,
                e.points
            );
        }
        assert!(e.points[3].2 < e.points[1].2, "{}: {:?}", e.name, e.points);
    }
    // Table 1's low-energy setting does improve the CSTR loop, and a larger amplitude helps.
    assert!(r.table1.iter().all(|row| row.2 > 1.0));
    assert!(r.table1[2].2 > r.table1[0].2);
    // Table 2: every setting improves the level loop; a = 2.5% beats a = 1%.
    assert!(r.table2.iter().all(|row| row.2 > 1.0));
    assert!(r.table2[1].2 > r.table2[0].2);
    assert!(r.cstr_best.is_some());
    assert!(r.markdown.contains("Quick mode"));
    assert!(r.markdown.contains("| first-order-d0.6 |"));
}

#[test]
fn committed_report_is_the_full_run() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("REPRODUCTION.md");
    let text = std::fs::read_to_string(&p).expect("REPRODUCTION.md is committed");
    assert!(!text.contains("Quick mode"));
    assert!(text.contains("405 valid points"));
}

#[test]
fn the_conditions_study_covers_noise_windows_and_integration_forms() {
    use knockopt::problem::Integration;
    let r = quick();
    let c = &r.conditions;
    // Quick mode: first-order and level at noise 0.01, 0.05 and bundled (0.01 / 0.15).
    let first: Vec<_> = c
        .iter()
        .filter(|x| x.file == "first-order.toml" && x.integration == Integration::Forward)
        .collect();
    assert!(first.iter().any(|x| x.noise == 0.05));
    let level: Vec<f64> = c
        .iter()
        .filter(|x| x.file == "level-d4.toml")
        .map(|x| x.noise)
        .collect();
    assert_eq!(level, vec![0.01, 0.05, 0.15]);
    // Every curve spans the study's a/d grid, with a seed range around each mean.
    for x in c {
        assert_eq!(x.curve.points.len(), 10);
        for (p, r) in x.curve.points.iter().zip(&x.range) {
            assert!(
                r.0 <= p.1 * (1.0 + 1e-9) && p.1 <= r.1 * (1.0 + 1e-9),
                "{p:?} {r:?}"
            );
        }
    }
    // The three forms at h = 0.01 s (h/Ti = 1) are different loops: the d/2 values differ.
    let half = |form: Integration| {
        c.iter()
            .find(|x| x.integration == form && x.h == 0.01)
            .unwrap()
            .curve
            .points
            .iter()
            .find(|p| (p.0 - 0.5).abs() < 1e-9)
            .unwrap()
            .1
    };
    let (f, b, t) = (
        half(Integration::Forward),
        half(Integration::Backward),
        half(Integration::Trapezoidal),
    );
    assert!(f != b && b != t && f != t, "{f} {b} {t}");
    assert!(r.markdown.contains("## When does the d/2 maximum appear?"));
    assert!(r.markdown.contains("| trapezoidal | 0.01 |"));
}

#[test]
fn a_longer_scored_window_lengthens_the_run_after_the_settling_time() {
    // The full run's table lists both windows; the committed report shows 5x the bundled.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("REPRODUCTION.md");
    let text = std::fs::read_to_string(&p).unwrap();
    // level-d4: scored 1800 - 950 = 850 s bundled, 4250 s five times longer.
    assert!(
        text.contains("| level-pilot-plant-d4 | 0.15 (bundled) | 850 s |"),
        "{text}"
    );
    assert!(text.contains("| level-pilot-plant-d4 | 0.15 (bundled) | 4250 s |"));
}

/// Issue 18's level setup (noise 0.01, set point 1 above the operating point from t = 0,
/// knocker on from t = 0, 10,000 s scored after 1,000 s, tau = 2h, hk = 5h, seeds 0..10)
/// against the values an independent implementation of the same loop reported with the
/// issue. The chaotic a/d = 0.9 point is left out (81 here, 104 there).
#[test]
fn level_loop_at_low_noise_matches_an_independent_implementation() {
    use knockopt::sweep::{Grid, run};
    let cfg = common::load_with("level-d4.toml", |p| {
        p.timing.duration = 10_000.0;
        p.timing.knocker_on = 0.0;
        p.timing.settle = 1_000.0;
        let sp = p.setpoint.as_mut().unwrap();
        sp.steps = vec![knockopt::problem::RawSetpointStep {
            t: 0.0,
            value: 51.0,
        }];
        p.noise.as_mut().unwrap().std = 0.01;
    });
    let d = cfg.knocker.d_estimate;
    let rel = [0.4, 0.45, 0.5, 0.55, 0.6, 1.0, 2.0];
    let independent = [20.3, 53.0, 203.0, 168.0, 141.0, 764.0, 39.0];
    let grid = Grid {
        a: rel.iter().map(|r| r * d).collect(),
        tau: vec![2],
        hk: vec![5],
    };
    let seeds: Vec<u64> = (0..10).collect();
    let sw = run(&cfg, &grid, &seeds, &|| {}).unwrap();
    for ((r, want), p) in rel.iter().zip(independent).zip(&sw.points) {
        let got = p.ise_reduction;
        let dev = (got / want - 1.0).abs();
        assert!(dev < 0.06, "a/d = {r}: {got:.1} here, {want} independent");
    }
    // The maximum near d/2 is there: 0.5 beats both neighbours.
    let v: Vec<f64> = sw.points.iter().map(|p| p.ise_reduction).collect();
    assert!(v[2] > v[1] && v[2] > v[3], "{v:?}");
}
