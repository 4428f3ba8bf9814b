//! `knockopt estimate DATA.csv`: stiction detection and quantification from routine data.

use std::path::PathBuf;

use knockopt::estimate::figure::estimate_figure;
use knockopt::estimate::workflow::describe;
use knockopt::output::plot;

use super::common::{DataArgs, estimate_error, truncation_note};

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub data: DataArgs,
    /// Write the full estimate (evidence, curve, identified model) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Plot the evidence (OP/PV cycles over their templates, phase plot, MSE against d) to
    /// this file (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let s = a.data.settings()?;
    let r = s.run().map_err(estimate_error)?;
    truncation_note(&s.file, r.truncated_from, s.max_samples);
    print!("{}", describe(&s.file, &r.data, &r.estimate));
    if let Some(p) = &a.json {
        r.write_json(&s.file, p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = &a.plot {
        let name = s
            .file
            .file_stem()
            .map_or("data".into(), |s| s.to_string_lossy().to_string());
        plot::save(&estimate_figure(&r.data, &r.estimate, &name), p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
