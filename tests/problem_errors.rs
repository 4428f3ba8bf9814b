//! Every kind of bad problem file gets a clear error naming the field and what is allowed.

use knockopt::error::ProblemError;
use knockopt::problem::parse_str;
use proptest::prelude::*;

const BASE: &str = r#"
name = "t"
[timing]
h = 0.5
duration = 100.0
knocker_on = 50.0
settle = 5.0
[process]
kind = "lti"
num = [-4.5]
den = [80.0, 1.0]
[controller]
kc = 0.88
ti = 72.46
action = "direct"
[valve]
model = "one_parameter"
d = 4.0
[knocker]
a = 2.0
tau = 1.0
hk = 2.5
[noise]
std = 0.1
seed = 1
"#;

/// Replace the first line starting with `key =` (after `section`) by `line`.
fn edit(section: &str, key: &str, line: &str) -> String {
    let mut out = Vec::new();
    let mut in_sec = section.is_empty();
    let mut done = false;
    for l in BASE.lines() {
        if l.starts_with('[') {
            in_sec = l == format!("[{section}]");
        }
        if in_sec && !done && l.starts_with(&format!("{key} =")) {
            out.push(line.to_string());
            done = true;
        } else {
            out.push(l.to_string());
        }
    }
    assert!(done, "no {section}.{key} in BASE");
    out.join("\n")
}

fn invalid_fields(text: &str) -> (Vec<String>, String) {
    match parse_str(text) {
        Err(e @ ProblemError::Invalid { .. }) => (
            e.issues().iter().map(|i| i.field.clone()).collect(),
            e.to_string(),
        ),
        Err(e) => panic!("expected a validation error, got {e}"),
        Ok(_) => panic!("expected an error for:\n{text}"),
    }
}

/// A sampling time absurdly long against the process used to hang nalgebra's matrix
/// exponential (its scaling count overflowed); now it is an error naming `process.den`.
#[test]
fn absurd_sampling_time_is_an_error_not_a_hang() {
    for h in [1e13, 1e50, 1e300] {
        let text = edit("timing", "h", &format!("h = {h:e}"));
        let (fields, msg) = invalid_fields(&text);
        assert!(
            fields.iter().any(|f| f == "process.den"),
            "h = {h}: {fields:?}\n{msg}"
        );
        assert!(msg.contains("1-norm"), "{msg}");
    }
    // The bound leaves slow sampling alone: h = 1e4 s against an 80 s lag is accepted.
    let text = edit("timing", "h", "h = 1e4")
        .replace("duration = 100.0", "duration = 2e6")
        .replace("knocker_on = 50.0", "knocker_on = 1e6")
        .replace("settle = 5.0", "settle = 0.0")
        .replace("tau = 1.0", "tau = 1e4")
        .replace("hk = 2.5", "hk = 5e4");
    parse_str(&text).unwrap();
}

#[test]
fn base_problem_is_valid() {
    let cfg = parse_str(BASE).unwrap();
    assert_eq!(cfg.timing.n_steps, 200);
    assert_eq!(cfg.knocker.setting.unwrap().hk, 5);
}

