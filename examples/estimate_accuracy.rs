//! Accuracy of the stiction estimate on simulated loops with a known band, on stiction-free
//! oscillating loops, the two-parameter valve fits, and the shared real windows.
//! `cargo run --release --example estimate_accuracy` (`-- valve-fits` for the valve fits
//! only, `-- real` for the shared real windows only: ISDB and the StictionGPT dev windows,
//! per window and per loop tag beside the published figures; `-- quick` for the paper's
//! two methods only, as `knockopt estimate --quick`; `-- stick-slip` for issue 17's study
//! of windows that do not oscillate, with `--ramps` under set-point ramps in place of the
//! step, `--tunings` on the flow loop under other PI tunings, and `--fresh`, `--held-out`,
//! `--held-out-2` .. `-14` for other noise seeds; `-- stick-slip-valves` for the same
//! windows with eq 4 and Kano valves).

use std::path::Path;

#[path = "../tests/common/study_window.rs"]
mod study_window;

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
    if std::env::args().any(|a| a == "stick-slip-valves") {
        stick_slip_valves();
        return;
    }
    if std::env::args().any(|a| a == "stick-slip") {
        stick_slip_study();
        return;
    }
    if std::env::args().any(|a| a == "valve-fits") {
        valve_fits(&cases);
        return;
    }
    if !std::env::args().any(|a| a == "isdb" || a == "real") {
        simulated(&cases);
    }
    real("isdb/");
    real("stictiongpt_dev/");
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

/// The study's loops: file, loop type, samples per kept one, set-point step.
const STUDY_CASES: [(&str, LoopType, usize, f64); 2] = [
    ("first-order.toml", LoopType::Flow, 2, 0.4),
    ("level-d4.toml", LoopType::Level, 4, 2.0),
];

/// The flow loop's PI tunings of `-- stick-slip --tunings` (`kc`, `ti` in s): the study's
/// own (0.1, 0.01: loop gain 0.04, the integral action carries the OP), then ever more
/// proportional ones up to P-only (`ti` 1e6 s), under which a load moves the PV while the
/// stem is stuck and the proportional action carries the OP across the band.
const TUNINGS: [(f64, f64); 6] = [
    (0.1, 0.01),
    (1.0, 0.05),
    (5.0, 0.5),
    (5.0, 5.0),
    (5.0, 50.0),
    (5.0, 1e6),
];

