//! Merging batch shards: the summaries of a batch's shards (or of whole batches) combined
//! into one, refusing incomplete, repeated or mixed shard sets, repeated loops and results
//! made under different options.

use std::path::{Path, PathBuf};

use super::run::{empty_row, mark_output, write_summary};
use super::{HEADER, Row, row_from_json};
use crate::error::BatchError;
use crate::error::ValueError;
use crate::output::plot::Format;

/// What to merge and where. `Default`: no directories yet (refused by [`merge`]), output
/// `merged`, SVG.
#[derive(Debug, Clone)]
pub struct MergeSettings {
    /// Batch output directories (shards) to combine.
    pub dirs: Vec<PathBuf>,
    /// Where the merged summary goes.
    pub out: PathBuf,
    /// Format of the plot.
    pub format: Format,
}

impl Default for MergeSettings {
    fn default() -> Self {
        MergeSettings {
            dirs: Vec::new(),
            out: PathBuf::from("merged"),
            format: Format::Svg,
        }
    }
}

/// What a merge did.
#[derive(Debug, Clone)]
pub struct MergeSummary {
    /// The merged rows, in loop-id order.
    pub rows: Vec<Row>,
    /// Loops whose results could not be read (they are error rows), one line each.
    pub warnings: Vec<String>,
    /// The merged summary file.
    pub summary: PathBuf,
}

impl std::fmt::Display for MergeSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "merged {} loop(s) into {}",
            self.rows.len(),
            self.summary.display()
        )?;
        if !self.warnings.is_empty() {
            writeln!(
                f,
                "{} loop(s) could not be read and are error rows:",
                self.warnings.len()
            )?;
            for w in &self.warnings {
                writeln!(f, "  {w}")?;
            }
        }
        Ok(())
    }
}

/// One loop's row as merge reads it, with where it came from and the options it was made
/// under (None for error rows and results of versions that did not record them).
struct Merged {
    row: Row,
    source: PathBuf,
    options: Option<String>,
}

fn read_rows(p: &Path, warnings: &mut Vec<String>) -> Result<Vec<Merged>, BatchError> {
    // Rows are re-read from the per-loop JSON files (result.json, or error.json for a loop
    // that failed) named by the summary's first column, so merging does not parse CSV cells.
    let text = std::fs::read_to_string(p)
        .map_err(|e| BatchError::Input(format!("{}: {e}", p.display())))?;
    let mut lines = text.lines();
    if lines.next() != Some(HEADER) {
        return Err(BatchError::Input(format!(
            "{}:1: not a knockopt batch summary of this version (unexpected header)",
            p.display()
        )));
    }
    let dir = p.parent().unwrap_or(Path::new("."));
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let cells = crate::estimate::data::split_quoted(l);
        let id = cells.first().map(|c| c.trim()).unwrap_or("");
        let file = cells.get(1).map(|c| c.trim()).unwrap_or("");
        if id.is_empty() || id.contains('/') || id.contains('\\') || id.starts_with('.') {
            return Err(BatchError::Input(format!(
                "{}:{}: '{id}' is not a loop id",
                p.display(),
                i + 2
            )));
        }
        let ld = dir.join("loops").join(id);
        let read = |f: &str| std::fs::read_to_string(ld.join(f)).ok();
        let result = read("result.json");
        let options = result
            .as_deref()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(t).ok())
            .and_then(|v| v["options"].as_str().map(str::to_string));
        let row = match row_from_json(result.as_deref(), read("error.json").as_deref()) {
            Some(r) if r.id == id => r,
            found => {
                let what = if found.is_some() {
                    "holds another loop's result".to_string()
                } else if result.is_some() {
                    "has a corrupt or incomplete result.json and no error.json".to_string()
                } else {
                    "has neither a complete result.json nor an error.json".to_string()
                };
                let status = format!(
                    "error: merge: {} {what}: rerun this loop's batch (or shard)",
                    ld.display()
                );
                warnings.push(format!("{}:{}: loop '{id}': {status}", p.display(), i + 2));
                Row {
                    status,
                    ..empty_row(id, Path::new(file))
                }
            }
        };
        rows.push(Merged {
            row,
            source: p.to_path_buf(),
            options,
        });
    }
    Ok(rows)
}

