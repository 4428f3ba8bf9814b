//! Stick-slip episodes: evidence of stiction that needs no oscillation.
//!
//! A historian window of a sticky valve often holds only one or two episodes in which the
//! controller output ramps while the stem stays (the PV stays within its noise band), after
//! which the stem slips and the PV jumps. This module finds such episodes, in the spirit of
//! the pattern methods of Kano et al. (2004, "Practical model and detection algorithm for
//! valve stiction", IFAC DYCOPS) and Yamashita (2006, "An automatic method for detection of
//! valve stiction in process control loops", Control Eng. Practice 14): the stuck phase and
//! the jump are read off the time series directly.
//!
//! The signal that follows the stem is the PV itself for self-regulating loops (flow and
//! the like) and the PV's slope for integrating (level) loops, whose inflow/outflow balance
//! is what the stem sets. On level loops a slip is a change of the PV's mean slope: with
//! `L` = [`SLOPE_WINDOW`], `D(k) = (pv[k + L] - 2 pv[k] + pv[k - L]) / L` beyond
//! [`JUMP_SIGMAS`] of its noise `sqrt 6 sigma_pv / L` and the largest within `L` either
//! side; the stuck phase runs from the previous such change, over it the OP travels at least
//! `OP_SIGMAS sqrt 2 sigma_op` (white noise through a PI's gain, not a random walk), its own
//! mean does not change by half that across the slip (a set-point kick), and the change
//! persists over `2 L` ([`PERSIST`]); the band is each such phase's own OP travel. On the
//! PV, with `y` that signal, `sigma_y` and `sigma_op` the noise levels
//! (robust: 1.4826 MAD of the first differences over sqrt 2), an **episode** is a sample `k`
//! where
//! - `y` jumps: `|y[k + JUMP_SAMPLES] - y[k]| > JUMP_SIGMAS sigma_y` (the slip), and by more
//!   than `JUMP_SPREADS` robust sigmas of all such `JUMP_SAMPLES`-sample changes of `y`;
//! - before it, `y` stayed within a band of `STUCK_SIGMAS sigma_y` for at least
//!   `MIN_STUCK` samples (the stuck phase, grown backwards from `k`);
//! - over the stuck phase the OP travelled more than its noise allows
//!   (`|Δop| >= OP_SIGMAS sigma_op sqrt(length)`, the random-walk scale of a controller
//!   following noise) and one way (`|Δop|` at least `MONOTONE` of its path length);
//! - the OP did not itself jump during the slip (by less than half the stuck-phase travel):
//!   a PV that jumps because the controller kicked it (a set-point step) is no slip;
//! - the signal did not repeat itself exactly over most of the stuck phase
//!   (`FROZEN_STUCK`): a value held unchanged and then stepping is a historian's
//!   compression or a frozen export (counted as `compressed`), not a stem.
//!
//! The **apparent band**: for the one-parameter model (eq 1) the stem slips once
//! `|u - x| > d`, where `x` is the OP at the previous slip, so the OP moves `d` from slip to
//! slip whatever path it took and however a load moved the PV meanwhile. With two or more
//! episodes the band is the median of `|op[slip_i+1] - op[slip_i]|` over consecutive
//! episodes, with their range as the spread; a pair is kept only when the OP moved from slip
//! to slip the way the second stuck phase did and at least as far (a slip missed in between
//! reads 0 or 2d: this drops the 0s), and then made consistent with eq 1 by
//! `slip_readings` (no reading below a stuck phase's OP travel; a reading over missed
//! slips divided by their count). Without a kept pair, or
//! with one episode, the stuck phases' OP travel (cut short when a
//! load moves the PV while the stem holds). Measured on simulated windows with a drifting
//! load (`cargo run --release --example estimate_accuracy -- stick-slip`): the stuck-phase
//! travel read 0.2-0.6 of the band on a flow loop, the slip-to-slip reading 0.9-1.0.
//!
//! The thresholds are first choices, written down before the real windows were scored, and
//! not tuned on them; `examples/estimate_accuracy.rs` reports them on simulated windows and
//! on the shared real windows.

use serde::Serialize;

use super::shape::LoopType;

