//! Eq 1 fitted by one-step prediction, on any window with OP travel (issue 17).
//!
//! The paper's model-based method ([`super::hammerstein`]) scores a band by the simulated
//! PV's error, which needs a regular oscillation: in a window of a drifting load and a
//! set-point step the simulated PV drifts away from the measured one whatever the band,
//! and a stiction-free window often "fits" better with some band than without (ratios of
//! 0.3-0.8 in the simulated study of `examples/estimate_accuracy.rs -- stick-slip`).
//! Here each band is scored instead by the one-step prediction error of the same
//! Hammerstein model: eq 1 turns the OP into a stem, and the ARX of the order grid
//! (orders by AIC, Akaike 1974; least squares, the prediction-error method of Ljung 1999)
//! predicts each PV sample from the past PV and stem. The load and its drift are in the
//! past PV, so the prediction follows them; what a band adds is the moment of each
//! stem move.
//!
//! The band is the one of least AIC over [`POINTS`] bands across 0.95 of the OP range
//! (17 initial stem positions each, as [`super::hammerstein::estimate`]), refined within
//! one step (21 bands, 33 positions) around each of the [`REFINED`] coarse bands of least
//! AIC, and then around the best band's half and third ([`SUBMULTIPLES`], eq 1's lattice).
//! It is accepted when its AIC beats the linear
//! model's (the stem is the OP) by [`MARGIN`]: eq 1 adds the band and the stem's initial
//! position, and the search over about 2,000 of them makes the best one look better than
//! two parameters would. The spread is the range of the scanned bands whose AIC is within
//! [`INTERVAL_AIC`] of the least (a likelihood-ratio interval for one parameter at 95 %),
//! widened by the refined scan's step.
//!
//! The ARX's equation error is taken as MA(1), `(1 + c q^-1) e` with `e` white, `c` of
//! [`NOISE_MA`] chosen per prepared window by the linear model's AIC ([`prepare`],
//! [`FitData::with_one_step_noise`]): the PV's measurement noise enters an ARX with a pole
//! near 1 as nearly `v_k - v_{k-1}`, a colour its AR part cannot take up, and the PV and
//! every stem are filtered by `1 / (1 + c q^-1)` before the least squares (generalised
//! least squares, Clarke 1967).
//!
//! The fit runs on the window as it is and, where that is not supported, on block means
//! of 2 and then 3 samples ([`DECIMATIONS`], the stems computed at the full rate and
//! averaged alike); the first supported fit is kept. Block means shrink the measurement
//! noise that an ARX fitted by one-step prediction carries into its equation error twice
//! (in the PV predicted and in the past PV it predicts from), while each predicted step
//! carries more of the stem's moves: on the study's flow windows at `d` = 1-2 % the gain
//! rose from a median of 26 to 52 (noise x 1) and of 1-9 to 26-70 (noise x 3) with 2
//! samples per block. Where the process is fast against the sampling (historian
//! windows at 10 s) the gain falls with decimation, and the undecimated fit stands.
//!
//! Beside eq 1 itself, each band is scored as eq 1 through a sampled OP
//! ([`crate::sim::valve::SampledEq1`], shortfalls of [`SHORTFALLS`] OP noise sigmas,
//! refined around the same coarse bands moved up by the shortfall): a historian keeps
//! every few samples of a noisy controller output, and the stem slips on an excursion
//! between them, short of the band on the kept OP, landing a band from where it stuck.
//! Eq 1 on the kept OP reads such a band short; the sampled form reads the band itself.
//!
//! The AIC's valley at the true band is narrower than the coarse scan's step: on the
//! study's flow windows at `d` = 1 % (noise x 1, OP ranges of 6-9 %, steps of 0.07-0.10)
//! the gain falls from 54 at 1.004 to 10 at 0.926 and to -4 at 1.081. Refined around the
//! single best coarse band, one of those six windows read 2.00 (eq 1's lattice: a band of
//! `2 d` fits every other slip, gain 38) where refining around the five best finds 0.994
//! (gain 45).

use rayon::prelude::*;
use serde::Serialize;

use super::hammerstein::{FitData, StemModel, starts};

/// Bands of the coarse scan over `(0, 0.95]` of the OP range.
pub const POINTS: usize = 80;

/// Coarse bands of least AIC around which the scan is refined. Chosen on the development
/// seeds of the simulated study (`cargo run --release --example estimate_accuracy --
/// stick-slip`) among 1, 3, 5 and 8 (59, 59, 60, 60 of 96 within 20 %; the fresh seeds 59
/// in all four; good valves flagged unchanged). A finer coarse scan refined around its
/// best only: 160 bands 60 and 57 (fresh), 240 bands 60 and 59.
pub const REFINED: usize = 5;

/// Submultiples of the best band (eq 1's band on the kept OP) around which the scan is
/// refined once more, within one coarse step (21 bands, 33 initial positions each): a
/// band of `2 d` or `3 d` holds the stem through every other or third slip of a band `d`,
/// and where the coarse scan steps over the true band's valley (narrower than its step)
/// the multiple's is the best it sees. Measured on the simulated study (`cargo run
/// --release --example estimate_accuracy -- stick-slip`, README "The one-step fit's
/// reach"): on the ten seed sets looked at 1,411 -> 1,418 of 1,920 within 20 % (7 right,
/// none wrong; good valves flagged 14 -> 13 of 480): five flow windows (noise x 1, four
/// at 1 %, one at 4 %) read at 1.93-2.00 of the band before, two level windows had no
/// finding. On seeds not looked at: 816 -> 818 of 1,152, flagged 16 -> 15 of 288.
pub const SUBMULTIPLES: [f64; 2] = [2.0, 3.0];

