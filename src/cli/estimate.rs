//! `knockopt estimate DATA.csv`: stiction detection and quantification from routine data.

use std::path::{Path, PathBuf};

use knockopt::estimate::data::{LoadOptions, LoopData, Missing, load};
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::{Estimate, Verdict, estimate_with};
use knockopt::report::figures::{estimate_figure, fmt_num};
use knockopt::report::{plot, write_json};
use serde::Serialize;

/// Data-file options shared by `estimate` and `tune`.
#[derive(Debug, Clone, clap::Args)]
pub struct DataArgs {
    /// Routine operating data (CSV with a header; `,` or `;` separated).
    pub file: PathBuf,
    /// Loop type: selects the sticky shape patterns of the paper's Table 3.
    #[arg(long, value_enum, default_value = "other")]
    pub loop_type: LoopType,
    /// Column names of time, set point, PV and OP, in that order (the set point column may
    /// be absent or empty: the mean-removed PV is then used).
    #[arg(long, value_name = "T,SP,PV,OP", default_value = "t,sp,pv,op")]
    pub columns: String,
    /// Sampling time (time units of the data); when given, the time column is not needed.
    #[arg(long)]
    pub ts: Option<f64>,
    /// Analyse from this time on (same units as the time column).
    #[arg(long)]
    pub from: Option<f64>,
    /// Analyse up to this time.
    #[arg(long)]
    pub to: Option<f64>,
    /// Empty or non-numeric PV/OP cells: reject the file (naming the line), interpolate, or
    /// drop the rows.
    #[arg(long, value_enum, default_value = "reject")]
    pub missing: Missing,
    /// Stiction bands below this (% of span) get no compensation (the paper's 0.5%).
    #[arg(long, default_value_t = knockopt::problem::DEFAULT_CUTOFF)]
    pub cutoff: f64,
    /// Analyse at most the last this many samples of the window (the whole file is still
    /// read and checked, streamed).
    #[arg(long, default_value_t = 200_000)]
    pub max_samples: usize,
    /// Refuse files whose samples would take more memory than this (MB, estimated from the
    /// file size and the length of its first lines; 44 bytes per sample while loading).
    #[arg(long, default_value_t = 4096.0)]
    pub max_memory: f64,
    /// The paper's two methods only: skip the fine eq 1 scan and the asymmetric (eq 4) and
    /// Kano valve fits that otherwise run on every regularly oscillating record (about ten
    /// times faster, less accurate; see README).
    #[arg(long)]
    pub quick: bool,
    /// Multiply the OP column by this factor on reading: 100 for an OP exported as 0-1
    /// (a 0-1 looking OP is warned about; it is not rescaled unasked).
    #[arg(long, default_value_t = 1.0)]
    pub op_scale: f64,
    /// Rows repeating the previous row's time stamp: keep the last (default, with a note),
    /// the first, their mean, or reject the file.
    #[arg(long, value_enum, default_value = "last")]
    pub duplicate_times: knockopt::estimate::data::DuplicateTimes,
}

impl DataArgs {
    /// Load options from the arguments.
    pub fn options(&self) -> Result<LoadOptions, String> {
        let cols: Vec<String> = self
            .columns
            .split(',')
            .map(|c| c.trim().to_string())
            .collect();
        let columns: [String; 4] = cols.try_into().map_err(|c: Vec<String>| {
            format!(
                "--columns takes four comma-separated names (time, set point, PV, OP), got {}",
                c.len()
            )
        })?;
        if !(self.cutoff.is_finite() && self.cutoff >= 0.0) {
            return Err(format!(
                "--cutoff must be a finite band >= 0 (% of span), got {}",
                self.cutoff
            ));
        }
        Ok(LoadOptions {
            columns,
            ts: self.ts,
            from: self.from,
            to: self.to,
            missing: self.missing,
            op_scale: self.op_scale,
            duplicate_times: self.duplicate_times,
            ..LoadOptions::default()
        })
    }

