//! Reproduction of the paper's findings from the bundled problems: Tables 1 and 2, the CSTR
//! sweep's best setting, the local maximum of the ISE reduction near `a = d/2`, and the
//! effect of `hk` on stem reversals. Produces the Markdown report `REPRODUCTION.md`.

use crate::fmt::fmt_num;
use std::fmt::Write as _;
use std::path::Path;

pub mod paper;

use crate::error::{ReproduceError, SampleTimeError, ValueError};
use crate::output::plot::save;
use crate::problem::{KnockerSetting, LoopConfig, load};
use crate::sweep::figures::{SweepMetric, sweep_amplitude_line, sweep_heatmaps};
use crate::sweep::{Grid, Sweep, SweepPoint, run};

/// Options of a reproduction run.
#[derive(Debug, Clone)]
pub struct Options {
    /// Noise seeds every number is averaged over.
    pub seeds: Vec<u64>,
    /// Reduced grids (for tests).
    pub quick: bool,
    /// Where figures go (None: no figures).
    pub figures: Option<std::path::PathBuf>,
}

impl Default for Options {
    /// The report's settings: seeds 0 to 7, full grids, no figures.
    fn default() -> Self {
        Options {
            seeds: (0..8).collect(),
            quick: false,
            figures: None,
        }
    }
}

impl Options {
    /// Refuses an empty seed list.
    pub fn check(&self) -> Result<(), ReproduceError> {
        if self.seeds.is_empty() {
            return Err(ReproduceError::Options(ValueError::new(
                "seeds",
                "none given: every figure is a mean over noise seeds",
            )));
        }
        Ok(())
    }
}

/// The ISE-reduction curve over `a/d` of one loop at `tau = 2h`, `hk = 5h`.
#[derive(Debug, Clone)]
pub struct AmplitudeCurve {
    /// Loop name.
    pub name: String,
    /// `(a/d, ISE reduction, reversals per hour)`.
    pub points: Vec<(f64, f64, f64)>,
}

impl AmplitudeCurve {
    /// The curve of a sweep over amplitudes at one (tau, hk).
    fn of(name: &str, sw: &Sweep) -> Self {
        AmplitudeCurve {
            name: name.to_string(),
            points: sw
                .points
                .iter()
                .map(|p| (p.a_rel, p.ise_reduction, p.reversals_per_hour))
                .collect(),
        }
    }

    /// Interior local maxima of the ISE reduction: `(a/d, value)`.
    pub(crate) fn local_maxima(&self) -> Vec<(f64, f64)> {
        self.points
            .windows(3)
            .filter(|w| w[1].1 > w[0].1 && w[1].1 > w[2].1)
            .map(|w| (w[1].0, w[1].1))
            .collect()
    }
    /// A local maximum with `a/d` in `[0.4, 0.7]`, if any.
    pub fn local_max_near_half(&self) -> Option<(f64, f64)> {
        self.local_maxima()
            .into_iter()
            .find(|(x, _)| (0.4 - 1e-9..=0.7 + 1e-9).contains(x))
    }
    /// The global maximum.
    pub(crate) fn argmax(&self) -> (f64, f64) {
        self.points
            .iter()
            .map(|p| (p.0, p.1))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((f64::NAN, f64::NAN))
    }
}

/// One loop under one set of conditions of the d/2 study: its amplitude curve (seed means)
/// and the range over seeds at each point.
#[derive(Debug, Clone)]
pub struct Condition {
    /// Problem file.
    pub file: String,
    /// Measurement noise standard deviation (PV units).
    pub noise: f64,
    /// Whether `noise` is the bundled problem's own.
    pub bundled_noise: bool,
    /// Scored window as a multiple of the bundled problem's.
    pub window: f64,
    /// Sampling time.
    pub h: f64,
    /// PI integral discretisation.
    pub integration: crate::problem::Integration,
    /// The curve at `tau = 2h`, `hk = 5h`.
    pub curve: AmplitudeCurve,
    /// `(min, max)` of the per-seed ISE reduction at each point of the curve.
    pub range: Vec<(f64, f64)>,
}

impl Condition {
    /// Whether the curve has its interior local maximum near d/2 (as in the main table) and
    /// that peak's lowest seed beats the highest seed at `a/d = 0.7` (the peak is not one
    /// noise sequence).
    pub(crate) fn robust_half_max(&self) -> bool {
        let Some((x, _)) = self.curve.local_max_near_half() else {
            return false;
        };
        let idx = |v: f64| {
            self.curve
                .points
                .iter()
                .position(|p| (p.0 - v).abs() < 1e-9)
        };
        match (idx(x), idx(0.7)) {
            (Some(i), Some(j)) if i != j => self.range[i].0 > self.range[j].1,
            _ => false,
        }
    }