/// AIC by which the best band must beat the linear model. Chosen on the development
/// seeds of the simulated study (`cargo run --release --example estimate_accuracy --
/// stick-slip`) and the StictionGPT development windows: above the largest gain on any
/// stiction-free window there (27.3 on a simulated level window, 23.3 on 2111FIC10201),
/// and the least of 20, 25, 30, 35 with the fewest of those flagged.
pub const MARGIN: f64 = 30.0;

/// Least band, in OP noise sigmas, that the fit may support: eq 1 with a band within a few
/// sigmas of the OP's noise holds through that noise and steps with the OP's drift, a
/// filter of the OP rather than a stem (a hand-made window of `tests/estimate_verdicts.rs`
/// whose PV repeats the OP's noise 7 samples later gained 30.9 at a band of 1.7 sigmas).
/// The same `4 sqrt 2` sigmas as the OP travel of a stuck phase on the PV slope
/// ([`super::stickslip`]).
pub const BAND_NOISE_SIGMAS: f64 = 4.0 * std::f64::consts::SQRT_2;

/// Whether the band `d` is at least [`BAND_NOISE_SIGMAS`] OP noise sigmas (`op_noise`):
/// the least band any one-step finding may rest on (a fit's own, the split check's and
/// the decimations' agreement).
fn beyond_noise(d: f64, op_noise: f64) -> bool {
    d >= BAND_NOISE_SIGMAS * op_noise
}

/// Decimations (samples per block mean) the fit runs at, in order, until one is supported
/// ([`fit_window`]). Chosen on the simulated study (`cargo run --release --example
/// estimate_accuracy -- stick-slip`, all four seed sets, README "Eq 1 on block means")
/// among `[1]`, `[2]`, `[3]`, and the largest gain of `[1, 2]`, `[2, 3]` and `[1, 2, 3]`:
/// the last two did best; starting with the window as it is keeps every fit it
/// supported, historian windows (sampled at 10 s, where a block mean blurs the slips)
/// among them. Judged on a fifth seed set, run once before and once after
/// (`-- stick-slip --held-out-3`): 60 -> 64 of 96 within 20 %, good valves flagged 2 -> 2
/// of 24.
pub const DECIMATIONS: [usize; 3] = [1, 2, 3];

/// MA(1) coefficients `c` of the one-step fits' equation error `(1 + c q^-1) e` among
/// which each prepared window chooses by its linear model's AIC
/// ([`FitData::with_one_step_noise`]). An ARX fitted to a measured PV carries the
/// measurement noise `v` into its equation error as `A(q) v`, and where the process has a
/// pole near 1 (a level, or a flow loop at block means) that is near `v_k - v_{k-1}`: an
/// MA(1) with `c` near -1, which the ARX's own AR part (up to 3 lags) cannot whiten.
/// Least squares on the filtered PV and stem weights the samples as that noise asks.
/// Measured on the simulated study's 30 first noise seeds (`-- stick-slip`, none to
/// `--held-out-3`, steps; the one-step fit alone on every window, README "An MA(1)
/// equation error"): the windows whose band is within 20 % and gains the margin rose
/// from 327 to 337 of 480 and those gaining 40 or more from 264 to 287, while the good
/// valves' largest gains stayed 24 and 27 (flow, level; 23 and 20 at noise x 3). The
/// true stem's own gain over the OP rose from a median of 85 to 102 on the level loop at
/// 4 %, noise x 3. Negative only, as measurement noise gives: with 0.2 and 0.4 added the
/// development seeds read 74 and 65 of 96 (steps, ramps; 74 and 66 without), and ISDB's
/// stiction-free PAP7 got a band (0.06, below the cutoff: 11 of 14 right). -0.8 the most,
/// since the filter's start-up transient (it decays as `c^k`) grows with `|c|`.
pub const NOISE_MA: [f64; 7] = [0.0, -0.2, -0.4, -0.5, -0.6, -0.7, -0.8];

/// The window `op`, `pv` prepared for the one-step fit at the decimation `q`, its
/// equation error's MA(1) coefficient chosen from [`NOISE_MA`].
pub fn prepare<'a>(op: &'a [f64], pv: &[f64], q: usize) -> FitData<'a> {
    FitData::with_decimation(op, pv, None, q).with_one_step_noise(&NOISE_MA)
}

/// Shortfalls of eq 1 through a sampled OP ([`crate::sim::valve::SampledEq1`]) scanned
/// beside eq 1 itself, in OP noise sigmas. A historian keeps every few samples of a
/// controller output that carries the PV's noise, and the stem slips on an excursion
/// between the kept samples: at a kept OP short of the band, landing a band from where it
/// stuck. Eq 1 on the kept OP then reads the band short (on the study's level windows,
/// every 4th sample kept, at `d` = 4 %, noise x 1, 30 seeds: a median of 0.88 of it,
/// 0.76-0.94 from the 10th to the 90th percentile); with these shortfalls the fit reads
/// 0.93 (0.76-1.00). Chosen on the simulated study (`cargo run --release --example
/// estimate_accuracy -- stick-slip`, five seed sets) and the StictionGPT development
/// windows among `[1, 1.5, 2]`, `[0.5, 1, 1.5, 2]`, `[1, 2, 3, 4]` and `[1, 1.5, 2, 2.5,
/// 3]`: shortfalls of 2.5 and 3 sigmas add 1-2 study windows per seed set but give the
/// stiction-free 2111FIC10201_1018 a supported band (gain 23 -> 38-41). README "Eq 1
/// through a sampled OP".
pub const SHORTFALLS: [f64; 3] = [1.0, 1.5, 2.0];

