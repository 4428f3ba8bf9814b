//! `knockopt heuristic --d D --h H`.

use knockopt::fmt::Exact;
use knockopt::heuristic::{Recommendation, hagglund, paper};
use knockopt::problem::DEFAULT_CUTOFF;

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Stiction estimate d (% of span).
    #[arg(long)]
    pub d: f64,
    /// Sampling time h (time units).
    #[arg(long)]
    pub h: f64,
    /// Cutoff below which no compensation is recommended (% of span).
    #[arg(long, default_value_t = DEFAULT_CUTOFF)]
    pub cutoff: f64,
    /// Name of the time unit, for the printout.
    #[arg(long, default_value = "s")]
    pub unit: String,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    if !a.d.is_finite() || !(0.0..=100.0).contains(&a.d) {
        return Err(format!(
            "--d must be a finite band in [0, 100] % of span, got {}",
            Exact(a.d)
        ));
    }
    if !a.h.is_finite() || a.h <= 0.0 {
        return Err(format!(
            "--h must be a finite sampling time > 0, got {}",
            Exact(a.h)
        ));
    }
    if !(0.0..=100.0).contains(&a.cutoff) {
        return Err(format!(
            "--cutoff must be a band in [0, 100] % of span, got {}",
            Exact(a.cutoff)
        ));
    }
    let u = &a.unit;
    match paper(a.d, a.cutoff) {
        Recommendation::NoCompensation { d, cutoff } => println!(
            "paper (Srinivasan & Rengaswamy 2005): no compensation: d = {}% is below the cutoff {}%",
            Exact(d),
            Exact(cutoff)
        ),
        Recommendation::Knocker(s) => println!(
            "paper (Srinivasan & Rengaswamy 2005): a = d/2 = {}%, tau = 2h = {} {u} ({} samples), hk = 5h = {} {u} ({} samples), a*tau = {} %·{u}",
            Exact(s.a),
            Exact(s.tau as f64 * a.h),
            s.tau,
            Exact(s.hk as f64 * a.h),
            s.hk,
            Exact(s.energy(a.h))
        ),
    }
    let g = hagglund();
    println!(
        "Hägglund (2002) defaults:         a = {}%, tau = h = {} {u} ({} sample), hk = 2h = {} {u} ({} samples), a*tau = {} %·{u}",
        Exact(g.a),
        Exact(g.tau as f64 * a.h),
        g.tau,
        Exact(g.hk as f64 * a.h),
        g.hk,
        Exact(g.energy(a.h))
    );
    Ok(())
}