/// Samples over which a slip's jump is measured.
pub const JUMP_SAMPLES: usize = 3;
/// A slip moves the stem-following signal by more than this many noise sigmas.
pub const JUMP_SIGMAS: f64 = 6.0;
/// ... and by more than this many robust sigmas (1.4826 MAD) of the signal's changes over
/// [`JUMP_SAMPLES`] samples: where a drifting load moves the PV by more than its noise from
/// sample to sample (the study's flow loop at noise x 1: those changes spread 2.2-2.9 times
/// what white noise gives), a jump of [`JUMP_SIGMAS`] noise sigmas is one of its common
/// moves. For white noise the noise threshold rules (2.5 x sqrt 2 sigma = 3.5 sigma, below
/// [`JUMP_SIGMAS`]). Chosen among 2, 2.5, 3, 3.5, 4 and 5 on the study's development and
/// fresh seeds, then judged once on held-out seeds (README, "The jump against the PV's own
/// moves").
pub const JUMP_SPREADS: f64 = 2.5;
/// The stuck phase keeps the stem-following signal within this many noise sigmas.
pub const STUCK_SIGMAS: f64 = 4.0;
/// Fewest samples of a stuck phase.
pub const MIN_STUCK: usize = 5;
/// Longest stuck phase searched (samples): bounds the work on long flat records.
pub const MAX_STUCK: usize = 5000;
/// The OP's travel over a stuck phase exceeds this many noise sigmas x sqrt(length).
pub const OP_SIGMAS: f64 = 4.0;
/// The OP's net travel over a stuck phase is at least this share of its path length.
pub const MONOTONE: f64 = 0.6;
/// The stem-following signal resolves slips when its 2-98 % range spans at least this many
/// noise sigmas (room for a stuck band of [`STUCK_SIGMAS`] and a jump of [`JUMP_SIGMAS`]
/// twice over); below it, finding no episode proves nothing.
pub const RESOLVE_SIGMAS: f64 = 20.0;
/// Self-regulating loops: a window whose plain episodes make a finding is read again
/// against the PV's least-squares trend over the `TREND_SAMPLES + 1` samples up to each
/// candidate jump (the jump is the move beyond the trend's extrapolation, the stuck phase
/// holds within [`STUCK_SIGMAS`] of the trend line), and that reading is kept where it
/// makes a finding too. A load that moves the PV while the stem holds cuts a flat stuck
/// phase short (its OP travel then reads a fraction of the band) and hides slips among its
/// moves (a slip missed between two read ones doubles a slip-to-slip reading). Chosen
/// among 10, 16 and 24 samples, and against taking the detrended reading wherever it makes
/// a finding (which flagged 4 of 6 good flow valves at noise x 3 on the fresh seeds), on
/// the study's development and fresh seeds, then judged once on the held-out seeds
/// (README, "The jump against the PV's trend").
pub const TREND_SAMPLES: usize = 16;
/// ... over the samples since the last slip only, and none where those are fewer than this.
pub const TREND_MIN_SAMPLES: usize = 5;
/// Integrating (level) loops: samples over which the PV's mean slope is taken on each side of
/// a candidate slip (a slip there is a change of that mean slope: see the module doc).
pub const SLOPE_WINDOW: usize = 8;
/// A slip's change of slope, measured over twice [`SLOPE_WINDOW`], is at least this share of
/// the change over the window: 1 for a kink (the stem slips and holds again), 0.5 for a
/// step or bump of the PV, 2 for a steady curvature, and below 0.3 only for an oscillation
/// whose period is 1.6-2.7 windows, whose half periods are no slips. Chosen after seeing
/// the shared window 2111LIC31102B_20250224_0006 (a good valve; three such half periods
/// read as episodes); on the simulated study it removes no episode.
pub const PERSIST: f64 = 0.3;
/// A stuck phase with more than this share of exactly repeated samples is a frozen export
/// (compression), not a stem.
pub const FROZEN_STUCK: f64 = 0.6;
/// Episodes needed for a stiction finding from stick-slip evidence alone: at least this
/// many ...
pub const MIN_EPISODES: usize = 2;
/// ... and at least one per this many samples: a rate, not a count, because a long record
/// holds a few chance jumps after an OP ramp even with a good valve (ISDB PAP7: 3 in
/// 14,101 samples; the sticky windows of the shared data have 2 or more in 750).
pub const SAMPLES_PER_EPISODE: usize = 2000;

/// One stick-slip episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Episode {
    /// First sample of the stuck phase.
    pub start: usize,
    /// Sample at which the slip starts: the last before the signal leaves the stuck band.
    pub slip: usize,
    /// Signed OP travel over the stuck phase (% of span): the apparent band.
    pub op_travel: f64,
    /// Signed jump of the stem-following signal over the slip.
    pub jump: f64,
}

