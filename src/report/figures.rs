//! The figures knockopt draws: sweep heat maps and amplitude lines, and time series.

use crate::problem::{KnockerSetting, LoopConfig};
use crate::report::plot::{HeatMaps, HeatPanel, LinePanel, LinePlots, Series};
use crate::sim::Trace;
use crate::sweep::Sweep;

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

/// Time series of a rollout: PV with set point, OP and compensated OP, stem position, with
/// the knocker switch-on marked (like the paper's Figs 4, 12, 15-19).
pub fn time_series(tr: &Trace, cfg: &LoopConfig, setting: Option<KnockerSetting>) -> LinePlots {
    let unit = cfg.timing.time_unit.name();
    let t_on = cfg.timing.k_on as f64 * cfg.timing.h;
    // Thin very long traces to at most ~4000 points per series (every n-th sample).
    let step = (tr.t.len() / 4000).max(1);
    let pick = |v: &[f64]| -> Vec<(f64, f64)> {
        tr.t.iter()
            .zip(v)
            .step_by(step)
            .map(|(&t, &y)| (t, y))
            .collect()
    };
    let title = match setting {
        Some(s) => format!(
            "{}: knocker a = {}%, tau = {} {unit}, hk = {} {unit} from t = {} {unit}",
            cfg.name,
            fmt_num(s.a),
            fmt_num(s.tau as f64 * cfg.timing.h),
            fmt_num(s.hk as f64 * cfg.timing.h),
            fmt_num(t_on)
        ),
        None => format!("{}: knocker off", cfg.name),
    };
    let pv_unit = if cfg.pv_unit.is_empty() {
        "PV units".to_string()
    } else {
        cfg.pv_unit.clone()
    };
    let on = vec![(t_on, "knocker on".to_string())];
    LinePlots {
        title,
        panels: vec![
            LinePanel {
                caption: "process variable".into(),
                x_label: format!("time ({unit})"),
                y_label: format!("PV ({pv_unit})"),
                series: vec![
                    Series {
                        label: "PV (measured)".into(),
                        points: pick(&tr.pv),
                        color: 0,
                        markers: false,
                    },
                    Series {
                        label: "set point".into(),
                        points: pick(&tr.sp),
                        color: 1,
                        markers: false,
                    },
                ],
                vlines: on.clone(),
            },
            LinePanel {
                caption: "controller output".into(),
                x_label: format!("time ({unit})"),
                y_label: "% of span".into(),
                series: vec![
                    Series {
                        label: "compensated OP".into(),
                        points: pick(&tr.u_compensated),
                        color: 3,
                        markers: false,
                    },
                    Series {
                        label: "PI output OP".into(),
                        points: pick(&tr.op),
                        color: 2,
                        markers: false,
                    },
                ],
                vlines: on.clone(),
            },
            LinePanel {
                caption: "valve stem".into(),
                x_label: format!("time ({unit})"),
                y_label: "stem position (% of span)".into(),
                series: vec![Series {
                    label: "stem".into(),
                    points: pick(&tr.stem),
                    color: 4,
                    markers: false,
                }],
                vlines: on,
            },
        ],
        width: 1100,
        panel_height: 280,
    }
}

pub use crate::fmt::fmt_num;

/// The Pareto front of a search: ISE ratio against reversal rate (colour = pulse energy)
/// with the baselines marked, and its two projections on the energy axis.
pub fn front_figure(
    r: &crate::optimize::search::SearchResult,
    loop_name: &str,
    unit: &str,
    marks: &[(usize, String)],
) -> crate::report::plot::Scatter {
    use crate::report::plot::{Scatter, ScatterPanel};
    let e = &r.evaluations;
    let bg =
        |fx: &dyn Fn(&crate::optimize::objective::Evaluation) -> (f64, f64)| -> Vec<(f64, f64)> {
            e.iter()
                .filter(|x| x.objectives().is_some())
                .map(fx)
                .collect()
        };
    let pts = |fx: &dyn Fn(&crate::optimize::objective::Evaluation) -> (f64, f64)| -> Vec<(f64, f64, f64)> {
        r.front
            .iter()
            .map(|&i| {
                let (x, y) = fx(&e[i]);
                (x, y, e[i].energy)
            })
            .collect()
    };
    let mk = |fx: &dyn Fn(&crate::optimize::objective::Evaluation) -> (f64, f64)| -> Vec<(f64, f64, String)> {
        marks
            .iter()
            .map(|(i, l)| {
                let (x, y) = fx(&e[*i]);
                (x, y, l.clone())
            })
            .collect()
    };
    let wear_ise =
        |x: &crate::optimize::objective::Evaluation| (x.reversals_per_hour, x.ise_ratio.log10());
    let energy_ise = |x: &crate::optimize::objective::Evaluation| (x.energy, x.ise_ratio.log10());
    let energy_wear = |x: &crate::optimize::objective::Evaluation| (x.energy, x.reversals_per_hour);
    let mut wear_marks = mk(&wear_ise);
    wear_marks.push((r.baseline_reversals_per_hour, 0.0, "knocker off".into()));
    Scatter {
        title: format!(
            "{loop_name}: Pareto front of {} evaluations ({} on the front)",
            e.len(),
            r.front.len()
        ),
        c_label: format!("pulse energy a·tau (%·{unit})"),
        panels: vec![
            ScatterPanel {
                caption: "quality against wear".into(),
                x_label: "stem reversals per hour".into(),
                y_label: "log10 (ISE_knocker / ISE_PI)".into(),
                background: bg(&wear_ise),
                points: pts(&wear_ise),
                marks: wear_marks,
            },
            ScatterPanel {
                caption: "quality against energy".into(),
                x_label: format!("a·tau (%·{unit})"),
                y_label: "log10 (ISE_knocker / ISE_PI)".into(),
                background: bg(&energy_ise),
                points: pts(&energy_ise),
                marks: mk(&energy_ise),
            },
            ScatterPanel {
                caption: "wear against energy".into(),
                x_label: format!("a·tau (%·{unit})"),
                y_label: "stem reversals per hour".into(),
                background: bg(&energy_wear),
                points: pts(&energy_wear),
                marks: mk(&energy_wear),
            },
        ],
    }
}

