//! Estimation from a data file as one library call: [`DataSettings`] (file, columns,
//! window, repairs, limits) -> [`DataSettings::run`] -> [`Estimated`] (the data, the
//! estimate, and what was done to the data), with [`describe`] for the account in words.
//!
//! ```no_run
//! use knockopt::estimate::shape::LoopType;
//! use knockopt::estimate::workflow::{DataSettings, describe};
//!
//! let s = DataSettings {
//!     loop_type: LoopType::Level,
//!     ..DataSettings::new("plant.csv")
//! };
//! let r = s.run()?;
//! print!("{}", describe(&s.file, &r.data, &r.estimate));
//! # Ok::<(), knockopt::error::EstimateError>(())
//! ```

use std::path::{Path, PathBuf};

use super::data::{DuplicateTimes, LoadOptions, LoopData, Missing, load};
use super::shape::LoopType;
use super::{Estimate, Verdict, estimate_with};
use crate::error::{EstimateError, ValueError};
use crate::fmt::fmt_num;

/// Default of [`DataSettings::max_samples`].
pub const DEFAULT_MAX_SAMPLES: usize = 200_000;
/// Fewest samples [`DataSettings::max_samples`] may keep.
pub const MIN_MAX_SAMPLES: usize = 200;
/// Default of [`DataSettings::max_memory_mb`].
pub const DEFAULT_MAX_MEMORY_MB: f64 = 4096.0;
/// Bytes per sample while loading, for the memory guard.
pub const LOAD_BYTES_PER_SAMPLE: f64 = 44.0;

/// How to read a data file and estimate stiction from it (the options of `knockopt
/// estimate` and of the data half of `knockopt tune`). Defaults: [`DataSettings::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct DataSettings {
    /// Routine operating data (CSV with a header; `,` or `;` separated).
    pub file: PathBuf,
    /// Loop type: selects the sticky shape patterns of the paper's Table 3. Default `Other`.
    pub loop_type: LoopType,
    /// Column names of time, set point, PV and OP. Default `t, sp, pv, op`.
    pub columns: [String; 4],
    /// Sampling time (time units of the data); when given, the time column is not needed.
    pub ts: Option<f64>,
    /// Analyse from this time on (same units as the time column).
    pub from: Option<f64>,
    /// Analyse up to this time.
    pub to: Option<f64>,
    /// Empty or non-numeric PV/OP cells. Default reject.
    pub missing: Missing,
    /// Stiction bands below this (% of span) get no compensation. Default
    /// [`crate::problem::DEFAULT_CUTOFF`] (the paper's 0.5 %).
    pub cutoff: f64,
    /// Analyse at most the last this many samples of the window (the whole file is still
    /// read and checked). At least [`MIN_MAX_SAMPLES`]; default [`DEFAULT_MAX_SAMPLES`].
    pub max_samples: usize,
    /// Refuse files whose samples would take more memory than this (MB, estimated from the
    /// file size and the length of its first lines). Default [`DEFAULT_MAX_MEMORY_MB`].
    pub max_memory_mb: f64,
    /// On a regularly oscillating window, the paper's two methods and the stick-slip pass
    /// only (no fine eq 1 scan, no eq 4 and Kano fits, no one-step eq 1 fit); no effect on
    /// a window without a regular oscillation.
    pub quick: bool,
    /// Factor applied to the OP column on reading (100 for an OP exported as 0-1). Default 1.
    pub op_scale: f64,
    /// Rows repeating the previous row's time stamp. Default keep the last.
    pub duplicate_times: DuplicateTimes,
}

impl Default for DataSettings {
    /// The defaults with no file yet (`check` refuses an empty `file`).
    fn default() -> Self {
        DataSettings::new(PathBuf::new())
    }
}

impl DataSettings {
    /// The defaults for `file`.
    pub fn new(file: impl Into<PathBuf>) -> Self {
        DataSettings {
            file: file.into(),
            loop_type: LoopType::Other,
            columns: LoadOptions::default().columns,
            ts: None,
            from: None,
            to: None,
            missing: Missing::Reject,
            cutoff: crate::problem::DEFAULT_CUTOFF,
            max_samples: DEFAULT_MAX_SAMPLES,
            max_memory_mb: DEFAULT_MAX_MEMORY_MB,
            quick: false,
            op_scale: 1.0,
            duplicate_times: DuplicateTimes::Last,
        }
    }