/// A shortfall must be under the band divided by this (a slip moves the stem by the band;
/// a shortfall of half the band or more is not a stuck valve's).
pub const SHORTFALL_BAND: f64 = 2.0;

/// OP travel (2-98 % range, in OP noise sigmas) a window needs for the fit to run where
/// no other method found a band. The insufficient-evidence verdict's
/// [`super::MIN_OP_TRAVEL_SIGMAS`] (20) is for a band worth compensating; the fit's own
/// support test guards its findings. First chosen with [`SHORTFALLS`] as 15: 20, 15 and
/// 10 on the simulated study gave 66 / 65 / 67 / 63 / 66, 68 / 66 / 69 / 65 / 68 and the
/// same of 96 within 20 % (five seed sets), good valves flagged unchanged; at 5 the
/// development windows lost 6 of 16 stiction-free verdicts. Lowered to 10 when the later
/// rules left level windows at 4 %, noise x 3, with supported fits at 0.84-0.92 of the
/// band and 11-15 sigmas of travel without a finding (README "The one-step fit's reach":
/// 1,411 -> 1,416 of 1,920 on the ten seed sets looked at with 10 for the check too, none
/// lost, and 816 -> 823 of 1,152 on seeds not looked at; good valves flagged unchanged).
pub const MIN_OP_TRAVEL_SIGMAS: f64 = 10.0;

/// OP travel (in OP noise sigmas) a window needs for the fit to run as a check of the
/// stick-slip episodes' band: the 15 first chosen for [`MIN_OP_TRAVEL_SIGMAS`], left where
/// it was when that was lowered for windows where nothing else finds a band. Not measured
/// apart: with 10 for this check too the ten seed sets read 1,416 (the figure at
/// [`MIN_OP_TRAVEL_SIGMAS`]); a check of the oscillation methods' band, tried at 10 and
/// not landed, lost two level windows at 4 %, noise x 3 (shape bands 0.95 and 1.01 of the
/// band to fits at 0.62 and 0.71; README "The one-step fit's reach").
pub const CHECK_MIN_OP_TRAVEL_SIGMAS: f64 = 15.0;

/// Fewest block means a decimation must leave (the loader's least window).
pub const MIN_BLOCKS: usize = 200;

/// AIC above the least within which a band belongs to the reported spread (the 95 %
/// point of chi-squared with one degree of freedom).
pub const INTERVAL_AIC: f64 = 3.84;

/// Least AIC gain at which a fit short of [`MARGIN`] is checked on a split of the window
/// ([`SplitCheck`]): half the margin.
pub const SPLIT_MIN_GAIN: f64 = MARGIN / 2.0;

/// AIC by which each half's band must beat the linear model on the other half
/// ([`SplitCheck`]).
pub const SPLIT_MARGIN: f64 = 5.0;

/// How near the whole window's band each half's band must be, as a share of it
/// ([`SplitCheck`]; the study's 20 % for a band read right).
pub const SPLIT_TOLERANCE: f64 = 0.2;

/// Share of the OP's variance that a straight line on the same-sample control error
/// explains ([`op_error_r2`]) from which the split check is withheld: where the
/// proportional action makes the OP the image of the error, the error's measurement noise
/// is in the OP, and on the study's flow loop retuned to `kc` = 5 (`ti` 5 s, 50 s and
/// P-only; `-- stick-slip --tunings --fresh` and `--held-out`) five good valves, with R² of
/// 0.978-1.000, passed the check. The study's own loops (integral-dominated flow, PI on the
/// level) show R² up to 0.43 where the check passed.
pub const SPLIT_MAX_OP_ERROR_R2: f64 = 0.9;

/// Least AIC gain over the linear model that the fit at each of the [`DECIMATIONS`] needs
/// for their agreement to support a band ([`decimations_agree`]).
pub const AGREE_MIN_GAIN: f64 = 20.0;

/// How near the median of the [`DECIMATIONS`]' bands each must be, as a share of it, for
/// their agreement ([`decimations_agree`]).
pub const AGREE_TOLERANCE: f64 = 0.1;

/// The one-step fit at one decimation (a row of [`OneStepFit::decimation_fits`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DecimationFit {
    /// Samples per block mean ([`DECIMATIONS`]).
    pub decimation: usize,
    /// Band of least AIC there (% of span).
    pub d: f64,
    /// Its AIC gain over the linear model there.
    pub aic_gain: f64,
}