/// The stick-slip evidence of a window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StickSlip {
    /// The stem-following signal used: `"pv"` or `"pv slope"` (integrating loops).
    pub signal: &'static str,
    /// Noise sigma of that signal (for `"pv slope"`: of the change of the mean slope over
    /// [`SLOPE_WINDOW`] samples, which is what a slip moves).
    pub signal_noise: f64,
    /// 2-98 % range of that signal (for `"pv slope"`: of the mean slope over
    /// [`SLOPE_WINDOW`] samples).
    pub signal_range: f64,
    /// Noise sigma of the OP.
    pub op_noise: f64,
    /// The episodes found, in time order.
    pub episodes: Vec<Episode>,
    /// Median apparent band over the episodes (% of span), if any.
    pub band: Option<f64>,
    /// Smallest and largest apparent band of the episodes.
    pub band_range: Option<(f64, f64)>,
    /// Slip-to-slip readings behind [`StickSlip::band`]: 0 when the band is the stuck
    /// phases' own OP travel (one episode, or no consistent pair), which a load moving the
    /// PV while the stem holds cuts short.
    pub pairs: usize,
    /// Jumps after a stuck phase in which the signal repeated itself exactly for more than
    /// [`FROZEN_STUCK`] of its samples (historian compression, not a stem): not counted as
    /// episodes.
    pub compressed: usize,
    /// Episodes needed for a finding on this window ([`MIN_EPISODES`],
    /// [`SAMPLES_PER_EPISODE`]).
    pub needed: usize,
    /// The episodes were read against the PV's local trend ([`TREND_SAMPLES`]): on the PV
    /// of a self-regulating loop whose episodes made a finding read plainly too.
    pub detrended: bool,
}

impl StickSlip {
    /// Whether a slip would show above the noise ([`RESOLVE_SIGMAS`]): only then does the
    /// absence of episodes count as evidence.
    pub fn resolves(&self) -> bool {
        self.signal_range >= RESOLVE_SIGMAS * self.signal_noise
    }

    /// Whether the episodes alone make a stiction finding ([`StickSlip::needed`] or more).
    pub fn stiction(&self) -> bool {
        self.episodes.len() >= self.needed
    }

    /// Whether the episodes make a finding and their band is read from slip to slip
    /// ([`StickSlip::pairs`]): eq 1's band measured as its definition, the OP's travel
    /// from where the stem last stopped to where it moves again.
    pub fn reads_band(&self) -> bool {
        self.stiction() && self.pairs > 0
    }
}

/// The median of `v` (sorted in place; the mean of the two middle values for an even
/// length). `v` must not be empty.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    0.5 * (v[(n - 1) / 2] + v[n / 2])
}

/// Robust noise sigma from the first differences (1.4826 MAD / sqrt 2); where more than
/// half the differences are zero (quantised or compressed records) the smallest non-zero
/// step, and 1e-12 for a constant signal.
pub(crate) fn noise_sigma(x: &[f64]) -> f64 {
    if x.len() < 3 {
        return 1e-12;
    }
    let mut d: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let s = robust_sigma(&d) / std::f64::consts::SQRT_2;
    if s > 0.0 {
        return s;
    }
    d.retain(|v| *v != 0.0);
    if d.is_empty() {
        return 1e-12;
    }
    d.iter()
        .map(|v| v.abs())
        .fold(f64::INFINITY, f64::min)
        .max(1e-12)
}

/// 1.4826 times the median absolute deviation of `v` (non-empty): the sigma of normal
/// values, robust to a few outliers.
fn robust_sigma(v: &[f64]) -> f64 {
    let m = median(&mut v.to_vec());
    let mut dev: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
    1.4826 * median(&mut dev)
}

/// Share of samples equal to the previous one (0 for fewer than two).
pub(crate) fn repeated_share(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    x.windows(2).filter(|w| w[0] == w[1]).count() as f64 / (x.len() - 1) as f64
}

/// Smallest and largest of non-negative values (None when empty).
pub(crate) fn extent(v: &[f64]) -> Option<(f64, f64)> {
    (!v.is_empty()).then(|| {
        (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(0.0, f64::max),
        )
    })
}

/// The 2-98 % range of `x` (0 when empty).
pub(crate) fn robust_range(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    q(0.98) - q(0.02)
}

/// The band readings from slip to slip, `readings` (OP travel between consecutive slips),
/// made consistent with eq 1, under which the stem holds until the OP is `d` from where it
/// last stopped:
/// - the band is at least the OP travel of every stuck phase (`held`, the largest): a
///   shorter reading spans a false episode, and is dropped (unless all are);
/// - a reading over a slip missed in between is a whole multiple of the band: with the
///   smallest remaining reading as the unit, each is divided by its nearest whole multiple
///   of it.
///
/// Measured in the study of `cargo run --release --example estimate_accuracy -- stick-slip`
/// (README): sticky windows with the band within 20 %, development / fresh seeds, 45 / 40
/// with neither step, 45 / 41 with the first only, 44 / 47 with the second only, 46 / 48 with
/// both.
pub(crate) fn slip_readings(mut readings: Vec<f64>, held: f64) -> Vec<f64> {
    if readings.iter().any(|b| *b >= held) {
        readings.retain(|b| *b >= held);
    }
    let unit = readings.iter().copied().fold(f64::INFINITY, f64::min);
    for b in &mut readings {
        *b /= (*b / unit).round().max(1.0);
    }
    readings
}