    /// Check the settings that are not about the file's content (the loader checks `ts`,
    /// `from`, `to`, `op_scale` and the columns against the file).
    pub fn check(&self) -> Result<(), ValueError> {
        if self.file.as_os_str().is_empty() {
            return Err(ValueError::new(
                "file",
                "no data file given (a CSV with time, set point, PV and OP columns)",
            ));
        }
        if !(0.0..=100.0).contains(&self.cutoff) {
            return Err(ValueError::new(
                "cutoff",
                format!(
                    "must be a band in [0, 100] (% of span), got {}",
                    crate::fmt::Exact(self.cutoff)
                ),
            ));
        }
        if self.max_samples < MIN_MAX_SAMPLES {
            return Err(ValueError::new(
                "max_samples",
                format!(
                    "must be at least {MIN_MAX_SAMPLES}, got {}",
                    self.max_samples
                ),
            ));
        }
        crate::output::check_memory_limit(self.max_memory_mb)?;
        Ok(())
    }

    /// The loader's options.
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            columns: self.columns.clone(),
            ts: self.ts,
            from: self.from,
            to: self.to,
            missing: self.missing,
            op_scale: self.op_scale,
            duplicate_times: self.duplicate_times,
            ..LoadOptions::default()
        }
    }

    /// The memory guard: rows estimated from the file size and its first 64 KiB.
    fn memory_check(&self) -> Result<(), EstimateError> {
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
        crate::output::memory_guard(
            &format!("{} (about {rows:.0} rows)", self.file.display()),
            rows * LOAD_BYTES_PER_SAMPLE,
            self.max_memory_mb,
        )?;
        Ok(())
    }

    /// Check, load the data (within the memory limit) and estimate.
    pub fn run(&self) -> Result<Estimated, EstimateError> {
        self.check()?;
        self.memory_check()?;
        let mut data = load(&self.file, &self.load_options())?;
        let n = data.pv.len();
        let mut truncated = None;
        if n > self.max_samples {
            truncated = Some(n);
            data = data.slice(n - self.max_samples, n);
        }
        let estimate = estimate_with(&data, self.loop_type, self.cutoff, !self.quick);
        Ok(Estimated {
            data,
            estimate,
            truncated_from: truncated,
        })
    }
}

/// Parse column names `t,sp,pv,op` (time, set point, PV, OP; four comma-separated names).
pub fn parse_columns(s: &str) -> Result<[String; 4], ValueError> {
    let cols: Vec<String> = s.split(',').map(|c| c.trim().to_string()).collect();
    cols.try_into().map_err(|c: Vec<String>| {
        ValueError::new(
            "columns",
            format!(
                "takes four comma-separated names (time, set point, PV, OP), got {}",
                c.len()
            ),
        )
    })
}

/// What [`DataSettings::run`] found.
#[derive(Debug, Clone)]
pub struct Estimated {
    /// The data analysed (the last `max_samples` samples of the window).
    pub data: LoopData,
    /// The estimate.
    pub estimate: Estimate,
    /// The window's length when it was longer than `max_samples` (only its end analysed).
    pub truncated_from: Option<usize>,
}

impl Estimated {
    /// Write the estimate of `file` as the JSON document of `knockopt estimate --json`
    /// (the file, the samples repaired, the loader's notes, and the estimate's fields).
    pub fn write_json(&self, file: &Path, out: &Path) -> Result<(), crate::error::OutputError> {
        #[derive(serde::Serialize)]
        struct Doc<'a> {
            file: String,
            repaired: usize,
            data_notes: &'a [String],
            #[serde(flatten)]
            estimate: &'a Estimate,
        }
        crate::output::write_json(
            out,
            &Doc {
                file: file.display().to_string(),
                repaired: self.data.repaired,
                data_notes: &self.data.notes,
                estimate: &self.estimate,
            },
        )
    }
}

