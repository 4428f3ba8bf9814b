//! `knockopt tune DATA.csv --loop-type T`: estimate stiction from plant data, build the loop
//! problem from the estimate, and search the Pareto front for a wear-aware setting.

use std::path::PathBuf;

use knockopt::optimize::run::{OptimizeSettings, run as run_optimizer};
use knockopt::optimize::validate::Candidate;
use knockopt::problem::Action;
use knockopt::report::figures::{estimate_figure, fmt_num};
use knockopt::report::{plot, write_atomic, write_json};
use knockopt::tune::{NoTune, TuneOptions, TuneProblem, build_problem};
use serde::Serialize;

use super::estimate::{DataArgs, describe};

/// Controller action option.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ActionArg {
    /// Output rises when the PV falls below the set point.
    Reverse,
    /// Output rises when the PV rises above the set point.
    Direct,
}

/// Arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub data: DataArgs,
    /// PI gain magnitude (% of span per PV unit); with --ti. Default: identified from the data.
    #[arg(long)]
    pub kc: Option<f64>,
    /// PI integral time (time units of the data); with --kc.
    #[arg(long)]
    pub ti: Option<f64>,
    /// Controller action (default: from the identified controller, or the process gain sign).
    #[arg(long, value_enum)]
    pub action: Option<ActionArg>,
    /// Optimiser evaluation budget.
    #[arg(long, default_value_t = 300)]
    pub budget: usize,
    /// Noise seeds of the scenarios (`A..B`, `A..=B` or a list).
    #[arg(long, default_value = "0..3")]
    pub seeds: String,
    #[command(flatten)]
    pub cost: super::optimize::CostArgs,
    /// Output directory: report.md, tune.json, problem.toml, estimate and front plots.
    #[arg(long, default_value = "tune-out")]
    pub out: PathBuf,
    /// Plot format.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: super::sweep::PlotFormat,
}

/// One recommended setting in the JSON and the report.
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
    }
}

/// The JSON document of `knockopt tune` (`tune.json`).
#[derive(Debug, Serialize)]
pub struct TuneOut<'a> {
    /// Software.
    pub software: String,
    /// Data file.
    pub data: String,
    /// The estimate.
    pub estimate: &'a knockopt::estimate::Estimate,
    /// "compensate", "no_compensation" or "unsupported".
    pub outcome: &'static str,
    /// Why there is no setting (no compensation / unsupported).
    pub reason: Option<String>,
    /// The built problem and its assumptions.
    pub tuning: Option<&'a TuneProblem>,
    /// Heuristic, knee and pick.
    pub settings: Vec<Setting>,
    /// Whether the knocker-off loop is the cost-weighted pick.
    pub pick_is_off: bool,
    /// Knocker-off stem reversals per hour (mean over scenarios).
    pub knocker_off_reversals_per_hour: Option<f64>,
}

/// The outcome of tuning one data file (also used by `batch`).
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
    /// What the recommendation rests on: "validated ...", "heuristic only: ..." or
    /// "none: ...".
    pub basis: String,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let t = tune(&a, true)?;
    println!(
        "wrote report.md, tune.json and plots in {}",
        t.dir.display()
    );
    Ok(())
}