/// Whether the fits at every one of the [`DECIMATIONS`] (`fits`, one per decimation)
/// agree on a band that none of them supports alone: each gains at least
/// [`AGREE_MIN_GAIN`] with a band of at least [`BAND_NOISE_SIGMAS`] OP noise sigmas
/// (`op_noise`), and each band is within [`AGREE_TOLERANCE`] of their median. False where
/// a decimation is missing (a window too short for its block means).
///
/// A band that a good valve's window "supports" by chance is the scan's best fit to that
/// window's noise and load, and block means of 1, 2 and 3 samples average the noise
/// differently, so the chance band moves from one decimation to the next; a stem's band
/// is the same at all three. Chosen on the simulated study's first 30 noise seeds (`cargo
/// run --release --example estimate_accuracy -- stick-slip`, none to `--held-out-3`,
/// steps and ramps; a scratch example fitting every decimation of every window, README
/// "The decimations' agreement") among least gains of 15 and 20, tolerances of 0.05, 0.1
/// and 0.2, and two or all three decimations agreeing, where the fit ran unsupported:
/// this rule read 3 more sticky windows of 960 within 20 % and flagged none of 240 good
/// valves (a least gain of 15: 5 and 1; two decimations of three: 8 and 2). Written down
/// before the next 30 seeds were scored the same way: 6 more and none flagged (a least
/// gain of 15 flagged six). In the estimator, on the ten seed sets under steps and ramps,
/// 1,403 -> 1,411 of 1,920 within 20 %, good valves flagged 14 -> 14 of 480; on two sets
/// first run for it, once before and once after (`--held-out-9`, `--held-out-10`), 272
/// -> 276 of 384, flagged 1 -> 1 of 96.
pub fn decimations_agree(fits: &[DecimationFit], op_noise: f64) -> bool {
    if fits.len() < DECIMATIONS.len() {
        return false;
    }
    let median = super::stickslip::median(&mut fits.iter().map(|f| f.d).collect::<Vec<_>>());
    fits.iter().all(|f| {
        f.aic_gain >= AGREE_MIN_GAIN
            && beyond_noise(f.d, op_noise)
            && (f.d / median - 1.0).abs() <= AGREE_TOLERANCE
    })
}

/// Whether the split check is withheld for a window whose OP has R² `op_error_r2` on the
/// same-sample error ([`op_error_r2`]): from [`SPLIT_MAX_OP_ERROR_R2`] up, or undefined.
pub fn split_withheld(op_error_r2: f64) -> bool {
    op_error_r2.is_nan() || op_error_r2 >= SPLIT_MAX_OP_ERROR_R2
}

/// R² of the least-squares line of `op` on `error` (same samples, over their common
/// length); NaN where either is constant (the split check is then withheld too).
pub fn op_error_r2(op: &[f64], error: &[f64]) -> f64 {
    let n = op.len().min(error.len());
    let (op, error) = (&op[..n], &error[..n]);
    let (ma, mb) = (
        super::oscillation::mean(op),
        super::oscillation::mean(error),
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in op.iter().zip(error) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab * sab / (saa * sbb)
}

/// A fit short of [`MARGIN`] judged out of sample: the window cut in two halves, eq 1
/// fitted to each alone (the same scan, decimation and shortfalls), and each half's band
/// scored on the other half ([`gain_at`]: only the initial stem position and the
/// shortfall are fitted there). The margin pays for the search over about 2,000 bands on
/// the data that chose the band; a band chosen on one half and scored on the other pays no
/// such price, so [`SPLIT_MARGIN`] can be small. Run where the whole window's gain is at
/// least [`SPLIT_MIN_GAIN`] and each half keeps at least half of [`MIN_BLOCKS`] block means
/// ([`OneStepFit::with_split`]); withheld where the OP is the image of the error
/// ([`SPLIT_MAX_OP_ERROR_R2`]).
///
/// Chosen on the simulated study's first five seed sets (noise seeds 100-129, `cargo run
/// --release --example estimate_accuracy -- stick-slip`, README "A split of the window"):
/// of the 37 stiction-free fits gaining 15-30 there, the halves gained up to 8.2 on each
/// other, but only one had both halves' bands near the whole window's. With that agreement
/// a held-out margin of 2 or 5 passed the same six sticky windows, each within 20 % of its
/// band (8 passed two). On all eight seed sets it gains 9 windows under set-point steps and
/// 5 under ramps, flags no good valve of the study's loops, and on the PI tunings of
/// `--tunings` gains 6 and flags one good valve (of 360).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SplitCheck {
    /// Band fitted to the first half alone (% of span).
    pub d_first: f64,
    /// Band fitted to the second half alone (% of span).
    pub d_second: f64,
    /// AIC gain of the first half's band over the linear model on the second half.
    pub gain_first_on_second: f64,
    /// AIC gain of the second half's band over the linear model on the first half.
    pub gain_second_on_first: f64,
    /// Whether both gains reach [`SPLIT_MARGIN`] and both halves' bands are within
    /// [`SPLIT_TOLERANCE`] of the whole window's: the fit is then supported.
    pub passed: bool,
}

