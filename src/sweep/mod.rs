//! Sensitivity sweeps: a grid over the knocker's `a`, `tau`, `hk`, each point scored against
//! the knocker-off loop and averaged over noise seeds.

pub mod figures;

use serde::Serialize;

use crate::error::{OutputError, SimError, SweepError, ValueError};
use crate::metrics::{Metrics, compare};
use crate::problem::{KnockerSetting, LoopConfig};
use crate::sim::{Exogenous, NoTrace, rollout, rollout_many_with_progress};

/// A grid of settings: amplitudes in % of span, widths and periods in samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Grid {
    /// Amplitudes (%).
    pub a: Vec<f64>,
    /// Pulse widths (samples).
    pub tau: Vec<u32>,
    /// Periods (samples).
    pub hk: Vec<u32>,
}

impl Grid {
    /// Valid settings (`tau < hk`) in the order a (slowest), tau, hk (fastest), plus the
    /// number of skipped (tau >= hk or otherwise invalid) combinations. The work is
    /// proportional to the valid settings (plus sorting), not to all combinations, so a grid
    /// whose [`Grid::count_valid`] passed the limits is built quickly however long its lists.
    pub fn settings(&self) -> (Vec<KnockerSetting>, usize) {
        if !self.a.iter().any(|&a| KnockerSetting::amplitude_valid(a)) {
            // Nothing valid; the per-tau lists below would otherwise be built for nothing.
            return (Vec::new(), self.len());
        }
        // hk indices by value: the valid hk of a tau are a suffix, put back in list order.
        let mut by_value: Vec<usize> = (0..self.hk.len()).collect();
        by_value.sort_by_key(|&i| self.hk[i]);
        // Only the taus with at least one valid hk, and only valid amplitudes, are walked,
        // so the time is proportional to the settings built, not to the lists' product.
        let valid_hk: Vec<(u32, Vec<u32>)> = self
            .tau
            .iter()
            .filter(|&&tau| tau >= 1)
            .map(|&tau| {
                let start = by_value.partition_point(|&i| self.hk[i] <= tau);
                let mut idx = by_value[start..].to_vec();
                idx.sort_unstable();
                (
                    tau,
                    idx.into_iter().map(|i| self.hk[i]).collect::<Vec<u32>>(),
                )
            })
            .filter(|(_, hks)| !hks.is_empty())
            .collect();
        let mut v = Vec::new();
        for &a in self
            .a
            .iter()
            .filter(|&&a| KnockerSetting::amplitude_valid(a))
        {
            for (tau, hks) in &valid_hk {
                for &hk in hks {
                    if let Ok(s) = KnockerSetting::new(a, *tau, hk) {
                        v.push(s);
                    }
                }
            }
        }
        let skipped = self.len() - v.len();
        (v, skipped)
    }

    /// Number of combinations (valid or not), saturating.
    pub fn len(&self) -> usize {
        self.a
            .len()
            .saturating_mul(self.tau.len())
            .saturating_mul(self.hk.len())
    }

    /// Number of valid settings ([`Grid::settings`]'s length) counted without building them
    /// (sorting `hk` once), so a grid too large for the limits is refused before its memory is
    /// taken. Amplitudes outside [0, 100] % count as invalid, as in [`Grid::settings`].
    pub fn count_valid(&self) -> u128 {
        let mut hk = self.hk.clone();
        hk.sort_unstable();
        let per_a: u128 = self
            .tau
            .iter()
            .filter(|&&t| t >= 1)
            .map(|&t| (hk.len() - hk.partition_point(|&h| h <= t)) as u128)
            .sum();
        per_a
            * self
                .a
                .iter()
                .filter(|&&a| KnockerSetting::amplitude_valid(a))
                .count() as u128
    }

