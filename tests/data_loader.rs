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
    let e = knockopt::batch::parse_manifest_text(text, &m).unwrap_err();
    assert!(
        e.contains("m.csv:3") && e.contains("already named on line 2"),
        "{e}"
    );
}
