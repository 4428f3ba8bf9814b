//! The figure of a search: the Pareto front and its projections.

/// The Pareto front of a search: ISE ratio against reversal rate (colour = pulse energy)
/// with the baselines marked, and its two projections on the energy axis.
pub(crate) fn front_figure(
    r: &crate::optimize::search::SearchResult,
    loop_name: &str,
    unit: &str,
    marks: &[(usize, String)],
) -> crate::output::plot::Scatter {
    use crate::output::plot::{Scatter, ScatterPanel};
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
