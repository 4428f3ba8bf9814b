//! Stiction estimation: DTW, templates, ARX/AIC, the model-based grid, data loading errors.

mod common;

use common::load_with;
use knockopt::estimate::data::{LoadOptions, LoopData, Missing, parse};
use knockopt::estimate::hammerstein::{
    ar_admissible, ar_stable, arx, best_arx, estimate as model_estimate, stem,
};
use knockopt::estimate::oscillation::detect;
use knockopt::estimate::shape::{SHAPES, Shape, classify, dtw, template};
use knockopt::problem::{RawNoise, RawValve};
use knockopt::sim::{Exogenous, Trace, rollout};
use rand::{Rng, SeedableRng};
use std::path::Path;

#[test]
fn dtw_hand_computed_cases() {
    assert_eq!(dtw(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0], 1), 0.0);
    // A repeated sample warps for free.
    assert_eq!(dtw(&[1.0, 2.0, 3.0], &[1.0, 2.0, 2.0, 3.0], 1), 0.0);
    // [0, 1] vs [1, 0]: best path costs |0-1| + |1-1|... = min over paths = 2? paths:
    // (0,0)(1,1): 1 + 1 = 2; (0,0)(0,1)(1,1): 1 + 0 + 1 = 2; (0,0)(1,0)(1,1): 1 + 0 + 1 = 2.
    assert_eq!(dtw(&[0.0, 1.0], &[1.0, 0.0], 1), 2.0);
    // Window 0 forces the diagonal: sum of |a_i - b_i|.
    assert_eq!(dtw(&[0.0, 0.0, 5.0], &[0.0, 5.0, 5.0], 0), 5.0);
    assert_eq!(dtw(&[0.0, 0.0, 5.0], &[0.0, 5.0, 5.0], 1), 0.0);
    assert!(dtw(&[], &[1.0], 1).is_infinite());
}

#[test]
fn each_template_is_classified_clean_and_noisy() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for &s in &SHAPES {
        for n in [48usize, 80, 150] {
            let t = template(s, n);
            assert_eq!(classify(&t).0, s, "clean {s:?} at {n} samples");
            // Uniform noise of +-2% of the amplitude: parabolic arches and a sine differ by at
            // most 4.3% of the amplitude, so larger noise makes those two indistinguishable.
            let noisy: Vec<f64> = t
                .iter()
                .map(|x| x + 0.04 * (rng.random::<f64>() - 0.5))
                .collect();
            assert_eq!(classify(&noisy).0, s, "noisy {s:?} at {n} samples");
            // Amplitude and offset do not matter.
            let scaled: Vec<f64> = t.iter().map(|x| 40.0 + 3.0 * x).collect();
            assert_eq!(classify(&scaled).0, s);
        }
    }
    assert_ne!(
        template(Shape::TriangularSharp, 64),
        template(Shape::TriangularSmooth, 64)
    );
}

#[test]
fn arx_recovers_known_coefficients_and_aic_picks_the_order() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let n = 4000;
    let x: Vec<f64> = (0..n)
        .map(|k| if (k / 37) % 2 == 0 { 1.0 } else { -1.0 } + 0.3 * rng.random::<f64>())
        .collect();
    // y_k = 1.2 y_{k-1} - 0.5 y_{k-2} + 0.4 x_{k-2} + 0.2 + e
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2]
            + 0.4 * x[k - 2]
            + 0.2
            + 0.01 * (rng.random::<f64>() - 0.5);
    }
    let m = arx(&y, &x, 2, 1, 2).unwrap();
    assert!(
        (m.a[0] + 1.2).abs() < 0.01 && (m.a[1] - 0.5).abs() < 0.01,
        "{:?}",
        m.a
    );
    assert!((m.b[0] - 0.4).abs() < 0.01, "{:?}", m.b);
    assert!((m.k0 - 0.2).abs() < 0.01);
    let best = best_arx(&y, &x, &[1, 2, 3]).unwrap();
    assert_eq!((best.a.len(), best.nk), (2, 2), "AIC chose {:?}", best);
}

fn simulated(d: f64, noise: f64) -> LoopData {
    let cfg = load_with("level-d4.toml", |p| {
        p.valve = RawValve::OneParameter { d };
        p.noise = Some(RawNoise {
            std: noise,
            seed: 4,
        });
        p.knocker = None;
        p.timing.duration = 3600.0;
        p.timing.knocker_on = 3000.0;
    });
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, 4), None, &mut tr).unwrap();
    LoopData::from_trace(&tr, cfg.timing.h, true).slice(1200, 7200)
}