/// Find the stick-slip episodes of `op`, `pv` (same length) for a loop of type `loop_type`:
/// on the PV's slope for level loops, on the PV otherwise (for `Other`, which may be
/// either, the slope is looked at only to keep an oscillation finding, see
/// [`crate::estimate::Estimate::no_slip_overrule`]).
pub fn detect(op: &[f64], pv: &[f64], loop_type: LoopType) -> StickSlip {
    detect_on(op, pv, loop_type == LoopType::Level)
}

/// [`detect`] on the PV (`integrating` false) or on its slope.
pub(crate) fn detect_on(op: &[f64], pv: &[f64], integrating: bool) -> StickSlip {
    let n = op.len().min(pv.len());
    if integrating {
        return detect_slope_changes(&op[..n], &pv[..n]);
    }
    // A window whose episodes make a finding is read again with the PV's trend taken out:
    // a load that moves the PV while the stem holds cuts the flat stuck phases short and
    // hides slips in its moves. That reading is kept where it makes a finding too, so it
    // changes the band, never whether there is one.
    let (op, pv) = (&op[..n], &pv[..n]);
    let noise = (noise_sigma(pv), noise_sigma(op));
    let plain = detect_pv(op, pv, noise, 0);
    if plain.stiction() {
        let detrended = detect_pv(op, pv, noise, TREND_SAMPLES);
        if detrended.stiction() {
            return detrended;
        }
    }
    plain
}

