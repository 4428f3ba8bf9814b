//! `knockopt demo`: the whole framework on a bundled level loop, in seconds.

use std::path::{Path, PathBuf};

use knockopt::estimate::shape::LoopType;
use knockopt::estimate::workflow::DataSettings;
use knockopt::metrics::evaluate;
use knockopt::optimize::search::Costs;
use knockopt::output::write_atomic;
use knockopt::problem::{KnockerSetting, ProblemFile};
use knockopt::sim::figure::trace_csv;
use knockopt::sim::{Exogenous, Trace, rollout};
use knockopt::tune::TuneSettings;

use super::common::tune_error;

/// The bundled plant: the paper's level pilot plant with a 6% band.
const PLANT: &str = include_str!("../../problems/level-d6.toml");

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "knockopt-demo")]
    pub out: PathBuf,
    /// Optimiser budget.
    #[arg(long, default_value_t = 300)]
    pub budget: usize,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("{}: cannot create: {e}", a.out.display()))?;
    // 1. "Plant data": two hours of the sticky loop, knocker off, as a historian would have it.
    let src = Path::new("problems/level-d6.toml (bundled)");
    let mut raw = ProblemFile::from_toml(PLANT, src).map_err(|e| e.to_string())?;
    raw.knocker = None;
    raw.timing.duration = 7200.0;
    raw.timing.knocker_on = 7000.0;
    let cfg = raw.check(src).map_err(|e| e.to_string())?;
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).map_err(|e| e.to_string())?;
    let csv = a.out.join("plant-data.csv");
    write_atomic(&csv, trace_csv(&tr).as_bytes()).map_err(|e| e.to_string())?;
    println!(
        "knockopt demo: level loop (K = -4.5, T = 80 s, PI Kc = 0.88, Ti = 72.46 s, true band 6%),\n\
         2 h of knocker-off data at h = 0.5 s in {}\n",
        csv.display()
    );
    // 2-3. Estimate, build the loop from the estimate, optimise: `knockopt tune`.
    let ts = TuneSettings {
        data: DataSettings {
            loop_type: LoopType::Level,
            ..DataSettings::new(&csv)
        },
        costs: Costs {
            per_1000_reversals: 0.5,
            variability_per_hour: Some(10.0),
            max_reversals_per_hour: None,
        },
        budget: a.budget,
        out: a.out.clone(),
        ..TuneSettings::new(&csv)
    };
    println!(
        "$ knockopt tune {} --loop-type level --variability-cost 10 --cost-per-1000-reversals 0.5\n",
        csv.display()
    );
    let t = knockopt::tune::run(&ts).map_err(tune_error)?;
    print!("{t}");
    // 4. The check a simulation allows and a plant does not: the pick on the true loop.
    let true_cfg = ProblemFile::from_toml(PLANT, src)
        .and_then(|p| p.check(src))
        .map_err(|e| e.to_string())?;
    if let Some(p) = &t.pick {
        let s = KnockerSetting {
            a: p.a,
            tau: p.tau_samples,
            hk: p.hk_samples,
        };
        // The true loop on the optimiser's scored window: on the same hold-out seeds as the
        // prediction (the gap is model error: estimated band, FOPTD fit, identified PI), and
        // on the true loop's own single seed (the further gap is the noise of one window).
        let mut tw = true_cfg.clone();
        if let Some(n) = t.window_samples {
            tw.timing.n_steps = tw.timing.k_score + n;
        }
        let (mut ik, mut ib, mut rev) = (0.0, 0.0, 0.0);
        for &seed in &t.holdout_seeds {
            let c =
                evaluate(&tw, &Exogenous::new(&tw, seed), Some(s)).map_err(|e| e.to_string())?;
            ik += c.knocker.ise;
            ib += c.baseline.ise;
            rev += c.knocker.reversals_per_hour;
        }
        let n = t.holdout_seeds.len().max(1) as f64;
        let (true_ise, true_rev) = (ik / ib, rev / n);
        let one =
            evaluate(&tw, &Exogenous::new(&tw, tw.seed), Some(s)).map_err(|e| e.to_string())?;
        println!(
            "\ncheck on the true loop (problems/level-d6.toml), on the {} hold-out seeds of the prediction: the {} gives ISE_knocker/ISE_PI = {:.4} (predicted {:.4}: model error {:+.0} %) at {:.0} reversals/h (predicted {:.0}: {:+.0} %)",
            t.holdout_seeds.len(),
            p.role,
            true_ise,
            p.ise_ratio,
            100.0 * (true_ise / p.ise_ratio - 1.0),
            true_rev,
            p.reversals_per_hour,
            100.0 * (true_rev / p.reversals_per_hour - 1.0)
        );
        println!(
            "  on the true loop's own seed {} alone (one {:.2} h window): {:.4} at {:.0} reversals/h (noise of one window: {:+.0} % on the ISE ratio against the {}-seed figure)",
            tw.seed,
            one.knocker.window_hours,
            one.ise_ratio,
            one.knocker.reversals_per_hour,
            100.0 * (one.ise_ratio / true_ise - 1.0),
            t.holdout_seeds.len()
        );
    }
    println!(
        "\nreport: {}  ({:.1} s)",
        a.out.join("report.md").display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