/// The best eq 1 band by one-step prediction.
#[derive(Debug, Clone, Serialize)]
pub struct OneStepFit {
    /// Band (% of span).
    pub d: f64,
    /// Initial stem position of the best fit.
    pub x0: f64,
    /// AIC of the linear model (stem = OP) minus the band's: positive when the band
    /// predicts better.
    pub aic_gain: f64,
    /// Smallest and largest scanned band with an AIC within [`INTERVAL_AIC`] of the
    /// least, widened by the refined scan's step (a tenth of `0.95 span / POINTS`).
    pub interval: (f64, f64),
    /// Whether the band is at least [`BAND_NOISE_SIGMAS`] OP noise sigmas and beats the
    /// linear model by [`MARGIN`], or short of that the fits at every decimation agree on
    /// it ([`decimations_agree`]) or it passes the split check ([`split`]).
    ///
    /// [`split`]: OneStepFit::split
    pub supported: bool,
    /// The fit at each decimation that gave one, where none was supported alone
    /// ([`fit_window`]; empty where one was, where the window as it is rejected every band
    /// by [`MARGIN`] so that block means were not tried, and for a fit by [`fit`]).
    pub decimation_fits: Vec<DecimationFit>,
    /// Whether those fits agree ([`decimations_agree`]): the fit is then supported.
    pub decimations_agree: bool,
    /// The check on a split of the window ([`SplitCheck`]), where the band gained at least
    /// [`SPLIT_MIN_GAIN`] but less than [`MARGIN`] (None where it did not run: not
    /// eligible, [`split_withheld`] for the window, or a half too short).
    pub split: Option<SplitCheck>,
    /// Whether the split check applied ([`OneStepFit::split_eligible`]) but was withheld
    /// for the window ([`split_withheld`]; set by [`OneStepFit::with_split_withheld`]).
    pub split_withheld: bool,
    /// Samples per block mean of the fit kept ([`DECIMATIONS`]; 1: the window as it is).
    pub decimation: usize,
    /// Kept-OP shortfall at a slip of the best fit (% of span; 0: eq 1 itself).
    pub delta: f64,
    /// MA(1) coefficient of the fit's equation error ([`NOISE_MA`]; 0: white).
    pub noise_ma: f64,
}

impl OneStepFit {
    /// Whether the split check ([`SplitCheck`]) applies: a band beyond
    /// [`BAND_NOISE_SIGMAS`] OP noise sigmas, not supported, gaining at least
    /// [`SPLIT_MIN_GAIN`].
    pub fn split_eligible(&self, op_noise: f64) -> bool {
        !self.supported && self.aic_gain >= SPLIT_MIN_GAIN && beyond_noise(self.d, op_noise)
    }

    /// The fit after the split check of the window `op`, `pv` it was fitted to (OP noise
    /// sigma `op_noise`), where it applies ([`OneStepFit::split_eligible`]): `split` set, and
    /// `supported` where the check passed.
    pub fn with_split(mut self, op: &[f64], pv: &[f64], op_noise: f64) -> Self {
        if self.split_eligible(op_noise) {
            self.split = split_check(op, pv, op_noise, self.decimation, self.d);
            self.supported = self.split.is_some_and(|c| c.passed);
        }
        self
    }

    /// The fit of a window for which the split check is withheld ([`split_withheld`]):
    /// unchanged but for `split_withheld`, set where the check would have applied
    /// ([`OneStepFit::split_eligible`] for OP noise sigma `op_noise`).
    pub fn with_split_withheld(mut self, op_noise: f64) -> Self {
        self.split_withheld = self.split_eligible(op_noise);
        self
    }

    /// The fitted valve as a stem model: eq 1 from `x0`, or eq 1 through a sampled OP
    /// where the fit's shortfall `delta` is positive.
    pub fn stem_model(&self) -> StemModel {
        if self.delta > 0.0 {
            StemModel::Sampled {
                d: self.d,
                delta: self.delta,
                x0: self.x0,
            }
        } else {
            StemModel::eq1(self.d, self.x0)
        }
    }
}

/// The one-step eq 1 fit of the window `op`, `pv` (same length) at the [`DECIMATIONS`]
/// that leave at least [`MIN_BLOCKS`] block means, in order: the first supported fit, or,
/// where none is, the fit of largest AIC gain (the least decimation of equal gains), with
/// the fit at each decimation ([`OneStepFit::decimation_fits`]) and supported where they
/// agree ([`decimations_agree`]).
/// Block means are not tried where the window as it is prefers the linear model to every
/// band by [`MARGIN`] or more: a PV that follows the OP within a sample (a flow loop
/// sampled slower than it responds) loses that timing in a block mean, and eq 1's holds
/// can then stand in for it (a hand-made good flow valve of `tests/estimate_verdicts.rs`:
/// gain -328 as it is, +46 at a band of 2.2 on block means of 3). None when no
/// decimation gives a fit. The split check is not run here: `estimate` runs it on the fit
/// ([`OneStepFit::with_split`]) where the window allows ([`split_withheld`]).
pub fn fit_window(op: &[f64], pv: &[f64], op_noise: f64) -> Option<OneStepFit> {
    fit_window_with_shortfalls(op, pv, op_noise, &SHORTFALLS)
}

/// [`fit_window`] with the shortfalls of [`fit_with_shortfalls`] (`&[]`: eq 1 alone).
pub fn fit_window_with_shortfalls(
    op: &[f64],
    pv: &[f64],
    op_noise: f64,
    shortfalls: &[f64],
) -> Option<OneStepFit> {
    let fit = |fd: &FitData| fit_with_shortfalls(fd, op_noise, shortfalls);
    let row = |f: &OneStepFit| DecimationFit {
        decimation: f.decimation,
        d: f.d,
        aic_gain: f.aic_gain,
    };
    let [first, coarser @ ..] = DECIMATIONS;
    let mut best = fit(&prepare(op, pv, first));
    // The window as it is decides where it supports a band, and where it prefers the
    // linear model to every band by the margin: its timing speaks against eq 1 then, and
    // block means (which blur it) are not asked.
    if best
        .as_ref()
        .is_some_and(|b| b.supported || b.aic_gain <= -MARGIN)
    {
        return best;
    }
    let mut rows: Vec<DecimationFit> = best.iter().map(row).collect();
    for q in coarser {
        if op.len() / q < MIN_BLOCKS {
            continue;
        }
        let Some(f) = fit(&prepare(op, pv, q)) else {
            continue;
        };
        if f.supported {
            return Some(f);
        }
        rows.push(row(&f));
        if best.as_ref().is_none_or(|b| f.aic_gain > b.aic_gain) {
            best = Some(f);
        }
    }
    // None supported alone: the fit of largest gain, supported where every decimation
    // agrees on its band.
    best.map(|mut b| {
        b.decimations_agree = decimations_agree(&rows, op_noise);
        b.supported = b.decimations_agree;
        b.decimation_fits = rows;
        b
    })
}