#[test]
fn model_based_grid_finds_stiction_on_a_noise_free_sticky_loop() {
    // Detection only: the band itself is not yet recovered to the accuracy issue 5 asks
    // (see README, "Stiction estimation (work in progress)").
    let data = simulated(4.0, 0.0);
    let osc = detect(&data.error(), data.ts);
    assert!(osc.regular, "{osc:?}");
    let r = model_estimate(&data.op, &data.pv, Some(osc.period / data.ts));
    assert!(
        r.d > 0.0 && r.mse < r.mse_linear,
        "d = {}, mse {} vs linear {}",
        r.d,
        r.mse,
        r.mse_linear
    );
}

#[test]
fn ar_stability_check() {
    assert!(ar_stable(&[-0.5]));
    assert!(!ar_stable(&[-1.2]));
    assert!(ar_stable(&[-1.2, 0.5])); // roots 0.6 +- 0.37i, |z| = 0.71
    assert!(!ar_stable(&[-2.0, 1.0])); // double root at 1
}

#[test]
fn undamped_oscillators_are_not_admissible_process_models() {
    // Poles r e^{+-i w}: A = 1 - 2 r cos(w) z^-1 + r^2 z^-2.
    let pair = |r: f64, w: f64| [-2.0 * r * w.cos(), r * r];
    let w = std::f64::consts::TAU / 40.0; // 40 samples per cycle
    // r^40 = 0.98^40 = 0.45 <= 0.5: damped enough; 0.99^40 = 0.67: a near-sustained sine.
    assert!(ar_admissible(&pair(0.98, w)));
    assert!(ar_stable(&pair(0.99, w)) && !ar_admissible(&pair(0.99, w)));
    // Real poles (first-order lags, up to an almost-integrator) stay admissible.
    assert!(ar_admissible(&[-0.999]));
    assert!(ar_admissible(&[-1.5, 0.56])); // 0.7 and 0.8
    assert!(!ar_admissible(&[-1.0]));
}

#[test]
fn eq1_stem_of_a_ramp() {
    let op: Vec<f64> = (0..10).map(|k| k as f64).collect();
    assert_eq!(
        stem(&op, 2.5),
        vec![0.0, 0.0, 0.0, 3.0, 3.0, 3.0, 6.0, 6.0, 6.0, 9.0]
    );
}

fn opts() -> LoadOptions {
    LoadOptions {
        min_samples: 3,
        ..Default::default()
    }
}

fn data_err(text: &str, o: &LoadOptions) -> String {
    parse(text, Path::new("d.csv"), o).unwrap_err().to_string()
}

#[test]
fn bad_data_gets_clear_messages_with_line_numbers() {
    let o = opts();
    assert!(data_err("", &o).contains("empty"));
    assert!(data_err("t,x,y\n0,1,2\n", &o).contains("no 'pv' column"));
    let e = data_err("t,sp,pv,op\n0,,1,2\n1,,,3\n2,,1,2\n", &o);
    assert!(
        e.contains("d.csv:3") && e.contains("empty or non-numeric pv"),
        "{e}"
    );
    let e = data_err("t,sp,pv,op\n0,,1,2\n1,,NaN,3\n2,,1,2\n", &o);
    assert!(e.contains("d.csv:3"), "{e}");
    let e = data_err("t,sp,pv,op\n0,,1,2\n2,,2,3\n1,,1,2\n", &o);
    assert!(
        e.contains("d.csv:4") && e.contains("time must increase"),
        "{e}"
    );
    let e = data_err("t,sp,pv,op\n0,,1,2\n1,,2,3\n2,,1,2\n4,,3,1\n", &o);
    assert!(e.contains("d.csv:5") && e.contains("irregular"), "{e}");
    let e = data_err("t,sp,pv,op\n0,,1,2\n1,,1,3\n2,,1,2\n", &o);
    assert!(e.contains("pv signal is constant"), "{e}");
    let e = data_err("t,sp,pv,op\n0,,1,2\n1,,2,2\n2,,1,2\n", &o);
    assert!(e.contains("op signal is constant"), "{e}");
    let e = data_err("t,sp,pv,op\n0,,1,2\n1,,2,3\n", &LoadOptions::default());
    assert!(e.contains("at least 200"), "{e}");
}

