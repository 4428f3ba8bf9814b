//! Batch studies: the manifest of data loops and the summary row of each loop, shared by
//! `knockopt batch` and `knockopt merge` (and reachable by the fuzz targets).

pub mod lock;
pub mod manifest;
pub mod merge;
pub mod run;
pub mod summary;

pub use lock::{LOCK_FILE, OutputLock};
pub use manifest::{DataJob, is_manifest, parse_manifest, parse_manifest_text};
pub use merge::{MergeSettings, MergeSummary, merge};
pub use run::{BatchSettings, BatchSummary, NoObserver, Observer, parse_shard, run};
pub use summary::{HEADER, Row, row_from_json};

/// Name of the marker file that makes a directory a batch output: walking inputs skips
/// directories holding it, so an `--out` inside an input directory is never read as input.
pub const OUTPUT_MARKER: &str = ".knockopt-batch-output";
