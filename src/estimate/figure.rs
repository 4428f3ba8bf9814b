//! The figure of a stiction estimate: OP and PV cycles over their templates, the phase
//! plot, and the model-based MSE against the band.

use crate::fmt::fmt_num;
use crate::output::plot::{LinePanel, LinePlots, Series};

/// Cycles of `v` over `ranges` (at most `max` of them) as the classifier sees them
/// (resampled to [`CLASSIFY_SAMPLES`] points, normalised), each with the template of its own
/// class warped onto it along their DTW path (the template value matched to each sample,
/// averaged where the path matches several): what the verdict rests on.
fn cycle_panel(
    caption: &str,
    v: &[f64],
    ranges: &[(usize, usize)],
    classes: &[crate::estimate::shape::Shape],
    max: usize,
) -> LinePanel {
    use crate::estimate::shape::{CLASSIFY_SAMPLES, dtw_path, normalize, resample, template};
    const N: usize = CLASSIFY_SAMPLES;
    let mut series = Vec::new();
    for (i, (&(a, b), cls)) in ranges.iter().zip(classes).take(max).enumerate() {
        let c = normalize(&resample(&v[a..b], N));
        let t = template(*cls, N);
        let (path, _) = dtw_path(&c, &t, N / 10);
        let mut sum = vec![0.0; N];
        let mut cnt = vec![0usize; N];
        for (ci, tj) in path {
            sum[ci] += t[tj];
            cnt[ci] += 1;
        }
        let phase = |k: usize| k as f64 / N as f64;
        series.push(Series {
            label: if i == 0 {
                "cycles (resampled, normalised)".into()
            } else {
                String::new()
            },
            points: c.iter().enumerate().map(|(k, y)| (phase(k), *y)).collect(),
            color: 5,
            markers: false,
        });
        series.push(Series {
            label: if i == 0 {
                "template (DTW-aligned)".into()
            } else {
                String::new()
            },
            points: (0..N)
                .map(|k| (phase(k), sum[k] / cnt[k].max(1) as f64))
                .collect(),
            color: 1,
            markers: false,
        });
    }
    let mut counts: Vec<(crate::estimate::shape::Shape, usize)> = Vec::new();
    for c in classes {
        match counts.iter_mut().find(|x| x.0 == *c) {
            Some(x) => x.1 += 1,
            None => counts.push((*c, 1)),
        }
    }
    counts.sort_by_key(|c| std::cmp::Reverse(c.1));
    let classes_text = counts
        .iter()
        .map(|(s, n)| format!("{s:?} {n}"))
        .collect::<Vec<_>>()
        .join(", ");
    LinePanel {
        caption: format!("{caption}: {classes_text}"),
        x_label: "phase (cycle from its upward crossing)".into(),
        y_label: "normalised".into(),
        series,
        vlines: vec![],
        bands: vec![],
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
        bands: vec![],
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
            bands: vec![],
        });
    }
    LinePlots {
        title: format!("{name}: stiction evidence"),
        panels,
        width: 900,
        panel_height: 300,
    }
}