/// Tune one data file into `a.out`; `verbose` prints the evidence and the optimiser report.
pub fn tune(a: &Args, verbose: bool) -> Result<Tuned, String> {
    let (data, est) = a.data.run()?;
    let dir = &a.out;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let evidence = describe(&a.data.file, &data, &est);
    if verbose {
        print!("{evidence}");
    }
    let name = a
        .data
        .file
        .file_stem()
        .map_or("loop".into(), |s| s.to_string_lossy().to_string());
    let ext = super::sweep::PlotFormat::ext(a.format);
    plot::save(
        &estimate_figure(&data, &est, &name),
        &dir.join(format!("estimate.{ext}")),
    )
    .map_err(|e| e.to_string())?;
    let seeds = knockopt::sweep::parse_seeds(&a.seeds)?;
    let opts = TuneOptions {
        kc: a.kc,
        ti: a.ti,
        action: a.action.map(|x| match x {
            ActionArg::Reverse => Action::Reverse,
            ActionArg::Direct => Action::Direct,
        }),
        budget: a.budget,
        seeds,
        name: name.clone(),
    };
    if let Some(k) = a.kc
        && !(k.is_finite() && k > 0.0)
    {
        return Err(format!("--kc must be a finite gain > 0, got {k}"));
    }
    if let Some(t) = a.ti
        && !(t.is_finite() && t > 0.0)
    {
        return Err(format!("--ti must be a finite time > 0, got {t}"));
    }
    let mk_out = |outcome, reason: Option<String>, tuning, settings, off, pick_off| TuneOut {
        software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
        data: a.data.file.display().to_string(),
        estimate: &est,
        outcome,
        reason,
        tuning,
        settings,
        pick_is_off: pick_off,
        knocker_off_reversals_per_hour: off,
    };
    let tp = match build_problem(&data, &est, &opts) {
        Ok(tp) => tp,
        Err(NoTune::NoCompensation(reason)) => {
            if verbose {
                println!("recommendation: {reason}");
            }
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
            )
            .map_err(|e| e.to_string())?;
            let md = format!(
                "# {name}: no compensation\n\n{reason}.\n\n## Evidence\n\n```\n{evidence}```\n\n![evidence](estimate.{ext})\n"
            );
            write_atomic(&dir.join("report.md"), md.as_bytes()).map_err(|e| e.to_string())?;
            return Ok(Tuned {
                verdict: reason.clone(),
                d: est.d,
                pick: None,
                off_reversals: None,
                heuristic: None,
                process: None,
                dir: dir.clone(),
                holdout_seeds: Vec::new(),
                window_samples: None,
                basis: format!("none: {reason}"),
            });
        }
        Err(NoTune::HeuristicOnly { d, reason }) => {
            let hs = knockopt::heuristic::paper_setting(d);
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
            };
            if verbose {
                println!(
                    "recommendation: the paper's heuristic a = {:.4}%, tau = 2 samples, hk = 5 samples (no figures: {reason})",
                    hs.a
                );
            }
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
            )
            .map_err(|e| e.to_string())?;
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
            write_atomic(&dir.join("report.md"), md.as_bytes()).map_err(|e| e.to_string())?;
            return Ok(Tuned {
                verdict: format!("stiction, d = {d:.3}%"),
                d: Some(d),
                pick: None,
                off_reversals: None,
                heuristic: Some(h),
                process: None,
                dir: dir.clone(),
                holdout_seeds: Vec::new(),
                window_samples: None,
                basis: format!("heuristic only: {reason}"),
            });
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
            )
            .map_err(|e| e.to_string())?;
            return Err(format!("{}: {reason}", a.data.file.display()));
        }
    };
    // The problem is written first: `knockopt optimize DIR/problem.toml` repeats the search.
    let problem_path = dir.join("problem.toml");
    let toml = toml::to_string(&tp.problem).map_err(|e| format!("problem.toml: {e}"))?;
    write_atomic(&problem_path, toml.as_bytes()).map_err(|e| e.to_string())?;
    let cfg = tp
        .problem
        .check(&problem_path)
        .map_err(|e| format!("the problem built from the data is not valid: {e}"))?;
    let settings_run = OptimizeSettings {
        costs: super::optimize::costs(&a.cost),
        source: problem_path.display().to_string(),
        ..OptimizeSettings::default()
    };
    let r = run_optimizer(&cfg, &settings_run)
        .map_err(|e| super::optimize::flag_error(&problem_path, e))?;
    let opt_report = r.to_string();
    if verbose {
        println!("assumptions:");
        for x in &tp.assumptions {
            println!("  - {x}");
        }
        print!("{opt_report}");
    }
    let names = r
        .write_dir(dir, a.format.into())
        .map_err(|e| e.to_string())?;
    if verbose {
        println!("wrote {} in {}", names.join(", "), dir.display());
    }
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
            knockopt::optimize::run::Rule::CostWeightedPick => "pick",
            knockopt::optimize::run::Rule::Knee => "knee",
        };
        setting(role, &v.candidates[k])
    });
    let off = v.baseline_reversals_per_hour;
    let mut basis = run_basis(&r);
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
    )
    .map_err(|e| e.to_string())?;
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
    write_atomic(&dir.join("report.md"), md.as_bytes()).map_err(|e| e.to_string())?;
    Ok(Tuned {
        verdict: match &est.verdict {
            knockopt::estimate::Verdict::Stiction { d } => format!("stiction, d = {d:.3}%"),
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
        basis,
    })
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

/// What a run's recommendation rests on, for summaries.
pub fn run_basis(r: &knockopt::optimize::run::OptimizeRun) -> String {
    use knockopt::optimize::run::Rule;
    match (r.recommended(), r.rule) {
        (Some(_), Rule::CostWeightedPick) => format!(
            "validated: cost-weighted pick, figures on {} hold-out seeds",
            r.optimizer.holdout_seeds.len()
        ),
        (Some(_), Rule::Knee) => format!(
            "validated: knee (no quality value given), figures on {} hold-out seeds",
            r.optimizer.holdout_seeds.len()
        ),
        (None, _) if r.validation.front.is_empty() => format!(
            "none: no setting beats the knocker-off loop on validation{}",
            if r.window.problem_reversals == 0 {
                " (the loop model shows no knocker-off limit cycle)"
            } else {
                ""
            }
        ),
        (None, _) => {
            "none: knocker off is cheaper than every validated setting at the given costs".into()
        }
    }
}
