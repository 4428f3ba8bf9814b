//! `knockopt optimize FILE`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use knockopt::optimize::objective::{Evaluation, Evaluator, Status};
use knockopt::optimize::search::{
    Costs, Pick, SearchOptions, SearchResult, hourly_cost, optimize, pick,
};
use knockopt::optimize::{OptimizeConfig, RawOptimize};
use knockopt::problem::{LoopConfig, load};
use knockopt::report::figures::front_figure;
use knockopt::report::plot::save;
use knockopt::report::{write_atomic, write_json};
use serde::Serialize;

/// Arguments (each overrides the problem file's `[optimize]` section).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Problem file (TOML).
    pub file: PathBuf,
    /// Evaluation budget (settings scored on every scenario).
    #[arg(long)]
    pub budget: Option<usize>,
    /// Seed of the optimiser.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Noise seeds of the scenarios: `A..B`, `A..=B` or a list.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Band scale factors of the scenarios, e.g. `0.8,1,1.2`.
    #[arg(long)]
    pub band_scale: Option<String>,
    /// Add the asymmetric-valve scenario (eq 4, d_down = 0.9 d).
    #[arg(long)]
    pub asymmetric: bool,
    /// All scenario options at once, e.g. `seeds=0..4;band=0.8,1,1.2;asymmetric`
    /// (the same as --seeds, --band-scale and --asymmetric).
    #[arg(long, value_name = "SPEC")]
    pub scenarios: Option<String>,
    /// Smallest amplitude (%).
    #[arg(long)]
    pub a_min: Option<f64>,
    /// Largest amplitude (%).
    #[arg(long)]
    pub a_max: Option<f64>,
    /// Largest pulse width (samples).
    #[arg(long)]
    pub tau_max: Option<u32>,
    /// Largest period (samples).
    #[arg(long)]
    pub hk_max: Option<u32>,
    /// Largest pulse energy a·tau (% x time units).
    #[arg(long)]
    pub max_energy: Option<f64>,
    /// Largest acceptable reversal rate (per hour): settings above it are infeasible.
    #[arg(long)]
    pub max_reversals_per_hour: Option<f64>,
    /// Hypervolume reference point `ise_ratio,reversals_per_hour,energy`.
    #[arg(long, value_name = "I,R,E")]
    pub reference: Option<String>,
    #[command(flatten)]
    pub cost: CostArgs,
    /// Stop starting new batches after this many seconds (results then depend on speed).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Output directory: front.csv, evaluations.csv, result.json, front plot.
    #[arg(long, default_value = "optimize-out")]
    pub out: PathBuf,
    /// Plot format.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: super::sweep::PlotFormat,
    /// Print every front member (default: at most 25 rows).
    #[arg(long)]
    pub full: bool,
}

/// The cost options of the cost-weighted pick (shared by optimize, tune and batch).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CostArgs {
    /// Cost of 1000 stem reversals (currency), for the cost-weighted pick.
    #[arg(long, default_value_t = 0.0)]
    pub cost_per_1000_reversals: f64,
    /// Cost per hour of the knocker-off output variability (currency per hour); a setting
    /// costs this times its ISE ratio.
    #[arg(long)]
    pub variability_cost: Option<f64>,
    /// Instead of costs: pick the best ISE ratio within this reversal rate (per hour).
    #[arg(long)]
    pub reversal_budget: Option<f64>,
}

impl Args {
    /// Options for `file` with the file's own `[optimize]` section, the given budget and
    /// costs, writing to `out` (used by `tune` and `batch`).
    pub fn for_problem(file: PathBuf, out: PathBuf, budget: Option<usize>, cost: CostArgs) -> Self {
        Args {
            file,
            budget,
            seed: None,
            seeds: None,
            band_scale: None,
            asymmetric: false,
            scenarios: None,
            a_min: None,
            a_max: None,
            tau_max: None,
            hk_max: None,
            max_energy: None,
            max_reversals_per_hour: None,
            reference: None,
            cost,
            time_limit: None,
            out,
            format: super::sweep::PlotFormat::Svg,
            full: false,
        }
    }
}

