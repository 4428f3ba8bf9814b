//! The tuning workflow as one library call: [`TuneSettings`] (a data file and its
//! [`DataSettings`], the controller if known, the optimiser's budget, seeds and costs, an
//! output directory) -> [`run`] -> [`Tuned`]: the estimate, the loop problem built from it,
//! the optimisation, and the files `report.md`, `tune.json`, `problem.toml` and plots.
//! `Display` of [`Tuned`] is the account `knockopt tune` prints.

use std::path::PathBuf;

use serde::Serialize;

use super::{NoTune, TuneOptions, TuneProblem, build_problem};
use crate::error::{TuneError, ValueError};
use crate::estimate::Estimate;
use crate::estimate::figure::estimate_figure;
use crate::estimate::workflow::{DataSettings, describe};
use crate::fmt::fmt_num;
use crate::optimize::run::{OptimizeSettings, Rule, run as run_optimizer};
use crate::optimize::search::Costs;
use crate::optimize::validate::{Candidate, VariantFigures};
use crate::output::plot::{self, Format};
use crate::output::{write_atomic, write_json};
use crate::problem::{Action, LoopConfig};

/// Default of [`TuneSettings::budget`].
pub const DEFAULT_BUDGET: usize = 300;

/// What to tune and how. Defaults: [`TuneSettings::new`].
#[derive(Debug, Clone)]
pub struct TuneSettings {
    /// The data file and how to read and estimate it.
    pub data: DataSettings,
    /// PI gain magnitude (% of span per PV unit); with `ti`. None: identified from the data.
    pub kc: Option<f64>,
    /// PI integral time (time units of the data); with `kc`.
    pub ti: Option<f64>,
    /// Controller action. None: from the identified controller, or the process gain sign.
    pub action: Option<Action>,
    /// Optimiser evaluation budget. Default [`DEFAULT_BUDGET`].
    pub budget: usize,
    /// Noise seeds of the scenarios. Default `0, 1, 2`.
    pub seeds: Vec<u64>,
    /// Costs of the cost-weighted pick (finite and `>= 0`; checked by [`TuneSettings::check`]).
    pub costs: Costs,
    /// Output directory. Default `tune-out`.
    pub out: PathBuf,
    /// Plot format. Default SVG.
    pub format: Format,
}

impl Default for TuneSettings {
    /// The defaults with no file yet (`check` refuses an empty data file).
    fn default() -> Self {
        TuneSettings {
            data: DataSettings::default(),
            kc: None,
            ti: None,
            action: None,
            budget: DEFAULT_BUDGET,
            seeds: vec![0, 1, 2],
            costs: Costs::default(),
            out: PathBuf::from("tune-out"),
            format: Format::Svg,
        }
    }
}

impl TuneSettings {
    /// The defaults for a data file.
    pub fn new(file: impl Into<PathBuf>) -> Self {
        TuneSettings {
            data: DataSettings::new(file),
            ..TuneSettings::default()
        }
    }

    /// Check the settings that need no data: the budget here too, so that a bad one is
    /// refused before the estimate runs (the optimiser checks it, and the costs, again on
    /// the built problem).
    pub fn check(&self) -> Result<(), ValueError> {
        self.data.check()?;
        crate::output::check_dir(&self.out).map_err(|e| ValueError::new("out", e.to_string()))?;
        crate::optimize::check_budget(self.budget)?;
        if let Some(k) = self.kc
            && !(k.is_finite() && k > 0.0 && k <= crate::problem::MAX_KC)
        {
            return Err(ValueError::new(
                "kc",
                format!(
                    "must be a finite gain > 0 and at most {:e} % per PV unit, got {}",
                    crate::problem::MAX_KC,
                    crate::fmt::Exact(k)
                ),
            ));
        }
        if let Some(t) = self.ti
            && !(t.is_finite() && t > 0.0)
        {
            return Err(ValueError::new(
                "ti",
                format!("must be a finite time > 0, got {}", crate::fmt::Exact(t)),
            ));
        }
        if self.seeds.is_empty() {
            return Err(ValueError::new("seeds", "at least one seed is needed"));
        }
        // Checked here, not only by the optimiser: a window without a finding runs no
        // optimisation, and a bad cost must not pass there unnoticed.
        match crate::optimize::settings::costs_issue(&self.costs) {
            Some((field, message)) => Err(ValueError::new(field, message)),
            None => Ok(()),
        }
    }
}