/// The episodes on the PV (self-regulating loops), against the PV's least-squares trend
/// over the `tw + 1` samples up to each candidate jump, none reaching back over the last
/// jump ([`TREND_MIN_SAMPLES`]; no trend for `tw` 0): the jump is the change beyond that
/// trend's extrapolation, and the stuck phase holds within [`STUCK_SIGMAS`] of the trend
/// line. `op` and `pv` equally long; `(sy, so)` their [`noise_sigma`]s.
fn detect_pv(op: &[f64], y: &[f64], (sy, so): (f64, f64), tw: usize) -> StickSlip {
    let m = y.len().min(op.len());
    // The least-squares slope of y over samples `from..=k` (0 for fewer than
    // TREND_MIN_SAMPLES, or without a trend).
    let slope_from = |from: usize, k: usize| -> f64 {
        if tw == 0 || k < from + TREND_MIN_SAMPLES - 1 {
            return 0.0;
        }
        let w = &y[from..=k];
        let c = (k - from) as f64 / 2.0;
        let (mut num, mut den) = (0.0, 0.0);
        for (i, v) in w.iter().enumerate() {
            num += (i as f64 - c) * v;
            den += (i as f64 - c) * (i as f64 - c);
        }
        num / den
    };
    // Without a trend (tw 0) every slope is 0 and none is stored.
    let slopes: Vec<f64> = if tw == 0 {
        Vec::new()
    } else {
        (0..m)
            .map(|k| if k < tw { 0.0 } else { slope_from(k - tw, k) })
            .collect()
    };
    let slope_at = |k: usize| slopes.get(k).copied().unwrap_or(0.0);
    // The jump must stand out of the PV's own moves over JUMP_SAMPLES too: where a
    // drifting load moves the PV by more than its noise from sample to sample, a jump of
    // JUMP_SIGMAS noise sigmas is a common move.
    let moves: Vec<f64> = (0..m.saturating_sub(JUMP_SAMPLES))
        .map(|k| y[k + JUMP_SAMPLES] - y[k] - JUMP_SAMPLES as f64 * slope_at(k))
        .collect();
    let move_sigma = if moves.len() >= 3 {
        robust_sigma(&moves)
    } else {
        0.0
    };
    let thr = (JUMP_SIGMAS * sy).max(JUMP_SPREADS * move_sigma);
    let mut episodes = Vec::new();
    let mut compressed = 0usize;
    let mut last = 0usize;
    // The end of the last jump, an episode's or not: the trend does not reach back over it.
    let mut trend_from = 0usize;
    let mut k = 0usize;
    while k + JUMP_SAMPLES < m {
        // The trend of the current stuck phase: not reaching back over the last jump.
        let (jump, sk) = if tw > 0 && k < trend_from + tw {
            let sk = slope_from(trend_from, k);
            (y[k + JUMP_SAMPLES] - y[k] - JUMP_SAMPLES as f64 * sk, sk)
        } else {
            (moves[k], slope_at(k))
        };
        if jump.abs() > thr {
            // The stuck phase ends at k, the first sample from which the jump shows (the
            // slip itself may take a few samples of process dynamics).
            let (mut lo, mut hi) = (y[k], y[k]);
            let mut i = k;
            let floor = last.max(k.saturating_sub(MAX_STUCK));
            while i > floor {
                let v = y[i - 1] + sk * (k - i + 1) as f64;
                if hi.max(v) - lo.min(v) > STUCK_SIGMAS * sy {
                    break;
                }
                lo = lo.min(v);
                hi = hi.max(v);
                i -= 1;
            }
            let len = k - i;
            // A stuck phase in which the signal mostly does not change at all is a
            // historian's compression or a frozen export (the value held), not a stem: a
            // real PV shows its noise while the stem holds.
            let frozen = len >= MIN_STUCK && repeated_share(&y[i..=k]) > FROZEN_STUCK;
            if frozen {
                compressed += 1;
            }
            if len >= MIN_STUCK && !frozen {
                let travel = op[k] - op[i];
                let path: f64 = op[i..=k].windows(2).map(|w| (w[1] - w[0]).abs()).sum();
                let kick = op[(k + JUMP_SAMPLES).min(m - 1)] - op[k];
                if travel.abs() >= OP_SIGMAS * so * (len as f64).sqrt()
                    && travel.abs() >= MONOTONE * path
                    && kick.abs() < 0.5 * travel.abs()
                {
                    // Where the slip itself starts: the last sample before the signal
                    // leaves the stuck band around y[k] (k itself is up to
                    // JUMP_SAMPLES - 1 samples early).
                    let slip = (k..k + JUMP_SAMPLES)
                        .find(|&a| {
                            (y[a + 1] - y[k] - sk * (a + 1 - k) as f64).abs() > STUCK_SIGMAS * sy
                        })
                        .unwrap_or(k);
                    episodes.push(Episode {
                        start: i,
                        slip,
                        op_travel: travel,
                        jump,
                    });
                    // The next stuck phase starts after the slip.
                    last = k + JUMP_SAMPLES;
                    trend_from = last;
                    k = last;
                    continue;
                }
            }
            trend_from = trend_from.max(k + JUMP_SAMPLES);
        }
        k += 1;
    }
    // With two or more slips the band is read between consecutive slips: eq 1 slips once
    // the OP is `d` away from where the stem last stopped (the OP at the previous slip),
    // whatever path the OP took in between and however the load moved the PV; the stuck
    // phase's own travel (the only reading with one slip) is cut short whenever a load
    // moves the PV while the stem holds.
    // A pair is kept when its reading is consistent with no slip missed in between: the
    // OP moved from slip to slip the way the second stuck phase did, and at least as far.
    let readings: Vec<f64> = episodes
        .windows(2)
        .map(|w| (op[w[1].slip] - op[w[0].slip], w[1].op_travel))
        .filter(|(delta, stuck)| delta * stuck > 0.0 && delta.abs() >= stuck.abs())
        .map(|(delta, _)| delta.abs())
        .collect();
    let held = episodes
        .iter()
        .map(|e| e.op_travel.abs())
        .fold(0.0, f64::max);
    let readings = slip_readings(readings, held);
    let mut record = conclude(
        episodes,
        readings,
        "pv",
        sy,
        robust_range(y),
        so,
        compressed,
        m,
    );
    record.detrended = tw > 0;
    record
}

/// The record of a detection: the band is the median of the slip-to-slip `readings`, or
/// without one of the stuck phases' own OP travel (`m` samples searched).
#[allow(clippy::too_many_arguments)]
fn conclude(
    episodes: Vec<Episode>,
    readings: Vec<f64>,
    signal: &'static str,
    sy: f64,
    signal_range: f64,
    so: f64,
    compressed: usize,
    m: usize,
) -> StickSlip {
    let pairs = readings.len();
    let mut bands = readings;
    if bands.is_empty() {
        bands = episodes.iter().map(|e| e.op_travel.abs()).collect();
    }
    let band_range = extent(&bands);
    let band = (!bands.is_empty()).then(|| median(&mut bands));
    StickSlip {
        signal,
        signal_noise: sy,
        signal_range,
        op_noise: so,
        episodes,
        band,
        band_range,
        pairs,
        compressed,
        needed: MIN_EPISODES.max(m.div_ceil(SAMPLES_PER_EPISODE)),
        detrended: false,
    }
}