fn parse_list(s: &str, what: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("{what}: '{t}' is not a finite number"))
        })
        .collect()
}

/// The file's `[optimize]` with the command line's overrides, checked.
pub fn config(a: &Args, cfg: &LoopConfig) -> Result<OptimizeConfig, String> {
    let mut raw: RawOptimize = cfg.optimize.clone().unwrap_or_default();
    if let Some(v) = a.budget {
        raw.budget = Some(v);
    }
    if let Some(v) = a.seed {
        raw.seed = Some(v);
    }
    if let Some(s) = &a.seeds {
        raw.seeds = Some(super::sweep::parse_seeds(s)?);
    }
    if let Some(s) = &a.band_scale {
        raw.band_scale = Some(parse_list(s, "--band-scale")?);
    }
    if a.asymmetric {
        raw.asymmetric = Some(true);
    }
    if let Some(spec) = &a.scenarios {
        for part in spec.split(';').map(str::trim).filter(|p| !p.is_empty()) {
            match part.split_once('=') {
                Some(("seeds", v)) => raw.seeds = Some(super::sweep::parse_seeds(v)?),
                Some(("band", v)) => raw.band_scale = Some(parse_list(v, "--scenarios band")?),
                None if part == "asymmetric" => raw.asymmetric = Some(true),
                _ => {
                    return Err(format!(
                        "--scenarios: '{part}' is not one of seeds=A..B, band=k1,k2,..., asymmetric (separated by ';')"
                    ));
                }
            }
        }
    }
    for (dst, src) in [
        (&mut raw.a_min, a.a_min),
        (&mut raw.a_max, a.a_max),
        (&mut raw.max_energy, a.max_energy),
        (&mut raw.max_reversals_per_hour, a.max_reversals_per_hour),
    ] {
        if src.is_some() {
            *dst = src;
        }
    }
    if a.tau_max.is_some() {
        raw.tau_max = a.tau_max;
    }
    if a.hk_max.is_some() {
        raw.hk_max = a.hk_max;
    }
    if let Some(r) = &a.reference {
        let v = parse_list(r, "--reference")?;
        if v.len() != 3 {
            return Err(format!(
                "--reference takes three numbers ise_ratio,reversals_per_hour,energy, got '{r}'"
            ));
        }
        raw.reference = Some([v[0], v[1], v[2]]);
    }
    OptimizeConfig::check(&raw, cfg).map_err(|issues| {
        let lines: Vec<String> = issues.iter().map(|i| i.to_string()).collect();
        format!(
            "{}: invalid optimiser settings:\n{}",
            a.file.display(),
            lines.join("\n")
        )
    })
}

/// The cost options, checked.
pub fn costs(a: &CostArgs) -> Result<Costs, String> {
    if !a.cost_per_1000_reversals.is_finite() || a.cost_per_1000_reversals < 0.0 {
        return Err(format!(
            "--cost-per-1000-reversals must be a finite number >= 0, got {}",
            a.cost_per_1000_reversals
        ));
    }
    if let Some(v) = a.variability_cost
        && (!v.is_finite() || v < 0.0)
    {
        return Err(format!(
            "--variability-cost must be a finite number >= 0, got {v}"
        ));
    }
    if let Some(v) = a.reversal_budget
        && (!v.is_finite() || v < 0.0)
    {
        return Err(format!(
            "--reversal-budget must be a finite rate >= 0, got {v}"
        ));
    }
    Ok(Costs {
        per_1000_reversals: a.cost_per_1000_reversals,
        variability_per_hour: a.variability_cost,
        max_reversals_per_hour: a.reversal_budget,
    })
}

