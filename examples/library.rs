//! knockopt as a library: estimate stiction from plant data, optimise the knocker on a loop
//! problem, and write the reports, all from Rust (README "Use as a library").
//!
//! `cargo run --release --example library [OUT_DIR]` (default `library-out`); runs in a few
//! seconds on the bundled data (`problems/plant-data/level-pilot-plant.csv`) and problem
//! (`problems/level-d4.toml`).

use std::path::{Path, PathBuf};

use knockopt::estimate::Verdict;
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::workflow::{DataSettings, describe};
use knockopt::optimize::RawOptimize;
use knockopt::optimize::run::{OptimizeSettings, run};
use knockopt::optimize::search::Costs;
use knockopt::output::plot::Format;
use knockopt::tune::TuneSettings;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("library-out"), PathBuf::from);

    // 1. Estimate: read a historian export and decide whether the valve sticks.
    let data = DataSettings {
        loop_type: LoopType::Level,
        ..DataSettings::new(root.join("problems/plant-data/level-pilot-plant.csv"))
    };
    let est = data.run()?;
    print!("{}", describe(&data.file, &est.data, &est.estimate));
    if let Verdict::Stiction { d } = est.estimate.verdict {
        println!("=> a sticky valve with a band of {d:.2} % of span\n");
    }

    // 2. Tune: the same data through the whole workflow (estimate, loop model, validated
    //    Pareto search, pick at the given costs), files written to OUT/tune.
    let tune = TuneSettings {
        data: data.clone(),
        budget: 60,
        costs: Costs {
            per_1000_reversals: 0.5,
            variability_per_hour: Some(10.0),
            max_reversals_per_hour: None,
            worst_band: false,
        },
        out: out.join("tune"),
        ..TuneSettings::new(&data.file)
    };
    let tuned = knockopt::tune::run(&tune)?;
    match &tuned.pick {
        Some(p) => println!(
            "tune: {} a = {:.3} %, tau = {} samples, hk = {} samples: hold-out ISE ratio {:.3} [{:.3}-{:.3}], {:.0} reversals/h ({})",
            p.role,
            p.a,
            p.tau_samples,
            p.hk_samples,
            p.ise_ratio,
            p.ise_ratio_p10_p90[0],
            p.ise_ratio_p10_p90[1],
            p.reversals_per_hour,
            tuned.basis
        ),
        None => println!("tune: no knocker ({})", tuned.basis),
    }

    // 3. Optimise a loop problem directly and print the library's report.
    let cfg = knockopt::load(root.join("problems/level-d4.toml"))?;
    let settings = OptimizeSettings {
        overrides: RawOptimize {
            budget: Some(60),
            ..RawOptimize::default()
        },
        ..OptimizeSettings::default()
    };
    let r = run(&cfg, &settings)?;
    print!("\n{r}");
    let files = r.write_dir(&out.join("optimize"), Format::Svg)?;
    println!(
        "wrote {} in {}",
        files.join(", "),
        out.join("optimize").display()
    );
    Ok(())
}
