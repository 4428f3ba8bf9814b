//! The sweep's figures: heat maps of a metric over (tau, hk) per amplitude, and the
//! metric against the amplitude.

use super::Sweep;
use crate::fmt::fmt_num;
use crate::output::plot::{HeatMaps, HeatPanel, LinePanel, LinePlots, Series};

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
    let panels = taus
        .iter()
        .map(|&tau| {
            let z = hks
                .iter()
                .map(|&hk| {
                    a.iter()
                        .map(|&av| {
                            sw.points
                                .iter()
                                .find(|p| {
                                    p.setting.tau == tau && p.setting.hk == hk && p.setting.a == av
                                })
                                .map_or(f64::NAN, |p| match metric {
                                    SweepMetric::IseReduction => p.ise_reduction,
                                    SweepMetric::ReversalRate => p.reversals_per_hour,
                                })
                        })
                        .collect()
                })
                .collect();
            HeatPanel {
                caption: format!("tau = {} samples = {} {unit}", tau, fmt_num(tau as f64 * h)),
                x: a.clone(),
                y: hks.iter().map(|&k| k as f64 * h).collect(),
                z,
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
    HeatMaps {
        title: format!(
            "{loop_name}: {what} (mean of {} seed{}, d = {}%)",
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
    let mut pts: Vec<(f64, f64)> = sw
        .points
        .iter()
        .filter(|p| p.setting.tau == 2 && p.setting.hk == 5 && p.error.is_none())
        .map(|p| (p.a_rel, p.ise_reduction))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rev: Vec<(f64, f64)> = sw
        .points
        .iter()
        .filter(|p| p.setting.tau == 2 && p.setting.hk == 5 && p.error.is_none())
        .map(|p| (p.a_rel, p.reversals_per_hour))
        .collect();
    rev.sort_by(|a, b| a.0.total_cmp(&b.0));
    Some(LinePlots {
        title: format!(
            "{loop_name}: knocker amplitude at tau = 2h, hk = 5h (d = {}%)",
            fmt_num(sw.d)
        ),
        panels: vec![
            LinePanel {
                caption: "ISE reduction ratio (higher is better)".into(),
                x_label: "a / d".into(),
                y_label: "ISE_PI / ISE_knocker".into(),
                series: vec![Series {
                    label: "ISE reduction".into(),
                    points: pts,
                    color: 0,
                    markers: true,
                }],
                vlines: vec![(0.5, "a = d/2 (paper)".into())],
            },
            LinePanel {
                caption: "valve wear".into(),
                x_label: "a / d".into(),
                y_label: "stem reversals per hour".into(),
                series: vec![Series {
                    label: "reversals per hour".into(),
                    points: rev,
                    color: 1,
                    markers: true,
                }],
                vlines: vec![(0.5, "a = d/2 (paper)".into())],
            },
        ],
        width: 900,
        panel_height: 320,
    })
}