#[test]
fn missing_cells_can_be_interpolated_or_dropped_and_formats_vary() {
    let text = "t,sp,pv,op\n0,,1,2\n1,,,3\n2,,3,2\n3,,1,5\n";
    let i = parse(
        text,
        Path::new("d.csv"),
        &LoadOptions {
            missing: Missing::Interpolate,
            ..opts()
        },
    )
    .unwrap();
    assert_eq!(i.pv, vec![1.0, 2.0, 3.0, 1.0]);
    assert_eq!(i.repaired, 1);
    assert!(i.sp.is_none());
    let d = parse(
        text,
        Path::new("d.csv"),
        &LoadOptions {
            missing: Missing::Drop,
            ..opts()
        },
    )
    .unwrap();
    assert_eq!(d.pv, vec![1.0, 3.0, 1.0]);
    // Semicolons with decimal commas, CRLF, a byte-order mark and other column names.
    let text =
        "\u{feff}time;setpoint;level;valve\r\n0;1,5;1,0;2,0\r\n1;1,5;2,5;3,0\r\n2;1,5;1,0;2,5\r\n";
    let o = LoadOptions {
        columns: [
            "time".into(),
            "setpoint".into(),
            "level".into(),
            "valve".into(),
        ],
        ..opts()
    };
    let r = parse(text, Path::new("d.csv"), &o).unwrap();
    assert_eq!(r.pv, vec![1.0, 2.5, 1.0]);
    assert_eq!(r.sp, Some(vec![1.5, 1.5, 1.5]));
    assert_eq!(r.ts, 1.0);
    // Without a time column, --ts is needed.
    let e = data_err("pv,op\n1,2\n2,3\n1,2\n", &opts());
    assert!(e.contains("--ts"), "{e}");
    let r = parse(
        "pv,op\n1,2\n2,3\n1,2\n",
        Path::new("d.csv"),
        &LoadOptions {
            ts: Some(0.5),
            ..opts()
        },
    )
    .unwrap();
    assert_eq!(r.t, vec![0.0, 0.5, 1.0]);
    // Window.
    let r = parse(
        "t,sp,pv,op\n0,,1,2\n1,,2,3\n2,,1,2\n3,,2,1\n4,,1,2\n",
        Path::new("d.csv"),
        &LoadOptions {
            from: Some(1.0),
            to: Some(3.0),
            ..opts()
        },
    )
    .unwrap();
    assert_eq!(r.t, vec![1.0, 2.0, 3.0]);
}

mod parser_properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

        /// Arbitrary text never panics the data loader; a success has finite, non-constant
        /// signals of equal length and a positive sampling time.
        #[test]
        fn arbitrary_csv_never_panics(body in "[0-9eE.,;+\\- \\n\\r]{0,400}", header in prop_oneof![
            Just("t,sp,pv,op\n"), Just("t;sp;pv;op\n"), Just("pv,op\n"), Just("")
        ], missing in prop_oneof![Just(Missing::Reject), Just(Missing::Interpolate), Just(Missing::Drop)]) {
            let text = format!("{header}{body}");
            let o = LoadOptions { missing, min_samples: 2, ts: header.starts_with("pv").then_some(1.0), ..Default::default() };
            if let Ok(d) = parse(&text, Path::new("f.csv"), &o) {
                prop_assert!(d.ts > 0.0 && d.ts.is_finite());
                prop_assert_eq!(d.pv.len(), d.op.len());
                prop_assert_eq!(d.t.len(), d.pv.len());
                prop_assert!(d.pv.iter().chain(&d.op).all(|v| v.is_finite()));
            }
        }
    }
}

#[test]
fn non_ascii_column_names_and_a_streamed_file_with_crlf_load() {
    // A historian export with accented names, CRLF line ends, a BOM, read from disk
    // (the streamed path) and from text: both give the same samples.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("température.csv");
    let mut text = String::from("\u{feff}Zeit (s);Sollwert °C;Température °C;Ventil µ%\r\n");
    for k in 0..300 {
        let x = k as f64 * 0.3;
        text.push_str(&format!("{k};20,0;{};{}\r\n", x.sin(), x.cos()).replace('.', ","));
    }
    std::fs::write(&p, &text).unwrap();
    let o = LoadOptions {
        columns: [
            "Zeit (s)".into(),
            "Sollwert °C".into(),
            "Température °C".into(),
            "Ventil µ%".into(),
        ],
        ..opts()
    };
    let a = knockopt::estimate::data::load(&p, &o).unwrap();
    let b = parse(&text, &p, &o).unwrap();
    assert_eq!(a.pv.len(), 300);
    assert_eq!(a.pv, b.pv);
    assert_eq!(a.op, b.op);
    assert_eq!(a.sp.as_ref().unwrap()[0], 20.0);
    assert!((a.pv[10] - 3.0f64.sin()).abs() < 1e-12);
    // A file that is not UTF-8 gets the file and the line.
    let q = dir.path().join("latin1.csv");
    let mut bytes = b"t,sp,pv,op\n0,1,2,3\n1,1,2,3\n".to_vec();
    bytes.extend_from_slice(b"2,1,\xe92,3\n");
    std::fs::write(&q, bytes).unwrap();
    let e = knockopt::estimate::data::load(&q, &opts())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("latin1.csv:4") && e.contains("cannot read"),
        "{e}"
    );
}

