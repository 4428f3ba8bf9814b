//! `knockopt sweep FILE`.

use std::path::PathBuf;

use knockopt::problem::load;
use knockopt::sweep::{SweepSettings, parse_range, parse_seeds, run};

use super::common::{PlotFormat, flag, progress_bar};

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Problem file (TOML).
    pub file: PathBuf,
    /// Amplitudes: `start:stop:count` or a list; % of span, or multiples of d with --a-rel.
    #[arg(long, default_value = "0.1:2:20", allow_hyphen_values = true)]
    pub a: String,
    /// Read --a as multiples of the problem's stiction estimate d.
    #[arg(long)]
    pub a_rel: bool,
    /// Pulse widths: `start:stop:count` or a list, in samples (or time units with --time).
    #[arg(long, default_value = "1:5:5", allow_hyphen_values = true)]
    pub tau: String,
    /// Periods: `start:stop:count` or a list, in samples (or time units with --time).
    #[arg(long, default_value = "2:10:9", allow_hyphen_values = true)]
    pub hk: String,
    /// Read --tau and --hk in the problem's time unit (whole multiples of h).
    #[arg(long)]
    pub time: bool,
    /// Noise seeds to average: `A..B` (B excluded), `A..=B`, or a list `1,5,9`.
    /// Default: the optimiser's validation seeds for the problem (16 by default).
    #[arg(long)]
    pub seeds: Option<String>,
    /// Output directory (created): sweep.csv, sweep.json and plots.
    #[arg(long, default_value = "sweep-out")]
    pub out: PathBuf,
    /// Plot format.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: PlotFormat,
    /// Refuse sweeps of more rollouts than this (grid points x seeds).
    #[arg(long, default_value_t = 2_000_000)]
    pub max_rollouts: usize,
    /// Refuse sweeps whose results would take more memory than this (MB, estimated).
    #[arg(long, default_value_t = 4096.0)]
    pub max_memory: f64,
}

/// The library's sweep settings from the arguments.
pub fn settings(a: &Args) -> Result<SweepSettings, String> {
    let range =
        |name: &str, v: &str| parse_range(v).map_err(|e| format!("--{name}: {}", e.message));
    Ok(SweepSettings {
        a: range("a", &a.a)?,
        a_rel: a.a_rel,
        tau: range("tau", &a.tau)?,
        hk: range("hk", &a.hk)?,
        time: a.time,
        seeds: a
            .seeds
            .as_deref()
            .map(parse_seeds)
            .transpose()
            .map_err(flag)?,
        limits: knockopt::sweep::Limits {
            max_rollouts: a.max_rollouts,
            max_memory_mb: a.max_memory,
        },
    })
}

/// Run.
pub fn run_cli(a: Args) -> Result<(), String> {
    let cfg = load(&a.file).map_err(|e| e.to_string())?;
    let s = settings(&a)?;
    let g = s.grid(&cfg).map_err(flag)?;
    let seeds = s.seeds(&cfg);
    // Counted, not built: a grid over the limit is refused before its settings take memory.
    let n_points =
        knockopt::sweep::check_limits(&cfg, &g, &seeds, &s.limits).map_err(|e| match e {
            knockopt::error::SweepError::Value(v) => flag(v),
            e => e.to_string(),
        })?;
    let total = n_points.saturating_mul(seeds.len());
    knockopt::output::create_dir(&a.out).map_err(|e| e.to_string())?;
    let pb = progress_bar(total as u64, "rollouts");
    let t0 = std::time::Instant::now();
    let sw = run(&cfg, &g, &seeds, &|| pb.inc(1)).map_err(|e| format!("knocker-off loop: {e}"))?;
    pb.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let unit = cfg.timing.time_unit.name();
    println!(
        "sweep of {}: {} points ({} skipped with tau >= hk) x {} seed(s) in {:.2} s ({:.0} rollouts/s)",
        cfg.name,
        n_points,
        sw.skipped,
        seeds.len(),
        secs,
        total as f64 / secs
    );
    for (s, b) in seeds.iter().zip(&sw.baseline) {
        println!(
            "knocker off (seed {s}): ISE = {:.6}, reversals per hour = {:.1}",
            b.ise, b.reversals_per_hour
        );
    }
    if let Some(b) = sw.best() {
        println!(
            "best ISE reduction: {:.3} at a = {}% (a/d = {:.3}), tau = {} samples ({} {unit}), hk = {} samples ({} {unit}); {:.1} reversals per hour",
            b.ise_reduction,
            b.setting.a,
            b.a_rel,
            b.setting.tau,
            b.setting.tau as f64 * cfg.timing.h,
            b.setting.hk,
            b.setting.hk as f64 * cfg.timing.h,
            b.reversals_per_hour
        );
    }
    let failed = sw.points.iter().filter(|p| p.error.is_some()).count();
    if failed > 0 {
        println!("{failed} point(s) diverged; their rows carry the error");
    }
    let written = sw
        .write_dir(&cfg, &a.file, &a.out, a.format.into())
        .map_err(|e| e.to_string())?;
    println!("wrote {} in {}", written.join(", "), a.out.display());
    Ok(())
}
