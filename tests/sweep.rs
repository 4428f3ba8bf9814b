//! Sweeps, batched rollouts, the heuristic and the plots.

mod common;

use common::load_with;
use knockopt::heuristic::{Recommendation, hagglund, paper, paper_setting};
use knockopt::output::plot::save;
use knockopt::problem::KnockerSetting;
use knockopt::sim::figure::time_series;
use knockopt::sim::{Exogenous, NoTrace, Trace, rollout, rollout_many};
use knockopt::sweep::figures::{SweepMetric, sweep_amplitude_line, sweep_heatmaps};
use knockopt::sweep::{Grid, parse_range, run};

#[test]
fn batched_rollouts_equal_single_rollouts_bit_for_bit() {
    for name in [
        "third-order.toml",
        "foptd-physical.toml",
        "cstr-d4.toml",
        "level-asymmetric.toml",
    ] {
        let cfg = load_with(name, |_| {});
        let exo = Exogenous::new(&cfg, 3);
        let d = cfg.knocker.d_estimate;
        let settings: Vec<Option<KnockerSetting>> = vec![
            None,
            Some(KnockerSetting::new(d / 2.0, 2, 5).unwrap()),
            Some(KnockerSetting::new(d, 1, 3).unwrap()),
            Some(KnockerSetting::new(0.1 * d, 4, 9).unwrap()),
        ];
        let many = rollout_many(&cfg, &exo, &settings);
        for (s, m) in settings.iter().zip(many) {
            let one = rollout(&cfg, &exo, *s, &mut NoTrace).unwrap();
            let m = m.unwrap();
            assert_eq!(one, m, "{name} {s:?}");
            assert_eq!(one.sum_e2.to_bits(), m.sum_e2.to_bits());
        }
    }
}

fn small_grid(d: f64) -> Grid {
    Grid {
        a: vec![0.25 * d, 0.5 * d, d],
        tau: vec![1, 2, 3],
        hk: vec![2, 5, 8],
    }
}

#[test]
fn sweep_is_identical_serial_and_parallel_and_equals_points_run_one_by_one() {
    let cfg = load_with("first-order.toml", |_| {});
    let g = small_grid(cfg.knocker.d_estimate);
    let seeds = [0, 1];
    let serial = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run(&cfg, &g, &seeds, &|| {}).unwrap());
    let parallel = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap()
        .install(|| run(&cfg, &g, &seeds, &|| {}).unwrap());
    assert_eq!(
        serde_json::to_string(&serial).unwrap(),
        serde_json::to_string(&parallel).unwrap()
    );
    assert_eq!(serial.to_csv(), parallel.to_csv());
    // 27 combinations, tau >= hk skipped: (2,2), (3,2) for each a -> 6 skipped.
    assert_eq!(serial.skipped, 6);
    assert_eq!(serial.points.len(), 21);
    // One by one: the geometric mean over seeds of ISE_k / ISE_PI.
    for p in &serial.points {
        let mut logs = 0.0;
        for &seed in &seeds {
            let exo = Exogenous::new(&cfg, seed);
            let base = rollout(&cfg, &exo, None, &mut NoTrace).unwrap();
            let on = rollout(&cfg, &exo, Some(p.setting), &mut NoTrace).unwrap();
            logs += (on.sum_e2 / base.sum_e2).ln();
        }
        let expect = (logs / seeds.len() as f64).exp();
        assert!(
            (p.ise_ratio - expect).abs() <= 1e-12 * expect,
            "{:?}: {} vs {}",
            p.setting,
            p.ise_ratio,
            expect
        );
    }
    let best = serial.best().unwrap();
    assert!(
        serial
            .points
            .iter()
            .all(|p| p.ise_reduction <= best.ise_reduction)
    );
}