/// A test record: an OP random walk with slow swings (so that stems stick and slip) and a
/// PV with lagged dependence on it.
fn random_record(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut u = 50.0;
    let op: Vec<f64> = (0..n)
        .map(|k| {
            u += 0.3 * (rng.random::<f64>() - 0.5);
            u + 6.0 * (k as f64 / 97.0).sin()
        })
        .collect();
    let mut y = vec![20.0; n];
    for k in 3..n {
        y[k] = 1.3 * y[k - 1] - 0.4 * y[k - 2]
            + 0.05 * op[k - 2]
            + 0.02 * op[k - 3]
            + 0.3
            + 0.05 * (rng.random::<f64>() - 0.5);
    }
    (op, y)
}

/// The moment-table ARX equals least squares on the explicit regression matrix (nalgebra's
/// SVD) over the same samples, for every order of the grid.
#[test]
fn moment_table_arx_equals_direct_least_squares() {
    use knockopt::estimate::moments::{PvMoments, XMoments};
    use nalgebra::{DMatrix, DVector};
    // Centred, as the fits use them (the table's ridge of 1e-12 of the largest diagonal
    // element is then negligible).
    let (x, y) = random_record(900, 5);
    let centre = |v: Vec<f64>| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.into_iter().map(|e| e - m).collect::<Vec<f64>>()
    };
    let (x, y) = (centre(x), centre(y));
    let nks = [1, 2, 3, 5];
    let t = PvMoments::new(&y, &nks).unwrap();
    let mut xm = XMoments::default();
    t.cross(&y, &x, None, &mut xm);
    let n = y.len();
    let k0 = t.k0;
    assert_eq!(k0, 7, "common start max(3, 5 + 1) + 1");
    for na in 1..=3 {
        for nb in 1..=2 {
            for &nk in &nks {
                let p = na + nb + 1;
                let rows = n - k0;
                let mut a = DMatrix::<f64>::zeros(rows, p);
                let mut b = DVector::<f64>::zeros(rows);
                for (r, k) in (k0..n).enumerate() {
                    for i in 0..na {
                        a[(r, i)] = -y[k - 1 - i];
                    }
                    for j in 0..nb {
                        a[(r, na + j)] = x[k - nk - j];
                    }
                    a[(r, p - 1)] = 1.0;
                    b[r] = y[k];
                }
                let th = a.clone().svd(true, true).solve(&b, 1e-14).unwrap();
                let res = &b - &a * &th;
                let s2 = res.dot(&res) / rows as f64;
                let m = t.solve(&xm, na, nb, nk).unwrap();
                let got: Vec<f64> = m.a[..na]
                    .iter()
                    .chain(&m.b[..nb])
                    .chain([m.c].iter())
                    .copied()
                    .collect();
                for (g, w) in got.iter().zip(th.iter()) {
                    assert!(
                        (g - w).abs() <= 1e-6 * (1.0 + w.abs()),
                        "({na},{nb},{nk}): {got:?} vs {:?}",
                        th.as_slice()
                    );
                }
                assert!(
                    (m.sigma2 - s2).abs() <= 1e-6 * s2,
                    "({na},{nb},{nk}): sigma2 {} vs {s2}",
                    m.sigma2
                );
            }
        }
    }
}