/// [`SplitCheck`] of the band `d` fitted to `op`, `pv` at the decimation `q`. None where a
/// half would keep fewer than half of [`MIN_BLOCKS`] block means or a half gives no fit.
fn split_check(op: &[f64], pv: &[f64], op_noise: f64, q: usize, d: f64) -> Option<SplitCheck> {
    let h = op.len() / 2;
    if h / q < MIN_BLOCKS / 2 {
        return None;
    }
    // Each half prepared once, for its own fit and for the other half's band.
    let first = prepare(&op[..h], &pv[..h], q);
    let second = prepare(&op[h..], &pv[h..], q);
    let d_first = fit(&first, op_noise)?.d;
    let d_second = fit(&second, op_noise)?.d;
    let score = |fd: &FitData, b: f64| gain_on(fd, op_noise, b).unwrap_or(f64::NEG_INFINITY);
    let gain_first_on_second = score(&second, d_first);
    let gain_second_on_first = score(&first, d_second);
    let near = |x: f64| (x / d - 1.0).abs() <= SPLIT_TOLERANCE;
    Some(SplitCheck {
        d_first,
        d_second,
        gain_first_on_second,
        gain_second_on_first,
        passed: gain_first_on_second.min(gain_second_on_first) >= SPLIT_MARGIN
            && near(d_first)
            && near(d_second),
    })
}

/// AIC gain over the linear model of the band `d` alone, at the decimation `q` (eq 1 and
/// its sampled form at [`SHORTFALLS`], the best of 33 initial stem positions): how well
/// the window supports that one band, to set beside a fit's best ([`OneStepFit::aic_gain`]).
/// None when the OP does not move or no model can be fitted.
pub fn gain_at(op: &[f64], pv: &[f64], op_noise: f64, q: usize, d: f64) -> Option<f64> {
    gain_on(&prepare(op, pv, q), op_noise, d)
}

/// [`gain_at`] on a window already prepared at its decimation.
fn gain_on(fd: &FitData, op_noise: f64, d: f64) -> Option<f64> {
    if fd.op.is_empty() || fd.span.is_nan() || fd.span <= 0.0 || d.is_nan() || d <= 0.0 {
        return None;
    }
    let linear = fd.one_step_aic(StemModel::eq1(0.0, fd.op[0]), &mut fd.scratch())?;
    let best = std::iter::once(0.0)
        .chain(SHORTFALLS.iter().map(|m| m * op_noise))
        .filter(|&delta| delta == 0.0 || d > SHORTFALL_BAND * delta)
        .map(|delta| best_sampled(fd, d, delta, 33).2)
        .fold(f64::INFINITY, f64::min);
    best.is_finite().then_some(linear - best)
}

/// `(d, x0, AIC)` at the best of `n` initial stem positions across the band (the first of
/// equal minima; infinite AIC when no order can be fitted).
fn best_at(fd: &FitData, d: f64, n: usize) -> (f64, f64, f64) {
    best_sampled(fd, d, 0.0, n)
}

/// [`best_at`] for eq 1 through a sampled OP with shortfall `delta`.
fn best_sampled(fd: &FitData, d: f64, delta: f64, n: usize) -> (f64, f64, f64) {
    let u0 = fd.op[0];
    let mut buf = fd.scratch();
    let mut best = (d, u0, f64::INFINITY);
    for x0 in starts(u0, d, n) {
        let m = if delta > 0.0 {
            StemModel::Sampled { d, delta, x0 }
        } else {
            StemModel::eq1(d, x0)
        };
        let aic = fd.one_step_aic(m, &mut buf).unwrap_or(f64::INFINITY);
        if aic < best.2 {
            best = (d, x0, aic);
        }
    }
    best
}

/// Eq 1 at 21 bands a tenth of `step` apart within one `step` of each of `centres` (the
/// positive ones), each at the best of 33 initial stem positions ([`best_at`]), in order.
fn refine_around(
    fd: &FitData,
    centres: impl Iterator<Item = f64>,
    step: f64,
) -> Vec<(f64, f64, f64)> {
    centres
        .flat_map(|c0| (-10..=10).map(move |k| c0 + step * k as f64 / 10.0))
        .filter(|&d| d > 0.0)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|d| best_at(fd, d, 33))
        .collect()
}

/// The one-step eq 1 fit of the prepared window `fd` (prepared without a period, at any
/// decimation) whose OP has noise sigma `op_noise`. None when the OP does not move or no
/// linear model can be fitted.
/// Deterministic: the bands are scored in parallel and collected in order.
pub fn fit(fd: &FitData, op_noise: f64) -> Option<OneStepFit> {
    fit_with_shortfalls(fd, op_noise, &SHORTFALLS)
}