#[test]
fn progress_is_reported_once_per_rollout() {
    let cfg = load_with("level-d4.toml", |_| {});
    let g = small_grid(4.0);
    let n = std::sync::atomic::AtomicUsize::new(0);
    run(&cfg, &g, &[1, 2, 3], &|| {
        n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(n.into_inner(), 21 * 3);
}

#[test]
fn ranges_parse_and_reject_nonsense() {
    assert_eq!(parse_range("1:3:3").unwrap(), vec![1.0, 2.0, 3.0]);
    assert_eq!(parse_range("0.5,1,4").unwrap(), vec![0.5, 1.0, 4.0]);
    assert_eq!(parse_range("2:2:1").unwrap(), vec![2.0]);
    for bad in [
        "1:2",
        "1:2:0",
        "a:2:3",
        "1:2:x",
        "1,,2",
        "nan",
        "1:2:1000000000",
    ] {
        assert!(parse_range(bad).is_err(), "{bad}");
    }
}

#[test]
fn heuristic_values_and_cutoff() {
    assert_eq!(
        paper(4.0, 0.5),
        Recommendation::Knocker(KnockerSetting {
            a: 2.0,
            tau: 2,
            hk: 5
        })
    );
    assert_eq!(
        paper(5.92, 0.5),
        Recommendation::Knocker(paper_setting(5.92))
    );
    assert_eq!(paper_setting(5.92).a, 2.96);
    assert_eq!(
        paper(0.4, 0.5),
        Recommendation::NoCompensation {
            d: 0.4,
            cutoff: 0.5
        }
    );
    // At the cutoff itself the knocker is on ("no compensation below 0.5%").
    assert!(matches!(paper(0.5, 0.5), Recommendation::Knocker(_)));
    assert_eq!(
        hagglund(),
        KnockerSetting {
            a: 2.0,
            tau: 1,
            hk: 2
        }
    );
}

fn count(hay: &str, needle: &str) -> usize {
    hay.matches(needle).count()
}

#[test]
fn plots_are_valid_svg_and_png_with_titles_and_data() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = load_with("level-d4.toml", |_| {});
    let g = Grid {
        a: vec![1.0, 2.0, 3.0, 4.0],
        tau: vec![1, 2],
        hk: vec![3, 5],
    };
    let sw = run(&cfg, &g, &[1], &|| {}).unwrap();
    let hm = sweep_heatmaps(&sw, &cfg.name, "s", SweepMetric::IseReduction);
    let p = dir.path().join("h.svg");
    save(&hm, &p).unwrap();
    let svg = std::fs::read_to_string(&p).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..100]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("level-pilot-plant-d4: ISE reduction ratio"));
    assert!(svg.contains("pulse amplitude a (% of span)"));
    assert!(svg.contains("tau = 2 samples = 1 s"));
    // 2 panels x 2 hk x 4 a cells, plus the 100-step colour bar.
    assert!(count(&svg, "<rect") >= 16 + 100, "{}", count(&svg, "<rect"));
    let line = sweep_amplitude_line(
        &run(
            &cfg,
            &Grid {
                a: vec![0.5, 1.0, 2.0, 3.0],
                tau: vec![2],
                hk: vec![5],
            },
            &[1],
            &|| {},
        )
        .unwrap(),
        &cfg.name,
    )
    .unwrap();
    let p2 = dir.path().join("l.svg");
    save(&line, &p2).unwrap();
    let svg2 = std::fs::read_to_string(&p2).unwrap();
    assert!(svg2.contains("a / d"));
    assert!(count(&svg2, "<polyline") >= 2, "no series drawn");
    // Time series as PNG: signature and the image size in the IHDR chunk.
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, 1), cfg.knocker.setting, &mut tr).unwrap();
    let ts = time_series(&tr, &cfg, cfg.knocker.setting);
    let p3 = dir.path().join("t.png");
    save(&ts, &p3).unwrap();
    let png = std::fs::read(&p3).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), (1100, 3 * 280 + 40));
    assert!(
        png.len() > 20_000,
        "suspiciously small PNG: {} bytes",
        png.len()
    );
    // Same figure as SVG carries the title naming the loop and the setting.
    let p4 = dir.path().join("t.svg");
    save(&ts, &p4).unwrap();
    let svg4 = std::fs::read_to_string(&p4).unwrap();
    assert!(svg4.contains("level-pilot-plant-d4: knocker a = 2%, tau = 1 s, hk = 2.5 s"));
    assert!(count(&svg4, "<polyline") >= 5);
    // Unknown extension: a clear error, nothing written.
    assert!(save(&ts, &dir.path().join("t.gif")).is_err());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
}