/// Stick-slip episodes of an integrating (level) loop, whose PV's slope is what the stem
/// sets: a slip is a change of that slope. With `L` = [`SLOPE_WINDOW`] and the mean slope
/// `s(k) = (pv[k + L] - pv[k]) / L`, a candidate slip is a sample `k` where the change
/// `D(k) = s(k) - s(k - L) = (pv[k + L] - 2 pv[k] + pv[k - L]) / L` exceeds
/// [`JUMP_SIGMAS`] times its noise `sqrt 6 sigma_pv / L`, and is the largest within `L`
/// samples either side. The stuck phase runs from the previous candidate (or the window's
/// start) to `k`: the slope holds there at this resolution. It is an episode when
/// - over it the OP travelled more than its noise allows, `|Δop| >= OP_SIGMAS sqrt 2
///   sigma_op` (a PI controller passes the measurement noise on to the OP as white noise
///   through its gain, so the two ends of a phase differ by `sqrt 2 sigma_op` without a
///   trend; the random-walk scale of the self-regulating detector rejected most stuck
///   phases of the study's level windows);
/// - the OP did not itself change its mean by half that travel across `k` (a set-point
///   kick, which moves a good valve's stem too, is no slip);
/// - the PV did not repeat itself exactly over most of the phase ([`FROZEN_STUCK`]);
/// - the slope change persists over `2 L` ([`PERSIST`]; checked, so taken, only from `2 L`
///   after the start to `2 L` before the end).
///
/// The band is read from slip to slip: a phase that starts at the previous episode's slip
/// reads it as its own OP travel.
///
/// The 5-sample slope this replaces compared overlapping smoothed samples 3 apart, whose
/// noise hid slips of 1-2 % on the study's level windows (README, "The slope's change").
fn detect_slope_changes(op: &[f64], pv: &[f64]) -> StickSlip {
    let n = op.len().min(pv.len());
    let l = SLOPE_WINDOW;
    let sigma = noise_sigma(pv);
    let so = noise_sigma(op);
    let s_noise = 6f64.sqrt() * sigma / l as f64;
    let mean_slope: Vec<f64> = (0..n.saturating_sub(l))
        .map(|k| (pv[k + l] - pv[k]) / l as f64)
        .collect();
    let change = |k: usize| mean_slope[k] - mean_slope[k - l];
    let op_change = |k: usize| {
        let after: f64 = op[k..k + l].iter().sum();
        let before: f64 = op[k - l..k].iter().sum();
        (after - before) / l as f64
    };
    let mut episodes = Vec::new();
    let mut compressed = 0usize;
    let mut prev = 0usize;
    if n > 2 * l + 1 {
        let last = n - l - 1;
        for k in l..=last {
            let c = change(k).abs();
            if c <= JUMP_SIGMAS * s_noise {
                continue;
            }
            let (lo, hi) = (k.saturating_sub(l).max(l), (k + l).min(last));
            // The largest within L either side (the first of equals).
            if (lo..k).any(|j| change(j).abs() >= c) || (k + 1..=hi).any(|j| change(j).abs() > c) {
                continue;
            }
            let start = prev.max(k.saturating_sub(MAX_STUCK));
            prev = k;
            if repeated_share(&pv[start..=k]) > FROZEN_STUCK {
                compressed += 1;
                continue;
            }
            let travel = op[k] - op[start];
            // The change persists over twice the window (a slip's kink keeps it whole, a
            // step or bump of the PV keeps half of it): half a period of an oscillation
            // with a period of 1.6-2.7 L is no slip. Within 2 L of the ends it cannot be
            // told, and no episode is taken there.
            let persists = k >= 2 * l
                && k + 2 * l < n
                && (pv[k + 2 * l] - 2.0 * pv[k] + pv[k - 2 * l]).abs() / (2 * l) as f64
                    >= PERSIST * change(k).abs();
            if travel.abs() >= OP_SIGMAS * std::f64::consts::SQRT_2 * so
                && op_change(k).abs() < 0.5 * travel.abs()
                && persists
            {
                episodes.push(Episode {
                    start,
                    slip: k,
                    op_travel: travel,
                    jump: change(k),
                });
            }
        }
    }
    // The stuck phases run from slip to slip: a phase that starts at the previous
    // episode's slip reads the band as its own OP travel.
    let readings = episodes
        .windows(2)
        .filter(|w| w[1].start == w[0].slip)
        .map(|w| w[1].op_travel.abs())
        .collect();
    conclude(
        episodes,
        readings,
        "pv slope",
        s_noise,
        robust_range(&mean_slope),
        so,
        compressed,
        n,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made flow record: OP ramps 0.05 per sample while the PV holds, slips by 2
    /// after 20 samples (OP travel 1.0), then the OP ramps back; noise-free but for a
    /// small deterministic dither.
    /// A deterministic value in [0, 1) from `k` (splitmix64, in steps of 0.001).
    fn unit(k: u64) -> f64 {
        let mut z = k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % 1000) as f64 / 1000.0
    }

    fn sawtooth(cycles: usize) -> (Vec<f64>, Vec<f64>) {
        let (mut op, mut pv) = (Vec::new(), Vec::new());
        let mut u = 50.0;
        let mut x = 50.0;
        let mut dir = 1.0;
        for c in 0..cycles {
            for j in 0..20 {
                let k = (c * 20 + j) as u64;
                let dither = 0.01 * (unit(k + 1) - 0.5);
                u += 0.05 * dir;
                op.push(u + 0.1 * dither);
                pv.push(x + dither);
            }
            x = u;
            dir = -dir;
        }
        (op, pv)
    }

    /// An integrating (level) loop under eq 1: the OP ramps at 0.1 %/sample between
    /// reversals every 40 samples; the stem holds until the OP is `d` = 2 from where it
    /// last stopped, then jumps to the OP; the PV integrates `0.5 (stem - 50)` per sample,
    /// with a deterministic dither of +-0.01 on the PV.
    fn level_sawtooth(stuck: bool) -> (Vec<f64>, Vec<f64>) {
        let (mut op, mut pv) = (Vec::new(), Vec::new());
        let (mut u, mut x, mut y, mut dir) = (50.0, 50.0, 50.0, 1.0);
        for k in 0..800u64 {
            if k % 40 == 0 {
                dir = -dir;
            }
            u += 0.1 * dir;
            x = if stuck {
                crate::sim::valve::eq1(x, u, 2.0)
            } else {
                u
            };
            y += 0.5 * (x - 50.0);
            let dither = 0.02 * (unit(k + 7) - 0.5);
            op.push(u);
            pv.push(y + dither);
        }
        (op, pv)
    }

    #[test]
    fn a_sticky_level_loop_reads_its_band_from_the_slope_changes() {
        let (op, pv) = level_sawtooth(true);
        let s = detect(&op, &pv, LoopType::Level);
        assert_eq!(s.signal, "pv slope");
        // The stem slips each time the OP has gone 2 past where it last stopped: 0.1 per
        // sample, so every 20 samples or so, 40 in 800 samples less the reversals.
        assert!(s.episodes.len() >= 20, "{} episodes", s.episodes.len());
        assert!(s.stiction() && s.reads_band());
        let b = s.band.unwrap();
        assert!((b - 2.0).abs() <= 0.2, "band {b}");
    }

    #[test]
    fn a_level_loop_whose_stem_follows_the_op_has_no_episode() {
        let (op, pv) = level_sawtooth(false);
        let s = detect(&op, &pv, LoopType::Level);
        assert!(s.episodes.is_empty(), "{:?}", s.episodes);
    }

    #[test]
    fn half_periods_of_a_fast_oscillation_on_a_level_pv_are_no_slips() {
        // A steady slope with an OP ramp (a stem that holds) and an oscillation of period
        // 2 L on the PV: its mean slope changes across every half period, but over 2 L the
        // change cancels.
        let n = 400;
        let l = SLOPE_WINDOW as f64;
        let op: Vec<f64> = (0..n).map(|k| 50.0 + 0.05 * k as f64).collect();
        let wave = |k: usize| (std::f64::consts::PI * k as f64 / l).sin();
        let pv: Vec<f64> = (0..n)
            .map(|k| 50.0 + 0.01 * k as f64 + 0.5 * wave(k) + 0.002 * ((k * 7919) % 11) as f64)
            .collect();
        let s = detect(&op, &pv, LoopType::Level);
        assert!(s.episodes.is_empty(), "{:?}", s.episodes);
        // With a kink at every 50th sample instead (the slope changes by 0.5 and back), the
        // same record has episodes.
        let mut y = 50.0;
        let pv: Vec<f64> = (0..n)
            .map(|k| {
                y += if (k / 50) % 2 == 0 { 0.01 } else { 0.51 };
                y + 0.002 * ((k * 7919) % 11) as f64
            })
            .collect();
        let s = detect(&op, &pv, LoopType::Level);
        assert!(s.episodes.len() >= 4, "{:?}", s.episodes);
    }

    #[test]
    fn a_set_point_kick_on_a_level_loop_is_no_slip() {
        // The OP steps by 3 and the PV's slope changes with it at once: the stem followed
        // the OP.
        let n = 300;
        let op: Vec<f64> = (0..n).map(|k| if k < 150 { 50.0 } else { 53.0 }).collect();
        let mut y = 50.0;
        let pv: Vec<f64> = (0..n)
            .map(|k| {
                y += 0.2 * (op[k] - 50.0) + 0.003 * ((k * 7919) % 11) as f64;
                y
            })
            .collect();
        let s = detect(&op, &pv, LoopType::Level);
        assert!(s.episodes.is_empty(), "{:?}", s.episodes);
    }

    #[test]
    fn a_sawtooth_gives_one_episode_per_slip_with_its_band() {
        let (op, pv) = sawtooth(8);
        let s = detect(&op, &pv, LoopType::Flow);
        // Every slip is found (the last cycle's falls off the end of the record).
        assert!(
            s.episodes.len() >= 6,
            "{:?} {} {}",
            s.episodes,
            s.signal_noise,
            s.op_noise
        );
        let b = s.band.unwrap();
        // The OP travels 1.0 (20 steps of 0.05) between slips, which the band reads from
        // slip to slip; the stuck phases' own travel is a little shorter.
        assert!((b - 1.0).abs() <= 0.051, "band {b}");
        let stuck = s.episodes[1].op_travel.abs();
        assert!((0.84..=1.0).contains(&stuck), "stuck travel {stuck}");
        assert!(s.stiction());
    }

    #[test]
    fn a_pv_that_follows_the_op_has_no_episode() {
        // A linear valve: the PV follows the OP (one-sample lag) through steps and ramps.
        let op: Vec<f64> = (0..600)
            .map(|k| 50.0 + 3.0 * ((k / 60) % 2) as f64 + 0.01 * k as f64)
            .collect();
        let mut pv = vec![50.0];
        pv.extend(op[..599].iter().map(|u| 2.0 * u - 50.0));
        let s = detect(&op, &pv, LoopType::Flow);
        assert!(s.episodes.is_empty(), "{:?}", s.episodes);
        assert!(!s.stiction());
    }

    #[test]
    fn a_set_point_kick_is_no_slip() {
        // The PV holds while the OP ramps, then OP and PV jump together (the controller's
        // kick): not a slip.
        let mut op: Vec<f64> = (0..100).map(|k| 50.0 + 0.02 * k as f64).collect();
        let mut pv = vec![10.0; 100];
        op.extend((0..50).map(|_| 60.0));
        pv.extend((0..50).map(|_| 20.0));
        let s = detect(&op, &pv, LoopType::Flow);
        assert!(s.episodes.is_empty(), "{:?}", s.episodes);
    }

    #[test]
    fn a_frozen_stretch_is_no_stick_slip() {
        // A good valve (PV = 2 OP + noise) whose export froze the PV for 20 samples out of
        // every 100 (the value held, then the live value again): flat PV while the OP
        // ramps, then a jump, the picture of stick-slip, but exactly constant.
        let mut op = Vec::new();
        let mut pv = Vec::new();
        let mut u = 50.0;
        let mut rate = 0.05;
        let mut held = 0.0;
        for k in 0..750u64 {
            if k % 150 == 0 {
                rate = -rate;
            }
            u += rate;
            let mut z = (k + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            let noise = 0.02 * (((z >> 11) % 1000) as f64 / 1000.0 - 0.5);
            let live = 2.0 * u + noise;
            if k % 100 == 40 {
                held = live;
            }
            let frozen = (40..60).contains(&(k % 100));
            op.push(u + 0.1 * noise);
            pv.push(if frozen { held } else { live });
        }
        let s = detect(&op, &pv, LoopType::Flow);
        assert!(s.episodes.is_empty(), "{:?}", s.episodes);
        assert!(s.compressed >= 5, "{}", s.compressed);
    }

    #[test]
    fn slip_readings_over_a_missed_slip_count_once_and_short_ones_go() {
        // Two readings span a missed slip (about 2 d), one is d.
        let r = slip_readings(vec![1.07, 2.12, 2.22], 0.5);
        assert_eq!(r.len(), 3);
        for (got, want) in r.iter().zip([1.07, 1.06, 1.11]) {
            assert!((got - want).abs() < 1e-12, "{r:?}");
        }
        // A reading shorter than a stuck phase's OP travel (0.41) spans a false episode:
        // dropped; 1.32 is the nearest whole multiple 1 of the unit 1.00.
        assert_eq!(
            slip_readings(vec![0.32, 1.00, 1.32], 0.41),
            vec![1.00, 1.32]
        );
        // All readings below the largest stuck travel: kept (nothing better to read).
        assert_eq!(slip_readings(vec![0.69, 0.89], 1.26), vec![0.69, 0.89]);
        // 3.4 / 1.1 rounds to 3.
        let r = slip_readings(vec![1.1, 3.4], 0.0);
        assert!((r[1] - 3.4 / 3.0).abs() < 1e-12, "{r:?}");
        assert!(slip_readings(Vec::new(), 1.0).is_empty());
    }

    #[test]
    fn noise_sigma_of_a_quantised_record_is_its_step() {
        let x: Vec<f64> = (0..100)
            .map(|k| if k % 10 == 0 { 0.5 } else { 0.0 })
            .collect();
        assert_eq!(noise_sigma(&x), 0.5);
        assert_eq!(noise_sigma(&[3.0; 50]), 1e-12);
    }
}