    /// True when a dimension is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Most seeds a seed list may select.
pub const MAX_SEEDS: u64 = 10_000;

/// Parse a seed list (`--seeds`): `a..b` (end excluded), `a..=b`, or `s1,s2,...`; at most
/// [`MAX_SEEDS`], counted before anything is allocated.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, ValueError> {
    const MAX: u64 = MAX_SEEDS;
    let e = |m: String| ValueError::new("seeds", m);
    let bad = |t: &str| e(format!("'{t}' is not a whole number >= 0"));
    let num = |t: &str| t.trim().parse::<u64>().map_err(|_| bad(t));
    let too_many = |n: u128| e(format!("'{s}' selects {n} seeds, at most {MAX}"));
    // Ranges are counted before anything is allocated.
    let range = |a: u64, end_excl: u128| -> Result<Vec<u64>, ValueError> {
        let n = end_excl.saturating_sub(a as u128);
        if n > MAX as u128 {
            return Err(too_many(n));
        }
        Ok((0..n as u64).map(|i| a + i).collect())
    };
    let v: Vec<u64> = if let Some((a, b)) = s.split_once("..=") {
        range(num(a)?, num(b)? as u128 + 1)?
    } else if let Some((a, b)) = s.split_once("..") {
        range(num(a)?, num(b)? as u128)?
    } else {
        let parts = s.split(',').count() as u128;
        if parts > MAX as u128 {
            return Err(too_many(parts));
        }
        s.split(',').map(num).collect::<Result<_, _>>()?
    };
    if v.is_empty() {
        return Err(e(format!("'{s}' selects no seed")));
    }
    Ok(v)
}

/// Parse `start:stop:count` (inclusive, evenly spaced) or a comma list into numbers.
pub fn parse_range(s: &str) -> Result<Vec<f64>, ValueError> {
    parse_range_text(s).map_err(|m| ValueError::new("range", m))
}

fn parse_range_text(s: &str) -> Result<Vec<f64>, String> {
    let s = s.trim();
    let num = |t: &str| -> Result<f64, String> {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("'{t}' is not a finite number"))
    };
    if s.contains(':') {
        let p: Vec<&str> = s.split(':').collect();
        if p.len() != 3 {
            return Err(format!("range '{s}' must be start:stop:count"));
        }
        let (a, b) = (num(p[0])?, num(p[1])?);
        let n: u64 = p[2]
            .trim()
            .parse()
            .map_err(|_| format!("count '{}' in '{s}' must be a whole number >= 1", p[2]))?;
        if n == 0 {
            return Err(format!("count in '{s}' must be at least 1"));
        }
        if n > 100_000 {
            return Err(format!("count {n} in '{s}' is more than 100000 values"));
        }
        if n == 1 {
            if a != b {
                return Err(format!("range '{s}' with count 1 needs start = stop"));
            }
            return Ok(vec![a]);
        }
        Ok((0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect())
    } else {
        let v: Result<Vec<f64>, String> = s.split(',').map(num).collect();
        let v = v?;
        if v.is_empty() {
            return Err("empty list".into());
        }
        Ok(v)
    }
}

/// One scored grid point, averaged over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    /// The setting.
    pub setting: KnockerSetting,
    /// `a / d` (d = the problem's stiction estimate).
    pub a_rel: f64,
    /// `a * tau` (% x time units).
    pub energy: f64,
    /// Geometric mean over seeds of `ISE_knocker / ISE_PI`.
    pub ise_ratio: f64,
    /// `1 / ise_ratio`: the ISE reduction ratio.
    pub ise_reduction: f64,
    /// Smallest per-seed ISE reduction.
    pub ise_reduction_min: f64,
    /// Largest per-seed ISE reduction.
    pub ise_reduction_max: f64,
    /// 10th percentile over the seeds of the per-seed ISE reduction (linear interpolation
    /// between order statistics).
    pub ise_reduction_p10: f64,
    /// 90th percentile of the per-seed ISE reduction.
    pub ise_reduction_p90: f64,
    /// 10th percentile over the seeds of the reversals per hour.
    pub reversals_per_hour_p10: f64,
    /// 90th percentile of the reversals per hour.
    pub reversals_per_hour_p90: f64,
    /// Geometric mean of `IAE_knocker / IAE_PI`.
    pub iae_ratio: f64,
    /// Mean reversals per hour.
    pub reversals_per_hour: f64,
    /// Mean travel per hour (%/h).
    pub travel_per_hour: f64,
    /// Mean share of samples at an output limit.
    pub saturated_fraction: f64,
    /// Why the point has no score (divergence), if so.
    pub error: Option<String>,
}