#[test]
fn grid_settings_match_a_plain_triple_loop_and_their_count() {
    use knockopt::problem::KnockerSetting;
    use knockopt::sweep::Grid;
    // Unsorted lists with repeats, zeros and tau >= hk combinations.
    let g = Grid {
        a: vec![0.5, -1.0, 2.0, f64::NAN, 0.0, 101.0],
        tau: vec![3, 1, 0, 7, 3],
        hk: vec![5, 2, 9, 3, 1, 5],
    };
    let mut plain = Vec::new();
    for &a in &g.a {
        for &tau in &g.tau {
            for &hk in &g.hk {
                if let Ok(s) = KnockerSetting::new(a, tau, hk) {
                    plain.push(s);
                }
            }
        }
    }
    let (v, skipped) = g.settings();
    assert_eq!(v, plain);
    assert_eq!(skipped, g.len() - plain.len());
    assert_eq!(g.count_valid(), plain.len() as u128);
}

#[test]
fn a_long_grid_with_few_valid_settings_is_built_from_those_only() {
    use knockopt::sweep::Grid;
    // 100,000 widths x 2,000 amplitudes x 3 periods = 6e8 combinations, 12,000 valid
    // (tau 1: three periods, tau 2: two, tau 3: one): built without visiting the 6e8.
    let g = Grid {
        a: (0..2000).map(|i| i as f64 * 0.001).collect(),
        tau: (1..=100_000).collect(),
        hk: vec![4, 2, 3],
    };
    assert_eq!(g.count_valid(), 2000 * 6);
    let (v, skipped) = g.settings();
    assert_eq!(v.len(), 12_000);
    assert_eq!(skipped, 600_000_000 - 12_000);
    assert_eq!((v[0].tau, v[0].hk, v[1].hk, v[2].hk), (1, 4, 2, 3));
}

#[test]
fn a_grid_whose_widths_or_amplitudes_are_all_invalid_is_refused_at_once() {
    use knockopt::sweep::Grid;
    // The input libFuzzer's `flags` target timed out on (9 minutes before the fix):
    // 100,000 amplitudes x tau 0 x 100,000 periods, no valid setting, 1e10 combinations.
    let g = Grid {
        a: (0..100_000).map(|i| i as f64 * 0.001).collect(),
        tau: vec![0],
        hk: (1..=100_000).collect(),
    };
    assert_eq!(g.count_valid(), 0);
    let (v, skipped) = g.settings();
    assert!(v.is_empty());
    assert_eq!(skipped, 10_000_000_000usize);
    // All amplitudes out of range: nothing valid either, and no per-width lists are built.
    let g = Grid {
        a: vec![f64::NAN, 150.0],
        tau: (1..=100_000).collect(),
        hk: (2..=100_001).collect(),
    };
    assert_eq!(g.count_valid(), 0);
    assert!(g.settings().0.is_empty());
}

/// A width or period of 0 samples in a sweep's lists was dropped and counted among the
/// "skipped with tau >= hk" combinations (`--tau 0:1:2` printed "180 points (180 skipped
/// with tau >= hk)" though half the grid had tau = 0): refused, naming the list.
#[test]
fn a_sweep_list_holding_zero_samples_is_refused_naming_it() {
    use knockopt::sweep::SweepSettings;
    let cfg = load_with("first-order.toml", |_| {});
    for (tau, hk, name) in [
        (vec![0.0, 1.0], vec![5.0], "tau"),
        (vec![1.0], vec![0.0, 5.0], "hk"),
    ] {
        let s = SweepSettings {
            tau,
            hk,
            ..SweepSettings::default()
        };
        let e = s.grid(&cfg).unwrap_err();
        assert_eq!(e.field, name, "{e}");
        assert!(e.to_string().contains("0 samples"), "{e}");
    }
    // Zeros kept out, the same lists are a grid.
    let s = SweepSettings {
        tau: vec![1.0],
        hk: vec![5.0],
        ..SweepSettings::default()
    };
    assert!(s.grid(&cfg).is_ok());
}