/// The shard a summary file holds: `summary.csv` is a whole batch (None),
/// `summary-shard-K-of-N.csv` shard K of N. Other names are not summaries.
fn summary_kind(name: &str) -> Option<Option<(usize, usize)>> {
    if name == "summary.csv" {
        return Some(None);
    }
    let kn = name.strip_prefix("summary-shard-")?.strip_suffix(".csv")?;
    let (k, n) = kn.split_once("-of-")?;
    Some(Some((k.parse().ok()?, n.parse().ok()?)))
}

/// Merge the summaries under `a.dirs` into `a.out`.
pub fn merge(a: &MergeSettings) -> Result<MergeSummary, BatchError> {
    if a.dirs.is_empty() {
        return Err(
            ValueError::new("dirs", "none given (batch output directories to merge)").into(),
        );
    }
    let mut rows: Vec<Merged> = Vec::new();
    let mut warnings = Vec::new();
    // Shards seen: (K, N) -> the summary holding it.
    let mut shards: std::collections::BTreeMap<(usize, usize), PathBuf> = Default::default();
    for d in &a.dirs {
        let mut entries = Vec::new();
        for e in std::fs::read_dir(d)
            .map_err(|e| BatchError::Input(format!("{}: cannot read: {e}", d.display())))?
        {
            let p = e
                .map_err(|e| BatchError::Input(format!("{}: cannot read: {e}", d.display())))?
                .path();
            let kind = p
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(summary_kind);
            if let Some(kind) = kind {
                entries.push((p, kind));
            }
        }
        if entries.is_empty() {
            return Err(BatchError::Input(format!(
                "{}: no summary.csv or summary-shard-K-of-N.csv (is it a batch output directory?)",
                d.display()
            )));
        }
        entries.sort();
        for (p, kind) in entries {
            if let Some(kn) = kind
                && let Some(first) = shards.insert(kn, p.clone())
            {
                return Err(BatchError::Input(format!(
                    "shard {}/{} is given twice: {} and {}",
                    kn.0,
                    kn.1,
                    first.display(),
                    p.display()
                )));
            }
            rows.extend(read_rows(&p, &mut warnings)?);
        }
    }
    // A sharded batch is merged only whole: one N, every K from 1 to N.
    let ns: std::collections::BTreeSet<usize> = shards.keys().map(|k| k.1).collect();
    if ns.len() > 1 {
        return Err(BatchError::Input(format!(
            "the shards come from different splits (N = {}): merge the shards of one batch",
            ns.iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    if let Some(&n) = ns.first() {
        let missing: Vec<String> = (1..=n)
            .filter(|k| !shards.contains_key(&(*k, n)))
            .map(|k| format!("summary-shard-{k}-of-{n}.csv"))
            .collect();
        if !missing.is_empty() {
            return Err(BatchError::Input(format!(
                "incomplete shard set: {} of {n} shards given; missing {}",
                n - missing.len(),
                missing.join(", ")
            )));
        }
    }
    rows.sort_by(|x, y| x.row.id.cmp(&y.row.id));
    for w in rows.windows(2) {
        if w[0].row.id == w[1].row.id {
            return Err(BatchError::Input(format!(
                "loop '{}' appears twice: in {} and in {}; merge each loop once",
                w[0].row.id,
                w[0].source.display(),
                w[1].source.display()
            )));
        }
    }
    // Results made under other options (budget, costs, version) do not belong in one table.
    let mut keys: Vec<(&str, &Merged)> = rows
        .iter()
        .filter_map(|m| Some((m.options.as_deref()?, m)))
        .collect();
    keys.sort_by(|x, y| x.0.cmp(y.0));
    keys.dedup_by(|x, y| x.0 == y.0);
    if keys.len() > 1 {
        return Err(BatchError::Input(format!(
            "the loops were run under different options; merge results of one batch:\n{}",
            keys.iter()
                .map(|(k, m)| format!("  {k} (e.g. loop '{}' in {})", m.row.id, m.source.display()))
                .collect::<Vec<_>>()
                .join("\n")
        )));
    }
    let rows: Vec<Row> = rows.into_iter().map(|m| m.row).collect();
    crate::output::create_dir(&a.out).map_err(|e| BatchError::Input(e.to_string()))?;
    mark_output(&a.out)?;
    write_summary(&a.out, "summary", &rows, a.format)?;
    Ok(MergeSummary {
        rows,
        warnings,
        summary: a.out.join("summary.csv"),
    })
}
