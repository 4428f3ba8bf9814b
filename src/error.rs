//! Errors, one enum per layer (problem files, simulation, output).

use std::path::PathBuf;

/// A problem file that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ProblemError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// TOML syntax or schema error (unknown field, wrong type); the message carries line and column.
    #[error("{path}: {message}")]
    Parse {
        /// File that failed.
        path: PathBuf,
        /// Parser message with location.
        message: String,
    },
    /// One or more fields have values outside their allowed range.
    #[error("{path}: invalid problem:\n{}", format_issues(issues))]
    Invalid {
        /// File that failed (`<memory>` for in-memory problems).
        path: PathBuf,
        /// Every rejected field.
        issues: Vec<FieldIssue>,
    },
}

/// One rejected value: where it is, what was wrong and what is allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldIssue {
    /// Dotted path of the field, e.g. `valve.d` or `setpoint.steps[2].t`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl std::fmt::Display for FieldIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "  {}: {}", self.field, self.message)
    }
}

fn format_issues(issues: &[FieldIssue]) -> String {
    issues
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

impl ProblemError {
    /// The field issues, if this is a validation error.
    pub fn issues(&self) -> &[FieldIssue] {
        match self {
            ProblemError::Invalid { issues, .. } => issues,
            _ => &[],
        }
    }
}

/// A rollout that could not produce finite results.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A state or the process output became non-finite or left the divergence bound.
    #[error(
        "the closed loop diverged at t = {t} (sample {step}): {what} = {value:.4e} (bound \
         {limit:e}); the loop is unstable with these settings"
    )]
    Diverged {
        /// Sample index.
        step: usize,
        /// Time in the problem's unit.
        t: f64,
        /// Which quantity.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The bound that was crossed.
        limit: f64,
    },
    /// A knocker setting that the simulator refuses.
    #[error("invalid knocker setting: {0}")]
    Knocker(String),
}

/// Output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// I/O failure on a given file.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// Target file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// An output directory names an existing file that is not a directory.
    #[error("{path}: exists and is not a directory: give a directory for the output")]
    NotADirectory {
        /// The path given.
        path: PathBuf,
    },
    /// Serialisation failure.
    #[error("{path}: cannot serialise: {message}")]
    Serialize {
        /// Target file.
        path: PathBuf,
        /// Message.
        message: String,
    },
}

/// An optimisation run that could not start or finish.
#[derive(Debug, thiserror::Error)]
pub enum OptimizeError {
    /// Optimiser settings out of range (each with its `optimize.*` field).
    #[error("invalid optimiser settings:\n{}", format_issues(.0))]
    Invalid(Vec<FieldIssue>),
    /// A run option out of range.
    #[error("{field}: {message}")]
    Option {
        /// The option (`time_limit`, `costs.variability_per_hour`, ...).
        field: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The knocker-off loop of a scenario could not be simulated.
    #[error("knocker-off loop: {0}")]
    Sim(#[from] SimError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// The output directory of a batch could not be locked for this process.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the lock.
    #[error(
        "{dir}: another batch ({owner}) is writing to this directory (lock file {lock}); \
         wait for it to finish or use another output directory (--out)"
    )]
    Held {
        /// The output directory.
        dir: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// What the lock file says about its holder (host, process, start time).
        owner: String,
    },
    /// The lock file could not be created, opened or locked.
    #[error("{dir}: the output directory is not writable (lock file {lock}): {source}")]
    Io {
        /// The output directory.
        dir: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
}

/// A value handed to a library call (a setting, or text parsed into one, such as a seed
/// list) outside what is allowed. `field` names the setting the way the library's settings
/// structs spell it (`seeds`, `max_samples`, `shard`); the command line shows it as its flag.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ValueError {
    /// The setting, e.g. `seeds` or `cutoff`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl ValueError {
    /// A value error of `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        ValueError {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Work refused before its memory is taken: the estimate is above the limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{what} would take about {mb:.0} MB of memory, more than the limit of {} MB (max_memory, --max-memory); narrow it or raise the limit",
    crate::fmt::Exact(*.limit_mb)
)]
pub struct MemoryError {
    /// The work refused.
    pub what: String,
    /// Its estimated memory (MB).
    pub mb: f64,
    /// The limit (MB): the `max_memory` setting, `--max-memory` on the command line.
    pub limit_mb: f64,
}

