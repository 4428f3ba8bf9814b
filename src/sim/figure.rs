//! The figure of a rollout: PV with set point, OP and compensated OP, stem position.

use super::Trace;
use crate::fmt::fmt_num;
use crate::output::plot::{LinePanel, LinePlots, Series};
use crate::problem::{KnockerSetting, LoopConfig};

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
                bands: vec![],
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
                bands: vec![],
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
                bands: vec![],
            },
        ],
        width: 1100,
        panel_height: 280,
    }
}

/// The trace as CSV: `t,sp,pv,op,u_compensated,stem,pv_true`.
pub fn trace_csv(tr: &Trace) -> String {
    let mut s = String::with_capacity(tr.t.len() * 80);
    s.push_str("t,sp,pv,op,u_compensated,stem,pv_true\n");
    for i in 0..tr.t.len() {
        s.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            tr.t[i], tr.sp[i], tr.pv[i], tr.op[i], tr.u_compensated[i], tr.stem[i], tr.pv_true[i]
        ));
    }
    s
}