/// Cycles of `v` over `ranges` (at most `max` of them) as series of phase (0..1) against
/// the normalised cycle, plus the template of the most common class drawn on top.
fn cycle_panel(
    caption: &str,
    v: &[f64],
    ranges: &[(usize, usize)],
    classes: &[crate::estimate::shape::Shape],
    max: usize,
) -> LinePanel {
    use crate::estimate::shape::{SHAPES, normalize, template};
    let mut series: Vec<Series> = ranges
        .iter()
        .take(max)
        .enumerate()
        .map(|(i, &(a, b))| {
            let c = normalize(&v[a..b]);
            let n = c.len() as f64;
            Series {
                label: if i == 0 {
                    "cycles (normalised)".into()
                } else {
                    String::new()
                },
                points: c
                    .iter()
                    .enumerate()
                    .map(|(k, y)| (k as f64 / n, *y))
                    .collect(),
                color: 5,
                markers: false,
            }
        })
        .collect();
    let common = SHAPES
        .iter()
        .copied()
        .max_by_key(|s| classes.iter().filter(|c| *c == s).count());
    if let Some(s) = common.filter(|_| !classes.is_empty()) {
        let t = template(s, 128);
        series.push(Series {
            label: format!("template: {s:?}"),
            points: t
                .iter()
                .enumerate()
                .map(|(k, y)| (k as f64 / 128.0, *y))
                .collect(),
            color: 1,
            markers: false,
        });
    }
    LinePanel {
        caption: caption.into(),
        x_label: "phase (cycle from its upward crossing)".into(),
        y_label: "normalised".into(),
        series,
        vlines: vec![],
    }
}

/// The evidence of a stiction estimate: OP and PV cycles over their most common templates,
/// the PV-OP phase plot, and the model-based MSE against the band.
pub fn estimate_figure(
    data: &crate::estimate::data::LoopData,
    est: &crate::estimate::Estimate,
    name: &str,
) -> LinePlots {
    let mut panels = Vec::new();
    if let Some(s) = &est.shape {
        let op_cls: Vec<_> = s.classes.iter().map(|c| c.0).collect();
        let pv_cls: Vec<_> = s.classes.iter().map(|c| c.1).collect();
        panels.push(cycle_panel(
            &format!("OP cycles ({} analysed, first 8 drawn)", s.cycles),
            &data.op,
            &s.op_cycles,
            &op_cls,
            8,
        ));
        panels.push(cycle_panel("PV cycles", &data.pv, &s.pv_cycles, &pv_cls, 8));
    }
    // Phase plot over the first cycles (or the first 2000 samples).
    let end = est
        .shape
        .as_ref()
        .and_then(|s| s.op_cycles.get(3.min(s.op_cycles.len().saturating_sub(1))))
        .map_or(data.op.len().min(2000), |c| c.1);
    let start = est
        .shape
        .as_ref()
        .and_then(|s| s.op_cycles.first())
        .map_or(0, |c| c.0);
    panels.push(LinePanel {
        caption: "PV against OP (phase plot)".into(),
        x_label: "OP (% of span)".into(),
        y_label: "PV".into(),
        series: vec![Series {
            label: format!("samples {start}..{end}"),
            points: data.op[start..end]
                .iter()
                .zip(&data.pv[start..end])
                .map(|(&o, &p)| (o, p))
                .collect(),
            color: 0,
            markers: false,
        }],
        vlines: vec![],
    });
    if let Some(m) = &est.model {
        panels.push(LinePanel {
            caption: "model-based: simulated-PV MSE against the band".into(),
            x_label: "d (% of span)".into(),
            y_label: "MSE".into(),
            series: vec![Series {
                label: "MSE(d)".into(),
                points: m
                    .curve
                    .iter()
                    .copied()
                    .filter(|p| p.1.is_finite())
                    .collect(),
                color: 0,
                markers: true,
            }],
            vlines: vec![(m.d, format!("d = {}", fmt_num(m.d)))],
        });
    }
    LinePlots {
        title: format!("{name}: stiction evidence"),
        panels,
        width: 900,
        panel_height: 300,
    }
}