/// A finished sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    /// The grid.
    pub grid: Grid,
    /// Seeds averaged.
    pub seeds: Vec<u64>,
    /// Stiction estimate used for `a_rel`.
    pub d: f64,
    /// Sampling time.
    pub h: f64,
    /// Knocker-off metrics per seed.
    pub baseline: Vec<Metrics>,
    /// Points, in grid order (a, tau, hk), tau >= hk skipped.
    pub points: Vec<SweepPoint>,
    /// Combinations skipped because tau >= hk.
    pub skipped: usize,
}

fn geo_mean(v: &[f64]) -> f64 {
    (v.iter().map(|x| x.ln()).sum::<f64>() / v.len() as f64).exp()
}

/// Score every valid setting of `grid` on `cfg` for each seed (rollouts in parallel) and
/// average. Deterministic: the same inputs give the same points whatever the thread count.
/// The logic switch is not applied (a sweep studies the knocker itself).
pub fn run(
    cfg: &LoopConfig,
    grid: &Grid,
    seeds: &[u64],
    progress: &(dyn Fn() + Sync),
) -> Result<Sweep, SimError> {
    let (settings, skipped) = grid.settings();
    let opts: Vec<Option<KnockerSetting>> = settings.iter().map(|s| Some(*s)).collect();
    let mut baseline = Vec::new();
    // per seed, per point: Ok(comparison) or Err(message)
    let mut per_seed = Vec::new();
    for &seed in seeds {
        let exo = Exogenous::new(cfg, seed);
        let base = Metrics::from_stats(&rollout(cfg, &exo, None, &mut NoTrace)?, cfg, None);
        baseline.push(base);
        let res = rollout_many_with_progress(cfg, &exo, &opts, progress);
        per_seed.push(
            res.into_iter()
                .zip(&settings)
                .map(|(r, s)| {
                    r.map(|st| compare(Some(*s), Metrics::from_stats(&st, cfg, Some(*s)), base))
                })
                .collect::<Vec<_>>(),
        );
    }
    let d = cfg.knocker.d_estimate;
    let h = cfg.timing.h;
    let points = settings
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut err = None;
            let mut cs = Vec::new();
            for (k, ps) in per_seed.iter().enumerate() {
                match &ps[i] {
                    Ok(c) => cs.push(*c),
                    Err(e) => {
                        err.get_or_insert_with(|| format!("seed {}: {e}", seeds[k]));
                    }
                }
            }
            let nan = f64::NAN;
            if err.is_some() || cs.is_empty() {
                return SweepPoint {
                    setting: *s,
                    a_rel: if d > 0.0 { s.a / d } else { nan },
                    energy: s.energy(h),
                    ise_ratio: nan,
                    ise_reduction: nan,
                    ise_reduction_min: nan,
                    ise_reduction_max: nan,
                    ise_reduction_p10: nan,
                    ise_reduction_p90: nan,
                    reversals_per_hour_p10: nan,
                    reversals_per_hour_p90: nan,
                    iae_ratio: nan,
                    reversals_per_hour: nan,
                    travel_per_hour: nan,
                    saturated_fraction: nan,
                    error: err,
                };
            }
            let n = cs.len() as f64;
            let ratios: Vec<f64> = cs.iter().map(|c| c.ise_ratio).collect();
            let ise_ratio = geo_mean(&ratios);
            let sorted = |mut v: Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v
            };
            let red = sorted(cs.iter().map(|c| c.ise_reduction).collect());
            let rev = sorted(cs.iter().map(|c| c.knocker.reversals_per_hour).collect());
            SweepPoint {
                setting: *s,
                a_rel: if d > 0.0 { s.a / d } else { nan },
                energy: s.energy(h),
                ise_ratio,
                ise_reduction: 1.0 / ise_ratio,
                ise_reduction_min: cs.iter().map(|c| c.ise_reduction).fold(f64::MAX, f64::min),
                ise_reduction_max: cs.iter().map(|c| c.ise_reduction).fold(f64::MIN, f64::max),
                ise_reduction_p10: crate::metrics::percentile(&red, 0.1),
                ise_reduction_p90: crate::metrics::percentile(&red, 0.9),
                reversals_per_hour_p10: crate::metrics::percentile(&rev, 0.1),
                reversals_per_hour_p90: crate::metrics::percentile(&rev, 0.9),
                iae_ratio: geo_mean(&cs.iter().map(|c| c.iae_ratio).collect::<Vec<_>>()),
                reversals_per_hour: cs.iter().map(|c| c.knocker.reversals_per_hour).sum::<f64>()
                    / n,
                travel_per_hour: cs.iter().map(|c| c.knocker.travel_per_hour).sum::<f64>() / n,
                saturated_fraction: cs.iter().map(|c| c.knocker.saturated_fraction).sum::<f64>()
                    / n,
                error: None,
            }
        })
        .collect();
    Ok(Sweep {
        grid: grid.clone(),
        seeds: seeds.to_vec(),
        d,
        h,
        baseline,
        points,
        skipped,
    })
}

