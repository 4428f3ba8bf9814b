//! Manifests: a CSV naming one loop per row (`file`, relative to the manifest) with its
//! optional tuning options, checked line by line.

use std::path::{Path, PathBuf};

use crate::error::BatchError;

/// A data CSV to tune, with its per-loop options (from a manifest row or the defaults).
#[derive(Debug, Clone, Default)]
pub struct DataJob {
    /// Loop type (default `other`).
    pub loop_type: Option<String>,
    /// PI gain magnitude.
    pub kc: Option<f64>,
    /// PI integral time.
    pub ti: Option<f64>,
    /// Controller action: "direct" or "reverse".
    pub action: Option<String>,
    /// Column names `t,sp,pv,op`.
    pub columns: Option<String>,
    /// Sampling time.
    pub ts: Option<f64>,
    /// Cost of 1000 reversals (overrides the batch's).
    pub cost_per_1000_reversals: Option<f64>,
    /// Hourly variability cost (overrides the batch's).
    pub variability_cost: Option<f64>,
    /// Factor applied to the OP column (100 for an OP exported as 0-1).
    pub op_scale: Option<f64>,
}

/// Columns a manifest may have besides `file`.
const MANIFEST_COLUMNS: &[&str] = &[
    "file",
    "loop_type",
    "kc",
    "ti",
    "action",
    "columns",
    "ts",
    "cost_per_1000_reversals",
    "variability_cost",
    "op_scale",
];

/// Whether a CSV is a manifest (its header has a `file` column) rather than loop data.
pub fn is_manifest(p: &Path) -> bool {
    std::fs::read_to_string(p).ok().is_some_and(|t| {
        t.lines().next().is_some_and(|h| {
            crate::estimate::data::split_quoted(h.trim_start_matches('\u{feff}'))
                .iter()
                .any(|c| c.trim() == "file")
        })
    })
}

/// Parse a manifest: one loop per row, `file` relative to the manifest's directory (a
/// problem file or a data CSV), other columns optional and empty for "default".
pub fn parse_manifest(p: &Path) -> Result<Vec<(PathBuf, DataJob)>, BatchError> {
    let text = std::fs::read_to_string(p)
        .map_err(|e| BatchError::Input(format!("{}: cannot read: {e}", p.display())))?;
    parse_manifest_text(&text, p)
}

/// [`parse_manifest`] on the text of the manifest at `p` (the files it names are checked
/// relative to `p`'s directory).
pub fn parse_manifest_text(text: &str, p: &Path) -> Result<Vec<(PathBuf, DataJob)>, BatchError> {
    manifest_rows(text, p).map_err(BatchError::Input)
}

fn manifest_rows(text: &str, p: &Path) -> Result<Vec<(PathBuf, DataJob)>, String> {
    let mut lines = text.lines().enumerate();
    let (_, header) = lines
        .next()
        .ok_or_else(|| format!("{}: empty manifest", p.display()))?;
    let cols: Vec<String> =
        crate::estimate::data::split_quoted(header.trim_start_matches('\u{feff}'))
            .into_iter()
            .map(|c| c.trim().to_string())
            .collect();
    for c in &cols {
        if !MANIFEST_COLUMNS.contains(&c.as_str()) {
            return Err(format!(
                "{}:1: unknown manifest column '{c}'; allowed: {}",
                p.display(),
                MANIFEST_COLUMNS.join(", ")
            ));
        }
    }
    let base = p.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    let mut seen: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let at = |m: String| format!("{}:{}: {m}", p.display(), i + 1);
        let f = crate::estimate::data::split_quoted(line);
        if f.len() != cols.len() {
            return Err(at(format!(
                "{} fields, the header has {}",
                f.len(),
                cols.len()
            )));
        }
        let get = |name: &str| -> Option<String> {
            cols.iter()
                .position(|c| c == name)
                .map(|k| f[k].trim().to_string())
                .filter(|v| !v.is_empty())
        };
        // Gains and times must be > 0 (as their flags); costs may be 0; op_scale is
        // refused at 0 below, with a hint.
        let num = |name: &str, positive: bool| -> Result<Option<f64>, String> {
            get(name)
                .map(|v| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite() && (*x > 0.0 || (!positive && *x == 0.0)))
                        .ok_or_else(|| {
                            at(format!(
                                "{name}: '{v}' is not a finite number {}",
                                if positive { "> 0" } else { ">= 0" }
                            ))
                        })
                })
                .transpose()
        };
        let file = get("file").ok_or_else(|| at("empty 'file'".into()))?;
        if let Some(first) = seen.get(&file) {
            return Err(at(format!(
                "'{file}' is already named on line {first}: one row per loop (two rows of one file would share a loop id and one would be dropped)"
            )));
        }
        seen.insert(file.clone(), i + 1);
        if let Some(lt) = get("loop_type") {
            crate::estimate::shape::LoopType::parse(&lt).ok_or_else(|| {
                at(format!(
                    "loop_type '{lt}' is not one of flow, pressure, temperature, level, other"
                ))
            })?;
        }
        if let Some(act) = get("action")
            && act != "direct"
            && act != "reverse"
        {
            return Err(at(format!("action '{act}' is not direct or reverse")));
        }
        let job = DataJob {
            loop_type: get("loop_type"),
            kc: num("kc", true)?,
            ti: num("ti", true)?,
            action: get("action"),
            columns: get("columns"),
            ts: num("ts", true)?,
            cost_per_1000_reversals: num("cost_per_1000_reversals", false)?,
            variability_cost: num("variability_cost", false)?,
            op_scale: num("op_scale", false)?,
        };
        if job.op_scale == Some(0.0) {
            return Err(at(
                "op_scale: must be a factor > 0 (100 for an OP exported as 0-1)".into(),
            ));
        }
        let path = base.join(&file);
        if !path.is_file() {
            return Err(at(format!("file '{}' does not exist", path.display())));
        }
        out.push((path, job));
    }
    Ok(out)
}
