//! `knockopt tune DATA.csv --loop-type T`: estimate stiction from plant data, build the loop
//! problem from the estimate, and search the Pareto front for a wear-aware setting
//! ([`knockopt::tune::run()`]).

use std::path::PathBuf;

use knockopt::tune::TuneSettings;

use super::common::{ActionArg, CostArgs, DataArgs, PlotFormat, flag, truncation_note, tune_error};

/// Arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub data: DataArgs,
    /// PI gain magnitude (% of span per PV unit); with --ti. Default: identified from the data.
    #[arg(long)]
    pub kc: Option<f64>,
    /// PI integral time (time units of the data); with --kc.
    #[arg(long)]
    pub ti: Option<f64>,
    /// Controller action (default: from the identified controller, or the process gain sign).
    #[arg(long, value_enum)]
    pub action: Option<ActionArg>,
    /// Optimiser evaluation budget.
    #[arg(long, default_value_t = knockopt::tune::run::DEFAULT_BUDGET)]
    pub budget: usize,
    /// Noise seeds of the scenarios (`A..B`, `A..=B` or a list).
    #[arg(long, default_value = "0..3")]
    pub seeds: String,
    #[command(flatten)]
    pub cost: CostArgs,
    /// Output directory: report.md, tune.json, problem.toml, estimate and front plots.
    #[arg(long, default_value = "tune-out")]
    pub out: PathBuf,
    /// Plot format.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: PlotFormat,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let s = TuneSettings {
        data: a.data.settings()?,
        kc: a.kc,
        ti: a.ti,
        action: a.action.map(Into::into),
        budget: a.budget,
        seeds: knockopt::sweep::parse_seeds(&a.seeds).map_err(flag)?,
        costs: a.cost.costs(),
        out: a.out.clone(),
        format: a.format.into(),
    };
    let t = knockopt::tune::run(&s).map_err(tune_error)?;
    truncation_note(&s.data.file, t.truncated_from, s.data.max_samples);
    print!("{t}");
    println!(
        "wrote report.md, tune.json and plots in {}",
        t.dir.display()
    );
    Ok(())
}