impl Sweep {
    /// CSV, one row per point.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "a,a_rel,tau_samples,hk_samples,tau,hk,energy,ise_reduction,ise_ratio,ise_reduction_min,ise_reduction_max,iae_ratio,reversals_per_hour,travel_per_hour,saturated_fraction,error,ise_reduction_p10,ise_reduction_p90,reversals_per_hour_p10,reversals_per_hour_p90\n",
        );
        for p in &self.points {
            let k = p.setting;
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                k.a,
                p.a_rel,
                k.tau,
                k.hk,
                k.tau as f64 * self.h,
                k.hk as f64 * self.h,
                p.energy,
                p.ise_reduction,
                p.ise_ratio,
                p.ise_reduction_min,
                p.ise_reduction_max,
                p.iae_ratio,
                p.reversals_per_hour,
                p.travel_per_hour,
                p.saturated_fraction,
                p.error.as_deref().unwrap_or("").replace(',', ";"),
                p.ise_reduction_p10,
                p.ise_reduction_p90,
                p.reversals_per_hour_p10,
                p.reversals_per_hour_p90,
            );
        }
        s
    }

    /// The scored point with the largest ISE reduction.
    pub fn best(&self) -> Option<&SweepPoint> {
        self.points
            .iter()
            .filter(|p| p.error.is_none())
            .max_by(|a, b| a.ise_reduction.total_cmp(&b.ise_reduction))
    }
}

