//! The figure of a stiction estimate: OP and PV cycles over their templates, the phase
//! plot, and the model-based MSE against the band.

use crate::fmt::fmt_num;
use crate::output::plot::{LinePanel, LinePlots, Series};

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
