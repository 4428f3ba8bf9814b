//! Batch studies: the manifest of data loops and the summary row of each loop, shared by
//! `knockopt batch` and `knockopt merge` (and reachable by the fuzz targets).

use std::path::{Path, PathBuf};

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
pub fn parse_manifest(p: &Path) -> Result<Vec<(PathBuf, DataJob)>, String> {
    let text =
        std::fs::read_to_string(p).map_err(|e| format!("{}: cannot read: {e}", p.display()))?;
    parse_manifest_text(&text, p)
}

/// [`parse_manifest`] on the text of the manifest at `p` (the files it names are checked
/// relative to `p`'s directory).
pub fn parse_manifest_text(text: &str, p: &Path) -> Result<Vec<(PathBuf, DataJob)>, String> {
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
        let num = |name: &str| -> Result<Option<f64>, String> {
            get(name)
                .map(|v| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite() && *x >= 0.0)
                        .ok_or_else(|| at(format!("{name}: '{v}' is not a finite number >= 0")))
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
            <crate::estimate::shape::LoopType as clap::ValueEnum>::from_str(&lt, true).map_err(
                |_| {
                    at(format!(
                        "loop_type '{lt}' is not one of flow, pressure, temperature, level, other"
                    ))
                },
            )?;
        }
        if let Some(act) = get("action")
            && act != "direct"
            && act != "reverse"
        {
            return Err(at(format!("action '{act}' is not direct or reverse")));
        }
        let job = DataJob {
            loop_type: get("loop_type"),
            kc: num("kc")?,
            ti: num("ti")?,
            action: get("action"),
            columns: get("columns"),
            ts: num("ts")?,
            cost_per_1000_reversals: num("cost_per_1000_reversals")?,
            variability_cost: num("variability_cost")?,
        };
        let path = base.join(&file);
        if !path.is_file() {
            return Err(at(format!("file '{}' does not exist", path.display())));
        }
        out.push((path, job));
    }
    Ok(out)
}

/// One summary row.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Row {
    /// Loop id.
    pub id: String,
    /// Problem file.
    pub file: String,
    /// "ok" or the error.
    pub status: String,
    /// Process description.
    pub process: String,
    /// Valve model.
    pub valve: String,
    /// Stiction band used by the heuristic (%).
    pub d: Option<f64>,
    /// Recommended setting: a (%), tau and hk (samples); none = no knocker.
    pub a: Option<f64>,
    /// Pulse width (samples).
    pub tau: Option<u32>,
    /// Period (samples).
    pub hk: Option<u32>,
    /// Predicted ISE ratio of the recommendation.
    pub ise_ratio: Option<f64>,
    /// Predicted reversals per hour.
    pub reversals_per_hour: Option<f64>,
    /// Hourly cost under the batch's costs.
    pub cost_per_hour: Option<f64>,
    /// Knocker-off reversals per hour.
    pub off_reversals_per_hour: Option<f64>,
    /// The paper's heuristic: ISE ratio.
    pub heuristic_ise_ratio: Option<f64>,
    /// The paper's heuristic: reversals per hour.
    pub heuristic_reversals_per_hour: Option<f64>,
    /// What the recommendation rests on: `validated: ...` (figures from hold-out seeds),
    /// `heuristic only: <what is missing>`, or `none: <why>`.
    #[serde(default)]
    pub basis: String,
}

/// Header of `summary.csv`.
pub const HEADER: &str = "id,file,status,process,valve,d,a,tau,hk,ise_ratio,reversals_per_hour,cost_per_hour,off_reversals_per_hour,heuristic_ise_ratio,heuristic_reversals_per_hour,basis";

/// A loop's row from the JSON that `merge` reads: a complete `result.json` (`{"complete":
/// true, "row": ...}`) or an `error.json` (the row itself). None for anything else.
pub fn row_from_json(result: Option<&str>, error: Option<&str>) -> Option<Row> {
    let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).ok();
    match (result.and_then(parse), error.and_then(parse)) {
        (Some(v), _) if v["complete"] == true => serde_json::from_value(v["row"].clone()).ok(),
        (_, Some(v)) => serde_json::from_value(v).ok(),
        _ => None,
    }
}
