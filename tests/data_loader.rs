//! Data-loader cases that used to give silent wrong answers (issue 15).

use std::path::Path;

use knockopt::estimate::data::{LoadOptions, parse_lines};

fn lines(text: &str) -> impl Iterator<Item = Result<String, std::io::Error>> + '_ {
    text.lines().map(|l| Ok(l.to_string()))
}

fn record(n: usize, sep: &str) -> String {
    let mut s = format!("t{sep}sp{sep}pv{sep}op\n");
    for k in 0..n {
        let x = (k as f64 * 0.1).sin();
        s += &format!(
            "{}{sep}50{sep}{}{sep}{}\n",
            k as f64 * 0.5,
            50.0 + x,
            40.0 + x
        );
    }
    s
}

#[test]
fn from_and_to_select_the_window_when_ts_is_given() {
    let text = record(1000, ",");
    let o = LoadOptions {
        ts: Some(0.5),
        from: Some(100.0),
        to: Some(300.0),
        ..LoadOptions::default()
    };
    let d = parse_lines(lines(&text), Path::new("x.csv"), &o).unwrap();
    // Rows 200..=600 (time = index x 0.5).
    assert_eq!(d.pv.len(), 401);
    let x0 = 50.0 + (200.0f64 * 0.1).sin();
    assert!((d.pv[0] - x0).abs() < 1e-12, "{} vs {x0}", d.pv[0]);
    // The same window through the time column.
    let o2 = LoadOptions {
        from: Some(100.0),
        to: Some(300.0),
        ..LoadOptions::default()
    };
    let d2 = parse_lines(lines(&text), Path::new("x.csv"), &o2).unwrap();
    assert_eq!(d2.pv, d.pv);
}

#[test]
fn a_row_with_more_fields_than_the_header_is_refused_with_its_line() {
    let mut text = record(300, ",");
    // A quoted decimal comma in a comma-separated export: 0,50,"49,5","50,1".
    text += "150,50,\"49,5\",\"50,1\"\n";
    let e = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.csv:302"), "{e}");
    assert!(e.contains("6 fields, the header has 4"), "{e}");
    // Semicolon-separated with decimal commas loads.
    let text = record(300, ";").replace('.', ",");
    let d = parse_lines(lines(&text), Path::new("y.csv"), &LoadOptions::default()).unwrap();
    assert_eq!(d.pv.len(), 300);
}

#[test]
fn a_manifest_naming_one_file_twice_is_refused_with_both_lines() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.csv"), record(300, ",")).unwrap();
    let m = dir.path().join("m.csv");
    let text = "file,loop_type\na.csv,flow\na.csv,level\n";
    std::fs::write(&m, text).unwrap();
    let e = knockopt::batch::parse_manifest_text(text, &m)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.csv:3") && e.contains("already named on line 2"),
        "{e}"
    );
}

#[test]
fn an_op_exported_as_a_fraction_is_warned_about_and_op_scale_rescales_it() {
    // OP between 0.39 and 0.41 (a 0-1 export of 39-41 %).
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..400 {
        let x = (k as f64 * 0.1).sin();
        text += &format!("{},50,{},{}\n", k as f64 * 0.5, 50.0 + x, 0.40 + 0.01 * x);
    }
    let d = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default()).unwrap();
    assert_eq!(d.notes.len(), 1, "{:?}", d.notes);
    assert!(
        d.notes[0].contains("0-1 fraction") && d.notes[0].contains("--op-scale 100"),
        "{:?}",
        d.notes
    );
    assert!((d.op[0] - 0.40).abs() < 1e-12, "not rescaled unasked");
    let o = LoadOptions {
        op_scale: 100.0,
        ..LoadOptions::default()
    };
    let d = parse_lines(lines(&text), Path::new("x.csv"), &o).unwrap();
    assert!(d.notes.is_empty(), "{:?}", d.notes);
    assert!((d.op[0] - 40.0).abs() < 1e-9, "{}", d.op[0]);
    // An OP in % of span gets no note; a bad factor is refused with the flag.
    let d = parse_lines(
        lines(&record(400, ",")),
        Path::new("x.csv"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert!(d.notes.is_empty());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let o = LoadOptions {
            op_scale: bad,
            ..LoadOptions::default()
        };
        let e = parse_lines(lines(&text), Path::new("x.csv"), &o)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--op-scale"), "{bad}: {e}");
    }
}