/// Settings of a sweep as a workflow (`knockopt sweep`): the grid as given (amplitudes in %
/// or in multiples of d, widths and periods in samples or in the problem's time unit), the
/// seeds and the limits. [`SweepSettings::grid`] turns them into a [`Grid`] for a loop;
/// [`sweep`] checks the limits and runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSettings {
    /// Amplitudes: % of span, or multiples of the problem's `d` with `a_rel`. Default 20
    /// from 0.1 to 2.
    pub a: Vec<f64>,
    /// Read `a` as multiples of the problem's stiction estimate `d`. Default false.
    pub a_rel: bool,
    /// Pulse widths: samples, or time units with `time`. Default 1 to 5.
    pub tau: Vec<f64>,
    /// Periods: samples, or time units with `time`. Default 2 to 10.
    pub hk: Vec<f64>,
    /// Read `tau` and `hk` in the problem's time unit (whole multiples of h). Default false.
    pub time: bool,
    /// Noise seeds averaged. Default (None): the optimiser's validation seeds for the
    /// problem ([`SweepSettings::seeds`]).
    pub seeds: Option<Vec<u64>>,
    /// Resource limits.
    pub limits: Limits,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            a: (0..20).map(|i| 0.1 + 0.1 * i as f64).collect(),
            a_rel: false,
            tau: (1..=5).map(f64::from).collect(),
            hk: (2..=10).map(f64::from).collect(),
            time: false,
            seeds: None,
            limits: Limits::default(),
        }
    }
}

impl SweepSettings {
    /// The grid for `cfg`: amplitudes scaled by `d` with `a_rel` and within [0, 100] %,
    /// widths and periods whole samples (converted from time units with `time`), at least
    /// one valid setting. Errors name the field (`a`, `tau`, `hk`).
    pub fn grid(&self, cfg: &LoopConfig) -> Result<Grid, ValueError> {
        let mut a = self.a.clone();
        if self.a_rel {
            a.iter_mut().for_each(|x| *x *= cfg.knocker.d_estimate);
        }
        if let Some(x) = a.iter().find(|x| !(0.0..=100.0).contains(*x)) {
            return Err(ValueError::new(
                "a",
                format!(
                    "amplitude {}% is outside [0, 100] % of span",
                    crate::fmt::Exact(*x)
                ),
            ));
        }
        let samples = |name: &str, v: &[f64]| -> Result<Vec<u32>, ValueError> {
            v.iter()
                .map(|&x| {
                    if self.time {
                        cfg.samples_of(x)
                            .map_err(|e| ValueError::new(name, format!("{}: {e}", crate::fmt::Exact(x))))
                    } else if x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64 {
                        Ok(x as u32)
                    } else {
                        Err(ValueError::new(
                            name,
                            format!(
                                "{}: must be a whole number of samples (for a value in {}, set time: --time)",
                                crate::fmt::Exact(x),
                                cfg.timing.time_unit.name()
                            ),
                        ))
                    }
                })
                .collect()
        };
        let g = Grid {
            a,
            tau: samples("tau", &self.tau)?,
            hk: samples("hk", &self.hk)?,
        };
        // A width or period of 0 samples is no pulse: refused here rather than dropped
        // with the tau >= hk combinations, which the report counts as skipped.
        for (name, v) in [("tau", &g.tau), ("hk", &g.hk)] {
            if v.contains(&0) {
                return Err(ValueError::new(
                    name,
                    "0 samples: a pulse width and a period are at least 1 sample",
                ));
            }
        }
        if g.count_valid() == 0 {
            return Err(ValueError::new(
                "tau",
                "the grid has no valid setting: every tau must be >= 1 and below some hk",
            ));
        }
        Ok(g)
    }

    /// The seeds: as given, or else the validation seeds the optimiser uses for `cfg` (its
    /// `[optimize] validation_seeds`, by default the 16 seeds after the training seeds), so
    /// that a sweep's means and 10-90 % bands rest on the same noise as the optimiser's
    /// validated figures, not on one noise sequence ([`crate::problem::seeds::validation_seeds`]).
    pub fn seeds(&self, cfg: &LoopConfig) -> Vec<u64> {
        self.seeds
            .clone()
            .unwrap_or_else(|| crate::problem::seeds::validation_seeds(cfg))
    }
}

