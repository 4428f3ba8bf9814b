//! Batch on plant-like data (issue 16): a manifest of simulated plant exports with a
//! mean-centred loop and a loop whose controller no PI law explains; every loop gets a
//! usable row that says what its recommendation rests on.

mod common;

use std::path::Path;
use std::process::Command;

use common::plant_data;

/// Rewrite the `t,sp,pv,op,...` export at `src` as `t,sp,pv,op` into `dst`, mapping
/// `(pv, op)` through `f` (which sees the whole columns).
fn rewrite(src: &Path, dst: &Path, f: impl Fn(&mut Vec<f64>, &mut Vec<f64>)) {
    let text = std::fs::read_to_string(src).unwrap();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for l in text.lines().skip(1) {
        let v: Vec<f64> = l.split(',').take(4).map(|x| x.parse().unwrap()).collect();
        rows.push(v);
    }
    let mut pv: Vec<f64> = rows.iter().map(|r| r[2]).collect();
    let mut op: Vec<f64> = rows.iter().map(|r| r[3]).collect();
    f(&mut pv, &mut op);
    let mut out = String::from("t,sp,pv,op\n");
    for (i, r) in rows.iter().enumerate() {
        out += &format!("{},,{},{}\n", r[0], pv[i], op[i]);
    }
    std::fs::write(dst, out).unwrap();
}

/// `knockopt batch INPUT --out OUT EXTRA...`, which must succeed; its stdout.
fn batch(input: &Path, out: &Path, extra: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .arg("batch")
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let so = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{so}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    so
}

#[test]
fn mean_centred_and_unidentifiable_loops_get_usable_rows() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    std::fs::create_dir_all(&sim).unwrap();
    // Two hours of the level pilot plant with d = 6 %, knocker off.
    let csv = plant_data(
        &sim,
        "level-d6.toml",
        &[
            ("duration = 1800.0", "duration = 7200.0"),
            ("knocker_on = 900.0", "knocker_on = 7000.0"),
        ],
        "",
    );
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    // Mean-centred, as the ISDB exports are: OP and PV around 0.
    rewrite(&csv, &data.join("centred.csv"), |pv, op| {
        let mp = pv.iter().sum::<f64>() / pv.len() as f64;
        let mo = op.iter().sum::<f64>() / op.len() as f64;
        pv.iter_mut().for_each(|x| *x -= mp);
        op.iter_mut().for_each(|x| *x -= mo);
    });
    // A controller no PI law explains: its output is the PI's smoothed over 40 samples
    // (a heavy output filter), then shifted by a slow ramp the error does not explain.
    rewrite(&csv, &data.join("filtered.csv"), |_pv, op| {
        let raw = op.clone();
        for k in 0..op.len() {
            let lo = k.saturating_sub(39);
            op[k] = raw[lo..=k].iter().sum::<f64>() / (k + 1 - lo) as f64
                + 3.0 * (k as f64 * 0.013).sin();
        }
    });
    let manifest = data.join("manifest.csv");
    std::fs::write(
        &manifest,
        "file,loop_type\ncentred.csv,level\nfiltered.csv,level\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let so = batch(&manifest, &out, &["--budget", "60"]);
    assert!(so.contains("0 failed"), "{so}");
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let row = |id: &str| {
        summary
            .lines()
            .find(|l| l.starts_with(&format!("manifest.{id},")))
            .unwrap_or_else(|| panic!("no row {id} in {summary}"))
            .to_string()
    };
    let centred = row("centred");
    assert!(centred.contains(",ok,"), "{centred}");
    assert!(centred.contains("stiction, d = "), "{centred}");
    assert!(centred.contains("validated: knee"), "{centred}");
    let report =
        std::fs::read_to_string(out.join("loops/manifest.centred/tune/report.md")).unwrap();
    assert!(
        report.contains("deviation variables around a nominal OP"),
        "{report}"
    );
    let filtered = row("filtered");
    assert!(filtered.contains(",ok,"), "{filtered}");
    if filtered.contains("stiction, d = ") {
        // The verdict and band stay; the heuristic a = d/2, tau 2, hk 5 is the row's setting
        // with the reason.
        assert!(
            filtered
                .contains("heuristic only: the data's controller could not be identified as a PI"),
            "{filtered}"
        );
        assert!(filtered.contains("give kc and ti"), "{filtered}");
        // The valve cell "stiction, d = ...%" is quoted and holds one comma: d, a, tau, hk
        // are cells 6-9.
        let cells: Vec<&str> = filtered.split(',').collect();
        let d: f64 = cells[6].parse().unwrap();
        let a: f64 = cells[7].parse().unwrap();
        assert!((a - d / 2.0).abs() < 1e-9, "{filtered}");
        assert_eq!((cells[8], cells[9]), ("2", "5"), "{filtered}");
    } else {
        panic!("the filtered loop lost its stiction verdict: {filtered}");
    }
}

#[test]
fn a_summary_of_an_older_version_in_an_input_directory_is_not_read_as_a_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("in");
    std::fs::create_dir_all(&inp).unwrap();
    let src =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/batch/flow-first-order-d0.6.toml");
    let t = std::fs::read_to_string(src).unwrap().replace(
        "budget = 200",
        "budget = 20\nvalidation_seeds = [100, 101]\nholdout_seeds = [200]\nmin_periods = 0",
    );
    std::fs::write(inp.join("flow.toml"), t).unwrap();
    // The header of the summaries before the `basis` column existed.
    std::fs::write(
        inp.join("summary.csv"),
        "id,file,status,process,valve,d,a,tau,hk,ise_ratio,reversals_per_hour,cost_per_hour,off_reversals_per_hour,heuristic_ise_ratio,heuristic_reversals_per_hour\nin_flow,flow.toml,ok,x,y,1,,,,,,,,,\n",
    )
    .unwrap();
    let so = batch(&inp, &dir.path().join("out"), &[]);
    assert!(so.contains("batch: 1 loop(s)"), "{so}");
}