#[test]
fn estimate_prints_the_fraction_warning_in_text_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("frac.csv");
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..2000 {
        let x = (k as f64 * 0.05).sin();
        text += &format!("{},50,{},{}\n", k as f64, 50.0 + x, 0.5 + 0.02 * x.signum());
    }
    std::fs::write(&f, text).unwrap();
    let j = dir.path().join("e.json");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .arg("estimate")
        .arg(&f)
        .arg("--json")
        .arg(&j)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        s.contains("warning: the op column") && s.contains("0-1 fraction"),
        "{s}"
    );
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    assert!(
        v["data_notes"][0].as_str().unwrap().contains("--op-scale"),
        "{v}"
    );
}

#[test]
fn repeated_time_stamps_are_merged_by_the_chosen_policy_and_said() {
    use knockopt::estimate::data::DuplicateTimes;
    // 300 rows at 1 s, the stamp of rows 100 and 200 repeated (each repeat carries other
    // values), as a historian export that truncates sub-second changes.
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..300 {
        let x = (k as f64 * 0.1).sin();
        text += &format!("{k},50,{},{}\n", 50.0 + x, 40.0 + x);
        if k == 100 || k == 200 {
            text += &format!("{k},50,{},{}\n", 60.0, 45.0);
        }
    }
    let load = |p: DuplicateTimes| {
        let o = LoadOptions {
            duplicate_times: p,
            ..LoadOptions::default()
        };
        parse_lines(lines(&text), Path::new("x.csv"), &o)
    };
    let last = load(DuplicateTimes::Last).unwrap();
    assert_eq!(last.pv.len(), 300);
    assert_eq!(last.ts, 1.0);
    assert_eq!((last.pv[100], last.op[200]), (60.0, 45.0));
    assert!(
        last.notes
            .iter()
            .any(|n| n.contains("2 row(s) repeated") && n.contains("last")),
        "{:?}",
        last.notes
    );
    let first = load(DuplicateTimes::First).unwrap();
    assert_eq!(first.pv[100], 50.0 + 10.0f64.sin());
    let mean = load(DuplicateTimes::Mean).unwrap();
    assert!((mean.pv[100] - 0.5 * (60.0 + 50.0 + 10.0f64.sin())).abs() < 1e-12);
    // Rows after the repeats keep their places (no shift).
    assert_eq!(first.pv[150], 50.0 + 15.0f64.sin());
    let e = load(DuplicateTimes::Reject).unwrap_err().to_string();
    // Line 103: header, rows 0..=100, then the repeat.
    assert!(
        e.contains("x.csv:103") && e.contains("--duplicate-times"),
        "{e}"
    );
    // A stamp going backwards is still refused.
    let back = text.replacen("\n150,50", "\n148,50", 1);
    let e = parse_lines(lines(&back), Path::new("x.csv"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("not after the previous"), "{e}");
}

#[test]
fn denormal_numbers_of_unset_tags_are_named_and_never_analysed() {
    let rows = |sp: &dyn Fn(usize) -> String, pv: &dyn Fn(usize) -> String| {
        let mut t = String::from("t,sp,pv,op\n");
        for k in 0..300 {
            let x = (k as f64 * 0.1).sin();
            t += &format!("{k},{},{},{}\n", sp(k), pv(k), 40.0 + x);
        }
        t
    };
    let good_pv = |k: usize| format!("{}", 50.0 + (k as f64 * 0.1).sin());
    // A set point of denormals: treated as absent, said.
    let text = rows(&|k| format!("{:e}", 5e-324 * (k % 3) as f64), &good_pv);
    let d = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default()).unwrap();
    assert!(d.sp.is_none());
    assert!(
        d.notes
            .iter()
            .any(|n| n.contains("sp column") && n.contains("denormal")),
        "{:?}",
        d.notes
    );
    // A set point of exact zeros is a set point (deviation variables), kept.
    let text = rows(&|_| "0".into(), &good_pv);
    let d = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default()).unwrap();
    assert_eq!(d.sp.as_ref().map(|s| s[0]), Some(0.0));
    // A PV of nothing but denormals: refused, naming the column.
    let text = rows(&|_| "50".into(), &|k| {
        format!("{:e}", 5e-324 * (1 + k % 5) as f64)
    });
    let e = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("pv column") && e.contains("denormal"), "{e}");
    // Stray denormals in a real signal are read as 0, counted.
    let text = rows(&|_| "50".into(), &|k| {
        if k % 100 == 7 {
            "1e-310".into()
        } else {
            good_pv(k)
        }
    });
    let d = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default()).unwrap();
    assert_eq!(d.pv[7], 0.0);
    assert!(
        d.notes.iter().any(|n| n.starts_with("3 denormal")),
        "{:?}",
        d.notes
    );
}

