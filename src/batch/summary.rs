//! The summary row of each loop, as `summary.csv` and the per-loop JSON files hold it.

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
    /// Hourly cost under the batch's costs (with `Costs::worst_band`, at the setting's
    /// costliest band scenario, the figure the pick was chosen by).
    pub cost_per_hour: Option<f64>,
    /// Knocker-off reversals per hour.
    pub off_reversals_per_hour: Option<f64>,
    /// Hourly cost of the knocker-off loop under the batch's costs (its variability at ratio
    /// 1 and its own reversals); `cost_per_hour` below it is what the recommendation saves.
    #[serde(default)]
    pub off_cost_per_hour: Option<f64>,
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
