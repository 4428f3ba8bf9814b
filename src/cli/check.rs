//! `knockopt check FILE`.

use std::path::PathBuf;

use knockopt::problem::load;

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Problem file (TOML).
    pub file: PathBuf,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let cfg = load(&a.file).map_err(|e| e.to_string())?;
    print!("{}", cfg.describe());
    println!("ok: {} is valid", a.file.display());
    Ok(())
}