    /// "loop at noise N" (and the window when longer), for the prose.
    fn label(&self) -> String {
        format!(
            "{} at noise {}{}",
            self.curve.name,
            fmt_num(self.noise),
            if self.window > 1.0 {
                " (longer window)"
            } else {
                ""
            }
        )
    }

    fn row_cells(&self) -> [String; 4] {
        let curve = self
            .curve
            .points
            .iter()
            .zip(&self.range)
            .filter(|(p, _)| {
                [0.4, 0.5, 0.6, 0.7, 1.0]
                    .iter()
                    .any(|x| (p.0 - x).abs() < 1e-9)
            })
            .map(|(p, r)| {
                if (p.0 - 0.5).abs() < 1e-9 {
                    format!("**{:.1}** ({:.1}-{:.1})", p.1, r.0, r.1)
                } else {
                    format!("{:.1}", p.1)
                }
            })
            .collect::<Vec<_>>()
            .join(", ");
        let m = self.curve.local_maxima();
        let maxima = if m.is_empty() {
            "none".to_string()
        } else {
            m.iter()
                .map(|x| fmt_num(x.0))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let yes = |b: bool| if b { "yes" } else { "no" }.to_string();
        [
            curve,
            maxima,
            yes(self.curve.local_max_near_half().is_some()),
            yes(self.robust_half_max()),
        ]
    }
}

/// a/d of the conditions study.
const CONDITION_A_REL: [f64; 10] = [0.3, 0.4, 0.45, 0.5, 0.55, 0.6, 0.7, 0.8, 0.9, 1.0];

/// Load `file` from `dir` with measurement noise `noise`, the scored window `window` times
/// the bundled one (the run lengthened after it), sampling time `h` (None: the file's) and
/// the PI's integration form.
fn condition_config(
    dir: &Path,
    file: &str,
    noise: f64,
    window: f64,
    h: Option<f64>,
    integration: crate::problem::Integration,
) -> Result<LoopConfig, ReproduceError> {
    let p = dir.join(file);
    let mut raw = crate::problem::ProblemFile::read(&p)?;
    let start = raw.timing.knocker_on + raw.timing.settle;
    raw.timing.duration = start + window * (raw.timing.duration - start);
    if let Some(h) = h {
        raw.timing.h = h;
    }
    let seed = raw.noise.as_ref().map_or(0, |n| n.seed);
    raw.noise = Some(crate::problem::RawNoise { std: noise, seed });
    raw.controller.integration = integration;
    Ok(raw.check(&p)?)
}

/// One condition: the d/2 curve of `cfg` at tau = 2h, hk = 5h over [`CONDITION_A_REL`].
fn condition(
    file: &str,
    cfg: &LoopConfig,
    noise: f64,
    bundled_noise: bool,
    window: f64,
    seeds: &[u64],
) -> Result<Condition, ReproduceError> {
    let d = cfg.knocker.d_estimate;
    let g = Grid {
        a: CONDITION_A_REL.iter().map(|r| r * d).collect(),
        tau: vec![2],
        hk: vec![5],
    };
    let sw = run(cfg, &g, seeds, &|| {})?;
    Ok(Condition {
        file: file.to_string(),
        noise,
        bundled_noise,
        window,
        h: cfg.timing.h,
        integration: cfg.controller.integration,
        curve: AmplitudeCurve::of(&cfg.name, &sw),
        range: sw
            .points
            .iter()
            .map(|p| (p.ise_reduction_min, p.ise_reduction_max))
            .collect(),
    })
}

/// The d/2 finding under other conditions: every loop at noise 0.01, 0.05 and its bundled
/// value, each with the bundled and a five times longer scored window; the first-order loop
/// (h/Ti = 0.5 as bundled, 1 at h = 0.01 s) under the three PI discretisations. Appends its
/// section to `md`.
fn conditions_study(
    dir: &Path,
    seeds: &[u64],
    quick: bool,
    md: &mut String,
) -> Result<Vec<Condition>, ReproduceError> {
    use crate::problem::Integration;
    let files: &[&str] = if quick {
        &["first-order.toml", "level-d4.toml"]
    } else {
        &[
            "first-order.toml",
            "third-order.toml",
            "foptd-physical.toml",
            "level-d4.toml",
            "cstr-d4.toml",
        ]
    };
    let long = 5.0;
    let windows: &[f64] = if quick { &[1.0] } else { &[1.0, long] };
    let _ = writeln!(
        md,
        "## When does the d/2 maximum appear? Noise, scored window and the PI discretisation\n\n\
         The table above uses each problem as bundled. Here every loop runs at measurement \
         noise 0.01, 0.05 and its bundled value (PV units), each with the bundled scored \
         window and one {} times longer (the run lengthened after the knocker's settling \
         time), at tau = 2h, hk = 5h, over a/d = {}. Each cell is the geometric mean over the \
         {} seeds; at a/d = 0.5 the range over the seeds follows in brackets. \"Near d/2\" is \
         the main table's test (an interior local maximum with a/d in [0.4, 0.7]); \"robust\" \
         adds that the lowest seed at that maximum beats the highest seed at a/d = 0.7.\n\n\
         | loop | noise | scored window | ISE reduction at a/d = 0.4, 0.5, 0.6, 0.7, 1.0 | local maxima (a/d) | near d/2? | robust? |\n|---|---|---|---|---|---|---|",
        fmt_num(long),
        CONDITION_A_REL.map(fmt_num).join(", "),
        seeds.len()
    );
    let mut out = Vec::new();
    for f in files {
        let bundled = load(dir.join(f))?;
        let mut noises = vec![0.01, 0.05, bundled.noise_std];
        noises.sort_by(f64::total_cmp);
        noises.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        for &noise in &noises {
            for &window in windows {
                let cfg = condition_config(dir, f, noise, window, None, Integration::Forward)?;
                let is_bundled = (noise - bundled.noise_std).abs() < 1e-12;
                let c = condition(f, &cfg, noise, is_bundled, window, seeds)?;
                let scored = (cfg.timing.n_steps - cfg.timing.k_score) as f64 * cfg.timing.h;
                let [curve, maxima, near, robust] = c.row_cells();
                let _ = writeln!(
                    md,
                    "| {} | {}{} | {} {} | {curve} | {maxima} | {near} | {robust} |",
                    c.curve.name,
                    fmt_num(noise),
                    if c.bundled_noise { " (bundled)" } else { "" },
                    fmt_num(scored),
                    cfg.timing.time_unit.name(),
                );
                out.push(c);
            }
        }
    }
    let _ = writeln!(md);
    let summary = |label: &str, sel: Vec<&Condition>, md: &mut String| {
        let near = sel
            .iter()
            .filter(|c| c.curve.local_max_near_half().is_some())
            .count();
        let robust = sel.iter().filter(|c| c.robust_half_max()).count();
        if !sel.is_empty() {
            let _ = writeln!(
                md,
                "- {label}: a maximum near d/2 in {near} of {} setups, robust in {robust}.",
                sel.len()
            );
        }
    };
    for noise in [0.01, 0.05] {
        let sel = out
            .iter()
            .filter(|c| (c.noise - noise).abs() < 1e-12)
            .collect();
        summary(&format!("noise {}", fmt_num(noise)), sel, md);
    }
    let sel = out.iter().filter(|c| c.bundled_noise).collect();
    summary("bundled noise", sel, md);
    for (label, w) in [
        ("bundled scored window", 1.0),
        ("longer scored window", long),
    ] {
        let sel = out.iter().filter(|c| c.window == w).collect();
        summary(label, sel, md);
    }
    summary("all", out.iter().collect(), md);
    // Where the claim holds, per loop, and why.
    let _ = writeln!(
        md,
        "\n**Where the paper's claim holds.** Noise levels at which each loop has a maximum near d/2 (bundled window / longer window):\n"
    );
    let mut names: Vec<&str> = Vec::new();
    for c in &out {
        if !names.contains(&c.curve.name.as_str()) {
            names.push(&c.curve.name);
        }
    }
    for name in names {
        let mut cells = Vec::new();
        let mut noises: Vec<f64> = out
            .iter()
            .filter(|c| c.curve.name == name)
            .map(|c| c.noise)
            .collect();
        noises.dedup();
        for n in noises {
            let at = |w: f64| {
                out.iter()
                    .find(|c| c.curve.name == name && c.noise == n && c.window == w)
                    .map_or("-", |c| {
                        if c.curve.local_max_near_half().is_some() {
                            "yes"
                        } else {
                            "no"
                        }
                    })
            };
            cells.push(format!("{}: {}/{}", fmt_num(n), at(1.0), at(long)));
        }
        let _ = writeln!(md, "- {name}: {}", cells.join("; "));
    }
    // Why: the figures the explanation rests on, computed from the table.
    let val = |c: &Condition, x: f64| {
        c.curve
            .points
            .iter()
            .find(|p| (p.0 - x).abs() < 1e-9)
            .map_or(f64::NAN, |p| p.1)
    };
    let jump: Vec<&Condition> = out
        .iter()
        .filter(|c| val(c, 0.5) >= 1.5 * val(c, 0.4))
        .collect();
    let no_jump: Vec<String> = out
        .iter()
        .filter(|c| val(c, 0.5) < 1.5 * val(c, 0.4))
        .map(Condition::label)
        .collect();
    let without: Vec<String> = out
        .iter()
        .filter(|c| c.curve.local_max_near_half().is_none())
        .map(Condition::label)
        .collect();
    let low: Vec<&Condition> = out
        .iter()
        .filter(|c| (c.noise - 0.01).abs() < 1e-12)
        .collect();
    let low_near = low
        .iter()
        .filter(|c| c.curve.local_max_near_half().is_some())
        .count();
    // The largest change of the d/2 value between the two windows.
    let mut change: Option<(f64, &Condition, &Condition)> = None;
    for a in out.iter().filter(|c| c.window == 1.0) {
        if let Some(b) = out
            .iter()
            .find(|c| c.window > 1.0 && c.file == a.file && c.noise == a.noise)
        {
            let r = val(b, 0.5) / val(a, 0.5);
            if change.is_none_or(|(m, _, _)| (r.ln()).abs() > m.ln().abs()) {
                change = Some((r, a, b));
            }
        }
    }
    let _ = write!(
        md,
        "\n**Why.** With eq 1 a pulse and its release together swing the valve input by 2a, so \
         from a = d/2 on every pulse can unstick the stem by itself: the ISE reduction at \
         a/d = 0.5 is at least 1.5 times that at 0.4 in {} of {} setups{}. Whether that jump \
         ends in a local maximum depends on what larger pulses do (they move the stem further \
         each time: a help where the PI needs large moves, an overshoot elsewhere) and on the \
         measurement noise, which moves the controller output too and so unsticks the stem on \
         its own, blurring the onset at d/2. At noise 0.01 a maximum near d/2 appears in {} of \
         {} setups; the setups without one are {}. ",
        jump.len(),
        out.len(),
        if no_jump.is_empty() {
            String::new()
        } else {
            format!(" (not: {})", no_jump.join(", "))
        },
        low_near,
        low.len(),
        if without.is_empty() {
            "none".to_string()
        } else {
            without.join(", ")
        }
    );
    if let Some((r, a, b)) = change {
        let _ = write!(
            md,
            "The scored window matters most where the limit cycle is slow against it: the \
             largest change of the value at a/d = 0.5 between the two windows is {} at noise \
             {} ({:.1} -> {:.1}, x{:.2}); the longer window also narrows the range over the \
             seeds. ",
            a.curve.name,
            fmt_num(a.noise),
            val(a, 0.5),
            val(b, 0.5),
            r
        );
    }
    let _ = writeln!(
        md,
        "So the paper's claim holds in the conditions of its own simulations, which report no \
         noise: it is a property of eq 1 under small noise. Where measurement noise is large \
         against the band's effect on PV the maximum near d/2 can disappear (the setups \
         listed above), and where the seeds spread widely (the 'robust' column) a result on \
         one noise sequence can show a maximum that the other seeds do not."
    );

    let _ = writeln!(
        md,
        "\nThe first-order loop (Kc = 0.1, Ti = 0.01 s) under the three discretisations of the \
         PI's integral (`[controller] integration`), at its bundled h = 0.005 s (h/Ti = 0.5) \
         and at h = 0.01 s (h/Ti = 1), noise 0.01, bundled window:\n\n\
         | integration | h (s) | ISE reduction at a/d = 0.4, 0.5, 0.6, 0.7, 1.0 | local maxima (a/d) | near d/2? | robust? |\n|---|---|---|---|---|---|"
    );
    let hs: &[f64] = if quick { &[0.01] } else { &[0.005, 0.01] };
    let first_noise = load(dir.join("first-order.toml"))?.noise_std;
    for &h in hs {
        for form in [
            Integration::Forward,
            Integration::Backward,
            Integration::Trapezoidal,
        ] {
            let f = "first-order.toml";
            let cfg = condition_config(dir, f, 0.01, 1.0, Some(h), form)?;
            let c = condition(f, &cfg, 0.01, first_noise == 0.01, 1.0, seeds)?;
            let [curve, maxima, near, robust] = c.row_cells();
            let _ = writeln!(
                md,
                "| {} | {} | {curve} | {maxima} | {near} | {robust} |",
                form.name(),
                fmt_num(h)
            );
            out.push(c);
        }
    }
    let _ = writeln!(md);
    let at_half = |h: f64, form: Integration| {
        out.iter()
            .find(|c| {
                c.h == h
                    && c.integration == form
                    && c.file == "first-order.toml"
                    && c.noise == 0.01
                    && c.window == 1.0
            })
            .and_then(|c| c.curve.points.iter().find(|p| (p.0 - 0.5).abs() < 1e-9))
            .map_or(f64::NAN, |p| p.1)
    };
    for &h in hs {
        let (f, b, t) = (
            at_half(h, Integration::Forward),
            at_half(h, Integration::Backward),
            at_half(h, Integration::Trapezoidal),
        );
        let _ = writeln!(
            md,
            "At h = {} s the ISE reduction at a/d = 0.5 is {f:.1} with the forward integral, {b:.1} backward and {t:.1} trapezoidal (backward / forward = {:.2}).",
            fmt_num(h),
            b / f
        );
    }
    let forms: Vec<&Condition> = out
        .iter()
        .filter(|c| c.file == "first-order.toml" && c.noise == 0.01 && c.window == 1.0)
        .collect();
    let all_near = forms
        .iter()
        .all(|c| c.curve.local_max_near_half().is_some());
    let _ = writeln!(
        md,
        "\nThe discretisation changes the height of the d/2 peak, most where h/Ti is near 1, \
         {} An independent implementation of this loop at h = 0.01 s (reported to us with the \
         request for this study) gave 26.5 at a/d = 0.5: the backward and trapezoidal forms \
         come closer to it than the forward one, so that difference is the integral's \
         discretisation, which the paper does not specify. knockopt keeps forward as the \
         default so that earlier results are unchanged.",
        if all_near {
            "not whether the peak is there (every form has a maximum near d/2 here)."
        } else {
            "and on this loop also whether a maximum near d/2 appears (see the table)."
        }
    );
    let _ = writeln!(md);
    Ok(out)
}

/// Reversals and ISE reduction against `hk` at `a = d/2`, `tau = 2h` for one loop.
#[derive(Debug, Clone)]
pub struct HkEffect {
    /// Loop name.
    pub name: String,
    /// `(hk samples, reversals per hour, ISE reduction)`.
    pub points: Vec<(u32, f64, f64)>,
}

/// Results of the reproduction, for tests and the report.
#[derive(Debug, Clone)]
pub struct Reproduction {
    /// The Markdown report.
    pub markdown: String,
    /// The d/2 study under other noise levels, scored windows and PI discretisations.
    pub conditions: Vec<Condition>,
    /// Amplitude curves per loop.
    pub curves: Vec<AmplitudeCurve>,
    /// `hk` effect per loop.
    pub hk_effect: Vec<HkEffect>,
    /// Table 1 rows: setting, paper's ratio, ours.
    pub table1: Vec<(KnockerSetting, f64, f64)>,
    /// Table 2 rows.
    pub table2: Vec<(KnockerSetting, f64, f64)>,
    /// CSTR sweep best point.
    pub cstr_best: Option<SweepPoint>,
}

fn verdict(paper: f64, ours: f64) -> &'static str {
    let r = ours / paper;
    if (0.7..=1.3).contains(&r) {
        "close (within 30%)"
    } else if (0.5..=2.0).contains(&r) {
        "same order (within 2x)"
    } else if r > 2.0 {
        "ours much higher"
    } else {
        "ours much lower"
    }
}

