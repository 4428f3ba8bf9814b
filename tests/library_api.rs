//! The workflows' settings through the public API: defaults, and `check()` naming the
//! field of each bad value (the command line shows the field as its flag).

use knockopt::batch::{BatchSettings, parse_shard};
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::workflow::{DataSettings, parse_columns};
use knockopt::sweep::parse_seeds;
use knockopt::tune::TuneSettings;

fn field<T: std::fmt::Debug>(r: Result<T, knockopt::error::ValueError>) -> String {
    r.unwrap_err().field
}

#[test]
fn data_settings_defaults_and_checks() {
    let s = DataSettings::new("x.csv");
    assert_eq!(s.cutoff, knockopt::problem::DEFAULT_CUTOFF);
    assert_eq!(s.loop_type, LoopType::Other);
    assert_eq!(s.columns, ["t", "sp", "pv", "op"].map(String::from));
    assert!(s.check().is_ok());
    let bad = |edit: fn(&mut DataSettings)| {
        let mut s = DataSettings::new("x.csv");
        edit(&mut s);
        field(s.check())
    };
    assert_eq!(bad(|s| s.cutoff = -0.1), "cutoff");
    assert_eq!(bad(|s| s.cutoff = f64::NAN), "cutoff");
    assert_eq!(bad(|s| s.max_samples = 199), "max_samples");
    assert_eq!(bad(|s| s.max_memory_mb = 0.0), "max_memory");
    assert_eq!(bad(|s| s.max_memory_mb = f64::INFINITY), "max_memory");
    // run() checks first: no file is opened for a bad setting.
    let mut s = DataSettings::new("/nonexistent/x.csv");
    s.cutoff = -1.0;
    let e = s.run().unwrap_err().to_string();
    assert!(e.starts_with("cutoff:"), "{e}");
}

#[test]
fn tune_settings_defaults_and_checks() {
    let s = TuneSettings::new("x.csv");
    assert_eq!(s.budget, 300);
    assert_eq!(s.seeds, vec![0, 1, 2]);
    assert!(s.check().is_ok());
    for (kc, ti, want) in [
        (Some(0.0), None, "kc"),
        (Some(f64::NAN), None, "kc"),
        (None, Some(-1.0), "ti"),
    ] {
        let s = TuneSettings {
            kc,
            ti,
            ..TuneSettings::new("x.csv")
        };
        assert_eq!(field(s.check()), want);
    }
    let s = TuneSettings {
        seeds: vec![],
        ..TuneSettings::new("x.csv")
    };
    assert_eq!(field(s.check()), "seeds");
    // The budget is refused before any data is read (it was, after the estimate, on the
    // built problem file).
    for budget in [3, 100_001] {
        let s = TuneSettings {
            budget,
            ..TuneSettings::new("x.csv")
        };
        assert_eq!(field(s.check()), "budget");
    }
}

#[test]
fn batch_settings_checks_and_shards() {
    let ok = BatchSettings::new(vec!["in".into()], "out");
    assert!(ok.check().is_ok());
    let e = |edit: fn(&mut BatchSettings)| {
        let mut s = BatchSettings::new(vec!["in".into()], "out");
        edit(&mut s);
        s.check().unwrap_err().to_string()
    };
    assert!(e(|s| s.time_limit = Some(0.0)).starts_with("time_limit:"));
    assert!(e(|s| s.time_limit = Some(1e20)).starts_with("time_limit:"));
    assert!(e(|s| s.shard = Some((0, 2))).starts_with("shard:"));
    assert!(e(|s| s.max_memory_mb = -1.0).starts_with("max_memory:"));
    assert!(e(|s| s.costs.per_1000_reversals = -1.0).contains("per_1000_reversals"));
    assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
    for bad in ["0/3", "4/3", "1/0", "x", "1/", "/2"] {
        assert_eq!(field(parse_shard(bad)), "shard", "{bad}");
    }
}

#[test]
fn text_values_parse_or_name_their_field() {
    assert_eq!(
        parse_columns("time, SP ,pv,op").unwrap(),
        ["time", "SP", "pv", "op"].map(String::from)
    );
    assert_eq!(field(parse_columns("t,sp,pv")), "columns");
    assert_eq!(LoopType::parse(" Level "), Some(LoopType::Level));
    assert_eq!(LoopType::parse("FLOW"), Some(LoopType::Flow));
    assert_eq!(LoopType::parse("valve"), None);
    for t in LoopType::ALL {
        assert_eq!(LoopType::parse(t.name()), Some(t));
    }
    assert_eq!(parse_seeds("3..6").unwrap(), vec![3, 4, 5]);
    assert_eq!(field(parse_seeds("5..5")), "seeds");
    assert!(
        parse_seeds("0..100000000000")
            .unwrap_err()
            .message
            .contains("at most 10000")
    );
}