/// Issue 17's simulated study: windows of 750 samples (every `q`-th sample of the
/// simulation, as a historian keeps them) of a flow-like loop (`first-order.toml`, q = 2)
/// and the level pilot plant (`level-d4.toml`, q = 4) with a drifting load (AR(1) at the
/// process input, std 2 %, correlation time 150 samples), a set-point step at 60 % of the
/// window, measurement noise x 1 and x 3 and eq 1 bands 1, 2, 4, 8 % (and 0: a good valve),
/// 6 seeds each. Sticky windows: verdict stiction and the band within 20 %; good valves:
/// flagged as stiction or not. The last column: how well eq 1 with the true band rebuilds the
/// simulated stem from the OP samples the window kept (the stem slips on OP samples in
/// between too): the share of kept samples where the rebuilt stem is within 5 % of the band
/// of the simulated one (median and range over the seeds), a bound on what any method that
/// runs eq 1 on the kept OP can read. The column after it: the AIC gain of the simulated
/// stem itself over the OP as the input of the best ARX by AIC (`best_arx`, the one-step
/// fit's delays), the largest over the one-step fit's decimations (median and range), and
/// the count of sticky windows where it reaches the one-step fit's margin: what the PV
/// says about the stem's moves by one-step prediction when eq 1 rebuilds them perfectly.
/// A guide, not a bound: a scanned band can gain more than the true stem (on the scan's
/// fit to the noise, or where its block means of the kept OP fit better than those of the
/// kept stem), and the split check supports fits from half the margin. The summary also
/// counts the windows at the split check's least gain.
fn stick_slip_study() {
    // Seeds 0..6 are the development set the thresholds were chosen on; `--fresh` runs
    // seeds 6..12, first kept aside, since looked at for several rules (README);
    // `--held-out` runs seeds 12..18, run once per rule chosen on the other two;
    // `--held-out-2` seeds 18..24, first run for the one-step lattice check (README);
    // `--held-out-3` seeds 24..30, first run for the one-step fit on block means, chosen on
    // the other four (README, "Eq 1 on block means"); `--held-out-4` seeds 30..36, first
    // run for eq 1 through a sampled OP, chosen on the other five (README, "Eq 1 through a
    // sampled OP"); `--held-out-5` seeds 36..42, first run for the missed-slip rule (README,
    // "Missed slips"); `--held-out-6` seeds 42..48, first run for the level rule's lasting
    // limit cycle (README, "Set-point ramps"); `--held-out-7` seeds 48..54 and
    // `--held-out-8` seeds 54..60, first run for a weaker AIC test of the missed-slip rule,
    // not kept (README, "Missed slips"); `--held-out-9` seeds 60..66 and `--held-out-10`
    // seeds 66..72, first run for the lattice check in a flow loop's limit cycle (README,
    // "Missed slips"); `--held-out-11` seeds 72..78 and `--held-out-12` seeds 78..84,
    // first run for the slip-to-slip unit, not kept (README, "The slip-to-slip unit");
    // `--held-out-13` seeds 84..90 and `--held-out-14` seeds 90..96, first run for the
    // one-step fit's wider reach (README, "The one-step fit's reach").
    let seeds = [
        ("--fresh", 6u64),
        ("--held-out", 12),
        ("--held-out-2", 18),
        ("--held-out-3", 24),
        ("--held-out-4", 30),
        ("--held-out-5", 36),
        ("--held-out-6", 42),
        ("--held-out-7", 48),
        ("--held-out-8", 54),
        ("--held-out-9", 60),
        ("--held-out-10", 66),
        ("--held-out-11", 72),
        ("--held-out-12", 78),
        ("--held-out-13", 84),
        ("--held-out-14", 90),
    ]
    .iter()
    .find(|(flag, _)| std::env::args().any(|a| a == *flag))
    .map_or(0..6, |&(_, first)| first..first + 6);
    println!("noise seeds 100 + {seeds:?}");
    // `--tunings`: the flow loop alone under the PI tunings of TUNINGS, so that a rule
    // chosen on the study's loops is seen under others.
    let tunings = std::env::args().any(|a| a == "--tunings");
    // `--ramps`: the set-point step replaced by a ramp of the same size
    // (`study_window_ramp`).
    let ramps = std::env::args().any(|a| a == "--ramps");
    let cases: Vec<_> = if tunings {
        TUNINGS
            .iter()
            .map(|&(kc, ti)| {
                let label = format!("first-order.toml, kc {kc}, ti {ti}");
                (
                    "first-order.toml",
                    label,
                    LoopType::Flow,
                    2,
                    0.4,
                    Some((kc, ti)),
                )
            })
            .collect()
    } else {
        STUDY_CASES
            .iter()
            .map(|&(f, lt, q, sp)| (f, f.to_string(), lt, q, sp, None))
            .collect()
    };
    println!(
        "| loop | band | noise x | windows | stiction verdict | band within 20 % | insufficient evidence | by stick-slip | found / true band (s: stick-slip, m: methods) | stem rebuilt from the kept OP | true stem's one-step gain over the OP (windows at the margin) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut sticky, mut within, mut good, mut flagged) = (0, 0, 0, 0);
    let (mut oracle_at_margin, mut within_at_margin) = (0, 0);
    let (mut oracle_at_split, mut within_at_split) = (0, 0);
    for (file, label, lt, q, sp_step, pi) in &cases {
        let (file, lt, q, sp_step, pi) = (*file, *lt, *q, *sp_step, *pi);
        for d in [0.0, 1.0, 2.0, 4.0, 8.0] {
            for nx in [1.0, 3.0] {
                let (mut n, mut st, mut ok, mut ins, mut ss) = (0, 0, 0, 0, 0);
                let mut ratios = Vec::new();
                let mut rebuilt = Vec::new();
                let mut oracle = Vec::new();
                let mut at_margin = 0;
                for seed in seeds.clone() {
                    let study_window::StudyWindow { data, stem: kept } = match pi {
                        Some((kc, ti)) => study_window::flow_window_retuned(kc, ti, d, seed, nx),
                        None if ramps => {
                            study_window::study_window_ramp(file, q, sp_step, d, seed, nx)
                        }
                        None => study_window::study_window(file, q, sp_step, d, seed, 750, nx),
                    };
                    if d > 0.0 {
                        // eq 1 on the kept OP from the simulated stem's first kept value.
                        let mut x = kept[0];
                        let close = data
                            .op
                            .iter()
                            .zip(&kept)
                            .filter(|&(&u, &xs)| {
                                x = knockopt::sim::valve::eq1(x, u, d);
                                (x - xs).abs() <= 0.05 * d
                            })
                            .count();
                        rebuilt.push(close as f64 / kept.len() as f64);
                        oracle.push(true_stem_gain(&data.op, &data.pv, &kept));
                    }
                    let e = estimate(&data, lt, 0.5);
                    n += 1;
                    st += e.stiction() as usize;
                    ins += matches!(
                        e.verdict,
                        knockopt::estimate::Verdict::InsufficientEvidence { .. }
                    ) as usize;
                    ss += (e.detected_by.last() == Some(&"stick-slip")) as usize;
                    if d > 0.0 {
                        let b = e.d.unwrap_or(f64::NAN);
                        let right = e.stiction() && (b - d).abs() <= 0.2 * d;
                        ok += right as usize;
                        let g = oracle.last().copied().unwrap_or(f64::NAN);
                        let reaches = g >= knockopt::estimate::one_step::MARGIN;
                        at_margin += reaches as usize;
                        within_at_margin += (reaches && right) as usize;
                        let checked = g >= knockopt::estimate::one_step::SPLIT_MIN_GAIN;
                        oracle_at_split += checked as usize;
                        within_at_split += (checked && right) as usize;
                        ratios.push(format!(
                            "{:.2}{}",
                            b / d,
                            match e.detected_by.last() {
                                Some(&"stick-slip") => "s",
                                Some(_) => "m",
                                None => "",
                            }
                        ));
                    }
                }
                if d > 0.0 {
                    sticky += n;
                    within += ok;
                } else {
                    good += n;
                    flagged += st;
                }
                let rebuilt = median_range(&mut rebuilt).map_or("-".to_string(), |(m, lo, hi)| {
                    format!("{:.0} % ({:.0}-{:.0})", 100.0 * m, 100.0 * lo, 100.0 * hi)
                });
                oracle_at_margin += at_margin;
                let oracle = median_range(&mut oracle).map_or("-".to_string(), |(m, lo, hi)| {
                    format!("{m:.0} ({lo:.0} .. {hi:.0}; {at_margin})")
                });
                println!(
                    "| {label} | {d} | {nx} | {n} | {st} | {} | {ins} | {ss} | {} | {rebuilt} | {oracle} |",
                    if d > 0.0 { ok.to_string() } else { "-".into() },
                    ratios.join(" ")
                );
            }
        }
    }
    println!(
        "\nsticky windows with the band within 20 %: {within} of {sticky} ({:.0} %); good valves flagged: {flagged} of {good} ({:.0} %)",
        100.0 * within as f64 / sticky as f64,
        100.0 * flagged as f64 / good as f64
    );
    println!(
        "sticky windows whose true stem reaches the one-step margin over the OP: {oracle_at_margin} of {sticky}; of those, band within 20 %: {within_at_margin}; elsewhere: {}",
        within - within_at_margin
    );
    println!(
        "sticky windows whose true stem reaches the split check's least gain: {oracle_at_split} of {sticky}; of those, band within 20 %: {within_at_split}; elsewhere: {}",
        within - within_at_split
    );
}

/// The median (upper of the middle two), least and largest of `v` (None when empty).
fn median_range(v: &mut [f64]) -> Option<(f64, f64, f64)> {
    v.sort_by(f64::total_cmp);
    (!v.is_empty()).then(|| (v[v.len() / 2], v[0], v[v.len() - 1]))
}

/// The AIC gain of the simulated stem `stem` over the OP `op` as the input of the best
/// ARX by AIC for `pv` (the one-step fit's delays and equation error), the largest over
/// the one-step fit's decimations that leave its least number of blocks (NaN where none
/// fits).
fn true_stem_gain(op: &[f64], pv: &[f64], stem: &[f64]) -> f64 {
    use knockopt::estimate::ident::arx::best_arx;
    use knockopt::estimate::one_step::{DECIMATIONS, MIN_BLOCKS, prepare};
    DECIMATIONS
        .iter()
        .filter(|&&q| op.len() / q >= MIN_BLOCKS)
        .filter_map(|&q| {
            // The PV, the inputs, the delays and the MA(1) equation error as the one-step
            // fit itself has them.
            let fd = prepare(op, pv, q);
            let (y, u, x) = (
                fd.one_step_pv(),
                fd.one_step_input(op),
                fd.one_step_input(stem),
            );
            Some(best_arx(y, &u, &fd.nks)?.aic - best_arx(y, &x, &fd.nks)?.aic)
        })
        .fold(f64::NAN, f64::max)
}

/// The study's windows (as [`stick_slip_study`]) with two-parameter valves in place of
/// eq 1: asymmetric bands (eq 4) and Kano's `S`/`J`. Right: a stiction verdict with the
/// equivalent band (eq 4: the mean of the two bands; Kano: `S`, the OP travel that reverses
/// the stem) within 20 %; printed with the methods that made the finding.
fn stick_slip_valves() {
    let seeds = if std::env::args().any(|a| a == "--held-out") {
        6..12u64
    } else {
        0..6u64
    };
    println!("noise seeds 100 + {seeds:?}");
    let valves = [
        RawValve::Asymmetric {
            d_up: 2.0,
            d_down: 6.0,
        },
        RawValve::Kano { s: 4.0, j: 2.0 },
        RawValve::Kano { s: 4.0, j: 0.5 },
        RawValve::Kano { s: 2.0, j: 0.2 },
    ];
    println!(
        "| loop | valve | noise x | windows | stiction verdict | equivalent band within 20 % | no stiction verdict | found / equivalent band (methods) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let (mut total, mut right) = (0, 0);
    for (file, lt, q, sp_step) in STUDY_CASES {
        for v in &valves {
            let eq = match *v {
                RawValve::Asymmetric { d_up, d_down } => 0.5 * (d_up + d_down),
                RawValve::Kano { s, .. } => s,
                _ => unreachable!(),
            };
            for nx in [1.0, 3.0] {
                let (mut n, mut st, mut ok, mut no) = (0, 0, 0, 0);
                let mut rows = Vec::new();
                for seed in seeds.clone() {
                    let w = study_window::study_window_valve(
                        file,
                        q,
                        sp_step,
                        v.clone(),
                        seed,
                        750,
                        nx,
                    );
                    let e = estimate(&w.data, lt, 0.5);
                    let b = e.d.unwrap_or(f64::NAN);
                    n += 1;
                    st += e.stiction() as usize;
                    ok += (e.stiction() && (b - eq).abs() <= 0.2 * eq) as usize;
                    no += (e.verdict == knockopt::estimate::Verdict::NoStiction) as usize;
                    rows.push(format!("{:.2} ({})", b / eq, e.detected_by.join(" + ")));
                }
                total += n;
                right += ok;
                println!(
                    "| {file} | {v:?} | {nx} | {n} | {st} | {ok} | {no} | {} |",
                    rows.join(", ")
                );
            }
        }
    }
    println!("\ntwo-parameter valves with the equivalent band within 20 %: {right} of {total}");
}

/// The shared real windows of `folder` (`isdb/` or `stictiongpt_dev/`) beside the published
/// figures: one row per window, then per loop tag, then the counts (stiction and stiction
/// below the cutoff count as "stiction"; insufficient evidence counts as "not stiction" in
/// the balanced accuracy and is reported as its own share).
fn real(folder: &str) {
    use knockopt::estimate::Verdict;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real-loops");
    let meta = std::fs::read_to_string(dir.join("metadata.csv")).expect("shared data");
    let published = std::fs::read_to_string(dir.join("published_stiction_estimates.csv"))
        .expect("published_stiction_estimates.csv");
    let psi = |name: &str, row: &[String]| -> String {
        published
            .lines()
            .skip(1)
            .map(split_quoted)
            .find(|f| f[0] == name && f[1].starts_with("linear-regression"))
            .map_or_else(
                || row[15].split(' ').next().unwrap_or("-").to_string(),
                |f| format!("Psi {} ({})", f[6], f[4]),
            )
    };
    let mut table = vec![
        "| window | type | label | ours | by | stick-slip episodes (band) | d shape | d model (eq 1) | published |"
            .to_string(),
        "|---|---|---|---|---|---|---|---|---|".to_string(),
    ];
    // (tag, label, right, insufficient)
    let mut results: Vec<(String, bool, bool, bool)> = Vec::new();
    for line in meta.lines().skip(1) {
        let f = split_quoted(line);
        if !f[2].starts_with(folder) || !matches!(f[13].as_str(), "stiction" | "no_stiction") {
            continue;
        }
        let data = load(&dir.join(&f[2]), &LoadOptions::default()).unwrap();
        let lt = LoopType::from_code(&f[10]);
        let e = estimate(&data, lt, 0.5);
        let truth = f[13] == "stiction";
        let verdict = match &e.verdict {
            Verdict::Stiction { d } => format!("stiction {d:.2}"),
            Verdict::StictionBelowCutoff { d } => format!("stiction {d:.2} (< cutoff)"),
            Verdict::NoStiction => "no stiction".into(),
            Verdict::InsufficientEvidence { reason } => format!("insufficient: {reason:?}"),
        };
        let ss = &e.stick_slip;
        let name = Path::new(&f[2])
            .file_stem()
            .map_or(String::new(), |s| s.to_string_lossy().into_owned());
        table.push(format!(
            "| {} | {:?} | {} | {}{} | {} | {}{} | {} | {} | {} |",
            name,
            lt,
            f[13],
            verdict,
            if e.stiction() == truth {
                ""
            } else {
                " (wrong)"
            },
            if e.no_slip_overrule {
                "methods overruled (no episode)".to_string()
            } else if e.sinusoidal {
                "methods overruled (sinusoidal)".to_string()
            } else {
                e.detected_by.join(" + ")
            },
            ss.episodes.len(),
            ss.band.map_or(String::new(), |b| format!(" ({b:.2})")),
            e.shape
                .as_ref()
                .map_or("-".into(), |s| format!("{:.2}", s.d)),
            e.model
                .as_ref()
                .map_or("-".into(), |m| format!("{:.2}", m.d)),
            psi(&f[1], &f)
        ));
        results.push((
            f[1].clone(),
            truth,
            e.stiction() == truth,
            matches!(e.verdict, Verdict::InsufficientEvidence { .. }),
        ));
    }
    println!("{}", table.join("\n"));
    let mut tags: Vec<String> = results.iter().map(|r| r.0.clone()).collect();
    tags.dedup();
    println!("\n| tag | label | windows | right | insufficient evidence |\n|---|---|---|---|---|");
    for t in &tags {
        let w: Vec<_> = results.iter().filter(|r| &r.0 == t).collect();
        println!(
            "| {t} | {} | {} | {} | {} |",
            if w[0].1 { "stiction" } else { "no stiction" },
            w.len(),
            w.iter().filter(|r| r.2).count(),
            w.iter().filter(|r| r.3).count()
        );
    }
    let count = |label: bool| results.iter().filter(|r| r.1 == label).count().max(1) as f64;
    let right = |label: bool| results.iter().filter(|r| r.1 == label && r.2).count() as f64;
    println!(
        "\n{folder}: {} of {} right, balanced accuracy {:.2} (stiction {}/{}, no stiction {}/{}), insufficient evidence {} ({:.0} %)",
        results.iter().filter(|r| r.2).count(),
        results.len(),
        0.5 * (right(true) / count(true) + right(false) / count(false)),
        right(true),
        count(true),
        right(false),
        count(false),
        results.iter().filter(|r| r.3).count(),
        100.0 * results.iter().filter(|r| r.3).count() as f64 / results.len().max(1) as f64
    );
}
