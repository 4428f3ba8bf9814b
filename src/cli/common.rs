//! What the commands share: option groups (data file, costs, plot format), the mirrors of
//! the library's enums as command-line values, the progress bar, and library errors shown
//! with flag names.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use knockopt::error::{OptimizeError, ValueError};
use knockopt::estimate::data::{DuplicateTimes, Missing};
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::workflow::{DataSettings, parse_columns};
use knockopt::optimize::search::Costs;
use knockopt::output::plot::Format;
use knockopt::problem::Action;

/// A library value error as the command line shows it: `--flag: message`.
pub fn flag(e: ValueError) -> String {
    format!("--{}: {}", e.field.replace('_', "-"), e.message)
}

/// A library optimiser error as the command line shows it: option names as flags.
pub fn flag_error(source: &Path, e: OptimizeError) -> String {
    match e {
        OptimizeError::Option { field, message } => {
            format!("--{}: {message}", field.replace('_', "-"))
        }
        OptimizeError::Invalid(issues) => format!(
            "{}: invalid optimiser settings (the problem's [optimize] section or the matching --flag):\n{}",
            source.display(),
            issues
                .iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join("\n")
        ),
        e => format!("{}: {e}", source.display()),
    }
}

/// Plot format option.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PlotFormat {
    /// SVG.
    Svg,
    /// PNG.
    Png,
}

impl From<PlotFormat> for Format {
    fn from(p: PlotFormat) -> Format {
        match p {
            PlotFormat::Svg => Format::Svg,
            PlotFormat::Png => Format::Png,
        }
    }
}

/// A progress bar on stderr counting `what`, hidden when stderr is not a terminal.
pub fn progress_bar(n: u64, what: &str) -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        let pb = indicatif::ProgressBar::new(n);
        pb.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:40}} {{pos}}/{{len}} {what}, {{eta}} left"
            ))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb
    } else {
        indicatif::ProgressBar::hidden()
    }
}

/// The cost options of the cost-weighted pick (shared by optimize, tune and batch).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CostArgs {
    /// Cost of 1000 stem reversals (currency), for the cost-weighted pick.
    #[arg(long, default_value_t = 0.0)]
    pub cost_per_1000_reversals: f64,
    /// Cost per hour of the knocker-off output variability (currency per hour); a setting
    /// costs this times its ISE ratio.
    #[arg(long)]
    pub variability_cost: Option<f64>,
    /// Instead of costs: pick the best ISE ratio within this reversal rate (per hour).
    #[arg(long)]
    pub reversal_budget: Option<f64>,
    /// Judge each setting at its costliest band scenario, not on the figures pooled over
    /// the band scenarios (only differs where the scenarios hold more than one band).
    #[arg(long)]
    pub worst_band: bool,
}

impl CostArgs {
    /// The library's costs (checked by the run).
    pub fn costs(&self) -> Costs {
        Costs {
            per_1000_reversals: self.cost_per_1000_reversals,
            variability_per_hour: self.variability_cost,
            max_reversals_per_hour: self.reversal_budget,
            worst_band: self.worst_band,
        }
    }
}

/// Loop type option (the library's [`LoopType`]).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum LoopTypeArg {
    /// Fast process (flow).
    Flow,
    /// Slow process (pressure).
    Pressure,
    /// Slow process (temperature).
    Temperature,
    /// Integrating process (level), also level with PI control.
    Level,
    /// Anything else (concentration, analyser, unknown): any sticky pattern of Table 3.
    Other,
}

impl From<LoopTypeArg> for LoopType {
    fn from(t: LoopTypeArg) -> LoopType {
        match t {
            LoopTypeArg::Flow => LoopType::Flow,
            LoopTypeArg::Pressure => LoopType::Pressure,
            LoopTypeArg::Temperature => LoopType::Temperature,
            LoopTypeArg::Level => LoopType::Level,
            LoopTypeArg::Other => LoopType::Other,
        }
    }
}

/// Missing-cell option (the library's [`Missing`]).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MissingArg {
    /// Refuse the file, naming the first bad line.
    Reject,
    /// Fill by linear interpolation between the neighbouring good samples.
    Interpolate,
    /// Drop the rows (the remaining samples are treated as consecutive).
    Drop,
}

impl From<MissingArg> for Missing {
    fn from(m: MissingArg) -> Missing {
        match m {
            MissingArg::Reject => Missing::Reject,
            MissingArg::Interpolate => Missing::Interpolate,
            MissingArg::Drop => Missing::Drop,
        }
    }
}

/// Repeated time stamp option (the library's [`DuplicateTimes`]).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum DuplicateTimesArg {
    /// Keep the last row of each repeated stamp (the state at the end of that stamp), and
    /// say how many rows were merged.
    Last,
    /// Keep the first row of each repeated stamp.
    First,
    /// Average the rows of each repeated stamp.
    Mean,
    /// Refuse the file, naming the line.
    Reject,
}

impl From<DuplicateTimesArg> for DuplicateTimes {
    fn from(d: DuplicateTimesArg) -> DuplicateTimes {
        match d {
            DuplicateTimesArg::Last => DuplicateTimes::Last,
            DuplicateTimesArg::First => DuplicateTimes::First,
            DuplicateTimesArg::Mean => DuplicateTimes::Mean,
            DuplicateTimesArg::Reject => DuplicateTimes::Reject,
        }
    }
}