/// Marks of the notable evaluations: index -> labels.
fn marks(r: &SearchResult, p: &Pick) -> Vec<(usize, String)> {
    let mut m = Vec::new();
    if let Some(i) = r.heuristic {
        m.push((i, "paper heuristic".to_string()));
    }
    if let Some(i) = r.hagglund {
        m.push((i, "Hägglund defaults".to_string()));
    }
    if let Some(i) = r.knee {
        m.push((i, "knee".to_string()));
    }
    if let Pick::Knocker(i) = p {
        m.push((*i, "cost-weighted pick".to_string()));
    }
    m
}

fn csv(evs: &[&Evaluation], h: f64) -> String {
    let mut s = String::from(
        "index,a,tau_samples,hk_samples,tau,hk,ise_ratio,ise_reduction,reversals_per_hour,travel_per_hour,energy,saturated_fraction,status\n",
    );
    for e in evs {
        let st = match &e.status {
            Status::Ok => "ok".to_string(),
            Status::Diverged(m) => format!("diverged: {}", m.replace(',', ";")),
            Status::Saturated => "saturated".into(),
            Status::OverWearLimit => "over wear limit".into(),
        };
        let num = |x: f64| {
            if x == f64::MAX {
                String::new()
            } else {
                x.to_string()
            }
        };
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            e.index,
            e.setting.a,
            e.setting.tau,
            e.setting.hk,
            e.setting.tau as f64 * h,
            e.setting.hk as f64 * h,
            num(e.ise_ratio),
            num(1.0 / e.ise_ratio),
            num(e.reversals_per_hour),
            num(e.travel_per_hour),
            e.energy,
            e.saturated_fraction,
            st
        );
    }
    s
}

#[derive(Serialize)]
struct Output<'a> {
    software: String,
    problem: String,
    loop_name: &'a str,
    time_unit: &'a str,
    h: f64,
    optimizer: &'a OptimizeConfig,
    scenarios: Vec<ScenarioOut>,
    costs: Costs,
    result: &'a SearchResult,
    pick: &'a Pick,
    seconds: f64,
}

#[derive(Serialize)]
struct ScenarioOut {
    label: String,
    seed: u64,
    band_scale: f64,
    asymmetric: bool,
    knocker_off_ise: f64,
    knocker_off_reversals_per_hour: f64,
}

/// Run the optimisation for a loop and return (config, result, pick, seconds).
pub fn solve(
    a: &Args,
    cfg: &LoopConfig,
) -> Result<(OptimizeConfig, Evaluator, SearchResult, Pick, f64), String> {
    let oc = config(a, cfg)?;
    let c = costs(&a.cost)?;
    if let Some(t) = a.time_limit
        && (!t.is_finite() || t <= 0.0)
    {
        return Err(format!(
            "--time-limit must be a finite number of seconds > 0, got {t}"
        ));
    }
    let t0 = std::time::Instant::now();
    let ev = Evaluator::new(cfg, &oc).map_err(|e| format!("knocker-off loop: {e}"))?;
    let pb = super::sweep::progress_bar(oc.budget as u64, "evaluations");
    let r = optimize(
        &ev,
        &SearchOptions {
            time_limit: a.time_limit.map(Duration::from_secs_f64),
            progress: &|n| pb.set_position(n as u64),
        },
    );
    pb.finish_and_clear();
    let p = pick(&r, &c);
    Ok((oc, ev, r, p, t0.elapsed().as_secs_f64()))
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let cfg = load(&a.file).map_err(|e| e.to_string())?;
    let (oc, ev, r, p, secs) = solve(&a, &cfg)?;
    let c = costs(&a.cost)?;
    print!(
        "{}",
        report(&a.file, &cfg, &oc, &ev, &r, &p, &c, secs, a.full)
    );
    write_all(
        &a.out,
        &a.file,
        &cfg,
        &oc,
        &ev,
        &r,
        &p,
        &c,
        secs,
        a.format.into(),
        true,
    )?;
    Ok(())
}

