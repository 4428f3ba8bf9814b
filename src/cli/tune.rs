//! `knockopt tune DATA.csv --loop-type T`: estimate stiction from plant data, build the loop
//! problem from the estimate, and search the Pareto front for a wear-aware setting.

use std::path::PathBuf;

use knockopt::optimize::objective::Evaluation;
use knockopt::optimize::search::Pick;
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
    /// Predicted `ISE_knocker / ISE_PI` (mean over the scenarios; < 1 is better).
    pub ise_ratio: f64,
    /// Predicted stem reversals per hour.
    pub reversals_per_hour: f64,
}

fn setting(role: &'static str, e: &Evaluation) -> Setting {
    Setting {
        role,
        a: e.setting.a,
        tau_samples: e.setting.tau,
        hk_samples: e.setting.hk,
        ise_ratio: e.ise_ratio,
        reversals_per_hour: e.reversals_per_hour,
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
    let seeds = super::sweep::parse_seeds(&a.seeds)?;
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
                verdict: reason,
                d: est.d,
                pick: None,
                off_reversals: None,
                heuristic: None,
                process: None,
                dir: dir.clone(),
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
    let mut oa = super::optimize::Args::for_problem(
        problem_path.clone(),
        dir.clone(),
        Some(a.budget),
        a.cost.clone(),
    );
    oa.format = a.format;
    let (oc, ev, r, p, secs) = super::optimize::solve(&oa, &cfg)?;
    let c = super::optimize::costs(&a.cost)?;
    let opt_report =
        super::optimize::report(&problem_path, &cfg, &oc, &ev, &r, &p, &c, secs, false);
    if verbose {
        println!("assumptions:");
        for x in &tp.assumptions {
            println!("  - {x}");
        }
        print!("{opt_report}");
    }
    super::optimize::write_all(
        dir,
        &problem_path,
        &cfg,
        &oc,
        &ev,
        &r,
        &p,
        &c,
        secs,
        a.format.into(),
        verbose,
    )?;
    let mut settings = Vec::new();
    if let Some(i) = r.heuristic {
        settings.push(setting("heuristic", &r.evaluations[i]));
    }
    if let Some(i) = r.knee {
        settings.push(setting("knee", &r.evaluations[i]));
    }
    let pick = match p {
        Pick::Knocker(i) => {
            let s = setting("pick", &r.evaluations[i]);
            settings.push(s.clone());
            Some(s)
        }
        Pick::Off => None,
    };
    let off = ev
        .scenarios
        .iter()
        .map(|s| s.baseline.reversals_per_hour)
        .sum::<f64>()
        / ev.scenarios.len().max(1) as f64;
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
    s.push_str("| setting | a (%) | tau (samples) | hk (samples) | predicted ISE_knocker/ISE_PI | predicted reversals/h |\n|---|---|---|---|---|---|\n");
    for x in settings {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            x.role,
            fmt_num(x.a),
            x.tau_samples,
            x.hk_samples,
            fmt_num(x.ise_ratio),
            fmt_num(x.reversals_per_hour)
        ));
    }
    s.push_str(&format!(
        "| knocker off | - | - | - | 1 | {} |\n\n",
        fmt_num(off)
    ));
    if pick_off {
        s.push_str("At the given costs no setting on the front is cheaper than leaving the knocker off.\n\n");
    }
    s.push_str("Predictions are simulated on the model below, averaged over the scenarios; they are only as good as the model.\n\n");
    s.push_str("## Assumptions\n\n");
    for x in &tp.assumptions {
        s.push_str(&format!("- {x}\n"));
    }
    s.push_str(&format!(
        "\n## Evidence\n\n```\n{evidence}```\n\n![evidence](estimate.{ext})\n\n## Pareto front\n\n![front](front.{ext})\n\n```\n{opt_report}```\n\nFiles: `problem.toml` (re-run with `knockopt optimize problem.toml`), `front.csv`, `evaluations.csv`, `result.json`, `tune.json`.\n"
    ));
    s
}