/// One recommended setting in `tune.json` and the report.
#[derive(Debug, Clone, Serialize)]
pub struct Setting {
    /// Which: "heuristic", "knee", "pick".
    pub role: &'static str,
    /// Amplitude (%).
    pub a: f64,
    /// Width (samples).
    pub tau_samples: u32,
    /// Period (samples).
    pub hk_samples: u32,
    /// Predicted `ISE_knocker / ISE_PI`: pooled over the hold-out scenarios (< 1 is better).
    pub ise_ratio: f64,
    /// 10th-90th percentile of the per-scenario ISE ratios (hold-out scenarios).
    pub ise_ratio_p10_p90: [f64; 2],
    /// Predicted stem reversals per hour (mean over the hold-out scenarios).
    pub reversals_per_hour: f64,
    /// 10th-90th percentile of the reversal rate over the hold-out scenarios.
    pub reversals_per_hour_p10_p90: [f64; 2],
    /// The ISE ratio on the training scenarios (what the search saw).
    pub training_ise_ratio: f64,
    /// Whether it is on the validated front.
    pub confirmed: bool,
    /// The hold-out figures per band scenario (the figures above pool them): what the
    /// setting gives if the band is the estimate times that scale.
    pub by_band: Vec<VariantFigures>,
}

fn setting(role: &'static str, c: &Candidate) -> Setting {
    let v = c.holdout.as_ref().unwrap_or(&c.validation);
    Setting {
        role,
        a: c.setting.a,
        tau_samples: c.setting.tau,
        hk_samples: c.setting.hk,
        ise_ratio: v.ise_ratio.mean,
        ise_ratio_p10_p90: [v.ise_ratio.p10, v.ise_ratio.p90],
        reversals_per_hour: v.reversals_per_hour.mean,
        reversals_per_hour_p10_p90: [v.reversals_per_hour.p10, v.reversals_per_hour.p90],
        training_ise_ratio: c.training.ise_ratio,
        confirmed: c.confirmed,
        by_band: v.by_variant.clone(),
    }
}

/// The JSON document `tune.json`.
#[derive(Debug, Serialize)]
struct TuneOut<'a> {
    software: String,
    data: String,
    estimate: &'a Estimate,
    outcome: &'static str,
    reason: Option<String>,
    tuning: Option<&'a TuneProblem>,
    settings: Vec<Setting>,
    pick_is_off: bool,
    knocker_off_reversals_per_hour: Option<f64>,
}

/// The outcome of tuning one data file.
#[derive(Debug, Clone)]
pub struct Tuned {
    /// One-line verdict.
    pub verdict: String,
    /// Estimated band.
    pub d: Option<f64>,
    /// The recommended setting, if any.
    pub pick: Option<Setting>,
    /// Knocker-off reversal rate.
    pub off_reversals: Option<f64>,
    /// The paper's heuristic on the built loop.
    pub heuristic: Option<Setting>,
    /// The process used, in words.
    pub process: Option<String>,
    /// Output directory.
    pub dir: PathBuf,
    /// Hold-out seeds the recommendation's figures come from (empty: no optimisation).
    pub holdout_seeds: Vec<u64>,
    /// Scored samples of the optimiser's window (None: no optimisation).
    pub window_samples: Option<usize>,
    /// The loop built from the data (the estimated band, the fitted process, the identified
    /// PI, the problem's own window, its scoring from `timing.k_score` after the switch-on
    /// at `timing.k_on`), as optimised (None: no optimisation).
    pub model: Option<LoopConfig>,
    /// What the recommendation rests on: "validated ...", "heuristic only: ..." or
    /// "none: ...".
    pub basis: String,
    /// The data window's length when it was longer than `max_samples` (only its end was
    /// analysed).
    pub truncated_from: Option<usize>,
    /// The account in words: the evidence, then the recommendation or the assumptions,
    /// the optimiser's report and the files written (what `Display` prints).
    pub account: String,
}

impl std::fmt::Display for Tuned {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.account)
    }
}