#[test]
fn default_settings_name_what_is_missing() {
    // Every workflow's settings have a Default; what has no sensible default (the input)
    // is refused by check() with its field.
    assert_eq!(field(DataSettings::default().check()), "file");
    assert_eq!(field(TuneSettings::default().check()), "file");
    let t = TuneSettings::default();
    assert_eq!(t.data, DataSettings::default());
    assert_eq!(t.budget, knockopt::tune::run::DEFAULT_BUDGET);
    match BatchSettings::default().check() {
        Err(knockopt::error::BatchError::Value(v)) => assert_eq!(v.field, "inputs"),
        r => panic!("{r:?}"),
    }
    match knockopt::batch::merge(&knockopt::batch::MergeSettings::default()) {
        Err(knockopt::error::BatchError::Value(v)) => assert_eq!(v.field, "dirs"),
        r => panic!("{r:?}"),
    }
    let d = knockopt::tune::DemoSettings::default();
    assert_eq!((d.out.to_str(), d.budget), (Some("knockopt-demo"), 300));
    let e = knockopt::tune::DemoSettings {
        out: "".into(),
        ..d
    }
    .check()
    .unwrap_err();
    assert!(
        matches!(e, knockopt::error::DemoError::Value(ref v) if v.field == "out"),
        "{e}"
    );
}

#[test]
fn sweep_settings_build_the_grid_or_name_the_field() {
    use knockopt::sweep::{SweepSettings, sweep};
    let cfg = knockopt::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/problems/first-order.toml"
    ))
    .unwrap();
    let d = cfg.knocker.d_estimate;
    let s = SweepSettings {
        a: vec![0.5, 1.0],
        a_rel: true,
        tau: vec![2.0 * cfg.timing.h],
        hk: vec![5.0 * cfg.timing.h],
        time: true,
        seeds: Some(vec![0, 1]),
        ..SweepSettings::default()
    };
    let g = s.grid(&cfg).unwrap();
    assert_eq!(
        (g.a.clone(), g.tau.clone(), g.hk.clone()),
        (vec![0.5 * d, d], vec![2], vec![5])
    );
    let sw = sweep(&cfg, &s, &|| {}).unwrap();
    assert_eq!((sw.points.len(), sw.seeds.clone()), (2, vec![0, 1]));
    // Defaults: the optimiser's 16 validation seeds (after the 4 training seeds from the
    // problem's seed 11), 20 amplitudes, widths 1-5, periods 2-10.
    let def = SweepSettings::default();
    assert_eq!(cfg.seed, 11);
    assert_eq!(def.seeds(&cfg), (15..=30).collect::<Vec<u64>>());
    assert_eq!(
        def.seeds(&cfg),
        knockopt::optimize::run::OptimizeSettings::default()
            .check(&cfg)
            .unwrap()
            .validation_seeds
    );
    assert_eq!((def.a.len(), def.tau.len(), def.hk.len()), (20, 5, 9));
    let field = |s: SweepSettings| s.grid(&cfg).unwrap_err().field;
    assert_eq!(
        field(SweepSettings {
            tau: vec![1.5],
            ..def.clone()
        }),
        "tau"
    );
    assert_eq!(
        field(SweepSettings {
            a: vec![200.0],
            ..def.clone()
        }),
        "a"
    );
    assert_eq!(
        field(SweepSettings {
            tau: vec![9.0],
            hk: vec![3.0],
            ..def.clone()
        }),
        "tau"
    );
    // The limits are checked before the grid is built.
    let big = SweepSettings {
        limits: knockopt::sweep::Limits {
            max_rollouts: 10,
            ..Default::default()
        },
        ..def
    };
    assert!(matches!(
        sweep(&cfg, &big, &|| {}),
        Err(knockopt::error::SweepError::TooManyRollouts { .. })
    ));
}

#[test]
fn reproduce_options_default_to_the_report_and_refuse_no_seeds() {
    use knockopt::reproduce::Options;
    let o = Options::default();
    assert_eq!(
        (o.seeds.clone(), o.quick, o.figures.is_none()),
        ((0..8).collect(), false, true)
    );
    assert!(o.check().is_ok());
    let e = Options { seeds: vec![], ..o }.check().unwrap_err();
    assert!(
        matches!(e, knockopt::error::ReproduceError::Options(ref v) if v.field == "seeds"),
        "{e}"
    );
}