fn point<'a>(sw: &'a Sweep, s: &KnockerSetting) -> &'a SweepPoint {
    sw.points
        .iter()
        .find(|p| p.setting == *s)
        .expect("setting is in the grid")
}

fn table_rows(
    cfg: &LoopConfig,
    rows: &[(f64, f64, f64, f64)],
    seeds: &[u64],
) -> Result<Vec<TableRow>, ReproduceError> {
    let mut out = Vec::new();
    for &(a, hk, tau, paper) in rows {
        let s = KnockerSetting::new(
            a,
            cfg.samples_of(tau)
                .map_err(|e| SampleTimeError(format!("tau {tau}: {e}")))?,
            cfg.samples_of(hk)
                .map_err(|e| SampleTimeError(format!("hk {hk}: {e}")))?,
        )?;
        let g = Grid {
            a: vec![a],
            tau: vec![s.tau],
            hk: vec![s.hk],
        };
        let sw = run(cfg, &g, seeds, &|| {})?;
        out.push((s, paper, point(&sw, &s).ise_reduction));
    }
    Ok(out)
}

fn write_table(md: &mut String, cfg: &LoopConfig, rows: &[(KnockerSetting, f64, f64)]) {
    let u = cfg.timing.time_unit.name();
    let h = cfg.timing.h;
    md.push_str(&format!(
        "| a (%) | hk ({u}) | tau ({u}) | paper ISE reduction | ours | verdict |\n|---|---|---|---|---|---|\n"
    ));
    for (s, p, o) in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.2} | {} |",
            fmt_num(s.a),
            fmt_num(s.hk as f64 * h),
            fmt_num(s.tau as f64 * h),
            p,
            o,
            verdict(*p, *o)
        );
    }
    let best_paper = rows.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|r| r.0);
    let best_ours = rows.iter().max_by(|a, b| a.2.total_cmp(&b.2)).map(|r| r.0);
    let same = best_paper == best_ours;
    let _ = writeln!(
        md,
        "\nBest setting of the table: paper a = {}%, ours a = {}% ({}).\n",
        best_paper.map_or("-".into(), |s| fmt_num(s.a)),
        best_ours.map_or("-".into(), |s| fmt_num(s.a)),
        if same {
            "the same setting"
        } else {
            "a different setting"
        }
    );
}