/// The block-skipping decimated stem equals block means of the model's stem stepped
/// sample by sample, for eq 1, eq 4 and Kano, at several decimation factors.
#[test]
fn decimated_stems_equal_block_means_of_the_full_rate_stem() {
    use knockopt::estimate::hammerstein::{FitData, StemModel, decimate};
    let (op, pv) = random_record(4000, 6);
    for period in [None, Some(160.0), Some(280.0), Some(1000.0)] {
        let fd = FitData::new(&op, &pv, period);
        let mut buf = fd.scratch();
        let u0 = op[0];
        let models = [
            StemModel::eq1(0.0, u0),
            StemModel::eq1(2.5, u0 + 1.0),
            StemModel::Bands {
                up: 3.0,
                down: 1.2,
                x0: u0 - 0.5,
            },
            StemModel::Kano {
                s: 3.0,
                j: 1.0,
                us: u0 + 0.4,
                dir: 1.0,
            },
            StemModel::Kano {
                s: 2.0,
                j: 0.2,
                us: u0 - 0.4,
                dir: -1.0,
            },
        ];
        let mut skipped_blocks = false;
        for m in models {
            let moved = fd.stem_into(m, &mut buf);
            let want = decimate(&m.stem(&op), fd.q);
            assert_eq!(buf.len(), want.len());
            // The fast stem is centred by a constant: compare differences from block 0.
            for (k, (g, w)) in buf.iter().zip(&want).enumerate() {
                let (dg, dw) = (g - buf[0], w - want[0]);
                assert!(
                    (dg - dw).abs() < 1e-9,
                    "{m:?}, q {}: block {k}: {dg} vs {dw}",
                    fd.q
                );
            }
            assert_eq!(moved, want.iter().any(|v| *v != want[0]));
            skipped_blocks |=
                fd.q > 1 && want.windows(2).filter(|w| w[0] == w[1]).count() > want.len() / 10;
        }
        assert!(
            fd.q == 1 || skipped_blocks,
            "q {}: no held blocks tested",
            fd.q
        );
    }
}

/// The centred simulation of a moment-table model (two samples per step) equals the
/// record-unit simulation of the same model (one sample per step) with the intercept
/// converted (`k0 = c + mean_y (1 + sum a) - mean_x sum b`), for an even and an odd number
/// of simulated samples.
#[test]
fn centred_simulation_equals_simulation_in_record_units() {
    use knockopt::estimate::hammerstein::{LinearModel, simulation_mse};
    use knockopt::estimate::moments::{Arx, sim_mse};
    let (x, y) = random_record(1500, 7);
    let (my, mx) = (
        y.iter().sum::<f64>() / y.len() as f64,
        x.iter().sum::<f64>() / x.len() as f64,
    );
    let yc: Vec<f64> = y.iter().map(|v| v - my).collect();
    let xc: Vec<f64> = x.iter().map(|v| v - mx).collect();
    for (na, nb, nk, a, b) in [
        (1, 1, 1, [-0.9, 0.0, 0.0], [0.1, 0.0]),
        (2, 2, 2, [-1.3, 0.4, 0.0], [0.05, 0.02]),
        (3, 1, 3, [-1.2, 0.3, 0.05], [0.07, 0.0]),
    ] {
        let m = Arx {
            na,
            nb,
            nk,
            a,
            b,
            c: 0.01,
            sigma2: 1.0,
            aic: 0.0,
        };
        let lm = LinearModel {
            kind: "arx",
            a: a[..na].to_vec(),
            b: b[..nb].to_vec(),
            nk,
            c: vec![],
            k0: 0.01 + my * (1.0 + a.iter().sum::<f64>()) - mx * b.iter().sum::<f64>(),
            sigma2: 1.0,
            aic: 0.0,
            gain: 0.0,
        };
        let got = sim_mse(&m, &yc, &xc, 1e9, f64::INFINITY);
        let want = simulation_mse(&lm, &y, &x);
        assert!(
            (got - want).abs() <= 1e-9 * want,
            "({na},{nb},{nk}): {got} vs {want}"
        );
        // A limit at or above the MSE changes nothing; below it, the simulation stops.
        assert_eq!(sim_mse(&m, &yc, &xc, 1e9, got), got);
        assert_eq!(sim_mse(&m, &yc, &xc, 1e9, 2.0 * got), got);
        assert!(sim_mse(&m, &yc, &xc, 1e9, 0.999 * got).is_infinite());
        // An odd number of simulated samples: the last one after the two-sample steps.
        let odd = yc.len() - 1;
        let got = sim_mse(&m, &yc[..odd], &xc[..odd], 1e9, f64::INFINITY);
        let want = simulation_mse(&lm, &y[..odd], &x[..odd]);
        assert!(
            (got - want).abs() <= 1e-9 * want,
            "({na},{nb},{nk}), {odd} samples: {got} vs {want}"
        );
    }
    // A runaway model is infinite, not NaN.
    let m = Arx {
        na: 1,
        nb: 1,
        nk: 1,
        a: [-1.5, 0.0, 0.0],
        b: [1.0, 0.0],
        c: 0.0,
        sigma2: 1.0,
        aic: 0.0,
    };
    assert!(sim_mse(&m, &yc, &xc, 1e6, f64::INFINITY).is_infinite());
}