#[test]
fn every_nth_keeps_every_qth_sample_from_the_first_and_scales_ts() {
    let d = knockopt::estimate::data::LoopData {
        path: "w.csv".into(),
        ts: 2.0,
        t: vec![0.0, 2.0, 4.0, 6.0, 8.0],
        sp: Some(vec![1.0, 1.0, 2.0, 2.0, 2.0]),
        pv: vec![10.0, 11.0, 12.0, 13.0, 14.0],
        op: vec![50.0, 51.0, 52.0, 53.0, 54.0],
        repaired: 0,
        notes: Vec::new(),
    };
    let e = d.every_nth(2);
    assert_eq!(e.ts, 2.0 * d.ts);
    assert_eq!(e.t, vec![0.0, 4.0, 8.0]);
    assert_eq!(e.sp, Some(vec![1.0, 2.0, 2.0]));
    assert_eq!(e.pv, vec![10.0, 12.0, 14.0]);
    assert_eq!(e.op, vec![50.0, 52.0, 54.0]);
    // q = 0 and 1 keep everything.
    assert_eq!(d.every_nth(0).pv, d.pv);
    assert_eq!(d.every_nth(1).ts, d.ts);
}

/// The loader's error for `text` under `o` (which must refuse it), as printed.
fn refusal_under(text: &str, o: &LoadOptions) -> String {
    parse_lines(lines(text), Path::new("x.csv"), o)
        .unwrap_err()
        .to_string()
}

/// [`refusal_under`] the default options.
fn refusal(text: &str) -> String {
    refusal_under(text, &LoadOptions::default())
}

/// Values whose squares overflow made the figures meaningless (an OP of 1e300 read as
/// "too little OP travel"; a time step of 1e300 made a regular oscillation irregular).
/// They are refused, naming the line and column; nanosecond epoch stamps, a step of 1e9 in
/// time units of 1.7e18, load and give the same samples as a plain index.
#[test]
fn values_beyond_the_magnitude_limit_are_refused_with_their_line() {
    let mut text = record(300, ",");
    text += "150,50,2e120,40\n";
    let e = refusal(&text);
    assert!(e.contains("x.csv:302"), "{e}");
    assert!(e.contains("pv cell 2e120") && e.contains("1e100"), "{e}");
    let text = record(300, ",") + "150,-3e200,50,40\n";
    let e = refusal(&text);
    assert!(
        e.contains("x.csv:302") && e.contains("sp cell -3e200"),
        "{e}"
    );
    let text = record(300, ",") + "150,50,50,1e101\n";
    let e = refusal(&text);
    assert!(e.contains("op cell 1e101"), "{e}");
    // A time step of 1e300.
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..300 {
        let x = (k as f64 * 0.1).sin();
        text += &format!("{:e},50,{},{}\n", k as f64 * 1e300, 50.0 + x, 40.0 + x);
    }
    let e = refusal(&text);
    assert!(e.contains("step 1e300"), "{e}");
    // Nanosecond epoch stamps: the same samples, ts = 1e9.
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..300u64 {
        let x = (k as f64 * 0.1).sin();
        text += &format!(
            "{},50,{},{}\n",
            1_700_000_000_000_000_000u64 + k * 1_000_000_000,
            50.0 + x,
            40.0 + x
        );
    }
    let d = parse_lines(lines(&text), Path::new("x.csv"), &LoadOptions::default()).unwrap();
    assert_eq!(d.ts, 1e9);
    assert_eq!(d.pv.len(), 300);
    assert_eq!(d.pv[7], 50.0 + (7.0f64 * 0.1).sin());
}