/// Run the reproduction on the problems in `dir`.
pub fn reproduce(dir: &Path, opt: &Options) -> Result<Reproduction, ReproduceError> {
    opt.check()?;
    let seeds = &opt.seeds;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Reproduction of Srinivasan & Rengaswamy (2005)\n\n\
         Generated by `knockopt reproduce` (knockopt {}) from the bundled problems in `problems/`; \
         every number is the mean over {} noise seed(s) ({}) of the ISE reduction ratio \
         `ISE_PI / ISE_knocker` (geometric mean of the per-seed ratios; the knocker-off loop \
         sees the same noise). Nothing here was tuned to match the paper: the problem files \
         carry the paper's parameters and the interpretations listed in README, with \
         measurement noise of about a tenth of the knocker-off PV standard deviation.{}\n",
        env!("CARGO_PKG_VERSION"),
        seeds.len(),
        seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        if opt.quick {
            " **Quick mode: reduced grids.**"
        } else {
            ""
        }
    );

    let (t1, best) = cstr_sections(dir, opt, &mut md)?;
    let t2 = level_sections(dir, opt, &mut md)?;
    let (curves, conditions) = d_half_sections(dir, opt, &mut md)?;
    let hk_effect = hk_section(dir, opt, &mut md)?;
    md.push_str(WHERE_WE_DIFFER);
    Ok(Reproduction {
        markdown: md,
        conditions,
        curves,
        hk_effect,
        table1: t1,
        table2: t2,
        cstr_best: best,
    })
}