/// A sweep as one call: the grid of `s` for `cfg`, its limits checked before any setting or
/// result takes memory, then [`run`] (`progress` called once per rollout).
pub fn sweep(
    cfg: &LoopConfig,
    s: &SweepSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<Sweep, SweepError> {
    let g = s.grid(cfg)?;
    let seeds = s.seeds(cfg);
    check_limits(cfg, &g, &seeds, &s.limits)?;
    Ok(run(cfg, &g, &seeds, progress)?)
}

/// The resource limits of a sweep, checked before its settings or results take memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Most rollouts (valid grid points x seeds). Default 2,000,000.
    pub max_rollouts: usize,
    /// Most memory for the results and the seeds' input signals (MB). Default 4096.
    pub max_memory_mb: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_rollouts: 2_000_000,
            max_memory_mb: 4096.0,
        }
    }
}

/// Check a sweep of `grid` over `seeds` on `cfg` against `limits` (counting the grid, not
/// building it); returns the number of valid points.
pub fn check_limits(
    cfg: &LoopConfig,
    grid: &Grid,
    seeds: &[u64],
    limits: &Limits,
) -> Result<usize, SweepError> {
    crate::output::check_memory_limit(limits.max_memory_mb)?;
    let n_points = usize::try_from(grid.count_valid()).unwrap_or(usize::MAX);
    let total = n_points.saturating_mul(seeds.len());
    if total > limits.max_rollouts {
        return Err(SweepError::TooManyRollouts {
            points: n_points,
            seeds: seeds.len(),
            rollouts: total,
            samples: cfg.timing.n_steps,
            limit: limits.max_rollouts,
        });
    }
    // Per (point, seed) the metrics of one rollout; per point its averages and output rows;
    // per seed its input signals (and prepared knocker-off state) for the whole run.
    let bytes = total as f64 * std::mem::size_of::<Metrics>() as f64
        + n_points as f64 * (std::mem::size_of::<SweepPoint>() as f64 + 1024.0)
        + seeds.len() as f64
            * cfg.timing.n_steps as f64
            * crate::sim::SCENARIO_BYTES_PER_SAMPLE as f64;
    crate::output::memory_guard(
        &format!("the sweep of {n_points} points x {} seeds", seeds.len()),
        bytes,
        limits.max_memory_mb,
    )?;
    Ok(n_points)
}

impl Sweep {
    /// Write `sweep.csv`, `sweep.json` (with the problem file `problem` named) and the
    /// figures into `dir`; returns the file names written.
    pub fn write_dir(
        &self,
        cfg: &LoopConfig,
        problem: &std::path::Path,
        dir: &std::path::Path,
        fmt: crate::output::plot::Format,
    ) -> Result<Vec<String>, OutputError> {
        use figures::{SweepMetric, sweep_amplitude_line, sweep_heatmaps};
        let unit = cfg.timing.time_unit.name();
        crate::output::create_dir(dir)?;
        crate::output::write_atomic(&dir.join("sweep.csv"), self.to_csv().as_bytes())?;
        #[derive(serde::Serialize)]
        struct J<'a> {
            software: String,
            problem: String,
            loop_name: &'a str,
            time_unit: &'a str,
            sweep: &'a Sweep,
        }
        crate::output::write_json(
            &dir.join("sweep.json"),
            &J {
                software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
                problem: problem.display().to_string(),
                loop_name: &cfg.name,
                time_unit: unit,
                sweep: self,
            },
        )?;
        let ext = fmt.ext();
        let mut written = vec!["sweep.csv".to_string(), "sweep.json".to_string()];
        for (m, name) in [
            (SweepMetric::IseReduction, "ise-reduction"),
            (SweepMetric::ReversalRate, "reversal-rate"),
        ] {
            let f = format!("heatmap-{name}.{ext}");
            crate::output::plot::save(&sweep_heatmaps(self, &cfg.name, unit, m), &dir.join(&f))?;
            written.push(f);
        }
        if let Some(lp) = sweep_amplitude_line(self, &cfg.name) {
            let f = format!("amplitude-line.{ext}");
            crate::output::plot::save(&lp, &dir.join(&f))?;
            written.push(f);
        }
        Ok(written)
    }
}