/// The human-readable account of an estimate: the data, the oscillation found, each
/// method's finding and the verdict, one line each.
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
                    super::hammerstein::SHARP_POINTS,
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
    if e.quick && (e.error_oscillation.regular || e.op_oscillation.regular) {
        let _ = writeln!(
            s,
            "quick: the paper's two methods and the stick-slip pass only (the fine eq 1 scan, the valve fits and the one-step eq 1 fit not run)"
        );
    } else if e.quick {
        let _ = writeln!(
            s,
            "quick: no effect without a regular oscillation (read as by the default stage)"
        );
    }
    if e.extended_skipped {
        let _ = writeln!(
            s,
            "  fine scan and valve fits not run: with the OP's travel and {} stick-slip episode(s) (a finding needs {}), any finding of the oscillation methods is overruled",
            e.stick_slip.episodes.len(),
            e.stick_slip.needed
        );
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
                    super::DISTORTION_MIN,
                    e.detected_by.join(" + ")
                )
            } else {
                String::new()
            }
        );
    }
    let ss = &e.stick_slip;
    let _ = writeln!(
        s,
        "stick-slip ({}{} against OP; noise {} and {}): {} episode{}{}{}",
        ss.signal,
        if ss.detrended {
            format!(
                ", less its trend over up to {} samples since the last jump",
                super::stickslip::TREND_SAMPLES + 1
            )
        } else {
            String::new()
        },
        fmt_num(ss.signal_noise),
        fmt_num(ss.op_noise),
        ss.episodes.len(),
        if ss.episodes.len() == 1 { "" } else { "s" },
        match (ss.band, ss.band_range) {
            (Some(b), Some((lo, hi))) => format!(
                ", apparent band {} (range {} .. {}; OP travel while the PV held, then a jump)",
                fmt_num(b),
                fmt_num(lo),
                fmt_num(hi)
            ),
            _ => String::new(),
        },
        if ss.compressed > 0 {
            format!(
                "; {} jump(s) after a frozen stretch left out (historian compression, not a stem)",
                ss.compressed
            )
        } else {
            String::new()
        }
    );
    if let Some(f) = &e.one_step {
        // Run as a check of the episodes' band, or because nothing else found one.
        let check = e.detected_by.contains(&"stick-slip");
        let _ = writeln!(
            s,
            "one-step eq 1 fit ({}{}{}): d = {} (range {} .. {}), AIC {} below the linear model's (needs {}{}) -> {}",
            if check {
                "a check of the stick-slip band: a spurious slip within a stuck phase halves a reading"
            } else {
                "no other method found a band"
            },
            match (f.decimation > 1, f.delta > 0.0) {
                (false, false) => String::new(),
                (true, false) => format!("; on block means of {} samples", f.decimation),
                (false, true) => format!(
                    "; through a sampled OP, slipping {} short of the band",
                    fmt_num(f.delta)
                ),
                (true, true) => format!(
                    "; on block means of {} samples, through a sampled OP slipping {} short of the band",
                    f.decimation,
                    fmt_num(f.delta)
                ),
            },
            if f.noise_ma != 0.0 {
                format!("; equation error MA(1), c = {}", fmt_num(f.noise_ma))
            } else {
                String::new()
            },
            fmt_num(f.d),
            fmt_num(f.interval.0),
            fmt_num(f.interval.1),
            fmt_num(f.aic_gain),
            super::one_step::MARGIN,
            match (f.decimation_fits.is_empty(), f.split.is_some()) {
                (true, false) => "",
                (true, true) => ", or the split check below",
                (false, false) => ", or the decimations' agreement below",
                (false, true) => ", or the decimations' agreement or the split check below",
            },
            match (f.supported, e.slip_lattice) {
                (true, Some(b)) => format!(
                    "supported, and the stick-slip band {} is {:.2} times it (eq 1's lattice): the band above",
                    fmt_num(b),
                    b / f.d
                ),
                (true, None) if check => {
                    "supported, not twice the stick-slip band, which stands".to_string()
                }
                (true, None) => "supported: the band above".to_string(),
                (false, _) if check => "not supported; the stick-slip band stands".to_string(),
                (false, _) => "not supported".to_string(),
            }
        );
        if !f.decimation_fits.is_empty() {
            let _ = writeln!(
                s,
                "  decimations (each needs a gain of {} or more, its band within {:.0} % of their median, at every one of {:?} samples per block): {} -> {}",
                super::one_step::AGREE_MIN_GAIN,
                100.0 * super::one_step::AGREE_TOLERANCE,
                super::one_step::DECIMATIONS,
                f.decimation_fits
                    .iter()
                    .map(|r| format!(
                        "{}: d = {} (gain {})",
                        r.decimation,
                        fmt_num(r.d),
                        fmt_num(r.aic_gain)
                    ))
                    .collect::<Vec<_>>()
                    .join(", "),
                if f.decimations_agree {
                    "agree: the fit is supported"
                } else {
                    "do not agree"
                }
            );
        }
        if f.split_withheld {
            let _ = writeln!(
                s,
                "  split check withheld: the OP is the image of the same-sample error (R² {}, from {}; undefined where either is constant), which carries the error's noise into it",
                fmt_num(e.op_error_r2),
                super::one_step::SPLIT_MAX_OP_ERROR_R2
            );
        }
        if let Some(c) = &f.split {
            let _ = writeln!(
                s,
                "  split check (a gain of {} or more, short of {}): the first half's band {} beats the linear model on the second half by {}, the second half's band {} on the first by {} (each needs {}, both bands within {:.0} % of d) -> {}",
                super::one_step::SPLIT_MIN_GAIN,
                super::one_step::MARGIN,
                fmt_num(c.d_first),
                fmt_num(c.gain_first_on_second),
                fmt_num(c.d_second),
                fmt_num(c.gain_second_on_first),
                super::one_step::SPLIT_MARGIN,
                100.0 * super::one_step::SPLIT_TOLERANCE,
                if c.passed {
                    "passed: the fit is supported"
                } else {
                    "not passed"
                }
            );
        }
    }
    let _ = writeln!(
        s,
        "OP travel (2-98 %): {}; repeated samples: PV {:.0} %, OP {:.0} %",
        fmt_num(e.op_travel),
        100.0 * e.repeated.0,
        100.0 * e.repeated.1
    );
    if e.no_slip_overrule {
        let _ = writeln!(
            s,
            "the oscillation methods' stiction finding is overruled: the OP travelled {} with {} stick-slip episode(s), fewer than the {} a finding needs (a sticky valve under PI control sticks and slips)",
            fmt_num(e.op_travel),
            e.stick_slip.episodes.len(),
            e.stick_slip.needed
        );
    }
    if e.unseen_slips {
        let _ = writeln!(
            s,
            "the oscillation methods' stiction finding is set aside: on a level loop a slip changes the PV's slope, which here moves only {:.1} noise sigmas (a slip shows from {}), and no episode is seen",
            e.stick_slip.signal_range / e.stick_slip.signal_noise,
            super::stickslip::RESOLVE_SIGMAS
        );
    }
    if let Some(h) = &e.held_stem {
        let _ = writeln!(
            s,
            "the {} fit's stiction finding is set aside: its stem slips {} time{} in the window, and a finding needs {} (a stem held through the window fits a noisy PV with a good valve too)",
            h.model,
            h.slips,
            if h.slips == 1 { "" } else { "s" },
            super::MIN_MODEL_SLIPS
        );
    }
    if e.band_from_slips {
        let _ = writeln!(
            s,
            "the band is the stick-slip episodes' ({} slip-to-slip reading{}): the OP's travel from where the stem stopped to where it slipped again, eq 1's band as defined",
            e.stick_slip.pairs,
            if e.stick_slip.pairs == 1 { "" } else { "s" }
        );
    }
    let interval = match e.interval {
        Some((lo, hi)) if hi > lo => format!(", range {} .. {}", fmt_num(lo), fmt_num(hi)),
        _ => String::new(),
    };
    let verdict = match &e.verdict {
        Verdict::InsufficientEvidence { reason } => format!(
            "insufficient evidence: {}; no compensation",
            reason.describe()
        ),
        Verdict::NoStiction => format!(
            "no stiction detected: no compensation; {}",
            e.reach().unwrap_or_default()
        ),
        Verdict::StictionBelowCutoff { d } => format!(
            "stiction, d = {}{interval} below the cutoff {}: no compensation",
            fmt_num(*d),
            fmt_num(e.cutoff)
        ),
        Verdict::Stiction { d } => format!(
            "STICTION, d = {} % of span{interval} (by {}{})",
            fmt_num(*d),
            e.detected_by.join(" + "),
            e.disagreement.map_or(String::new(), |x| format!(
                "; methods differ by {:.0}%",
                100.0 * x
            ))
        ),
    };
    let _ = writeln!(s, "verdict: {verdict}");
    if e.verdict == Verdict::NoStiction && e.valve_fits.is_none() {
        // No two-parameter valve was fitted (no regular oscillation, or the oscillation
        // methods were overruled for want of stick-slip episodes): the verdict rests on
        // eq 1's stick and slip, which a deadband with little slip jump lacks.
        let _ = writeln!(
            s,
            "  (eq 1's stick and slip not seen; a valve with a deadband and little slip jump (Kano's J well below S), which shows no stick-slip episode, is not ruled out where the eq 4 and Kano fits did not run: see README)"
        );
    }
    s
}