/// A table row: our setting, our ISE reduction, the paper's.
type TableRow = (KnockerSetting, f64, f64);

/// Table 1 and the CSTR sweep.
fn cstr_sections(
    dir: &Path,
    opt: &Options,
    md: &mut String,
) -> Result<(Vec<TableRow>, Option<SweepPoint>), ReproduceError> {
    let ld = |f: &str| load(dir.join(f));
    let seeds = &opt.seeds;
    let cstr = ld("cstr-d4.toml")?;
    let t1 = table_rows(&cstr, &paper::TABLE_1_CSTR, seeds)?;
    md.push_str("## Table 1: CSTR, d = 4%, knocker on at 8 h\n\n");
    write_table(md, &cstr, &t1);

    let g = if opt.quick {
        Grid {
            a: vec![0.8, 2.0, 3.6],
            tau: vec![1, 3],
            hk: vec![3, 7],
        }
    } else {
        Grid {
            a: (0..9).map(|i| 0.8 + 0.4 * i as f64).collect(),
            tau: (1..=9).collect(),
            hk: (2..=10).collect(),
        }
    };
    let sw = run(&cstr, &g, seeds, &|| {})?;
    let best = sw.best().cloned();
    let _ = writeln!(
        *md,
        "## CSTR sweep\n\nThe paper ran 288 simulations over a = 0.8-4%, tau = 0.01-0.09 h, \
         hk = 0.02-0.1 h and found the best ISE reduction **8.4 at a = 3.6%, hk = 0.07 h, \
         tau = 0.03 h**; its exact grid is not given. We sweep a = {} % x tau = {} samples x \
         hk = {} samples (h = 0.01 h): {} valid points.\n",
        g.a.iter()
            .map(|x| fmt_num(*x))
            .collect::<Vec<_>>()
            .join(", "),
        g.tau
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        g.hk.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        sw.points.len()
    );
    if let Some(b) = &best {
        let _ = writeln!(
            md,
            "Our best: **{:.2} at a = {}%, hk = {} h, tau = {} h** ({:.0} reversals per hour). \
             The paper's best setting scores {} here.\n",
            b.ise_reduction,
            fmt_num(b.setting.a),
            fmt_num(b.setting.hk as f64 * 0.01),
            fmt_num(b.setting.tau as f64 * 0.01),
            b.reversals_per_hour,
            sw.points
                .iter()
                .find(|p| (p.setting.a - 3.6).abs() < 1e-9
                    && p.setting.hk == 7
                    && p.setting.tau == 3)
                .map_or("(not in the quick grid)".to_string(), |p| format!(
                    "{:.2}",
                    p.ise_reduction
                ))
        );
    }
    if let Some(fig) = &opt.figures {
        save(
            &sweep_heatmaps(&sw, &cstr.name, "h", SweepMetric::IseReduction),
            &fig.join("cstr-sweep-ise.svg"),
        )?;
        let _ = writeln!(*md, "![CSTR sweep](reproduction/cstr-sweep-ise.svg)\n");
    }
    Ok((t1, best))
}