/// Tune one data file into `s.out`: estimate, build the loop problem, optimise, write.
pub fn run(s: &TuneSettings) -> Result<Tuned, TuneError> {
    use std::fmt::Write as _;
    s.check()?;
    let estimated = s.data.run()?;
    let truncated_from = estimated.truncated_from;
    let (data, est) = (&estimated.data, &estimated.estimate);
    let file = &s.data.file;
    let dir = &s.out;
    crate::output::create_dir(dir)?;
    let evidence = describe(file, data, est);
    let mut account = evidence.clone();
    let name = file
        .file_stem()
        .map_or("loop".into(), |s| s.to_string_lossy().to_string());
    let ext = s.format.ext();
    plot::save(
        &estimate_figure(data, est, &name),
        &dir.join(format!("estimate.{ext}")),
    )?;
    let opts = TuneOptions {
        kc: s.kc,
        ti: s.ti,
        action: s.action,
        budget: s.budget,
        seeds: s.seeds.clone(),
        name: name.clone(),
    };
    let mk_out = |outcome, reason: Option<String>, tuning, settings, off, pick_off| TuneOut {
        software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
        data: file.display().to_string(),
        estimate: est,
        outcome,
        reason,
        tuning,
        settings,
        pick_is_off: pick_off,
        knocker_off_reversals_per_hour: off,
    };
    let none = |verdict: String, d, heuristic, basis, account| Tuned {
        verdict,
        d,
        pick: None,
        off_reversals: None,
        heuristic,
        process: None,
        dir: dir.clone(),
        holdout_seeds: Vec::new(),
        window_samples: None,
        model: None,
        basis,
        account,
        truncated_from,
    };
    let tp = match build_problem(data, est, &opts) {
        Ok(tp) => tp,
        Err(NoTune::NoCompensation(reason)) => {
            let _ = writeln!(account, "recommendation: {reason}");
            write_json(
                &dir.join("tune.json"),
                &mk_out(
                    "no_compensation",
                    Some(reason.clone()),
                    None,
                    vec![],
                    None,
                    true,
                ),
            )?;
            let md = format!(
                "# {name}: no compensation\n\n{reason}.\n\n## Evidence\n\n```\n{evidence}```\n\n![evidence](estimate.{ext})\n"
            );
            write_atomic(&dir.join("report.md"), md.as_bytes())?;
            text_page(dir, &format!("{name}: no compensation"), &reason, &evidence)?;
            return Ok(none(
                reason.clone(),
                est.d,
                None,
                format!("none: {reason}"),
                account,
            ));
        }
        Err(NoTune::HeuristicOnly { d, reason }) => {
            let hs = crate::heuristic::paper_setting(d);
            let h = Setting {
                role: "heuristic",
                a: hs.a,
                tau_samples: hs.tau,
                hk_samples: hs.hk,
                ise_ratio: f64::NAN,
                ise_ratio_p10_p90: [f64::NAN; 2],
                reversals_per_hour: f64::NAN,
                reversals_per_hour_p10_p90: [f64::NAN; 2],
                training_ise_ratio: f64::NAN,
                confirmed: false,
                by_band: Vec::new(),
            };
            let _ = writeln!(
                account,
                "recommendation: the paper's heuristic a = {:.4}%, tau = 2 samples, hk = 5 samples (no figures: {reason})",
                hs.a
            );
            write_json(
                &dir.join("tune.json"),
                &mk_out(
                    "heuristic_only",
                    Some(reason.clone()),
                    None,
                    vec![h.clone()],
                    None,
                    false,
                ),
            )?;
            let md = format!(
                "# {name}: the paper's heuristic only

Stiction, d = {d:.3} %. Recommendation: the paper's heuristic a = d/2 = {:.4} %, tau = 2 samples, hk = 5 samples, with no predicted figures: {reason}.

## Evidence

```
{evidence}```

![evidence](estimate.{ext})
",
                hs.a
            );
            write_atomic(&dir.join("report.md"), md.as_bytes())?;
            text_page(
                dir,
                &format!("{name}: the paper's heuristic only"),
                &format!(
                    "Stiction, d = {d:.3} %. Recommendation: a = d/2 = {:.4} %, tau = 2 samples, hk = 5 samples, with no predicted figures: {reason}.",
                    hs.a
                ),
                &evidence,
            )?;
            return Ok(none(
                format!("stiction, d = {d:.3}%"),
                Some(d),
                Some(h),
                format!("heuristic only: {reason}"),
                account,
            ));
        }
        Err(NoTune::Unsupported(reason)) => {
            write_json(
                &dir.join("tune.json"),
                &mk_out(
                    "unsupported",
                    Some(reason.clone()),
                    None,
                    vec![],
                    None,
                    false,
                ),
            )?;
            return Err(TuneError::Unsupported {
                file: file.clone(),
                reason,
                evidence,
            });
        }
    };
    // The problem is written first: `knockopt optimize DIR/problem.toml` repeats the search.
    let problem_path = dir.join("problem.toml");
    let toml = toml::to_string(&tp.problem).map_err(|e| crate::error::OutputError::Serialize {
        path: problem_path.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&problem_path, toml.as_bytes())?;
    let cfg = tp.problem.check(&problem_path)?;
    let settings_run = OptimizeSettings {
        costs: s.costs,
        source: problem_path.display().to_string(),
        ..OptimizeSettings::default()
    };
    let optimize_error = |e| TuneError::Optimize {
        path: problem_path.clone(),
        source: e,
    };
    let r = run_optimizer(&cfg, &settings_run).map_err(optimize_error)?;
    let opt_report = r.to_string();
    let _ = writeln!(account, "assumptions:");
    for x in &tp.assumptions {
        let _ = writeln!(account, "  - {x}");
    }
    account.push_str(&opt_report);
    let names = r.write_dir(dir, s.format).map_err(optimize_error)?;
    let _ = writeln!(account, "wrote {} in {}", names.join(", "), dir.display());
    let v = &r.validation;
    let mut settings = Vec::new();
    if let Some(i) = v.heuristic {
        settings.push(setting("heuristic", &v.candidates[i]));
    }
    if let Some(i) = v.knee {
        settings.push(setting("knee", &v.candidates[i]));
    }
    if let Some(i) = r.pick {
        settings.push(setting("pick", &v.candidates[i]));
    }
    // The recommendation: the cost-weighted pick when a quality value (or a reversal
    // budget) is given, else the knee (one rule for problem and data loops).
    let pick = r.recommended().map(|k| {
        let role = match r.rule {
            Rule::CostWeightedPick => "pick",
            Rule::Knee => "knee",
        };
        setting(role, &v.candidates[k])
    });
    let off = v.baseline_reversals_per_hour;
    let mut basis = r.basis();
    if tp
        .assumptions
        .iter()
        .any(|x| x.starts_with("operating point: "))
    {
        basis.push_str("; OP data offset or mean-centred: tuned in deviation variables around a nominal OP (report.md)");
    }
    if r.recommended().is_none() && r.window.problem_reversals == 0 {
        // The model built from the data does not limit-cycle, so no setting can improve on
        // it: the stiction verdict stands and the paper's heuristic is the recommendation.
        basis = "heuristic only: the loop model built from the data shows no knocker-off limit cycle (the data oscillate, the model does not), so the optimiser has nothing to improve on; check the identified process and PI (report.md), or give kc and ti".to_string();
    }
    write_json(
        &dir.join("tune.json"),
        &mk_out(
            "compensate",
            None,
            Some(&tp),
            settings.clone(),
            Some(off),
            pick.is_none(),
        ),
    )?;
    let md = report_md(
        &name,
        &evidence,
        &tp,
        &settings,
        pick.is_none(),
        off,
        &opt_report,
        ext,
    );
    write_atomic(&dir.join("report.md"), md.as_bytes())?;
    Ok(Tuned {
        verdict: match &est.verdict {
            crate::estimate::Verdict::Stiction { d } => format!("stiction, d = {d:.3}%"),
            v => format!("{v:?}"),
        },
        d: est.d,
        heuristic: settings.iter().find(|x| x.role == "heuristic").cloned(),
        process: Some(if tp.process.integrating {
            format!("integrator + dead time {:.3}", tp.process.dead_time)
        } else {
            format!(
                "FOPTD K {:.3}, T {:.3}, dead time {:.3}",
                tp.process.gain, tp.process.time_constant, tp.process.dead_time
            )
        }),
        pick,
        off_reversals: Some(off),
        dir: dir.clone(),
        holdout_seeds: r.optimizer.holdout_seeds.clone(),
        window_samples: Some(r.window.samples),
        model: Some(cfg.clone()),
        basis,
        account,
        truncated_from,
    })
}
/// `report.html` of a tuning run that stopped before the optimiser: the outcome and the
/// estimator's evidence.
fn text_page(
    dir: &std::path::Path,
    title: &str,
    summary: &str,
    evidence: &str,
) -> Result<(), crate::error::OutputError> {
    crate::output::html::write_page(
        &dir.join("report.html"),
        title,
        &crate::output::html::TextPage {
            kind: "text",
            title,
            summary,
            text: evidence,
        },
    )
}

#[allow(clippy::too_many_arguments)]
fn report_md(
    name: &str,
    evidence: &str,
    tp: &TuneProblem,
    settings: &[Setting],
    pick_off: bool,
    off: f64,
    opt_report: &str,
    ext: &str,
) -> String {
    let mut s = format!("# {name}: knocker tuning from plant data\n\n");
    s.push_str("## Recommendation\n\n");
    s.push_str("| setting | a (%) | tau (samples) | hk (samples) | hold-out ISE_knocker/ISE_PI [p10-p90] | hold-out reversals/h [p10-p90] | training ISE ratio | confirmed |\n|---|---|---|---|---|---|---|---|\n");
    for x in settings {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} [{}-{}] | {} [{}-{}] | {} | {} |\n",
            x.role,
            fmt_num(x.a),
            x.tau_samples,
            x.hk_samples,
            fmt_num(x.ise_ratio),
            fmt_num(x.ise_ratio_p10_p90[0]),
            fmt_num(x.ise_ratio_p10_p90[1]),
            fmt_num(x.reversals_per_hour),
            fmt_num(x.reversals_per_hour_p10_p90[0]),
            fmt_num(x.reversals_per_hour_p10_p90[1]),
            fmt_num(x.training_ise_ratio),
            if x.confirmed { "yes" } else { "not confirmed" }
        ));
    }
    s.push_str(&format!(
        "| knocker off | - | - | - | 1 | {} | 1 | - |\n\n",
        fmt_num(off)
    ));
    if pick_off {
        s.push_str("At the given costs no setting on the front is cheaper than leaving the knocker off.\n\n");
    }
    // The table pools the band scenarios; what each setting gives at each band.
    let banded: Vec<&Setting> = settings.iter().filter(|x| !x.by_band.is_empty()).collect();
    if let Some(first) = banded.first() {
        s.push_str("By band scenario (hold-out seeds; ISE ratio, reversals/h): what a setting gives if the band is the estimate times the scale.\n\n| setting |");
        for b in &first.by_band {
            s.push_str(&format!(
                " band x{}{} |",
                fmt_num(b.band_scale),
                if b.asymmetric { " asymmetric" } else { "" }
            ));
        }
        s.push_str(&format!("\n|---|{}\n", "---|".repeat(first.by_band.len())));
        for x in banded {
            s.push_str(&format!("| {} |", x.role));
            for b in &x.by_band {
                s.push_str(&format!(
                    " {}, {} |",
                    fmt_num(b.ise_ratio),
                    fmt_num(b.reversals_per_hour)
                ));
            }
            s.push('\n');
        }
        s.push('\n');
    }
    s.push_str("Predictions are simulated on the model below: searched on the training noise seeds, knee and pick chosen on validation seeds the search never saw, and every figure in this table re-simulated on hold-out seeds that neither saw (ISE ratio pooled over the seeds, mean reversal rate, 10th-90th percentiles of the per-seed figures). They are only as good as the model.\n\n");
    s.push_str("## Assumptions\n\n");
    for x in &tp.assumptions {
        s.push_str(&format!("- {x}\n"));
    }
    s.push_str(&format!(
        "\n## Evidence\n\n```\n{evidence}```\n\n![evidence](estimate.{ext})\n\n## Pareto front\n\n![front](front.{ext})\n\n```\n{opt_report}```\n\nFiles: `problem.toml` (re-run with `knockopt optimize problem.toml`), `front.csv`, `evaluations.csv`, `result.json`, `tune.json`.\n"
    ));
    s
}