#[test]
fn each_bad_value_names_its_field() {
    let cases: &[(&str, &str, &str, &str, &str)] = &[
        ("timing", "h", "h = -0.5", "timing.h", "> 0"),
        ("timing", "h", "h = nan", "timing.h", "finite"),
        (
            "timing",
            "duration",
            "duration = 100.2",
            "timing.duration",
            "whole multiple",
        ),
        (
            "timing",
            "knocker_on",
            "knocker_on = 99.5",
            "timing.knocker_on",
            "scored samples",
        ),
        ("timing", "settle", "settle = -1.0", "timing.settle", ">= 0"),
        (
            "process",
            "num",
            "num = [1.0, 2.0]",
            "process.num",
            "strictly proper",
        ),
        (
            "process",
            "den",
            "den = [0.0, 0.0]",
            "process.den",
            "degree",
        ),
        (
            "process",
            "den",
            "den = [1.0, inf]",
            "process.den",
            "finite",
        ),
        ("controller", "kc", "kc = 0.0", "controller.kc", "> 0"),
        (
            "controller",
            "kc",
            "kc = 1e300",
            "controller.kc",
            "at most 1e6 % per PV unit",
        ),
        ("controller", "ti", "ti = -3.0", "controller.ti", "> 0"),
        ("valve", "d", "d = -1.0", "valve.d", "[0, 100]"),
        ("valve", "d", "d = nan", "valve.d", "finite"),
        ("knocker", "tau", "tau = 2.5", "knocker.tau", "tau < hk"),
        (
            "knocker",
            "tau",
            "tau = 0.7",
            "knocker.tau",
            "whole multiple",
        ),
        ("knocker", "a", "a = -1.0", "knocker.a", "[0, 100]"),
        ("knocker", "a", "a = inf", "knocker.a", "finite"),
        ("noise", "std", "std = -0.1", "noise.std", ">= 0"),
        // A refused value is echoed exactly as given (0.40001 is not rounded to a value that
        // would pass) and huge or tiny magnitudes in scientific notation: `{}` printed 1e300
        // as a 301-digit number.
        ("noise", "std", "std = -1e300", "noise.std", "got -1e300"),
        ("valve", "d", "d = 1e300", "valve.d", "got 1e300"),
        ("valve", "d", "d = 100.00001", "valve.d", "got 100.00001"),
        ("timing", "h", "h = -2.5e-300", "timing.h", "got -2.5e-300"),
    ];
    for (sec, key, line, field, words) in cases {
        let (fields, msg) = invalid_fields(&edit(sec, key, line));
        assert!(
            fields.iter().any(|f| f == field),
            "{line}: expected field {field}, got {fields:?}\n{msg}"
        );
        assert!(
            msg.contains(words),
            "{line}: message lacks '{words}':\n{msg}"
        );
    }
}

#[test]
fn several_errors_are_reported_together() {
    let t = edit("valve", "d", "d = -1.0").replace("kc = 0.88", "kc = -2.0");
    let (fields, _) = invalid_fields(&t);
    assert!(fields.contains(&"valve.d".to_string()));
    assert!(fields.contains(&"controller.kc".to_string()));
}

#[test]
fn output_limits_and_bias_are_checked() {
    let t = BASE.replace(
        "action = \"direct\"",
        "action = \"direct\"\nop_min = 60.0\nop_max = 40.0",
    );
    let (fields, msg) = invalid_fields(&t);
    assert!(fields.contains(&"controller.op_max".to_string()), "{msg}");
    let t = BASE.replace("action = \"direct\"", "action = \"direct\"\nbias = 120.0");
    let (fields, _) = invalid_fields(&t);
    assert!(fields.contains(&"controller.bias".to_string()));
}

#[test]
fn physical_valve_parameters_are_checked() {
    let t = BASE.replace(
        "model = \"one_parameter\"\nd = 4.0",
        "model = \"physical\"\nm = 0.1\nk = 2.0\nsa = 2.0\nfv = 0.1\nfs = 0.1\nfc = 0.2\nvs = 0.01\nsubsteps = 1",
    );
    let (fields, msg) = invalid_fields(&t);
    assert!(fields.contains(&"valve.fc".to_string()), "{msg}");
    assert!(fields.contains(&"valve.substeps".to_string()), "{msg}");
    assert!(msg.contains("raise substeps"), "{msg}");
}

#[test]
fn knocker_needs_exactly_one_form_of_tau_and_hk() {
    let t = BASE.replace("tau = 1.0", "tau = 1.0\ntau_samples = 2");
    let (fields, msg) = invalid_fields(&t);
    assert!(fields.contains(&"knocker.tau".to_string()), "{msg}");
    assert!(msg.contains("not both"));
    let t = BASE.replace("hk = 2.5\n", "");
    let (fields, msg) = invalid_fields(&t);
    assert!(fields.contains(&"knocker.hk".to_string()), "{msg}");
    let t = BASE.replace("tau = 1.0", "tau_samples = 5");
    let (_, msg) = invalid_fields(&t);
    assert!(msg.contains("tau < hk"), "{msg}");
}

#[test]
fn slope_window_and_time_varying_checks() {
    let t = BASE.replace("hk = 2.5", "hk = 2.5\nslope_window = 1");
    let (fields, _) = invalid_fields(&t);
    assert!(fields.contains(&"knocker.slope_window".to_string()));
    let t = BASE.replace(
        "model = \"one_parameter\"\nd = 4.0",
        "model = \"time_varying\"\nschedule = [[10.0, 2.0], [5.0, 3.0]]",
    );
    let (fields, msg) = invalid_fields(&t);
    assert!(
        fields.iter().any(|f| f.starts_with("valve.schedule")),
        "{msg}"
    );
    assert!(msg.contains("strictly increasing"));
}

