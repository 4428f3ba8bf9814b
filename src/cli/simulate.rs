//! `knockopt simulate FILE`.

use std::path::PathBuf;

use knockopt::heuristic;
use knockopt::metrics::{Comparison, Metrics, compare};
use knockopt::output::{finite, write_atomic, write_json};
use knockopt::problem::{KnockerSetting, LoopConfig, load};
use knockopt::sim::figure::trace_csv;
use knockopt::sim::{Exogenous, NoTrace, Trace, effective_setting, rollout};
use serde::Serialize;

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Problem file (TOML).
    pub file: PathBuf,
    /// Knocker `a,tau,hk`: a in % of span, tau and hk in the problem's time unit (whole
    /// multiples of h). Overrides the file's knocker.
    #[arg(long, value_name = "A,TAU,HK", allow_hyphen_values = true, conflicts_with_all = ["heuristic", "off"])]
    pub knocker: Option<String>,
    /// Use the paper's heuristic a = d/2, tau = 2h, hk = 5h (d = the problem's stiction estimate).
    #[arg(long, conflicts_with = "off")]
    pub heuristic: bool,
    /// Knocker off (PI only).
    #[arg(long)]
    pub off: bool,
    /// Ignore the logic switch (pulse even when the stiction estimate is below the cutoff).
    #[arg(long)]
    pub ignore_switch: bool,
    /// Seed for noise and random disturbances (default: the problem's `noise.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the time series of the knocker run (t, sp, pv, op, u_compensated, stem, pv_true) as CSV.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Write a JSON summary.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Plot the time series (PV and set point, OP and compensated OP, stem) to this file
    /// (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Refuse runs whose signals (and, with --out or --plot, the stored time series and its
    /// CSV text) would take more memory than this (MB).
    #[arg(long, default_value_t = 4096.0)]
    pub max_memory: f64,
}

/// Bytes per sample of the time series kept for --out/--plot (seven f64 series).
const TRACE_BYTES_PER_SAMPLE: f64 = 56.0;
/// Bytes per line of the --out CSV text (seven numbers; about 97 on level-d4).
const CSV_BYTES_PER_SAMPLE: f64 = 120.0;

/// Parse `a,tau,hk` (time units) into a setting in samples.
pub fn parse_knocker(s: &str, cfg: &LoopConfig) -> Result<KnockerSetting, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "--knocker takes three comma-separated numbers a,tau,hk (a in %, tau and hk in {}), got '{s}'",
            cfg.timing.time_unit.name()
        ));
    }
    let num = |name: &str, v: &str| -> Result<f64, String> {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("--knocker {name}: '{v}' is not a finite number"))
    };
    let a = num("a", parts[0])?;
    let tau = cfg
        .samples_of(num("tau", parts[1])?)
        .map_err(|e| format!("--knocker tau {e}"))?;
    let hk = cfg
        .samples_of(num("hk", parts[2])?)
        .map_err(|e| format!("--knocker hk {e}"))?;
    KnockerSetting::new(a, tau, hk).map_err(|e| format!("--knocker: {e}"))
}

#[derive(Serialize)]
struct Summary<'a> {
    software: String,
    problem: String,
    loop_name: &'a str,
    seed: u64,
    time_unit: &'static str,
    h: f64,
    requested: Option<KnockerSetting>,
    logic_switch_on: bool,
    setting: Option<KnockerSetting>,
    knocker: Metrics,
    knocker_off: Metrics,
    ise_reduction: Option<f64>,
    ise_ratio: Option<f64>,
    iae_ratio: Option<f64>,
}

fn row(name: &str, a: f64, b: f64) -> String {
    format!("{name:<28} {a:>14.6} {b:>14.6}\n")
}