/// Stiction estimation from a data file that could not run.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    /// A setting out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
    /// The file would take too much memory.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The data file could not be read or is malformed.
    #[error(transparent)]
    Data(#[from] DataError),
}

/// A tuning run (data file to knocker setting) that could not finish.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// A setting out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
    /// The data could not be read or estimated.
    #[error(transparent)]
    Estimate(#[from] EstimateError),
    /// The data support no loop model (e.g. no identifiable process); `evidence` is the
    /// estimate's account, which the command line prints before the error.
    #[error("{file}: {reason}")]
    Unsupported {
        /// The data file.
        file: PathBuf,
        /// Why.
        reason: String,
        /// The estimate's account of the data.
        evidence: String,
    },
    /// The loop problem built from the data did not pass validation (a bug if it happens).
    #[error("the problem built from the data is not valid: {0}")]
    Problem(#[from] ProblemError),
    /// The optimisation of the built problem failed.
    #[error("{path}: {source}")]
    Optimize {
        /// The built problem file.
        path: PathBuf,
        /// Underlying error.
        source: OptimizeError,
    },
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// The demo could not run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// A setting out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
    /// The bundled plant did not load (a bug if it happens).
    #[error(transparent)]
    Problem(#[from] ProblemError),
    /// The plant-data or true-loop simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The plant data could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The tuning failed.
    #[error(transparent)]
    Tune(#[from] TuneError),
}

/// A batch (or a merge of batch shards) that could not run. Errors of single loops are not
/// batch errors: they become the loop's row.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A setting out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
    /// The loops in flight would take too much memory.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The cost or run options are invalid.
    #[error(transparent)]
    Optimize(#[from] OptimizeError),
    /// An input (file, directory, manifest or summary) is missing or malformed.
    #[error("{0}")]
    Input(String),
    /// The output directory is held by another batch or not writable.
    #[error(transparent)]
    Lock(#[from] LockError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// A time that is not a whole number of samples (or too many of them); the caller names
/// the field or flag it came from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SampleTimeError(pub String);

impl From<SampleTimeError> for String {
    fn from(e: SampleTimeError) -> String {
        e.0
    }
}

/// `reproduce` could not regenerate the report.
#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    /// A bundled problem file could not be read or is invalid.
    #[error(transparent)]
    Problem(#[from] ProblemError),
    /// A setting of the paper's tables is not valid on its loop.
    #[error("a setting of the paper's tables: {0}")]
    Setting(#[from] ValueError),
    /// A time of the paper's tables is not a whole number of samples on its loop.
    #[error("a time of the paper's tables: {0}")]
    Time(#[from] SampleTimeError),
    /// A sweep diverged.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// An option of the run out of range (see `reproduce::Options::check`).
    #[error("{0}")]
    Options(ValueError),
}

/// A data file that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}{}: {message}", line.map_or(String::new(), |l| format!(":{l}")))]
pub struct DataError {
    /// File.
    pub path: String,
    /// 1-based line, where it applies.
    pub line: Option<usize>,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// A setting that could not be simulated on one scenario of an optimisation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{scenario}: {source}")]
pub struct ScenarioError {
    /// The scenario's label (seed, band scale, valve).
    pub scenario: String,
    /// The simulation's error.
    pub source: SimError,
}

/// A sweep refused before it runs, or that could not finish.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// More rollouts than the limit.
    #[error(
        "the sweep needs {points} points x {seeds} seeds = {rollouts} rollouts of {samples} samples, more than the limit of {limit} (max_rollouts, --max-rollouts); narrow the grid or raise the limit"
    )]
    TooManyRollouts {
        /// Valid grid points.
        points: usize,
        /// Seeds.
        seeds: usize,
        /// Points x seeds.
        rollouts: usize,
        /// Samples per rollout.
        samples: usize,
        /// The limit.
        limit: usize,
    },
    /// Its results would take more memory than the limit.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// A setting out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
    /// A knocker-off loop diverged.
    #[error("knocker-off loop: {0}")]
    Sim(#[from] SimError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}