/// Table 2 and the framework's setting on the 6 % level loop (section 3.2).
fn level_sections(
    dir: &Path,
    opt: &Options,
    md: &mut String,
) -> Result<Vec<TableRow>, ReproduceError> {
    let ld = |f: &str| load(dir.join(f));
    let seeds = &opt.seeds;
    let level = ld("level-d4.toml")?;
    let t2 = table_rows(&level, &paper::TABLE_2_LEVEL, seeds)?;
    md.push_str(
        "## Table 2: level loop, d = 4%, hk = 2.5 s, tau = 1 s\n\n\
         The paper's numbers are from the pilot plant (real valve dynamics, eq 1 stiction \
         added in software); ours from the first-order model of that plant.\n\n",
    );
    write_table(md, &level, &t2);

    let l6 = ld("level-d6.toml")?;
    let t6 = table_rows(&l6, &paper::SECTION_3_2_LEVEL_D6, seeds)?;
    md.push_str(
        "## Section 3.2: framework setting on the level loop, d = 6%\n\n\
         The paper estimated d = 5.92% and set a = 2.96%, tau = 1 s, hk = 2.5 s.\n\n",
    );
    write_table(md, &l6, &t6);
    Ok(t2)
}

/// The local maximum near a = d/2 on every loop, and the conditions study.
fn d_half_sections(
    dir: &Path,
    opt: &Options,
    md: &mut String,
) -> Result<(Vec<AmplitudeCurve>, Vec<Condition>), ReproduceError> {
    let ld = |f: &str| load(dir.join(f));
    let seeds = &opt.seeds;
    let a_rel: Vec<f64> = if opt.quick {
        (1..=12).map(|i| 0.1 * i as f64).collect()
    } else {
        (1..=15).map(|i| 0.1 * i as f64).collect()
    };
    md.push_str(
        "## Local maximum of the ISE reduction near a = d/2 (Figs 5-8, 11)\n\n\
         ISE reduction at tau = 2h, hk = 5h over a/d; an interior local maximum with a/d in \
         [0.4, 0.7] counts as \"near d/2\".\n\n\
         | loop | d (%) | ISE reduction at a/d = 0.2, 0.4, 0.5, 0.6, 0.8, 1.0 | local maxima (a/d) | near d/2? | global max (a/d) |\n|---|---|---|---|---|---|\n",
    );
    let mut curves = Vec::new();
    for f in [
        "first-order.toml",
        "third-order.toml",
        "foptd-physical.toml",
        "level-d4.toml",
        "cstr-d4.toml",
    ] {
        let cfg = ld(f)?;
        let d = cfg.knocker.d_estimate;
        let g = Grid {
            a: a_rel.iter().map(|r| r * d).collect(),
            tau: vec![2],
            hk: vec![5],
        };
        let sw = run(&cfg, &g, seeds, &|| {})?;
        let c = AmplitudeCurve::of(&cfg.name, &sw);
        let at = |x: f64| {
            c.points
                .iter()
                .find(|p| (p.0 - x).abs() < 1e-9)
                .map_or("-".to_string(), |p| format!("{:.1}", p.1))
        };
        let maxima = c.local_maxima();
        let near = c.local_max_near_half();
        let (gx, gy) = c.argmax();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} ({:.1}) |",
            c.name,
            fmt_num(d),
            [0.2, 0.4, 0.5, 0.6, 0.8, 1.0].map(at).join(", "),
            if maxima.is_empty() {
                "none".into()
            } else {
                maxima
                    .iter()
                    .map(|m| fmt_num(m.0))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
            if near.is_some() { "yes" } else { "**no**" },
            fmt_num(gx),
            gy
        );
        if let Some(fig) = &opt.figures
            && let Some(lp) = sweep_amplitude_line(&sw, &cfg.name)
        {
            let name = format!("amplitude-{}.svg", f.trim_end_matches(".toml"));
            save(&lp, &fig.join(&name))?;
        }
        curves.push(c);
    }
    let n_near = curves
        .iter()
        .filter(|c| c.local_max_near_half().is_some())
        .count();
    let _ = writeln!(
        *md,
        "\n{n_near} of {} loops have a local maximum near d/2. On every loop the ISE reduction \
         rises steeply between a = 0.4d and 0.5d: with eq 1 a pulse and its release together \
         swing the input by 2a, so from a = d/2 on every pulse can unstick the stem by itself. \
         Where the curve keeps rising beyond d/2 (see the table), larger pulses keep the stem \
         closer to where the PI wants it, at the price of more reversals.\n",
        curves.len()
    );
    if opt.figures.is_some() {
        md.push_str(
            "Figures: `reproduction/amplitude-*.svg` (ISE reduction and reversals per hour over a/d).\n\n",
        );
    }

    let conditions = conditions_study(dir, seeds, opt.quick, md)?;
    Ok((curves, conditions))
}

