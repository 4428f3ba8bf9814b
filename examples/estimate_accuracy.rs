//! Accuracy of the stiction estimate on simulated loops with a known band, on stiction-free
//! oscillating loops, the two-parameter valve fits, and the ISDB loops.
//! `cargo run --release --example estimate_accuracy` (`-- valve-fits` for the valve fits
//! only, `-- isdb` for the ISDB loops only, `-- quick` for the paper's two methods only,
//! as `knockopt estimate --quick`).

use std::path::Path;

use knockopt::estimate::Estimate;
use knockopt::estimate::data::{LoadOptions, LoopData, load, split_quoted};
use knockopt::estimate::shape::LoopType;
use knockopt::problem::{ProblemFile, RawDisturbance, RawNoise, RawValve};
use knockopt::sim::{Exogenous, Trace, rollout};

fn simulate(file: &str, edit: impl FnOnce(&mut ProblemFile)) -> (LoopData, f64) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(file);
    let mut raw = ProblemFile::read(&p).unwrap();
    raw.knocker = None;
    edit(&mut raw);
    let cfg = raw.check(&p).unwrap();
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
    let n = tr.t.len();
    let d = LoopData::from_trace(&tr, cfg.timing.h, true).slice(n / 4, n);
    (d, cfg.noise_std)
}

/// The asymmetric (eq 4) and Kano fits on prepared data (the oscillation gate bypassed:
/// asymmetric bands make the limit cycle irregular), three noise seeds per case.
fn valve_fits(cases: &[(&str, LoopType)]) {
    use knockopt::estimate::hammerstein::{FitData, estimate_with};
    use knockopt::estimate::oscillation;
    use knockopt::estimate::valve_fit::fit;
    let valves = [
        RawValve::Asymmetric {
            d_up: 4.0,
            d_down: 3.6,
        },
        RawValve::Asymmetric {
            d_up: 4.0,
            d_down: 3.0,
        },
        RawValve::Kano { s: 4.0, j: 2.0 },
        RawValve::Kano { s: 4.0, j: 0.5 },
        RawValve::OneParameter { d: 4.0 },
    ];
    println!(
        "two-parameter valve fits (right = parameters within 10% and supported; eq 1 data: neither supported)"
    );
    for v in valves {
        let mut right = 0;
        let mut total = 0;
        for (file, _) in cases.iter().filter(|c| c.0 != "third-order.toml") {
            for seed in 0..3u64 {
                let (data, _) = simulate(file, |p| {
                    p.valve = v.clone();
                    let n = p.noise.clone().unwrap_or_default();
                    p.noise = Some(RawNoise {
                        std: n.std,
                        seed: n.seed + 100 + seed,
                    });
                });
                let eo = oscillation::detect(&data.error(), data.ts);
                let fd = FitData::new(&data.op, &data.pv, Some(eo.period / data.ts));
                let m = estimate_with(&fd);
                let Some([a, k]) = fit(&fd, &m) else {
                    println!("  {file} {v:?} seed {seed}: no fit");
                    total += 1;
                    continue;
                };
                let ok = match v {
                    RawValve::Asymmetric { d_up, d_down } => {
                        a.supported
                            && (a.params.0 - d_up).abs() <= 0.1 * d_up
                            && (a.params.1 - d_down).abs() <= 0.1 * d_down
                    }
                    RawValve::Kano { s, j } => {
                        k.supported
                            && (k.params.0 - s).abs() <= 0.1 * s
                            && (k.params.1 - j).abs() <= 0.1 * s
                    }
                    _ => !a.supported && !k.supported,
                };
                right += ok as usize;
                total += 1;
                println!(
                    "  {file} {v:?} seed {seed}: eq 1 d {:.2}; asym {:.2}/{:.2} ratio {:.2} {}; kano {:.2}/{:.2} ratio {:.2} {} -> {}",
                    m.d,
                    a.params.0,
                    a.params.1,
                    a.mse / a.mse_one_parameter,
                    a.supported,
                    k.params.0,
                    k.params.1,
                    k.mse / k.mse_one_parameter,
                    k.supported,
                    if ok { "right" } else { "wrong" }
                );
            }
        }
        println!("valve fit {v:?}: {right} of {total} right");
    }
}

