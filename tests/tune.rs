//! `knockopt tune` end to end: simulated plant data with a known band and process.

mod common;

use common::plant_data;
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::workflow::DataSettings;
use knockopt::optimize::search::Costs;
use knockopt::tune::TuneSettings;
use std::path::Path;
use std::process::Command;

fn knockopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knockopt"))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// True-loop ISE ratio and reversal rate of a setting `a,tau,hk` (time units).
fn resimulate(problem: &str, knocker: &str, dir: &Path) -> (f64, f64) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(problem);
    let j = dir.join("sim.json");
    let out = knockopt()
        .arg("simulate")
        .arg(&p)
        .args(["--knocker", knocker, "--json"])
        .arg(&j)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&j);
    (
        v["ise_ratio"].as_f64().unwrap(),
        v["knocker"]["reversals_per_hour"].as_f64().unwrap(),
    )
}

#[test]
fn tune_recovers_band_and_controller_and_its_pick_helps_the_true_loop() {
    let dir = tempfile::tempdir().unwrap();
    // Level pilot plant with d = 6% (problems/level-d6.toml is the same loop), 2 h of data.
    let csv = plant_data(
        dir.path(),
        "level-d6.toml",
        &[
            ("duration = 1800.0", "duration = 7200.0"),
            ("knocker_on = 900.0", "knocker_on = 7000.0"),
        ],
        "",
    );
    // Through the library: the settings `knockopt tune --loop-type level
    // --variability-cost 10 --cost-per-1000-reversals 0.5` makes.
    let out_dir = dir.path().join("tune");
    let settings = TuneSettings {
        data: DataSettings {
            loop_type: LoopType::Level,
            ..DataSettings::new(&csv)
        },
        costs: Costs {
            per_1000_reversals: 0.5,
            variability_per_hour: Some(10.0),
            max_reversals_per_hour: None,
            worst_band: false,
        },
        out: out_dir.clone(),
        ..TuneSettings::new(&csv)
    };
    let tuned = knockopt::tune::run(&settings).unwrap();
    assert!(
        tuned.basis.starts_with("validated: cost-weighted pick"),
        "{}",
        tuned.basis
    );
    assert!(tuned.to_string().contains("assumptions:"), "{tuned}");
    let lib_pick = tuned.pick.clone().expect("a pick at these costs");
    let t = json(&out_dir.join("tune.json"));
    assert_eq!(t["outcome"], "compensate");
    // Band within 15% of the true 6%.
    let d = t["estimate"]["d"].as_f64().unwrap();
    assert!((d - 6.0).abs() <= 0.9, "d = {d}");
    // The PI law is identified exactly from the data: Kc 0.88, Ti 72.46 s, direct action.
    let pi = &t["tuning"]["pi"];
    assert!((pi["kc"].as_f64().unwrap() - 0.88).abs() < 1e-3, "{pi}");
    assert!((pi["ti"].as_f64().unwrap() - 72.46).abs() < 0.1, "{pi}");
    assert_eq!(pi["action"], "direct");
    // The band sharpened by the process fit, and the process: K = -4.5, T = 80 s, no dead
    // time, each within 15%.
    let band = t["tuning"]["band"].as_f64().unwrap();
    assert!((band - 6.0).abs() <= 0.06, "band = {band}");
    let p = &t["tuning"]["process"];
    let k = p["gain"].as_f64().unwrap();
    let tc = p["time_constant"].as_f64().unwrap();
    assert!(
        (k / -4.5 - 1.0).abs() <= 0.15 && (tc / 80.0 - 1.0).abs() <= 0.15,
        "{p}"
    );
    assert!(p["dead_time"].as_f64().unwrap() <= 2.0, "{p}");
    // The loop that is optimised (problem.toml) is that identified loop: the process, the
    // band and the PI as reported, not some other.
    let built = knockopt::problem::ProblemFile::read(&out_dir.join("problem.toml")).unwrap();
    match &built.process {
        knockopt::problem::RawProcess::Lti { num, den, .. } => {
            assert_eq!(num.as_slice(), [k], "{num:?} vs {p}");
            assert_eq!(den.as_slice(), [tc, 1.0], "{den:?} vs {p}");
        }
        other => panic!("built process {other:?}"),
    }
    assert_eq!(built.controller.kc, pi["kc"].as_f64().unwrap());
    match built.valve {
        knockopt::problem::RawValve::OneParameter { d } => assert_eq!(d, band),
        other => panic!("built valve {other:?}"),
    }
    // Every setting reported, with the files beside it.
    for f in [
        "report.md",
        "problem.toml",
        "front.csv",
        "estimate.svg",
        "front.svg",
    ] {
        assert!(out_dir.join(f).is_file(), "{f}");
    }
    let pick = t["settings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["role"] == "pick")
        .expect("a pick at these costs");
    let h = 0.5;
    let knocker = format!(
        "{},{},{}",
        pick["a"].as_f64().unwrap(),
        pick["tau_samples"].as_f64().unwrap() * h,
        pick["hk_samples"].as_f64().unwrap() * h
    );
    let (ise_true, rev_true) = resimulate("level-d6.toml", &knocker, dir.path());
    let ise_pred = pick["ise_ratio"].as_f64().unwrap();
    // tune.json holds what the library returned.
    assert_eq!(
        (lib_pick.a, lib_pick.tau_samples, lib_pick.ise_ratio),
        (
            pick["a"].as_f64().unwrap(),
            pick["tau_samples"].as_u64().unwrap() as u32,
            ise_pred
        )
    );
    let rev_pred = pick["reversals_per_hour"].as_f64().unwrap();
    // Stated factors (README): the true ISE ratio within 3x of the prediction and below 1
    // (the setting helps the real loop), the reversal rate within 1.5x.
    assert!(
        ise_true < 1.0,
        "the pick does not help the true loop: {ise_true}"
    );
    assert!(
        ise_true / ise_pred <= 3.0 && ise_pred / ise_true <= 3.0,
        "ISE ratio: predicted {ise_pred}, true {ise_true}"
    );
    assert!(
        rev_true / rev_pred <= 1.5 && rev_pred / rev_true <= 1.5,
        "reversals/h: predicted {rev_pred}, true {rev_true}"
    );
}

#[test]
fn tune_on_a_stiction_free_loop_recommends_no_compensation() {
    let dir = tempfile::tempdir().unwrap();
    let csv = plant_data(
        dir.path(),
        "first-order.toml",
        &[("model = \"one_parameter\"\nd = 0.6", "model = \"linear\"")],
        // It oscillates, but from an external sine, not from the valve.
        "\n[[disturbances]]\nkind = \"sine\"\namplitude = 1.0\nperiod = 0.5\n",
    );
    let out_dir = dir.path().join("tune");
    let out = knockopt()
        .arg("tune")
        .arg(&csv)
        .args(["--loop-type", "flow", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        s.contains("oscillation (error)") && s.contains("-> regular"),
        "{s}"
    );
    assert!(s.contains("recommendation: no stiction detected"), "{s}");
    // The recommendation states the verdict's reach in the estimate's own words and figure.
    let reach = |prefix: &str| {
        let line = s.lines().find(|l| l.starts_with(prefix)).unwrap_or("");
        line.split_once("a band above")
            .map(|(_, r)| r.to_string())
            .unwrap_or_default()
    };
    let (verdict, recommendation) = (reach("verdict:"), reach("recommendation:"));
    assert!(
        verdict.contains("% of span (half the OP's travel)")
            && verdict.contains("is not ruled out")
            && verdict == recommendation,
        "{s}"
    );
    let t = json(&out_dir.join("tune.json"));
    assert_eq!(t["outcome"], "no_compensation");
    assert!(
        std::fs::read_to_string(out_dir.join("report.md"))
            .unwrap()
            .contains("no compensation")
    );
    let page = common::report_data(&out_dir.join("report.html"));
    assert_eq!(page["kind"], "text");
    assert!(
        page["title"].as_str().unwrap().contains("no compensation"),
        "{page}"
    );
}

#[test]
fn demo_runs_end_to_end_and_writes_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = knockopt()
        .arg("demo")
        .current_dir(dir.path())
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for want in [
        "verdict: STICTION",
        "cost-weighted pick: a = ",
        "check on the true loop",
    ] {
        assert!(s.contains(want), "missing '{want}' in\n{s}");
    }
    let d = dir.path().join("knockopt-demo");
    for f in [
        "plant-data.csv",
        "report.md",
        "tune.json",
        "front.svg",
        "estimate.svg",
        "problem.toml",
    ] {
        assert!(d.join(f).is_file(), "{f}");
    }
    let page = common::report_data(&d.join("report.html"));
    assert_eq!(page["kind"], "front");
    assert!(
        page["recommended"].is_u64(),
        "the demo recommends a setting: {}",
        page["recommended"]
    );
}

/// The demo's check on the true loop measures what the prediction measured: scored from the
/// built loop's settling point after switch-on (problem.toml's `settle`), not the true
/// file's own, which counted another 49.5 s of the switch-on transient and made the pick look
/// 53 % worse than predicted. Scored alike, the true loop is within 25 % of the prediction
/// (measured: +1 %), and the built loop at the estimated band alone within 25 % of the true
/// loop on both figures (measured: +4 % and 0 %).
#[test]
fn the_demo_checks_the_true_loop_on_the_window_the_prediction_was_scored_on() {
    let dir = tempfile::tempdir().unwrap();
    let demo = knockopt::tune::demo::run(&knockopt::tune::DemoSettings {
        out: dir.path().join("demo"),
        ..Default::default()
    })
    .unwrap();
    let c = demo.check.expect("the demo recommends a setting");
    let built =
        knockopt::problem::ProblemFile::read(&dir.path().join("demo/problem.toml")).unwrap();
    assert_eq!(c.settle_seconds, built.timing.settle, "{c:?}");
    assert!(
        (c.ise_ratio / c.predicted_ise_ratio - 1.0).abs() <= 0.25,
        "true {} against predicted {}",
        c.ise_ratio,
        c.predicted_ise_ratio
    );
    let (ise, rev) = c.model_at_band.expect("the built loop");
    // The pick's figures per band scenario come from the optimiser's scenarios; at band x1
    // they are the built loop at the estimated band, which the check simulates on its own.
    let pick = demo.tuned.pick.as_ref().unwrap();
    let scales: Vec<f64> = pick.by_band.iter().map(|b| b.band_scale).collect();
    assert_eq!(scales, [0.8, 1.0, 1.2], "{pick:?}");
    let at1 = &pick.by_band[1];
    assert!(
        (at1.ise_ratio / ise - 1.0).abs() < 1e-9
            && (at1.reversals_per_hour / rev - 1.0).abs() < 1e-9,
        "{at1:?} against {ise} at {rev}/h"
    );
    assert!(
        (c.ise_ratio / ise - 1.0).abs() <= 0.25 && (c.reversals_per_hour / rev - 1.0).abs() <= 0.25,
        "true {} at {}/h against the built loop's {ise} at {rev}/h",
        c.ise_ratio,
        c.reversals_per_hour
    );
}

/// `Costs::worst_band` (`--worst-band`): the pick is the validated front member whose
/// costliest band scenario is cheapest (checked here against every member, from
/// result.json), and on the demo's loop, where the pooled pick trades 555 reversals/h at the
/// estimated band against 64/h at 1.2 times it, the worst-band pick costs less on the true
/// loop (measured: 0.0111 at 398/h, 0.310/h, against 0.0109 at 553/h, 0.385/h).
#[test]
fn the_worst_band_pick_is_cheapest_at_its_costliest_band_and_does_better_on_the_demo_loop() {
    use knockopt::tune::demo::{DemoSettings, plant_data, true_loop_check};
    let dir = tempfile::tempdir().unwrap();
    let demo = DemoSettings {
        out: dir.path().join("demo"),
        ..Default::default()
    };
    let csv = plant_data(&demo).unwrap();
    let pooled = knockopt::tune::run(&demo.tune_settings(&csv)).unwrap();
    let mut s = demo.tune_settings(&csv);
    s.costs.worst_band = true;
    s.out = dir.path().join("worst");
    let worst = knockopt::tune::run(&s).unwrap();
    let cost = |ise: f64, rev: f64| 10.0 * ise + 0.5 * rev / 1000.0;
    let r = json(&dir.path().join("worst/result.json"));
    let v = &r["validation"];
    let at_worst = |k: usize| {
        v["candidates"][k]["validation"]["by_variant"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| {
                cost(
                    b["ise_ratio"].as_f64().unwrap(),
                    b["reversals_per_hour"].as_f64().unwrap(),
                )
            })
            .fold(f64::MIN, f64::max)
    };
    let pick = r["pick"].as_u64().expect("a pick") as usize;
    for k in v["front"].as_array().unwrap() {
        let k = k.as_u64().unwrap() as usize;
        assert!(
            at_worst(pick) <= at_worst(k),
            "member {k}: {} < the pick's {}",
            at_worst(k),
            at_worst(pick)
        );
    }
    let (p, w) = (
        true_loop_check(&pooled).unwrap().unwrap(),
        true_loop_check(&worst).unwrap().unwrap(),
    );
    // The figures README quotes (`cargo test --release --test tune -- --nocapture`).
    eprintln!(
        "true loop: worst band {} at {}/h ({}/h), pooled {} at {}/h ({}/h)",
        w.ise_ratio,
        w.reversals_per_hour,
        cost(w.ise_ratio, w.reversals_per_hour),
        p.ise_ratio,
        p.reversals_per_hour,
        cost(p.ise_ratio, p.reversals_per_hour)
    );
    assert!(
        cost(w.ise_ratio, w.reversals_per_hour) < cost(p.ise_ratio, p.reversals_per_hour),
        "worst band {} at {}/h against pooled {} at {}/h",
        w.ise_ratio,
        w.reversals_per_hour,
        p.ise_ratio,
        p.reversals_per_hour
    );
}

/// A given PI gain must lie in (0, `MAX_KC`]: 1e300 was accepted and simulated as a loop
/// whose OP slams between its limits at every sample.
#[test]
fn a_gain_beyond_the_largest_accepted_is_refused_by_name() {
    let s = TuneSettings {
        kc: Some(1e300),
        ti: Some(10.0),
        ..TuneSettings::new(Path::new("plant.csv"))
    };
    let e = s.check().unwrap_err().to_string();
    assert!(
        e.contains("kc") && e.contains("at most 1e6") && e.contains("got 1e300"),
        "{e}"
    );
    let s = TuneSettings {
        kc: Some(knockopt::problem::MAX_KC),
        ti: Some(10.0),
        ..TuneSettings::new(Path::new("plant.csv"))
    };
    // The largest gain passes (the check reads no data, so the file need not exist).
    s.check().unwrap();
}