    /// The memory guard: rows estimated from the file size and the first 64 KiB.
    fn memory_check(&self) -> Result<(), String> {
        use std::io::Read;
        let Ok(meta) = std::fs::metadata(&self.file) else {
            return Ok(()); // the loader reports the missing file
        };
        let mut head = vec![0u8; 1 << 16];
        let got = std::fs::File::open(&self.file)
            .and_then(|mut f| f.read(&mut head))
            .unwrap_or(0);
        let lines = head[..got].iter().filter(|&&b| b == b'\n').count().max(1);
        let rows = meta.len() as f64 * lines as f64 / got.max(1) as f64;
        knockopt::report::memory_guard(
            &format!("{} (about {rows:.0} rows)", self.file.display()),
            rows * 44.0,
            self.max_memory,
        )
    }

    /// Load the data and run the estimation.
    pub fn run(&self) -> Result<(LoopData, Estimate), String> {
        self.memory_check()?;
        let mut data = load(&self.file, &self.options()?).map_err(|e| e.to_string())?;
        let n = data.pv.len();
        if self.max_samples < 200 {
            return Err(format!(
                "--max-samples must be at least 200, got {}",
                self.max_samples
            ));
        }
        if n > self.max_samples {
            eprintln!(
                "note: {}: {n} samples; analysing the last {} (--max-samples)",
                self.file.display(),
                self.max_samples
            );
            data = data.slice(n - self.max_samples, n);
        }
        let est = estimate_with(&data, self.loop_type, self.cutoff, !self.quick);
        Ok((data, est))
    }
}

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

/// JSON document of `knockopt estimate`.
#[derive(Debug, Serialize)]
pub struct EstimateReport<'a> {
    /// Data file.
    pub file: String,
    /// Samples repaired by interpolation or dropped.
    pub repaired: usize,
    /// What the loader noticed about the data (e.g. an OP that looks exported as 0-1).
    pub data_notes: &'a [String],
    /// The estimate.
    #[serde(flatten)]
    pub estimate: &'a Estimate,
}