/// [`fit`] with the shortfalls (in OP noise sigmas) of eq 1 through a sampled OP given in
/// place of [`SHORTFALLS`]; `&[]` scans eq 1 alone (the fit before the sampled form, for
/// ablations).
pub fn fit_with_shortfalls(fd: &FitData, op_noise: f64, shortfalls: &[f64]) -> Option<OneStepFit> {
    let span = fd.span;
    if span.is_nan() || span <= 0.0 || fd.op.is_empty() {
        return None;
    }
    let linear = fd.one_step_aic(StemModel::eq1(0.0, fd.op[0]), &mut fd.scratch())?;
    let step = span * 0.95 / POINTS as f64;
    let coarse: Vec<(f64, f64, f64)> = (1..=POINTS)
        .into_par_iter()
        .map(|i| best_at(fd, step * i as f64, 17))
        .collect();
    let least = |rows: &[(f64, f64, f64)]| {
        rows.iter()
            .copied()
            .fold((f64::NAN, fd.op[0], f64::INFINITY), |b, r| {
                if r.2 < b.2 { r } else { b }
            })
    };
    if !least(&coarse).2.is_finite() {
        return None;
    }
    // Refined around each of the REFINED coarse bands of least AIC (ties in scan order).
    let mut order: Vec<usize> = (0..coarse.len()).collect();
    order.sort_by(|&i, &j| coarse[i].2.total_cmp(&coarse[j].2).then(i.cmp(&j)));
    let refined = refine_around(fd, order.iter().take(REFINED).map(|&i| coarse[i].0), step);
    // Eq 1 through a sampled OP: at each shortfall, refined around the same coarse bands
    // moved up by it (the band that eq 1 itself reads on a sampled OP is short by about
    // the shortfall).
    let mut jobs = Vec::new();
    for delta in shortfalls.iter().map(|m| m * op_noise).filter(|&x| x > 0.0) {
        for &i in order.iter().take(REFINED) {
            let c0 = coarse[i].0 + delta;
            jobs.extend(
                (-10..=10)
                    .map(|k| (c0 + step * k as f64 / 10.0, delta))
                    .filter(|&(d, delta)| d > SHORTFALL_BAND * delta),
            );
        }
    }
    let sampled: Vec<(f64, f64, f64, f64)> = jobs
        .into_par_iter()
        .map(|(d, delta)| {
            let r = best_sampled(fd, d, delta, 17);
            (r.0, r.1, r.2, delta)
        })
        .collect();
    let all: Vec<(f64, f64, f64)> = coarse.into_iter().chain(refined).collect();
    let (d, x0, aic) = least(&all);
    // The least AIC over eq 1 and its sampled form (eq 1 on equal AIC); the spread is
    // over every band scanned, at any shortfall (the profile over the shortfall).
    let (d, x0, aic, delta) = sampled
        .iter()
        .copied()
        .fold((d, x0, aic, 0.0), |b, r| if r.2 < b.2 { r } else { b });
    // Eq 1's lattice: refined once more around the best band's submultiples (eq 1's
    // band on the kept OP, the shortfall taken off), with 33 initial positions.
    let lattice = refine_around(fd, SUBMULTIPLES.iter().map(|m| (d - delta) / m), step);
    let (d, x0, aic, delta) = lattice.iter().fold((d, x0, aic, delta), |b, r| {
        if r.2 < b.2 { (r.0, r.1, r.2, 0.0) } else { b }
    });
    let all: Vec<(f64, f64, f64)> = all
        .into_iter()
        .chain(sampled.iter().map(|r| (r.0, r.1, r.2)))
        .chain(lattice)
        .collect();
    // Widened by the refined scan's step: bands closer than that are not told apart.
    let near = all.iter().filter(|r| r.2 <= aic + INTERVAL_AIC);
    let lo = near.clone().map(|r| r.0).fold(f64::INFINITY, f64::min);
    let hi = near.map(|r| r.0).fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = ((lo - step / 10.0).max(0.0), hi + step / 10.0);
    let aic_gain = linear - aic;
    Some(OneStepFit {
        d,
        x0,
        aic_gain,
        interval: (lo, hi),
        supported: aic_gain >= MARGIN && beyond_noise(d, op_noise),
        decimation_fits: Vec::new(),
        decimations_agree: false,
        split: None,
        split_withheld: false,
        decimation: fd.q,
        delta,
        noise_ma: fd.one_step_ma(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// 1,000 samples: an OP wandering as a random walk, the valve (eq 1 with band `d`, or
    /// linear for 0), a first-order process with a drifting load, measurement noise.
    fn window(d: f64) -> (Vec<f64>, Vec<f64>) {
        let n = 1000;
        let (mut u, mut x, mut y, mut load) = (50.0, 50.0, 0.0, 0.0);
        let (mut op, mut pv) = (Vec::new(), Vec::new());
        let mut r = ChaCha8Rng::seed_from_u64(7);
        let mut unit = || r.random::<f64>() - 0.5;
        for _ in 0..n {
            u += 0.6 * unit();
            load = 0.99 * load + 0.05 * unit();
            y = 0.9 * y + 0.1 * (x - 50.0) + load;
            x = crate::sim::valve::eq1(x, u, d);
            op.push(u);
            pv.push(y + 0.02 * unit());
        }
        (op, pv)
    }

    #[test]
    fn the_band_of_a_sticky_valve_is_found_and_supported() {
        let (op, pv) = window(2.0);
        let f = fit(&FitData::new(&op, &pv, None), 0.01).expect("a fit");
        assert!(f.supported, "{f:?}");
        assert!((f.d - 2.0).abs() <= 0.1, "{f:?}");
        assert!(f.interval.0 <= f.d && f.d <= f.interval.1, "{f:?}");
    }

    #[test]
    fn a_linear_valve_is_not_supported() {
        let (op, pv) = window(0.0);
        let f = fit(&FitData::new(&op, &pv, None), 0.01).expect("a fit");
        assert!(!f.supported, "{f:?}");
        assert!(f.aic_gain < MARGIN);
    }

    #[test]
    fn the_window_fit_keeps_the_first_supported_decimation_or_the_largest_gain() {
        let fits = |op: &[f64], pv: &[f64]| -> Vec<OneStepFit> {
            DECIMATIONS
                .iter()
                .map(|&q| fit(&prepare(op, pv, q), 0.01).expect("a fit"))
                .collect()
        };
        // A sticky valve: supported as it is, so the undecimated fit is kept.
        let (op, pv) = window(2.0);
        let all = fits(&op, &pv);
        assert!(all[0].supported);
        let f = fit_window(&op, &pv, 0.01).expect("a fit");
        assert_eq!((f.decimation, f.aic_gain), (1, all[0].aic_gain));
        // A linear valve: supported at no decimation, so the largest gain is reported.
        let (op, pv) = window(0.0);
        let all = fits(&op, &pv);
        assert!(all.iter().all(|f| !f.supported), "{all:?}");
        let best = all
            .iter()
            .map(|f| f.aic_gain)
            .fold(f64::NEG_INFINITY, f64::max);
        let f = fit_window(&op, &pv, 0.01).expect("a fit");
        assert!(!f.supported);
        assert_eq!(f.aic_gain, best, "{all:?}");
        let at = all.iter().position(|g| g.aic_gain == best).unwrap();
        assert_eq!(f.decimation, DECIMATIONS[at]);
        // A window too short for block means of 2 (fewer than MIN_BLOCKS of them) is
        // fitted as it is.
        let n = 2 * MIN_BLOCKS - 1;
        let f = fit_window(&op[..n], &pv[..n], 0.01).expect("a fit");
        assert_eq!(f.decimation, 1);
        let direct = fit(&prepare(&op[..n], &pv[..n], 1), 0.01).expect("a fit");
        assert_eq!(f.aic_gain, direct.aic_gain);
    }

    #[test]
    fn eq_1_through_a_sampled_op_is_eq_1_without_a_shortfall_and_lands_a_band_away() {
        use crate::sim::valve::{Holds, SampledEq1, Valve, eq1};
        let mut r = ChaCha8Rng::seed_from_u64(9);
        let ops: Vec<f64> = (0..2000)
            .map(|_| 50.0 + 10.0 * (r.random::<f64>() - 0.5))
            .collect();
        let (mut v, mut x) = (SampledEq1::new(2.0, 0.0, 50.0), 50.0);
        for &u in &ops {
            x = eq1(x, u, 2.0);
            assert_eq!(v.step(u), x);
        }
        // Shortfall 0.5: slips once the OP is 1.5 away, by at least the band.
        let mut v = SampledEq1::new(2.0, 0.5, 50.0);
        assert!(v.holds_within(48.5, 51.5) && !v.holds_within(48.5, 51.6));
        assert_eq!(v.step(51.5), 50.0);
        assert_eq!(v.step(51.6), 52.0);
        // An OP far beyond the band carries the stem to it less the shortfall.
        assert_eq!(v.step(47.0), 47.5);
        assert_eq!(v.step(60.0), 59.5);
        v.hold_through(60.0);
        assert_eq!(v.position(), 59.5);
    }

    #[test]
    fn an_op_that_never_moves_gets_no_fit() {
        let op = vec![40.0; 800];
        let mut r = ChaCha8Rng::seed_from_u64(8);
        let pv: Vec<f64> = (0..800).map(|_| r.random::<f64>()).collect();
        assert!(fit(&FitData::new(&op, &pv, None), 0.01).is_none());
    }

    #[test]
    fn the_decimations_agree_only_with_every_decimation_gaining_near_one_band() {
        let rows = |v: &[(f64, f64)]| -> Vec<DecimationFit> {
            v.iter()
                .zip(DECIMATIONS)
                .map(|(&(d, aic_gain), decimation)| DecimationFit {
                    decimation,
                    d,
                    aic_gain,
                })
                .collect()
        };
        let sigma = 0.1;
        // Bands 1.00, 1.08 and 0.93: each within 10 % of the median 1.00, gains of 20 up.
        assert!(decimations_agree(
            &rows(&[(1.0, 20.0), (1.08, 25.0), (0.93, 40.0)]),
            sigma
        ));
        // One band 12 % above the median.
        assert!(!decimations_agree(
            &rows(&[(1.0, 25.0), (1.12, 25.0), (0.95, 25.0)]),
            sigma
        ));
        // One gain short of AGREE_MIN_GAIN.
        assert!(!decimations_agree(
            &rows(&[(1.0, 25.0), (1.0, 19.9), (1.0, 25.0)]),
            sigma
        ));
        // Bands under BAND_NOISE_SIGMAS sigmas (5.66 x 0.2 = 1.13).
        assert!(!decimations_agree(
            &rows(&[(1.0, 25.0), (1.0, 25.0), (1.0, 25.0)]),
            0.2
        ));
        // A decimation missing (a window too short for it).
        assert!(!decimations_agree(
            &rows(&[(1.0, 25.0), (1.0, 25.0)]),
            sigma
        ));
    }
}
