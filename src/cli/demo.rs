//! `knockopt demo`: the whole framework on a bundled level loop, in seconds
//! ([`knockopt::tune::demo`]).

use std::path::PathBuf;

use knockopt::error::DemoError;
use knockopt::tune::demo::{self, DemoSettings};

use super::common::tune_error;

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
    let s = DemoSettings {
        out: a.out,
        budget: a.budget,
    };
    let d = demo::run(&s).map_err(|e| match e {
        DemoError::Tune(e) => tune_error(e),
        e => e.to_string(),
    })?;
    print!("{d}");
    println!(
        "\nreport: {}  ({:.1} s)",
        s.out.join("report.md").display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