/// Run.
pub fn run(a: Args) -> Result<(), String> {
    let (data, est) = a.data.run()?;
    print!("{}", describe(&a.data.file, &data, &est));
    if let Some(p) = &a.json {
        let r = EstimateReport {
            file: a.data.file.display().to_string(),
            repaired: data.repaired,
            data_notes: &data.notes,
            estimate: &est,
        };
        write_json(p, &r).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = &a.plot {
        let name = a
            .data
            .file
            .file_stem()
            .map_or("data".into(), |s| s.to_string_lossy().to_string());
        plot::save(&estimate_figure(&data, &est, &name), p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// The human-readable account of an estimate.
pub fn describe(file: &Path, data: &LoopData, e: &Estimate) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "data: {}: {} samples, ts = {}{}{}",
        file.display(),
        e.samples,
        fmt_num(e.ts),
        if e.had_setpoint {
            ""
        } else {
            ", no set point (mean-removed PV used)"
        },
        if data.repaired > 0 {
            format!(", {} samples repaired", data.repaired)
        } else {
            String::new()
        }
    );
    for n in &data.notes {
        let _ = writeln!(s, "warning: {n}");
    }
    for (name, o) in [("error", &e.error_oscillation), ("OP", &e.op_oscillation)] {
        let _ = writeln!(
            s,
            "oscillation ({name}): {} cycles, period {}, regularity {} -> {}",
            o.cycles,
            fmt_num(o.period),
            fmt_num(o.regularity),
            if o.regular { "regular" } else { "not regular" }
        );
    }
    match &e.shape {
        Some(sh) => {
            let mut counts: Vec<(String, usize)> = Vec::new();
            for c in &sh.classes {
                let k = format!("{:?}/{:?}", c.0, c.1);
                match counts.iter_mut().find(|x| x.0 == k) {
                    Some(x) => x.1 += 1,
                    None => counts.push((k, 1)),
                }
            }
            counts.sort_by_key(|c| std::cmp::Reverse(c.1));
            let top: Vec<String> = counts
                .iter()
                .take(3)
                .map(|(k, n)| format!("{k} x{n}"))
                .collect();
            let _ = writeln!(
                s,
                "shape-based: {} cycles, OP/PV classes {}; sticky share {:.2} -> {}; d = {} (largest OP peak-to-peak; median {})",
                sh.cycles,
                top.join(", "),
                sh.confidence,
                if sh.stiction {
                    "stiction"
                } else {
                    "no stiction"
                },
                fmt_num(sh.d),
                fmt_num(sh.d_median)
            );
        }
        None => {
            let _ = writeln!(s, "shape-based: not run (no regular oscillation)");
        }
    }
    match &e.model {
        Some(m) => {
            let _ = writeln!(
                s,
                "model-based: d = {} (MSE {} against {} without stiction, ratio {:.3}) -> {}",
                fmt_num(m.d),
                fmt_num(m.mse),
                fmt_num(m.mse_linear),
                m.mse / m.mse_linear,
                if m.stiction {
                    "stiction"
                } else {
                    "no stiction"
                }
            );
            if let Some(sb) = &m.sharp {
                let _ = writeln!(
                    s,
                    "  fine scan ({} bands): minimum at d = {} ({:.3} of the scan's median MSE) -> {}",
                    knockopt::estimate::hammerstein::SHARP_POINTS,
                    fmt_num(sb.d),
                    sb.scan_mse / sb.median,
                    if m.sharpened {
                        "sharp: the band above"
                    } else if sb.sharp {
                        "sharp, but no better than the grid's"
                    } else {
                        "not sharp: the grid's band stays"
                    }
                );
            }
            if let Some(lm) = &m.model {
                let _ = writeln!(
                    s,
                    "  identified linear part ({}, every {} samples): na = {}, nb = {}, delay {} x {} samples, gain {}",
                    lm.kind,
                    m.decimation,
                    lm.a.len(),
                    lm.b.len(),
                    lm.nk,
                    m.decimation,
                    fmt_num(lm.gain)
                );
            }
        }
        None => {
            let _ = writeln!(s, "model-based: not run (no regular oscillation)");
        }
    }
    if let Some(fits) = &e.valve_fits {
        for f in fits {
            let (n1, n2) = f.names();
            let _ = writeln!(
                s,
                "  {:?} valve fit: {n1} = {}, {n2} = {} (MSE {}, {:.2} of eq 1's) -> {}",
                f.family,
                fmt_num(f.params.0),
                fmt_num(f.params.1),
                fmt_num(f.mse),
                f.mse / f.mse_one_parameter,
                if f.supported {
                    "supported by the data"
                } else {
                    "not supported (not clearly better than eq 1)"
                }
            );
        }
    }
    if e.distortion.0.is_finite() {
        let _ = writeln!(
            s,
            "harmonic distortion at the period: OP {:.3}, PV {:.3}{}",
            e.distortion.0,
            e.distortion.1,
            if e.sinusoidal {
                format!(
                    " -> both below {}: sinusoidal, as from an external oscillation; the methods' stiction finding ({}) is overruled",
                    knockopt::estimate::DISTORTION_MIN,
                    e.detected_by.join(" + ")
                )
            } else {
                String::new()
            }
        );
    }
    let verdict = match &e.verdict {
        Verdict::NoOscillation => {
            "no regular oscillation: no stiction verdict possible; no compensation".to_string()
        }
        Verdict::NoStiction => "no stiction detected: no compensation".to_string(),
        Verdict::StictionBelowCutoff { d } => format!(
            "stiction, d = {} below the cutoff {}: no compensation",
            fmt_num(*d),
            fmt_num(e.cutoff)
        ),
        Verdict::Stiction { d } => format!(
            "STICTION, d = {} % of span (by {}{})",
            fmt_num(*d),
            e.detected_by.join(" + "),
            e.disagreement.map_or(String::new(), |x| format!(
                "; methods differ by {:.0}%",
                100.0 * x
            ))
        ),
    };
    let _ = writeln!(s, "verdict: {verdict}");
    s
}
