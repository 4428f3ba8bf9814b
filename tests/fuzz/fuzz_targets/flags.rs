//! The numeric command-line flags, through the library functions the CLI hands them to:
//! seed lists (`--seeds`, `--validation-seeds`), grids (`sweep --a/--tau/--hk`), the
//! optimiser's box, budget and seed sets (`optimize --budget --tau-max --hk-max ...`) and
//! the costs. Input: one flag value per line. Never a panic, an abort or an allocation
//! beyond the guards (libFuzzer's -rss_limit_mb); what is accepted is within the documented
//! limits, and a grid's counted size equals the settings it builds.
#![no_main]
use knockopt::optimize::search::Costs;
use knockopt::optimize::{OptimizeConfig, RawOptimize};
use knockopt::sweep::{Grid, MAX_SEEDS, parse_range, parse_seeds};
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::sync::OnceLock;

static CFG: OnceLock<knockopt::problem::LoopConfig> = OnceLock::new();

fn samples(v: &[f64]) -> Option<Vec<u32>> {
    v.iter()
        .map(|&x| (x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64).then_some(x as u32))
        .collect()
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let cfg = CFG.get_or_init(|| {
        let p = Path::new("level-d4.toml");
        knockopt::problem::ProblemFile::from_toml(
            include_str!("../../../problems/level-d4.toml"),
            p,
        )
        .and_then(|r| r.check(p))
        .expect("the bundled problem is valid")
    });
    let f: Vec<&str> = text.lines().collect();
    let get = |i: usize| f.get(i).copied().unwrap_or("");
    let seeds = parse_seeds(get(0)).ok();
    let validation = parse_seeds(get(1)).ok();
    for s in [&seeds, &validation].into_iter().flatten() {
        assert!(!s.is_empty() && s.len() as u64 <= MAX_SEEDS);
    }
    // A sweep grid: counted before it is built; built only when small, and then equal.
    if let (Ok(a), Ok(tau), Ok(hk)) = (
        parse_range(get(2)),
        parse_range(get(3)),
        parse_range(get(4)),
    ) && a.iter().all(|x| (0.0..=100.0).contains(x))
        && let (Some(tau), Some(hk)) = (samples(&tau), samples(&hk))
    {
        let g = Grid { a, tau, hk };
        let n = g.count_valid();
        if n <= 100_000 {
            // Built in time proportional to n (however long the lists), and equal to it.
            let (v, skipped) = g.settings();
            assert_eq!(v.len() as u128, n);
            assert_eq!(v.len() + skipped, g.len());
            assert!(v.iter().all(|s| s.tau >= 1 && s.tau < s.hk));
        }
    }
    let num = |i: usize| get(i).trim().parse::<f64>().ok();
    let whole = |i: usize| get(i).trim().parse::<u64>().ok();
    let raw = RawOptimize {
        seeds,
        validation_seeds: validation,
        budget: whole(5).map(|x| x as usize),
        tau_max: whole(6).map(|x| x.min(u32::MAX as u64) as u32),
        hk_max: whole(7).map(|x| x.min(u32::MAX as u64) as u32),
        a_min: num(8),
        a_max: num(9),
        max_energy: num(10),
        min_periods: num(11),
        band_scale: parse_range(get(12)).ok(),
        ..RawOptimize::default()
    };
    if let Ok(oc) = OptimizeConfig::check(&raw, cfg) {
        assert!((10..=knockopt::optimize::MAX_BUDGET).contains(&oc.budget));
        assert!(oc.a_min.is_finite() && oc.a_min <= oc.a_max && oc.a_max <= 100.0);
        assert!(oc.tau_min >= 1 && oc.tau_min <= oc.tau_max);
        assert!(oc.seeds.iter().all(|s| !oc.validation_seeds.contains(s)));
    }
    let costs = Costs {
        per_1000_reversals: num(13).unwrap_or(0.0),
        variability_per_hour: num(14),
        max_reversals_per_hour: None,
        worst_band: false,
    };
    if knockopt::optimize::run::check_costs(&costs).is_ok() {
        assert!(costs.per_1000_reversals.is_finite() && costs.per_1000_reversals >= 0.0);
    }
});