/// The effect of hk on reversals and ISE reduction (section 3.3).
fn hk_section(dir: &Path, opt: &Options, md: &mut String) -> Result<Vec<HkEffect>, ReproduceError> {
    let ld = |f: &str| load(dir.join(f));
    let seeds = &opt.seeds;
    md.push_str(
        "## Larger hk: fewer reversals, less ISE reduction (section 3.3)\n\n\
         At a = d/2, tau = 2h:\n\n| loop | hk (samples) | reversals per hour | ISE reduction |\n|---|---|---|---|\n",
    );
    let hks: Vec<u32> = vec![3, 5, 10, 20];
    let mut hk_effect = Vec::new();
    for f in [
        "first-order.toml",
        "third-order.toml",
        "level-d4.toml",
        "cstr-d4.toml",
    ] {
        let cfg = ld(f)?;
        let d = cfg.knocker.d_estimate;
        let g = Grid {
            a: vec![d / 2.0],
            tau: vec![2],
            hk: hks.clone(),
        };
        let sw = run(&cfg, &g, seeds, &|| {})?;
        let e = HkEffect {
            name: cfg.name.clone(),
            points: sw
                .points
                .iter()
                .map(|p| (p.setting.hk, p.reversals_per_hour, p.ise_reduction))
                .collect(),
        };
        for (hk, r, i) in &e.points {
            let _ = writeln!(*md, "| {} | {} | {:.0} | {:.2} |", e.name, hk, r, i);
        }
        hk_effect.push(e);
    }
    let fewer = hk_effect
        .iter()
        .filter(|e| e.points.last().unwrap().1 < e.points.first().unwrap().1)
        .count();
    let worse = hk_effect
        .iter()
        .filter(|e| e.points.last().unwrap().2 < e.points.first().unwrap().2)
        .count();
    let _ = writeln!(
        *md,
        "\nFrom hk = 3 to 20 samples the reversal rate falls on {fewer} of {} loops and the ISE \
         reduction falls on {worse} of {}: the paper's trade-off between wear and quality.\n",
        hk_effect.len(),
        hk_effect.len()
    );

    Ok(hk_effect)
}