/// The printed report.
#[allow(clippy::too_many_arguments)]
pub fn report(
    file: &Path,
    cfg: &LoopConfig,
    oc: &OptimizeConfig,
    ev: &Evaluator,
    r: &SearchResult,
    p: &Pick,
    c: &Costs,
    secs: f64,
    full: bool,
) -> String {
    let u = cfg.timing.time_unit.name();
    let h = cfg.timing.h;
    let mut s = format!(
        "optimize {} ({}): {} evaluations on {} scenario(s) in {:.2} s{}\n",
        cfg.name,
        file.display(),
        r.evaluations.len(),
        ev.scenarios.len(),
        secs,
        if r.timed_out {
            " (stopped by --time-limit)"
        } else {
            ""
        }
    );
    s += &format!(
        "box: a in [{:.4}, {:.4}] %, tau in [{}, {}], hk in [{}, {}] samples (h = {h} {u}){}{}\n",
        oc.a_min,
        oc.a_max,
        oc.tau_min,
        oc.tau_max,
        oc.hk_min,
        oc.hk_max,
        oc.max_energy
            .map_or(String::new(), |e| format!(", a·tau <= {e}")),
        oc.max_reversals_per_hour
            .map_or(String::new(), |e| format!(", reversals <= {e}/h"))
    );
    s += &format!(
        "front: {} settings, hypervolume {:.6e} against reference (ISE ratio {}, {} reversals/h, energy {})\n",
        r.front.len(),
        r.hypervolume,
        r.reference[0],
        r.reference[1],
        r.reference[2]
    );
    let infeasible = r
        .evaluations
        .iter()
        .filter(|e| e.status != Status::Ok)
        .count();
    if infeasible > 0 {
        s += &format!(
            "{infeasible} evaluation(s) infeasible (diverged, saturated or over the wear limit): see evaluations.csv\n"
        );
    }
    let ms = marks(r, p);
    s += &format!(
        "\n{:<5} {:>10} {:>10} {:>12} {:>12} {:>10} {:>9} {:>8} {:>8}  {}\n",
        "",
        "ISE ratio",
        "reduction",
        "reversals/h",
        "travel %/h",
        "a·tau",
        "a %",
        "tau",
        "hk",
        "marks"
    );
    let row = |e: &Evaluation, tag: &str| {
        let labels: Vec<&str> = ms
            .iter()
            .filter(|(i, _)| *i == e.index)
            .map(|(_, l)| l.as_str())
            .collect();
        format!(
            "{:<5} {:>10.4} {:>10.2} {:>12.1} {:>12.1} {:>10.4} {:>9.4} {:>8} {:>8}  {}\n",
            tag,
            e.ise_ratio,
            1.0 / e.ise_ratio,
            e.reversals_per_hour,
            e.travel_per_hour,
            e.energy,
            e.setting.a,
            format!("{}{u}", fmt(e.setting.tau as f64 * h)),
            format!("{}{u}", fmt(e.setting.hk as f64 * h)),
            labels.join(", ")
        )
    };
    let limit = if full { usize::MAX } else { 25 };
    let n = r.front.len();
    let shown: Vec<usize> = if n <= limit {
        r.front.clone()
    } else {
        // An even spread along the front, always including the marked members.
        let mut v: Vec<usize> = (0..limit)
            .map(|k| r.front[k * (n - 1) / (limit - 1)])
            .collect();
        for (i, _) in &ms {
            if r.front.contains(i) && !v.contains(i) {
                v.push(*i);
            }
        }
        v.sort_by(|a, b| {
            r.evaluations[*a]
                .ise_ratio
                .total_cmp(&r.evaluations[*b].ise_ratio)
        });
        v
    };
    for i in &shown {
        s += &row(&r.evaluations[*i], "front");
    }
    if shown.len() < n {
        s += &format!(
            "... {} of {} front members shown (--full for all)\n",
            shown.len(),
            n
        );
    }
    for (i, l) in &ms {
        if !r.front.contains(i) {
            s += &row(&r.evaluations[*i], "dom.");
            s += &format!("      ^ {l} is dominated by the front\n");
        }
    }
    s += &format!(
        "{:<5} {:>10.4} {:>10.2} {:>12.1} {:>12} {:>10} {:>9} {:>8} {:>8}  knocker off\n",
        "off", 1.0, 1.0, r.baseline_reversals_per_hour, "-", 0, "-", "-", "-"
    );
    s += "\n";
    match p {
        Pick::Knocker(i) => {
            let e = &r.evaluations[*i];
            s += &format!(
                "cost-weighted pick: a = {:.4}%, tau = {} samples ({} {u}), hk = {} samples ({} {u}): ISE reduction {:.2}, {:.0} reversals/h",
                e.setting.a,
                e.setting.tau,
                fmt(e.setting.tau as f64 * h),
                e.setting.hk,
                fmt(e.setting.hk as f64 * h),
                1.0 / e.ise_ratio,
                e.reversals_per_hour
            );
            if c.max_reversals_per_hour.is_none() {
                s += &format!(", cost {:.4}/h", hourly_cost(e, c));
            }
            s += "\n";
        }
        Pick::Off => {
            s += "cost-weighted pick: no knocker (every front setting costs more than it saves under the given costs)\n"
        }
    }
    if c.variability_per_hour.is_none() && c.max_reversals_per_hour.is_none() {
        s += "  (no --variability-cost or --reversal-budget given: the pick minimises wear cost alone; give the value of quality to trade)\n";
    }
    s
}