/// Format the metrics table.
pub fn table(c: &Comparison, unit: &str) -> String {
    let (k, b) = (&c.knocker, &c.baseline);
    let mut s = format!("{:<28} {:>14} {:>14}\n", "metric", "knocker", "knocker off");
    s += &row(&format!("ISE (PV^2·{unit})"), k.ise, b.ise);
    s += &row(&format!("IAE (PV·{unit})"), k.iae, b.iae);
    s += &row("stem reversals", k.reversals as f64, b.reversals as f64);
    s += &row(
        "reversals per hour",
        k.reversals_per_hour,
        b.reversals_per_hour,
    );
    s += &row("stem moves", k.moves as f64, b.moves as f64);
    s += &row("stem travel (%)", k.travel, b.travel);
    s += &row(
        "travel per hour (%/h)",
        k.travel_per_hour,
        b.travel_per_hour,
    );
    s += &row(
        &format!("pulse energy a·tau (%·{unit})"),
        k.pulse_energy,
        b.pulse_energy,
    );
    s += &row("pulses", k.pulses as f64, b.pulses as f64);
    s += &row("PV variance", k.pv_variance, b.pv_variance);
    s += &row("OP variance (%^2)", k.op_variance, b.op_variance);
    s += &row(
        "share at output limit",
        k.saturated_fraction,
        b.saturated_fraction,
    );
    s += &format!(
        "ISE reduction ratio ISE_PI/ISE_knocker = {:.4}   (ISE_knocker/ISE_PI = {:.4}, IAE ratio = {:.4})\n",
        c.ise_reduction, c.ise_ratio, c.iae_ratio
    );
    s
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let cfg = load(&a.file).map_err(|e| e.to_string())?;
    let h = cfg.timing.h;
    let requested = if a.off {
        None
    } else if a.heuristic {
        Some(heuristic::paper_setting(cfg.knocker.d_estimate))
    } else if let Some(s) = &a.knocker {
        Some(parse_knocker(s, &cfg)?)
    } else {
        cfg.knocker.setting
    };
    let setting = if a.ignore_switch {
        requested
    } else {
        effective_setting(&cfg, requested)
    };
    if requested.is_some() && setting.is_none() {
        eprintln!(
            "note: logic switch: stiction estimate d = {}% is below the cutoff {}%, so no pulses are applied (--ignore-switch overrides)",
            cfg.knocker.d_estimate, cfg.knocker.cutoff
        );
    }
    let seed = a.seed.unwrap_or(cfg.seed);
    // Sizes are checked before anything is allocated: the input signals always, the stored
    // time series only when written or plotted.
    let n = cfg.timing.n_steps as f64;
    let keep = a.out.is_some() || a.plot.is_some();
    let bytes = n
        * (knockopt::optimize::SCENARIO_BYTES_PER_SAMPLE as f64
            + if keep { TRACE_BYTES_PER_SAMPLE } else { 0.0 }
            + if a.out.is_some() {
                CSV_BYTES_PER_SAMPLE
            } else {
                0.0
            });
    knockopt::output::check_memory_limit(a.max_memory).map_err(super::common::flag)?;
    knockopt::output::memory_guard(
        &format!(
            "a run of {} samples (timing.duration / timing.h){}",
            cfg.timing.n_steps,
            if keep {
                " with its time series kept for --out/--plot"
            } else {
                ""
            }
        ),
        bytes,
        a.max_memory,
    )
    .map_err(|e| e.to_string())?;
    let exo = Exogenous::new(&cfg, seed);
    let base = rollout(&cfg, &exo, None, &mut NoTrace).map_err(|e| format!("knocker off: {e}"))?;
    let mut trace = keep.then(|| Trace::for_config(&cfg));
    let on = match &mut trace {
        Some(t) => rollout(&cfg, &exo, setting, t),
        None => rollout(&cfg, &exo, setting, &mut NoTrace),
    }
    .map_err(|e| format!("knocker on: {e}"))?;
    let cmp = compare(
        setting,
        Metrics::from_stats(&on, &cfg, setting),
        Metrics::from_stats(&base, &cfg, None),
    );
    let unit = cfg.timing.time_unit.name();
    println!("loop: {} ({})", cfg.name, a.file.display());
    match setting {
        Some(s) => println!(
            "knocker: a = {}%, tau = {} samples = {} {unit}, hk = {} samples = {} {unit}, on at {} {unit}; scored from {} {unit}",
            s.a,
            s.tau,
            s.tau as f64 * h,
            s.hk,
            s.hk as f64 * h,
            cfg.timing.k_on as f64 * h,
            cfg.timing.k_score as f64 * h
        ),
        None => println!("knocker: off"),
    }
    print!("{}", table(&cmp, unit));
    if let (Some(p), Some(trace)) = (&a.out, &trace) {
        write_atomic(p, trace_csv(trace).as_bytes()).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    if let (Some(p), Some(trace)) = (&a.plot, &trace) {
        let fig = knockopt::sim::figure::time_series(trace, &cfg, setting);
        knockopt::output::plot::save(&fig, p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = &a.json {
        let s = Summary {
            software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
            problem: a.file.display().to_string(),
            loop_name: &cfg.name,
            seed,
            time_unit: unit,
            h,
            requested,
            logic_switch_on: cfg.knocker.switch_on(),
            setting,
            knocker: cmp.knocker,
            knocker_off: cmp.baseline,
            ise_reduction: finite(cmp.ise_reduction),
            ise_ratio: finite(cmp.ise_ratio),
            iae_ratio: finite(cmp.iae_ratio),
        };
        write_json(p, &s).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
