//! The sweep's figures: heat maps of a metric over (tau, hk) per amplitude, and the
//! metric against the amplitude.

use super::Sweep;
use crate::fmt::fmt_num;
use crate::output::plot::{Band, HeatMaps, HeatPanel, LinePanel, LinePlots, Series};

/// A heat-map cell is marked when the seeds disagree widely: the 90th percentile of the
/// per-seed ISE reduction over twice its 10th (reversal rate: a 10-90 % range above half
/// the mean).
pub const WIDE_ISE_FACTOR: f64 = 2.0;
/// See [`WIDE_ISE_FACTOR`].
pub const WIDE_REVERSALS_SHARE: f64 = 0.5;

fn wide(p: &super::SweepPoint, metric: SweepMetric) -> bool {
    match metric {
        SweepMetric::IseReduction => p.ise_reduction_p90 > WIDE_ISE_FACTOR * p.ise_reduction_p10,
        SweepMetric::ReversalRate => {
            p.reversals_per_hour_p90 - p.reversals_per_hour_p10
                > WIDE_REVERSALS_SHARE * p.reversals_per_hour
        }
    }
}

/// Which sweep metric a heat map shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepMetric {
    /// ISE reduction ratio ISE_PI / ISE_knocker (log colour scale).
    IseReduction,
    /// Stem reversals per hour.
    ReversalRate,
}

fn sorted_unique(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// Heat maps of a sweep metric over (a, hk), one panel per tau (like the paper's Figs 5-8, 11).
pub fn sweep_heatmaps(sw: &Sweep, loop_name: &str, unit: &str, metric: SweepMetric) -> HeatMaps {
    let a = sorted_unique(sw.grid.a.clone());
    let mut taus = sw.grid.tau.clone();
    taus.sort();
    taus.dedup();
    let mut hks = sw.grid.hk.clone();
    hks.sort();
    hks.dedup();
    let h = sw.h;
    let find = |tau: u32, hk: u32, av: f64| {
        sw.points
            .iter()
            .find(|p| p.setting.tau == tau && p.setting.hk == hk && p.setting.a == av)
    };
    let panels = taus
        .iter()
        .map(|&tau| {
            let z = hks
                .iter()
                .map(|&hk| {
                    a.iter()
                        .map(|&av| {
                            find(tau, hk, av).map_or(f64::NAN, |p| match metric {
                                SweepMetric::IseReduction => p.ise_reduction,
                                SweepMetric::ReversalRate => p.reversals_per_hour,
                            })
                        })
                        .collect()
                })
                .collect();
            let marked = if sw.seeds.len() > 1 {
                hks.iter()
                    .map(|&hk| {
                        a.iter()
                            .map(|&av| find(tau, hk, av).is_some_and(|p| wide(p, metric)))
                            .collect()
                    })
                    .collect()
            } else {
                Vec::new()
            };
            HeatPanel {
                caption: format!("tau = {} samples = {} {unit}", tau, fmt_num(tau as f64 * h)),
                x: a.clone(),
                y: hks.iter().map(|&k| k as f64 * h).collect(),
                z,
                marked,
            }
        })
        .collect();
    let (what, z_label, log) = match metric {
        SweepMetric::IseReduction => (
            "ISE reduction ratio ISE_PI/ISE_knocker",
            "ISE_PI/ISE_knocker",
            true,
        ),
        SweepMetric::ReversalRate => ("stem reversals per hour", "reversals per hour", false),
    };
    let spread = match (sw.seeds.len() > 1, metric) {
        (false, _) => String::new(),
        (true, SweepMetric::IseReduction) => {
            format!("; dot: p90 > {WIDE_ISE_FACTOR} x p10 over seeds")
        }
        (true, SweepMetric::ReversalRate) => {
            format!("; dot: p90 - p10 > {WIDE_REVERSALS_SHARE} x mean")
        }
    };
    HeatMaps {
        title: format!(
            "{loop_name}: {what} (mean of {} seed{}, d = {}%{spread})",
            sw.seeds.len(),
            if sw.seeds.len() == 1 { "" } else { "s" },
            fmt_num(sw.d)
        ),
        x_label: "pulse amplitude a (% of span)".into(),
        y_label: format!("hk ({unit})"),
        z_label: z_label.into(),
        panels,
        log,
    }
}

/// ISE reduction against `a/d` at `tau = 2h, hk = 5h` (the paper's heuristic width and
/// period), if the grid holds that pair.
pub fn sweep_amplitude_line(sw: &Sweep, loop_name: &str) -> Option<LinePlots> {
    let mut pts: Vec<&super::SweepPoint> = sw
        .points
        .iter()
        .filter(|p| p.setting.tau == 2 && p.setting.hk == 5 && p.error.is_none())
        .collect();
    if pts.len() < 2 {
        return None;
    }
    pts.sort_by(|a, b| a.a_rel.total_cmp(&b.a_rel));
    let n = sw.seeds.len();
    let band = |lo: fn(&super::SweepPoint) -> f64, hi: fn(&super::SweepPoint) -> f64, c| {
        if n > 1 {
            vec![Band {
                label: format!("10-90 % over {n} seeds"),
                points: pts.iter().map(|p| (p.a_rel, lo(p), hi(p))).collect(),
                color: c,
            }]
        } else {
            Vec::new()
        }
    };
    let what = if n > 1 {
        format!("mean of {n} seeds with the 10-90 % band")
    } else {
        "one seed: no spread".to_string()
    };
    Some(LinePlots {
        title: format!(
            "{loop_name}: amplitude at tau = 2h, hk = 5h (d = {}%)",
            fmt_num(sw.d)
        ),
        panels: vec![
            LinePanel {
                caption: format!("ISE reduction ratio (higher is better), {what}"),
                x_label: "a / d".into(),
                y_label: "ISE_PI / ISE_knocker".into(),
                series: vec![Series {
                    label: "ISE reduction (geometric mean)".into(),
                    points: pts.iter().map(|p| (p.a_rel, p.ise_reduction)).collect(),
                    color: 0,
                    markers: true,
                }],
                vlines: vec![(0.5, "a = d/2 (paper)".into())],
                bands: band(|p| p.ise_reduction_p10, |p| p.ise_reduction_p90, 0),
            },
            LinePanel {
                caption: format!("valve wear, {what}"),
                x_label: "a / d".into(),
                y_label: "stem reversals per hour".into(),
                series: vec![Series {
                    label: "reversals per hour (mean)".into(),
                    points: pts
                        .iter()
                        .map(|p| (p.a_rel, p.reversals_per_hour))
                        .collect(),
                    color: 1,
                    markers: true,
                }],
                vlines: vec![(0.5, "a = d/2 (paper)".into())],
                bands: band(
                    |p| p.reversals_per_hour_p10,
                    |p| p.reversals_per_hour_p90,
                    1,
                ),
            },
        ],
        width: 900,
        panel_height: 320,
    })
}
