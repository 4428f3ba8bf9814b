//! `knockopt reproduce`.

use std::path::PathBuf;

use knockopt::output::write_atomic;
use knockopt::reproduce::{Options, reproduce};

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory: REPRODUCTION.md and reproduction/*.svg.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Directory of the bundled problems.
    #[arg(long, default_value = "problems")]
    pub problems: PathBuf,
    /// Noise seeds: `A..B` (B excluded), `A..=B` or a list.
    #[arg(long, default_value = "0..8")]
    pub seeds: String,
    /// Reduced grids (a quick check, not the report).
    #[arg(long)]
    pub quick: bool,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let seeds = knockopt::sweep::parse_seeds(&a.seeds).map_err(super::common::flag)?;
    let fig = a.out.join("reproduction");
    knockopt::output::check_dir(&a.out).map_err(|e| e.to_string())?;
    knockopt::output::create_dir(&fig).map_err(|e| e.to_string())?;
    let t0 = std::time::Instant::now();
    let r = reproduce(
        &a.problems,
        &Options {
            seeds,
            quick: a.quick,
            figures: Some(fig),
        },
    )
    .map_err(|e| e.to_string())?;
    let p = a.out.join("REPRODUCTION.md");
    write_atomic(&p, r.markdown.as_bytes()).map_err(|e| e.to_string())?;
    println!(
        "wrote {} in {:.1} s",
        p.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