#[test]
fn syntax_and_unknown_fields_are_parse_errors_with_location() {
    let t = BASE.replace("d = 4.0", "d = 4.0\nband = 3.0");
    match parse_str(&t) {
        Err(ProblemError::Parse { message, .. }) => {
            assert!(message.contains("band"), "{message}");
            assert!(message.contains("line"), "{message}");
        }
        other => panic!("expected parse error, got {other:?}"),
    }
    let t = BASE.replace("model = \"one_parameter\"", "model = \"sticky\"");
    match parse_str(&t) {
        Err(ProblemError::Parse { message, .. }) => {
            assert!(
                message.contains("one_parameter"),
                "lists the allowed models: {message}"
            )
        }
        other => panic!("expected parse error, got {other:?}"),
    }
    assert!(matches!(
        parse_str("[timing\nh = 1"),
        Err(ProblemError::Parse { .. })
    ));
}

#[test]
fn missing_file_is_an_io_error_naming_the_file() {
    let e = knockopt::problem::load("no/such/problem.toml").unwrap_err();
    assert!(e.to_string().contains("no/such/problem.toml"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::default() })]

    /// Any band value is either accepted (finite, in [0, 100]) or rejected on valve.d.
    #[test]
    fn band_accepted_iff_in_range(d in prop_oneof![
        -1e3f64..1e3, Just(f64::NAN), Just(f64::INFINITY), Just(-0.0), Just(100.0)
    ]) {
        let text = edit("valve", "d", &format!("d = {}", toml_float(d)));
        let ok = d.is_finite() && (0.0..=100.0).contains(&d);
        match parse_str(&text) {
            Ok(cfg) => prop_assert!(ok, "accepted d = {} ({:?})", d, cfg.valve),
            Err(e) => {
                prop_assert!(!ok, "rejected valid d = {}: {}", d, e);
                prop_assert!(e.issues().iter().any(|i| i.field == "valve.d"));
            }
        }
    }

    /// tau/hk in samples: accepted iff 1 <= tau < hk.
    #[test]
    fn tau_hk_accepted_iff_ordered(tau in 0u32..30, hk in 0u32..30) {
        let text = BASE
            .replace("tau = 1.0", &format!("tau_samples = {tau}"))
            .replace("hk = 2.5", &format!("hk_samples = {hk}"));
        let r = parse_str(&text);
        prop_assert_eq!(r.is_ok(), tau >= 1 && tau < hk);
    }

    /// Arbitrary text never panics the parser and validator.
    #[test]
    fn arbitrary_text_never_panics(s in "\\PC{0,200}") {
        let _ = parse_str(&s);
    }

    /// Mutating one number of a valid file to any float never panics and never yields a
    /// config with non-finite values.
    #[test]
    fn any_float_in_any_numeric_field_is_handled(idx in 0usize..12, v in prop_oneof![
        any::<f64>(), Just(0.0), Just(-1.0), Just(1e50), Just(1e300)
    ]) {
        let keys = [("timing","h"),("timing","duration"),("timing","knocker_on"),("timing","settle"),
            ("controller","kc"),("controller","ti"),("valve","d"),("knocker","a"),("knocker","tau"),
            ("knocker","hk"),("noise","std"),("process","num")];
        let (sec, key) = keys[idx];
        let line = if key == "num" { format!("num = [{}]", toml_float(v)) } else { format!("{key} = {}", toml_float(v)) };
        if let Ok(cfg) = parse_str(&edit(sec, key, &line)) {
            prop_assert!(cfg.timing.h.is_finite() && cfg.timing.h > 0.0);
            prop_assert!(cfg.controller.kc.is_finite());
            prop_assert!(cfg.noise_std.is_finite());
            prop_assert!(cfg.timing.n_steps > cfg.timing.k_score);
        }
    }
}

fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:?}")
    }
}

/// `check`'s description echoes huge and tiny values in scientific notation (a Kc of 1e300
/// printed as 301 digits, before such a gain was refused: `MAX_KC`), others as given.
#[test]
fn the_description_prints_huge_and_tiny_values_readably() {
    let text = edit("controller", "kc", "kc = 1e-300").replace("std = 0.1", "std = 2.5e-9");
    let d = parse_str(&text).unwrap().describe();
    assert!(d.contains("Kc = 1e-300,"), "{d}");
    assert!(d.contains("std 2.5e-9 "), "{d}");
    assert!(d.lines().all(|l| l.len() < 300), "{d}");
    let d = parse_str(BASE).unwrap().describe();
    assert!(d.contains("Kc = 0.88,"), "{d}");
}