fn fmt(x: f64) -> String {
    knockopt::report::figures::fmt_num(x)
}

/// Write every output of an optimisation into `dir` (`verbose`: say so on stdout).
#[allow(clippy::too_many_arguments)]
pub fn write_all(
    dir: &Path,
    file: &Path,
    cfg: &LoopConfig,
    oc: &OptimizeConfig,
    ev: &Evaluator,
    r: &SearchResult,
    p: &Pick,
    c: &Costs,
    secs: f64,
    fmt: knockopt::report::plot::Format,
    verbose: bool,
) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let h = cfg.timing.h;
    let front: Vec<&Evaluation> = r.front.iter().map(|&i| &r.evaluations[i]).collect();
    let all: Vec<&Evaluation> = r.evaluations.iter().collect();
    let w = |name: &str, text: String| {
        write_atomic(&dir.join(name), text.as_bytes()).map_err(|e| e.to_string())
    };
    w("front.csv", csv(&front, h))?;
    w("evaluations.csv", csv(&all, h))?;
    let out = Output {
        software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
        problem: file.display().to_string(),
        loop_name: &cfg.name,
        time_unit: cfg.timing.time_unit.name(),
        h,
        optimizer: oc,
        scenarios: ev
            .scenarios
            .iter()
            .map(|s| ScenarioOut {
                label: s.label.clone(),
                seed: s.seed,
                band_scale: s.band_scale,
                asymmetric: s.asymmetric,
                knocker_off_ise: s.baseline.ise,
                knocker_off_reversals_per_hour: s.baseline.reversals_per_hour,
            })
            .collect(),
        costs: *c,
        result: r,
        pick: p,
        seconds: secs,
    };
    write_json(&dir.join("result.json"), &out).map_err(|e| e.to_string())?;
    let ext = fmt.ext();
    let fig = front_figure(r, &cfg.name, cfg.timing.time_unit.name(), &marks(r, p));
    save(&fig, &dir.join(format!("front.{ext}"))).map_err(|e| e.to_string())?;
    if verbose {
        println!(
            "wrote front.csv, evaluations.csv, result.json, front.{ext} in {}",
            dir.display()
        );
    }
    Ok(())
}