/// Controller action option.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ActionArg {
    /// Output rises when the PV falls below the set point.
    Reverse,
    /// Output rises when the PV rises above the set point.
    Direct,
}

impl From<ActionArg> for Action {
    fn from(a: ActionArg) -> Action {
        match a {
            ActionArg::Reverse => Action::Reverse,
            ActionArg::Direct => Action::Direct,
        }
    }
}

/// Data-file options shared by `estimate` and `tune` (the library's [`DataSettings`]).
#[derive(Debug, Clone, clap::Args)]
pub struct DataArgs {
    /// Routine operating data (CSV with a header; `,` or `;` separated).
    pub file: PathBuf,
    /// Loop type: selects the sticky shape patterns of the paper's Table 3.
    #[arg(long, value_enum, default_value = "other")]
    pub loop_type: LoopTypeArg,
    /// Column names of time, set point, PV and OP, in that order (the set point column may
    /// be absent or empty: the mean-removed PV is then used).
    #[arg(long, value_name = "T,SP,PV,OP", default_value = "t,sp,pv,op")]
    pub columns: String,
    /// Sampling time (time units of the data); when given, the time column is not needed.
    #[arg(long)]
    pub ts: Option<f64>,
    /// Analyse from this time on (same units as the time column).
    #[arg(long)]
    pub from: Option<f64>,
    /// Analyse up to this time.
    #[arg(long)]
    pub to: Option<f64>,
    /// Empty or non-numeric PV/OP cells: reject the file (naming the line), interpolate, or
    /// drop the rows.
    #[arg(long, value_enum, default_value = "reject")]
    pub missing: MissingArg,
    /// Stiction bands below this (% of span) get no compensation (the paper's 0.5%).
    #[arg(long, default_value_t = knockopt::problem::DEFAULT_CUTOFF)]
    pub cutoff: f64,
    /// Analyse at most the last this many samples of the window (the whole file is still
    /// read and checked, streamed).
    #[arg(long, default_value_t = knockopt::estimate::workflow::DEFAULT_MAX_SAMPLES)]
    pub max_samples: usize,
    /// Refuse files whose samples would take more memory than this (MB, estimated from the
    /// file size and the length of its first lines; 44 bytes per sample while loading).
    #[arg(long, default_value_t = knockopt::estimate::workflow::DEFAULT_MAX_MEMORY_MB)]
    pub max_memory: f64,
    /// On a regularly oscillating record, the paper's two methods and the stick-slip pass
    /// only: skip the fine eq 1 scan, the asymmetric (eq 4) and Kano valve fits and the
    /// one-step eq 1 fit that otherwise run there (about ten times faster, less accurate;
    /// see README). No effect on a record without a regular oscillation.
    #[arg(long)]
    pub quick: bool,
    /// Multiply the OP column by this factor on reading: 100 for an OP exported as 0-1
    /// (a 0-1 looking OP is warned about; it is not rescaled unasked).
    #[arg(long, default_value_t = 1.0)]
    pub op_scale: f64,
    /// Rows repeating the previous row's time stamp: keep the last (default, with a note),
    /// the first, their mean, or reject the file.
    #[arg(long, value_enum, default_value = "last")]
    pub duplicate_times: DuplicateTimesArg,
}

impl DataArgs {
    /// The library's settings.
    pub fn settings(&self) -> Result<DataSettings, String> {
        Ok(DataSettings {
            file: self.file.clone(),
            loop_type: self.loop_type.into(),
            columns: parse_columns(&self.columns).map_err(flag)?,
            ts: self.ts,
            from: self.from,
            to: self.to,
            missing: self.missing.into(),
            cutoff: self.cutoff,
            max_samples: self.max_samples,
            max_memory_mb: self.max_memory,
            quick: self.quick,
            op_scale: self.op_scale,
            duplicate_times: self.duplicate_times.into(),
        })
    }
}

/// A library estimation error as the command line shows it.
pub fn estimate_error(e: knockopt::error::EstimateError) -> String {
    match e {
        knockopt::error::EstimateError::Value(v) => flag(v),
        e => e.to_string(),
    }
}

/// The note printed when only the end of a long window is analysed.
pub fn truncation_note(file: &Path, truncated_from: Option<usize>, max: usize) {
    if let Some(n) = truncated_from {
        eprintln!(
            "note: {}: {n} samples; analysing the last {max} (--max-samples)",
            file.display()
        );
    }
}

/// A library tuning error as the command line shows it (the evidence first, when the data
/// were read but support no model).
pub fn tune_error(e: knockopt::error::TuneError) -> String {
    match e {
        knockopt::error::TuneError::Value(v) => flag(v),
        knockopt::error::TuneError::Estimate(e) => estimate_error(e),
        knockopt::error::TuneError::Optimize { path, source } => flag_error(&path, source),
        knockopt::error::TuneError::Unsupported {
            file,
            reason,
            evidence,
        } => {
            print!("{evidence}");
            format!("{}: {reason}", file.display())
        }
        e => e.to_string(),
    }
}