/// One header column named for two roles was analysed as both (`--columns t,sp,pv,pv` gave
/// a verdict on the PV against itself); `--from` after `--to` said only "0 samples".
#[test]
fn a_column_named_for_two_roles_and_an_empty_time_range_are_refused_plainly() {
    let text = record(300, ",");
    let o = LoadOptions {
        columns: ["t", "sp", "pv", "PV"].map(String::from),
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(e.contains("PV and OP columns are both 'pv'"), "{e}");
    let o = LoadOptions {
        columns: ["t", "pv", "pv", "op"].map(String::from),
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(e.contains("set point and PV columns are both 'pv'"), "{e}");
    // With ts the time column is not read: naming it for another role is allowed.
    let o = LoadOptions {
        columns: ["op", "sp", "pv", "op"].map(String::from),
        ts: Some(0.5),
        ..LoadOptions::default()
    };
    assert!(parse_lines(lines(&text), Path::new("x.csv"), &o).is_ok());
    let o = LoadOptions {
        from: Some(10.0),
        to: Some(5.0),
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(e.contains("from (--from) 10 is after to (--to) 5"), "{e}");
    // A window that keeps too few samples names itself and the file's time span (it said
    // only "0 samples: at least 200 needed").
    let o = LoadOptions {
        from: Some(1e300),
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(
        e.contains("0 samples from (--from) 1e300 on: at least 200 needed")
            && e.contains("the file's time runs from 0 to 149.5"),
        "{e}"
    );
    let o = LoadOptions {
        from: Some(100.0),
        to: Some(199.0),
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(
        e.contains("100 samples between from (--from) 100 and to (--to) 199"),
        "{e}"
    );
    let o = LoadOptions {
        to: Some(-1.0),
        ts: Some(2.0),
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(
        e.contains("0 samples up to (--to) -1") && e.contains("runs from 0 to 598"),
        "{e}"
    );
}

/// A manifest's gains and times must be > 0, as their flags (`--kc`, `--ti`, `--ts`); a
/// 0 used to pass the manifest and fail later, on the loop's row. An `op_scale` of 0 was
/// and is refused with a hint; costs may be 0.
#[test]
fn a_manifest_refuses_a_zero_gain_or_scale_and_accepts_a_zero_cost() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.csv"), record(300, ",")).unwrap();
    let m = &dir.path().join("m.csv");
    let text = "file,loop_type,op_scale\na.csv,flow,0\n";
    let e = knockopt::batch::parse_manifest_text(text, m)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.csv:2") && e.contains("op_scale: must be a factor > 0"),
        "{e}"
    );
    for col in ["kc", "ti", "ts"] {
        let text = format!("file,loop_type,{col}\na.csv,flow,0\n");
        let e = knockopt::batch::parse_manifest_text(&text, m)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.csv:2") && e.contains(&format!("{col}: '0' is not a finite number > 0")),
            "{e}"
        );
    }
    for col in ["variability_cost", "cost_per_1000_reversals"] {
        let text = format!("file,loop_type,{col}\na.csv,flow,0\n");
        assert!(
            knockopt::batch::parse_manifest_text(&text, m).is_ok(),
            "{col}"
        );
        let text = format!("file,loop_type,{col}\na.csv,flow,-1\n");
        let e = knockopt::batch::parse_manifest_text(&text, m)
            .unwrap_err()
            .to_string();
        assert!(e.contains("is not a finite number >= 0"), "{e}");
    }
}

/// A sampling time below `MIN_SAMPLING_TIME` (1e-100) is refused, given or read from the
/// time column: squared periods underflowed to 0, and `--ts 1e-300` made the irregular
/// oscillation of a plant window read as perfectly regular (regularity 1e6) and changed
/// its evidence. Within the accepted range the sampling time only scales the periods:
/// the bundled level window gives the same verdict and band at ts = 1e-100, 0.5 (its own)
/// and 1e100.
#[test]
fn a_sampling_time_too_small_to_square_is_refused_and_the_accepted_range_is_scale_free() {
    let text = record(300, ",");
    let e = refusal_under(
        &text,
        &LoadOptions {
            ts: Some(1e-300),
            ..LoadOptions::default()
        },
    );
    assert!(
        e.contains("ts, --ts") && e.contains("at least 1e-100") && e.contains("got 1e-300"),
        "{e}"
    );
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..300 {
        let x = (k as f64 * 0.1).sin();
        text += &format!("{:e},50,{},{}\n", k as f64 * 1e-300, 50.0 + x, 40.0 + x);
    }
    let e = refusal(&text);
    assert!(
        e.contains("step 1.0") && e.contains("e-300 is below 1e-100") && e.contains("underflow"),
        "{e}"
    );

    use knockopt::estimate::shape::LoopType;
    let plant =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/plant-data/level-pilot-plant.csv");
    let at = |ts: f64| {
        let o = LoadOptions {
            ts: Some(ts),
            ..LoadOptions::default()
        };
        let d = knockopt::estimate::data::load(&plant, &o).unwrap();
        knockopt::estimate::estimate(&d, LoopType::Level, 0.5)
    };
    let own = at(0.5);
    let band = own.d.expect("the bundled level window has a finding");
    for ts in [1e-100, 1e100] {
        let e = at(ts);
        assert_eq!(e.verdict, own.verdict, "ts = {ts:e}");
        assert_eq!(e.detected_by, own.detected_by, "ts = {ts:e}");
        let b = e.d.unwrap();
        assert!(
            (b - band).abs() <= 1e-9 * band,
            "ts = {ts:e}: band {b} against {band}"
        );
    }
}

/// `--from nan` and `--to nan` kept every sample without a word (a comparison with NaN is
/// false); they are refused by name. Infinite bounds still mean "no bound".
#[test]
fn a_nan_time_bound_is_refused_by_name() {
    let text = record(300, ",");
    for (o, flag) in [
        (
            LoadOptions {
                from: Some(f64::NAN),
                ..LoadOptions::default()
            },
            "from (--from) is NaN",
        ),
        (
            LoadOptions {
                to: Some(f64::NAN),
                ..LoadOptions::default()
            },
            "to (--to) is NaN",
        ),
    ] {
        let e = refusal_under(&text, &o);
        assert!(e.contains(flag), "{e}");
    }
    let o = LoadOptions {
        from: Some(f64::NEG_INFINITY),
        to: Some(f64::INFINITY),
        ..LoadOptions::default()
    };
    let d = parse_lines(lines(&text), Path::new("x.csv"), &o).unwrap();
    assert_eq!(d.pv.len(), 300);
}

/// An OP factor that takes the OP beyond `MAX_MAGNITUDE` is refused as the cell would be
/// (`--op-scale 1e300` printed an OP travel of 4.2e300 and a verdict).
#[test]
fn an_op_scale_taking_the_op_beyond_the_magnitude_limit_is_refused() {
    let text = record(300, ",");
    let o = LoadOptions {
        op_scale: 1e99,
        ..LoadOptions::default()
    };
    let e = refusal_under(&text, &o);
    assert!(
        e.contains("op_scale (--op-scale) 1e99") && e.contains("beyond 1e100"),
        "{e}"
    );
    // 1e58 keeps the OP (about 40) within the limit.
    let o = LoadOptions {
        op_scale: 1e58,
        ..LoadOptions::default()
    };
    let d = parse_lines(lines(&text), Path::new("x.csv"), &o).unwrap();
    assert_eq!(d.op[0], 40.0 * 1e58);
}