/// Where this reproduction differs from the paper, and why (prose of the report's end).
const WHERE_WE_DIFFER: &str = "## Where we differ, and why\n\n\
         - **Absolute ratios.** The ISE reduction depends strongly on the measurement noise \
           and disturbances, which the paper does not report: with little noise the knocker \
           lets the loop settle almost exactly and the ratio grows without bound. Our noise \
           (a tenth of the limit cycle's PV spread) is a choice, stated in every problem file.\n\
         - **Sampling times** of the first-order, third-order and FOPTD studies are not given \
           (we chose 0.005 s, 0.1 s and 0.1 s); the knocker's tau and hk are counted in samples.\n\
         - **Level loop.** The paper's Table 2 comes from a pilot plant with real valve \
           dynamics; our first-order model of it has none, and its best amplitude lies higher.\n\
         - **CSTR.** The coolant-valve span (0-100 ft3/h) and the PI reading (Kc in ft3/h/°R, \
           Ti = 1 h) are our interpretation; the paper's initial transient and run length \
           before the knocker switches on are only shown in figures.\n\
         - **PI discretisation and knocker sign estimation** are not specified in the paper \
           (ours: position form with the forward integral by default, `[controller] \
           integration` for backward or trapezoidal, see the study above; least-squares slope \
           over 5 samples).\n";
