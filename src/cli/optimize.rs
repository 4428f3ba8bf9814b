//! `knockopt optimize FILE`.

use std::path::PathBuf;

use knockopt::optimize::RawOptimize;
use knockopt::optimize::run::{OptimizeRun, OptimizeSettings, run_with_progress};
use knockopt::problem::{QpModel, SearchPhase, load};

use super::common::{CostArgs, PlotFormat, flag, flag_error, progress_bar};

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
    /// Noise seeds of the training scenarios (the search sees only these): `A..B`, `A..=B`
    /// or a list. Default: 4 seeds from the problem's seed on.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Noise seeds of the validation scenarios (disjoint from the training seeds); default
    /// the 16 seeds above the largest training seed.
    #[arg(long)]
    pub validation_seeds: Option<String>,
    /// Knocker-off limit-cycle periods the scored window must hold (the run is lengthened
    /// to reach them; 0 keeps the problem's duration). Default 30.
    #[arg(long)]
    pub min_periods: Option<f64>,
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
    pub format: PlotFormat,
    /// Print every front member (default: at most 25 rows).
    #[arg(long)]
    pub full: bool,
    /// Search phases that run, e.g. `brent,qp` (of brent, qp, refine, fit; default all): a
    /// round phase left out gives its budget to the others; without fit the gp surrogates
    /// keep their starting hyperparameters (ablation).
    #[arg(long, value_name = "LIST")]
    pub phases: Option<String>,
    /// Where the qp phase's steps come from: gp (Gaussian-process surrogates, the default),
    /// quadratic (least-squares local quadratics) or random (no model, the peer).
    #[arg(long, value_name = "MODEL")]
    pub qp_model: Option<String>,
    /// Also enumerate every (tau, hk) pair of the box x this many log-spaced amplitudes on
    /// the training scenarios and print the front's log-ISE hypervolume gap to it (2-1000;
    /// at most 200,000 evaluations in all; 145 pairs x 200 take about 20 s here)
    #[arg(long, value_name = "N")]
    pub reference_amplitudes: Option<usize>,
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

/// The command line's overrides of the problem's `[optimize]` section.
fn overrides(a: &Args) -> Result<RawOptimize, String> {
    let mut raw = RawOptimize {
        budget: a.budget,
        seed: a.seed,
        a_min: a.a_min,
        a_max: a.a_max,
        max_energy: a.max_energy,
        max_reversals_per_hour: a.max_reversals_per_hour,
        tau_max: a.tau_max,
        hk_max: a.hk_max,
        min_periods: a.min_periods,
        ..RawOptimize::default()
    };
    if let Some(s) = &a.seeds {
        raw.seeds = Some(knockopt::sweep::parse_seeds(s).map_err(flag)?);
    }
    if let Some(s) = &a.validation_seeds {
        raw.validation_seeds = Some(knockopt::sweep::parse_seeds(s).map_err(|mut e| {
            e.field = "validation_seeds".into();
            flag(e)
        })?);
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
                Some(("seeds", v)) => {
                    raw.seeds = Some(knockopt::sweep::parse_seeds(v).map_err(flag)?)
                }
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
    if let Some(p) = &a.phases {
        let mut v = Vec::new();
        for t in p
            .split(',')
            .map(str::trim)
            .filter(|t| !t.is_empty() && *t != "none")
        {
            v.push(SearchPhase::parse(t).ok_or_else(|| {
                let removed = if matches!(t, "nelder-mead" | "nelder_mead") {
                    " (the Nelder-Mead phase was removed: it added nothing measurable to the search, README 'Quality of the search'; Nelder-Mead still fits the gp surrogates, the phase fit)"
                } else {
                    ""
                };
                let allowed: Vec<&str> = SearchPhase::ALL.iter().map(|p| p.name()).collect();
                format!(
                    "--phases: '{t}' is not a phase{removed}; allowed: {} (comma-separated), or none",
                    allowed.join(", ")
                )
            })?);
        }
        raw.phases = Some(v);
    }
    if let Some(m) = &a.qp_model {
        raw.qp_model = Some(QpModel::parse(m).ok_or_else(|| {
            let allowed: Vec<&str> = QpModel::ALL.iter().map(|p| p.name()).collect();
            format!(
                "--qp-model: '{}' is not a model; allowed: {}",
                m.trim(),
                allowed.join(", ")
            )
        })?);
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
    Ok(raw)
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let cfg = load(&a.file).map_err(|e| e.to_string())?;
    let s = OptimizeSettings {
        overrides: overrides(&a)?,
        costs: a.cost.costs(),
        time_limit: a.time_limit,
        reference_amplitudes: a.reference_amplitudes,
        source: a.file.display().to_string(),
        ..OptimizeSettings::default()
    };
    let budget = s.check(&cfg).map_err(|e| flag_error(&a.file, e))?.budget;
    // Before the search, not after it.
    knockopt::output::check_dir(&a.out).map_err(|e| e.to_string())?;
    let pb = progress_bar(budget as u64, "evaluations");
    let r = run_with_progress(&cfg, &s, &|n| pb.set_position(n as u64));
    pb.finish_and_clear();
    let mut r: OptimizeRun = r.map_err(|e| flag_error(&a.file, e))?;
    r.full = a.full;
    print!("{r}");
    let names = r
        .write_dir(&a.out, a.format.into())
        .map_err(|e| e.to_string())?;
    println!("wrote {} in {}", names.join(", "), a.out.display());
    Ok(())
}