/// The estimate as `knockopt estimate` makes it (`-- quick`: without the extended stage).
fn estimate(data: &LoopData, lt: LoopType, cutoff: f64) -> Estimate {
    let quick = std::env::args().any(|a| a == "quick");
    knockopt::estimate::estimate_with(data, lt, cutoff, !quick)
}

fn main() {
    let cases = [
        ("first-order.toml", LoopType::Flow),
        ("third-order.toml", LoopType::Temperature),
        ("foptd-physical.toml", LoopType::Temperature),
        ("level-d4.toml", LoopType::Level),
    ];
    if std::env::args().any(|a| a == "valve-fits") {
        valve_fits(&cases);
        return;
    }
    if !std::env::args().any(|a| a == "isdb") {
        simulated(&cases);
    }
    isdb();
}

/// Known bands and stiction-free loops.
fn simulated(cases: &[(&str, LoopType)]) {
    let mut ok = 0;
    let mut total = 0;
    println!("case, d, noise x, verdict, d_shape, d_model, combined, within 15%");
    for &(file, lt) in cases {
        for d in [1.0, 2.0, 4.0, 6.0, 8.0] {
            for nx in [0.5, 1.0, 2.0] {
                let (data, _) = simulate(file, |p| {
                    p.valve = RawValve::OneParameter { d };
                    let n = p.noise.clone().unwrap_or_default();
                    // Noise relative to the band: the files' noise is scaled by d / their band.
                    p.noise = Some(RawNoise {
                        std: n.std * nx,
                        seed: n.seed + (d as u64) * 7,
                    });
                    if let Some(k) = p.knocker.as_mut() {
                        k.d_estimate = None;
                    }
                });
                let e = estimate(&data, lt, 0.5);
                eprintln!(
                    "  d/span {:.3} mse/var {:.4} lin/var {:.4} ratio {:.3} reg {:.2}/{:.2}",
                    e.model.as_ref().map_or(0.0, |m| m.d / m.span),
                    e.model.as_ref().map_or(0.0, |m| m.mse / m.pv_var),
                    e.model.as_ref().map_or(0.0, |m| m.mse_linear / m.pv_var),
                    e.model.as_ref().map_or(0.0, |m| m.mse / m.mse_linear),
                    e.error_oscillation.regularity,
                    e.op_oscillation.regularity
                );
                let within = e.d.is_some_and(|x| (x - d).abs() <= 0.15 * d);
                total += 1;
                ok += within as usize;
                println!(
                    "{file}, {d}, {nx}, {:?}, {:.3}, {:.3}, {:?}, {within}",
                    e.verdict,
                    e.shape.as_ref().map_or(f64::NAN, |s| s.d),
                    e.model.as_ref().map_or(f64::NAN, |m| m.d),
                    e.d
                );
            }
        }
    }
    println!("known band: {ok} of {total} within 15%");
    // Stiction-free oscillating loops.
    let mut fp = 0;
    let mut nf = 0;
    for &(file, lt) in cases {
        for k in 0..3 {
            let (data, _) = simulate(file, |p| {
                p.valve = RawValve::Linear;
                let period = match file {
                    "first-order.toml" => 0.5,
                    "level-d4.toml" => 150.0,
                    _ => 40.0,
                } * (1.0 + 0.3 * k as f64);
                p.disturbances.push(RawDisturbance::sine(1.0, period));
            });
            let e = estimate(&data, lt, 0.5);
            nf += 1;
            fp += e.stiction() as usize;
            println!(
                "sine {file} {k}: {:?} by {:?}, model d/span {:.3}, mse ratio {:.3}, mse/var {:.4} lin/var {:.4}, reg {:.2}",
                e.verdict,
                e.detected_by,
                e.model.as_ref().map_or(0.0, |m| m.d / m.span),
                e.model.as_ref().map_or(0.0, |m| m.mse / m.mse_linear),
                e.model.as_ref().map_or(0.0, |m| m.mse / m.pv_var),
                e.model.as_ref().map_or(0.0, |m| m.mse_linear / m.pv_var),
                e.error_oscillation.regularity
            );
        }
        for k in 0..3 {
            let (data, _) = simulate(file, |p| {
                p.valve = RawValve::Linear;
                p.controller.kc *= 3.0 + k as f64;
            });
            let e = estimate(&data, lt, 0.5);
            nf += 1;
            fp += e.stiction() as usize;
            println!(
                "aggressive PI {file} x{}: {:?} by {:?} mse/var {:.4} lin/var {:.4}",
                3 + k,
                e.verdict,
                e.detected_by,
                e.model.as_ref().map_or(0.0, |m| m.mse / m.pv_var),
                e.model.as_ref().map_or(0.0, |m| m.mse_linear / m.pv_var),
            );
        }
    }
    println!("stiction-free: {fp} false detections of {nf}");
    valve_fits(cases);
}

