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
        "the closed loop diverged at t = {t} (sample {step}): {what} = {value} (bound {limit}); \
         the loop is unstable with these settings"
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
         wait for it to finish or use another --out"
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
