//! `knockopt batch INPUTS... --out DIR` and `knockopt merge DIR... --out DIR`: arguments
//! into [`knockopt::batch::BatchSettings`] and [`knockopt::batch::MergeSettings`], progress
//! and notes printed.

use std::path::PathBuf;

use knockopt::batch::{BatchSettings, MergeSettings, Observer, parse_shard};
use knockopt::error::BatchError;

use super::common::{CostArgs, PlotFormat, flag, flag_error, progress_bar};

/// Arguments of `batch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Problem files (TOML), data CSVs (`t,sp,pv,op`: tuned as by `knockopt tune`),
    /// manifest CSVs (a `file` column and optional loop_type, kc, ti, action, columns, ts,
    /// cost_per_1000_reversals, variability_cost, op_scale), and directories (walked for *.toml, *.csv).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output directory: loops/<id>/{result.json, front.csv}, summary.csv, summary.md, plot.
    #[arg(long)]
    pub out: PathBuf,
    /// Evaluation budget per loop (default: each problem's [optimize] budget, else 500).
    #[arg(long)]
    pub budget: Option<usize>,
    #[command(flatten)]
    pub cost: CostArgs,
    /// Per loop: stop starting new optimiser batches after this many seconds.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Refuse batches whose loops in flight would take more memory than this (MB,
    /// estimated from the budget and the thread count).
    #[arg(long, default_value_t = knockopt::batch::run::DEFAULT_MAX_MEMORY_MB)]
    pub max_memory: f64,
    /// Run only slice K of N (1-based): loop i (in sorted order) belongs to shard i mod N + 1.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Redo loops whose results are already complete.
    #[arg(long)]
    pub force: bool,
    /// Format of the comparison plot.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: PlotFormat,
}

/// Arguments of `merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Batch output directories (shards) to combine.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where the merged summary goes.
    #[arg(long)]
    pub out: PathBuf,
    /// Format of the comparison plot.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: PlotFormat,
}

/// Progress bar and notes on stderr.
struct Progress {
    pb: std::sync::OnceLock<indicatif::ProgressBar>,
}

impl Observer for Progress {
    fn note(&self, message: &str) {
        eprintln!("note: {message}");
    }
    fn start(&self, loops: usize) {
        let _ = self.pb.set(progress_bar(loops as u64, "loops"));
    }
    fn loop_done(&self) {
        if let Some(pb) = self.pb.get() {
            pb.inc(1);
        }
    }
}

fn batch_error(e: BatchError) -> String {
    match e {
        BatchError::Value(v) => flag(v),
        BatchError::Optimize(e) => flag_error(std::path::Path::new("batch"), e),
        e => e.to_string(),
    }
}

/// Run `batch`.
pub fn run(a: Args) -> Result<(), String> {
    let s = BatchSettings {
        inputs: a.inputs,
        out: a.out,
        budget: a.budget,
        costs: a.cost.costs(),
        time_limit: a.time_limit,
        max_memory_mb: a.max_memory,
        shard: a
            .shard
            .as_deref()
            .map(parse_shard)
            .transpose()
            .map_err(flag)?,
        force: a.force,
        format: a.format.into(),
    };
    let progress = Progress {
        pb: std::sync::OnceLock::new(),
    };
    let r = knockopt::batch::run(&s, &progress);
    if let Some(pb) = progress.pb.get() {
        pb.finish_and_clear();
    }
    print!("{}", r.map_err(batch_error)?);
    Ok(())
}

/// Run `merge`.
pub fn merge(a: MergeArgs) -> Result<(), String> {
    let s = MergeSettings {
        dirs: a.dirs,
        out: a.out,
        format: a.format.into(),
    };
    print!("{}", knockopt::batch::merge(&s).map_err(batch_error)?);
    Ok(())
}