/// The ISDB loops beside the published estimates.
fn isdb() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real-loops");
    let meta = std::fs::read_to_string(dir.join("metadata.csv")).expect("shared data");
    let published = std::fs::read_to_string(dir.join("published_stiction_estimates.csv"))
        .expect("published_stiction_estimates.csv");
    let psi = |name: &str| -> String {
        published
            .lines()
            .skip(1)
            .map(split_quoted)
            .find(|f| f[0] == name && f[1].starts_with("linear-regression"))
            .map_or("-".into(), |f| format!("{} ({})", f[6], f[4]))
    };
    let mut table = vec![
        "| loop | type | ISDB label | ours | d shape | d model (eq 1) | supported valve fit | Damarla 2022 Psi (index) |"
            .to_string(),
        "|---|---|---|---|---|---|---|---|".to_string(),
    ];
    let mut right = 0;
    let mut n = 0;
    for line in meta.lines().skip(1) {
        let f = split_quoted(line);
        if !f[2].starts_with("isdb/") {
            continue;
        }
        let data = load(&dir.join(&f[2]), &LoadOptions::default()).unwrap();
        let lt = LoopType::from_code(&f[10]);
        let e = estimate(&data, lt, 0.5);
        let truth = f[13] == "stiction";
        let verdict = match &e.verdict {
            knockopt::estimate::Verdict::Stiction { d } => format!("stiction {d:.2}"),
            knockopt::estimate::Verdict::StictionBelowCutoff { d } => {
                format!("stiction {d:.2} (< cutoff)")
            }
            knockopt::estimate::Verdict::NoStiction => "no stiction".into(),
            knockopt::estimate::Verdict::InsufficientEvidence { reason } => {
                format!("insufficient: {reason:?}")
            }
        };
        let fit = e
            .valve_fits
            .as_ref()
            .and_then(|f| f.iter().find(|x| x.supported))
            .map_or("-".into(), |f| {
                let (a, b) = f.names();
                format!(
                    "{:?} {a} {:.2}, {b} {:.2}",
                    f.family, f.params.0, f.params.1
                )
            });
        table.push(format!(
            "| {} | {:?} | {} | {}{} | {} | {} | {} | {} |",
            f[1],
            lt,
            f[13],
            verdict,
            if e.stiction() == truth {
                ""
            } else {
                " (wrong)"
            },
            e.shape
                .as_ref()
                .map_or("-".into(), |s| format!("{:.2}", s.d)),
            e.model
                .as_ref()
                .map_or("-".into(), |m| format!("{:.2}", m.d)),
            fit,
            psi(&f[1])
        ));
        n += 1;
        right += (e.stiction() == truth) as usize;
        println!(
            "{} ({:?}, label {}): {:?} by {:?}, shape conf {:.2} d {:.2}, model d {:.2} mse ratio {:.3}",
            f[1],
            lt,
            f[13],
            e.verdict,
            e.detected_by,
            e.shape.as_ref().map_or(0.0, |s| s.confidence),
            e.shape.as_ref().map_or(0.0, |s| s.d),
            e.model.as_ref().map_or(0.0, |m| m.d),
            e.model.as_ref().map_or(0.0, |m| m.mse / m.mse_linear)
        );
    }
    println!("ISDB: {right} of {n} right");
    println!("{}", table.join("\n"));
}
