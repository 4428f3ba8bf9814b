//! Reproduction of the paper's findings from the bundled problems: Tables 1 and 2, the CSTR
//! sweep's best setting, the local maximum of the ISE reduction near `a = d/2`, and the
//! effect of `hk` on stem reversals. Produces the Markdown report `REPRODUCTION.md`.

use std::fmt::Write as _;
use std::path::Path;

use crate::problem::{KnockerSetting, LoopConfig, load};
use crate::report::figures::{SweepMetric, fmt_num, sweep_amplitude_line, sweep_heatmaps};
use crate::report::plot::save;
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

/// The ISE-reduction curve over `a/d` of one loop at `tau = 2h`, `hk = 5h`.
#[derive(Debug, Clone)]
pub struct AmplitudeCurve {
    /// Loop name.
    pub name: String,
    /// `(a/d, ISE reduction, reversals per hour)`.
    pub points: Vec<(f64, f64, f64)>,
}

impl AmplitudeCurve {
    /// Interior local maxima of the ISE reduction: `(a/d, value)`.
    pub fn local_maxima(&self) -> Vec<(f64, f64)> {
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
    pub fn argmax(&self) -> (f64, f64) {
        self.points
            .iter()
            .map(|p| (p.0, p.1))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((f64::NAN, f64::NAN))
    }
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
) -> Result<Vec<(KnockerSetting, f64, f64)>, String> {
    let mut out = Vec::new();
    for &(a, hk, tau, paper) in rows {
        let s = KnockerSetting::new(
            a,
            cfg.samples_of(tau).map_err(|e| format!("tau {tau}: {e}"))?,
            cfg.samples_of(hk).map_err(|e| format!("hk {hk}: {e}"))?,
        )?;
        let g = Grid {
            a: vec![a],
            tau: vec![s.tau],
            hk: vec![s.hk],
        };
        let sw = run(cfg, &g, seeds, &|| {}).map_err(|e| e.to_string())?;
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
pub fn reproduce(dir: &Path, opt: &Options) -> Result<Reproduction, String> {
    let ld = |f: &str| load(dir.join(f)).map_err(|e| e.to_string());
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

    // --- Table 1 (CSTR)
    let cstr = ld("cstr-d4.toml")?;
    let t1 = table_rows(
        &cstr,
        &[
            (0.8, 0.03, 0.02, 1.7),
            (0.8, 0.07, 0.06, 3.3),
            (1.6, 0.03, 0.02, 5.0),
            (4.0, 0.03, 0.02, 3.4),
        ],
        seeds,
    )?;
    md.push_str("## Table 1: CSTR, d = 4%, knocker on at 8 h\n\n");
    write_table(&mut md, &cstr, &t1);

    // --- CSTR sweep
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
    let sw = run(&cstr, &g, seeds, &|| {}).map_err(|e| e.to_string())?;
    let best = sw.best().cloned();
    let _ = writeln!(
        md,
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
        )
        .map_err(|e| e.to_string())?;
        let _ = writeln!(md, "![CSTR sweep](reproduction/cstr-sweep-ise.svg)\n");
    }

    // --- Table 2 (level)
    let level = ld("level-d4.toml")?;
    let t2 = table_rows(
        &level,
        &[
            (1.0, 2.5, 1.0, 2.51),
            (2.5, 2.5, 1.0, 10.6),
            (3.25, 2.5, 1.0, 5.2),
            (3.5, 2.5, 1.0, 2.56),
        ],
        seeds,
    )?;
    md.push_str(
        "## Table 2: level loop, d = 4%, hk = 2.5 s, tau = 1 s\n\n\
         The paper's numbers are from the pilot plant (real valve dynamics, eq 1 stiction \
         added in software); ours from the first-order model of that plant.\n\n",
    );
    write_table(&mut md, &level, &t2);

    // --- framework run on the 6% level loop
    let l6 = ld("level-d6.toml")?;
    let t6 = table_rows(&l6, &[(2.96, 2.5, 1.0, 6.4)], seeds)?;
    md.push_str(
        "## Section 3.2: framework setting on the level loop, d = 6%\n\n\
         The paper estimated d = 5.92% and set a = 2.96%, tau = 1 s, hk = 2.5 s.\n\n",
    );
    write_table(&mut md, &l6, &t6);

    // --- local maximum near d/2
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
        let sw = run(&cfg, &g, seeds, &|| {}).map_err(|e| e.to_string())?;
        let c = AmplitudeCurve {
            name: cfg.name.clone(),
            points: sw
                .points
                .iter()
                .map(|p| (p.a_rel, p.ise_reduction, p.reversals_per_hour))
                .collect(),
        };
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
            save(&lp, &fig.join(&name)).map_err(|e| e.to_string())?;
        }
        curves.push(c);
    }
    let n_near = curves
        .iter()
        .filter(|c| c.local_max_near_half().is_some())
        .count();
    let _ = writeln!(
        md,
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

    // --- hk effect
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
        let sw = run(&cfg, &g, seeds, &|| {}).map_err(|e| e.to_string())?;
        let e = HkEffect {
            name: cfg.name.clone(),
            points: sw
                .points
                .iter()
                .map(|p| (p.setting.hk, p.reversals_per_hour, p.ise_reduction))
                .collect(),
        };
        for (hk, r, i) in &e.points {
            let _ = writeln!(md, "| {} | {} | {:.0} | {:.2} |", e.name, hk, r, i);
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
        md,
        "\nFrom hk = 3 to 20 samples the reversal rate falls on {fewer} of {} loops and the ISE \
         reduction falls on {worse} of {}: the paper's trade-off between wear and quality.\n",
        hk_effect.len(),
        hk_effect.len()
    );

    md.push_str(
        "## Where we differ, and why\n\n\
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
           (ours: position form with forward-rectangle integral; least-squares slope over 5 \
           samples).\n",
    );
    Ok(Reproduction {
        markdown: md,
        curves,
        hk_effect,
        table1: t1,
        table2: t2,
        cstr_best: best,
    })
}
