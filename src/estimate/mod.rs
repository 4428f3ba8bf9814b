//! Stiction detection and quantification from routine operating data: oscillation
//! detection, the shape-based (DTW) and model-based (Hammerstein grid) methods of the paper,
//! and their combination.

pub mod data;
pub mod figure;
pub mod hammerstein;
pub mod ident;
pub mod moments;
pub mod one_step;
pub mod oscillation;
pub mod shape;
pub mod stickslip;
pub mod valve_fit;
pub mod workflow;

use serde::Serialize;

use data::LoopData;
use hammerstein::ModelResult;
use oscillation::Oscillation;
use shape::{LoopType, ShapeResult};

/// The overall verdict: stiction (with its band), no stiction, or insufficient evidence
/// (with the reason).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "verdict")]
pub enum Verdict {
    /// The data hold too little to say either way; `reason` says what is missing.
    InsufficientEvidence {
        /// What is missing.
        reason: Insufficient,
    },
    /// No stiction: the loop oscillates, but not in the way a sticky valve makes it, or
    /// the OP travelled widely without a single stick-slip episode.
    NoStiction,
    /// Stiction, but below the cutoff: no compensation.
    StictionBelowCutoff {
        /// Combined band.
        d: f64,
    },
    /// Stiction worth compensating.
    Stiction {
        /// Combined band.
        d: f64,
    },
}

/// Why a window gives no verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Insufficient {
    /// More than [`FROZEN_SHARE`] of the PV or OP samples repeat the previous one (values
    /// frozen by historian compression, or an unset signal).
    Frozen,
    /// The OP travelled less than [`MIN_OP_TRAVEL_CUTOFFS`] x the cutoff (or less than
    /// [`MIN_OP_TRAVEL_SIGMAS`] of its noise sigmas): a band worth compensating could not
    /// have shown.
    LittleOpTravel,
    /// Stick-slip episodes, but fewer than the window needs for a finding
    /// ([`stickslip::StickSlip::needed`]).
    FewEpisodes,
    /// No regular oscillation, and the PV (or its slope) moves too little against its noise
    /// for a slip to show ([`stickslip::RESOLVE_SIGMAS`]).
    Noisy,
    /// No regular oscillation, and the loop type's PV does not show the stem within a few
    /// samples (pressure, temperature), so the absence of stick-slip episodes proves
    /// nothing.
    NoOscillation,
    /// The oscillation methods find stiction on a level loop that is not in a regular limit
    /// cycle ([`LIMIT_CYCLE_PERIODS`], [`LIMIT_CYCLE_CYCLES`]), but its PV slope is too
    /// noisy for a slip to show ([`stickslip::RESOLVE_SIGMAS`]) and none is seen: the
    /// shape of an irregular oscillation alone does not tell a sticky valve from a PI controller on an integrating
    /// process ([`Estimate::unseen_slips`]).
    UnseenSlips,
    /// A valve model found stiction, but its own stem slips fewer than
    /// [`MIN_MODEL_SLIPS`] times in the window ([`Estimate::held_stem`]): a stem held
    /// through the window explains a noisy PV as well with a good valve, and nothing else
    /// finds a band.
    HeldStem,
}

impl Insufficient {
    /// The reason in words.
    pub fn describe(self) -> &'static str {
        match self {
            Insufficient::Frozen => {
                "PV or OP frozen over most of the window (historian compression or an unset signal)"
            }
            Insufficient::LittleOpTravel => {
                "too little OP travel for a band worth compensating to show"
            }
            Insufficient::FewEpisodes => {
                "stick-slip episodes, but fewer than the window's length needs (two, and one per 2000 samples)"
            }
            Insufficient::Noisy => {
                "no regular oscillation, and the PV moves too little against its noise for a slip to show"
            }
            Insufficient::NoOscillation => {
                "no regular oscillation, and on a slow loop the absence of stick-slip episodes proves nothing"
            }
            Insufficient::HeldStem => {
                "a valve model finds stiction, but its stem holds through nearly the whole window (fewer than two slips), which a good valve under a noisy PV fits as well"
            }
            Insufficient::UnseenSlips => {
                "the oscillation looks sticky but is irregular or too short for a limit cycle, and on a level loop whose PV slope is too noisy to show a slip that shape alone does not tell stiction from PI control of an integrating process"
            }
        }
    }
}

/// Largest ratio of the error's and the OP's oscillation periods for a limit cycle (one
/// oscillation of the whole loop). On the paper's sticky level loop (`level-d4.toml`, bands
/// 1-8 %, noise x 0.5-2, the known-band table of `examples/estimate_accuracy.rs`) the two
/// agree within 1 % at low noise and within 1.34 times at noise x 2 (43.8 and 58.9 s at
/// d = 2); on 10,000-sample windows of a good level valve under a drifting load whose error
/// and OP each pass as regular they differ by 3.0 to 4.3 times (289 and 881 s, 275 and
/// 1146 s, 304 and 1313 s). A factor 2 lies between.
pub const LIMIT_CYCLE_PERIODS: f64 = 2.0;

/// Fewest cycles of both the error and the OP for a level loop's oscillation to count as
/// a limit cycle in the level rule ([`Estimate::unseen_slips`]). PI control of a good level
/// valve answers a set-point ramp or step with an oscillation that is regular for a few
/// cycles: on the simulated study under ramps (`cargo run --release --example
/// estimate_accuracy -- stick-slip --ramps`, seven seed sets) four good level valves
/// were flagged through such a "limit cycle" of 3 cycles (periods of 250-390 samples in
/// 750), while a sticky level loop of the known-band table (`level-d4.toml`, `d` = 6,
/// noise x 2, `--quick`) is in a limit cycle of 4. Chosen among 4, 5, 6, 8, 10 and 12 on
/// the development and fresh seeds of the study (steps and ramps) and the known-band
/// tables: 5 and more each lose that known-band window in `--quick`, up to 12 remove no
/// right finding of the study; judged once on a new seed set (`--held-out-6`, README).
pub const LIMIT_CYCLE_CYCLES: usize = 4;

/// How near half the one-step fit's band ([`one_step`]) a stick-slip band must be (as a
/// share of 1/2) for the fit's band to replace it. Eq 1's lattice: the episodes read the
/// band from slip to slip, so a spurious slip within a stuck phase halves a reading,
/// while a one-step fit scores every stem move of the window. Where the episodes give the
/// band outside a limit cycle ([`LIMIT_CYCLE_PERIODS`]) the fit runs as a check; a
/// supported fit at another ratio leaves the episodes' band. Measured on the simulated
/// study (`cargo run --release --example estimate_accuracy -- stick-slip`, README): the
/// episodes read 0.45-0.55 of the band on four flow windows of the fresh and held-out
/// seeds, where the fit reads 0.92-1.00; no other window changes.
///
/// The other direction, missed slips: the episodes within the same tolerance of a whole
/// multiple `k >= 2` of the fit's band. There the fit's band replaces them only where the
/// window rejects the episodes' band against the fit's by [`one_step::MARGIN`]
/// ([`one_step::gain_at`]). Tried first without that test (before the block means and
/// the sampled form), the rule lost two held-out flow windows at 8 % whose fit read
/// 0.50 and 0.58 of the band, for one gain. With it, on the study's seven seed sets
/// (README "Missed slips"), 19 windows read 1.4-4.9 of the band by their episodes and
/// 0.86-1.05 now, and none that was right changed.
pub const LATTICE_TOLERANCE: f64 = 0.2;

/// Whether `band` is within [`LATTICE_TOLERANCE`] of a whole multiple `k >= 2` of `unit`
/// (`|band / (k unit) - 1| <= LATTICE_TOLERANCE`): the missed-slips test. Both multiples
/// either side of the ratio are tried; the nearest alone left ratios of 2.4-2.5 (within
/// the tolerance of 3, not of 2) untested. With the tolerance of 0.2 the multiples' ranges
/// (1.6-2.4, 2.4-3.6, 3.2-4.8, ...) join, so this holds for every ratio of 1.6 or more.
pub(crate) fn near_whole_multiple(band: f64, unit: f64) -> bool {
    let r = band / unit;
    [r.floor(), r.ceil()]
        .into_iter()
        .any(|k| k >= 2.0 && (r / k - 1.0).abs() <= LATTICE_TOLERANCE)
}

/// Least half-width of a finding's range ([`Estimate::interval`]), as a share of its band.
/// The methods' or the readings' spread alone is the data's, not the band's error: on the
/// simulated stick-slip study (`cargo run --release --example estimate_accuracy --
/// stick-slip`; eq 1 bands 1-8 %, the flow and level loops, noise x 1 and x 3) it covered
/// the true band in 45, 36, 39 and 37 of 66-67 stiction findings on the four seed sets
/// (noise seeds 100-123), 60-75 % of the findings within 20 % of the band. The least floor
/// of 0.05, 0.08, 0.1, 0.12 and 0.15 that covers at least 90 % of those right findings on
/// each of the four sets (97, 92, 97 and 96 %; 0.08 gave 85 % on one): 0.1. Run once on a
/// fifth set (noise seeds 124-129): 59 of 60 right findings covered (39 without the floor),
/// 62 of 69 findings. A range is a statement about the model's band (eq 1); on a real
/// valve the error can be larger.
pub const BAND_ERROR_FLOOR: f64 = 0.1;

/// Share of repeated samples above which a signal counts as frozen.
pub const FROZEN_SHARE: f64 = 0.5;
/// The OP's travel (2-98 % range) needed for a verdict without an oscillation, in
/// multiples of the cutoff: a band at the cutoff shows once each way.
pub const MIN_OP_TRAVEL_CUTOFFS: f64 = 2.0;
/// The same in OP noise sigmas.
pub const MIN_OP_TRAVEL_SIGMAS: f64 = 20.0;

/// Everything the estimation found.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// Verdict.
    pub verdict: Verdict,
    /// Combined band (mean of the methods that detect stiction), if any.
    pub d: Option<f64>,
    /// Relative disagreement `|d_shape - d_model| / mean` when both detect.
    pub disagreement: Option<f64>,
    /// Methods that detect stiction.
    pub detected_by: Vec<&'static str>,
    /// Oscillation of the control error (or mean-removed PV).
    pub error_oscillation: Oscillation,
    /// Oscillation of OP.
    pub op_oscillation: Oscillation,
    /// Shape-based result (None without a regular oscillation).
    pub shape: Option<ShapeResult>,
    /// Model-based result (None without a regular oscillation).
    pub model: Option<ModelResult>,
    /// Loop type used for the templates.
    pub loop_type: LoopType,
    /// Cutoff (%).
    pub cutoff: f64,
    /// Samples analysed.
    pub samples: usize,
    /// Sampling time.
    pub ts: f64,
    /// Whether a set point was available (else the mean-removed PV was used).
    pub had_setpoint: bool,
    /// Harmonic distortion of OP and PV at the oscillation period
    /// ([`oscillation::distortion`]); NaN without an oscillation.
    pub distortion: (f64, f64),
    /// The methods' stiction finding was overruled because OP and PV are both sinusoidal
    /// (distortion below [`DISTORTION_MIN`]): a linear loop driven by an external
    /// oscillation looks like that, and so, unavoidably, does stiction in a slow loop.
    pub sinusoidal: bool,
    /// The asymmetric (eq 4) and Kano fits on a regularly oscillating record ([`valve_fit`];
    /// each says whether the data support it over eq 1).
    pub valve_fits: Option<[valve_fit::ValveFit; 2]>,
    /// Eq 1 fitted by one-step prediction ([`one_step`]; in the quick stage,
    /// [`Estimate::quick`], only on a window without a regular oscillation), where no
    /// other method found a band (on a window whose OP travelled beyond
    /// [`one_step::MIN_OP_TRAVEL_SIGMAS`] noise sigmas), or as a check where the
    /// stick-slip episodes gave it outside a limit cycle (against eq 1's lattice,
    /// [`LATTICE_TOLERANCE`]; the OP beyond [`one_step::CHECK_MIN_OP_TRAVEL_SIGMAS`]);
    /// when supported, its band is the finding where there was none or where the
    /// episodes' band is half of it.
    pub one_step: Option<one_step::OneStepFit>,
    /// The stick-slip band that the one-step fit's replaced: half of the fit's band, or a
    /// whole multiple of it that the window rejects by [`one_step::MARGIN`] (missed
    /// slips; [`LATTICE_TOLERANCE`]).
    pub slip_lattice: Option<f64>,
    /// Stick-slip episodes ([`stickslip`]), searched on every window.
    pub stick_slip: stickslip::StickSlip,
    /// The oscillation methods' stiction finding was overruled because the OP travelled
    /// widely with fewer stick-slip episodes than a finding needs
    /// ([`stickslip::StickSlip::needed`]; none, until long good-valve windows with a few
    /// chance episodes showed the need), on a signal that would show them
    /// ([`stickslip::StickSlip::resolves`]), on a loop whose PV (flow, other) or PV slope
    /// (level, other) shows the stem within a few samples: a sticky valve under a PI
    /// controller sticks and slips.
    pub no_slip_overrule: bool,
    /// The extended stage (the fine eq 1 scan and the two-parameter valve fits) was not
    /// run on this oscillating window: the stick-slip evidence overrules any finding of the
    /// oscillation methods here ([`Estimate::no_slip_overrule`]'s conditions), so it could
    /// not change the verdict. The paper's two methods still run and are reported.
    pub extended_skipped: bool,
    /// The quick stage ran (`--quick`, [`estimate_with`] without `extended`): on a
    /// regularly oscillating window the paper's two methods and the stick-slip pass only,
    /// without the fine eq 1 scan, the two-parameter valve fits and the one-step eq 1 fit;
    /// a window without a regular oscillation is read as by the default stage.
    pub quick: bool,
    /// The oscillation methods' stiction finding was set aside as insufficient evidence
    /// ([`Insufficient::UnseenSlips`]): a level loop whose OP and error do not both oscillate
    /// regularly at one period ([`LIMIT_CYCLE_PERIODS`]) for [`LIMIT_CYCLE_CYCLES`] cycles
    /// or more, and whose PV slope is too noisy
    /// for a slip to show ([`stickslip::StickSlip::resolves`]), without a stick-slip
    /// episode. Measured
    /// with `cargo run --release --example estimate_accuracy -- stick-slip` (README): it
    /// removes most false findings on stiction-free simulated level windows.
    pub unseen_slips: bool,
    /// A valve model's stiction finding (eq 1's, a supported eq 4 or Kano fit's, or the
    /// supported one-step eq 1 fit's) was
    /// set aside because the model's own stem, simulated from the OP at the fitted band
    /// and initial state, slips fewer than [`MIN_MODEL_SLIPS`] times in the window (the
    /// first such model, with its slips); where nothing else finds a band the verdict is
    /// [`Insufficient::HeldStem`].
    pub held_stem: Option<HeldStem>,
    /// For a no-stiction verdict, the reach of the evidence: half the OP's travel
    /// ([`Estimate::op_travel`], % of span). A band narrower than that makes the stem move
    /// somewhere in the window; a wider one could have held it still throughout, so the
    /// verdict does not rule such a band out (None for other verdicts).
    pub ruled_out_below: Option<f64>,
    /// The methods found stiction and the stick-slip episodes read the band from slip to
    /// slip ([`stickslip::StickSlip::reads_band`]): the band and its range are the
    /// episodes'. Measured with `cargo run --release --example estimate_accuracy --
    /// stick-slip` (README): on simulated flow windows the methods' band read 0.14-0.88 of
    /// the true band where the slip-to-slip reading was within 3 %.
    pub band_from_slips: bool,
    /// The range of the band: the methods' smallest and largest band, the stick-slip
    /// episodes', or the one-step fit's likelihood interval, widened to at least
    /// [`BAND_ERROR_FLOOR`] of the band either side (None without a finding).
    pub interval: Option<(f64, f64)>,
    /// Share of repeated samples of PV and OP.
    pub repeated: (f64, f64),
    /// The OP's 2-98 % range (% of span).
    pub op_travel: f64,
    /// R² of the OP on the same-sample control error ([`one_step::op_error_r2`]); the
    /// one-step fit's split check is withheld from
    /// [`one_step::SPLIT_MAX_OP_ERROR_R2`] up.
    pub op_error_r2: f64,
}

/// Fewest slips of a valve model's own stem ([`hammerstein::slips`], simulated from the
/// OP at the fitted band and initial state) for its stiction finding to stand. A stem
/// that holds through the window but for one step fits a noisy PV better than a linear
/// valve whether or not the valve sticks: on the stick-slip study's flow loop under six PI
/// tunings (`cargo run --release --example estimate_accuracy -- stick-slip --tunings
/// --fresh`, README) such fits were behind every good valve flagged.
pub const MIN_MODEL_SLIPS: usize = 2;

/// A valve model's finding set aside for a stem that barely slips
/// ([`Estimate::held_stem`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct HeldStem {
    /// The model: `"eq 1"`, `"eq 4"`, `"Kano"` or `"one-step eq 1"`.
    pub model: &'static str,
    /// Slips of its stem in the window.
    pub slips: usize,
}

/// Share of the PV variance a sharp eq 1 fit must explain to stand against the sinusoidal
/// rule. Chosen after seeing sine-disturbed level loops whose sharp fits explained 89-90%
/// (sharp minima that are not stiction), while the sharp fits of sticky loops in the
/// accuracy study explain at least 97% (`cargo run --release --example estimate_accuracy`).
pub const SHARP_EXPLAINED: f64 = 0.95;

/// Below this harmonic distortion of both OP and PV the oscillation counts as sinusoidal
/// and no stiction is reported. Chosen from `examples/estimate_accuracy`: the stiction-free
/// loops with a sinusoidal disturbance reach at most 0.062, the sticky first-order, FOPTD
/// and level loops at least 0.075 (the sticky third-order loop only 0.01-0.02).
pub const DISTORTION_MIN: f64 = 0.07;

/// Run both methods on `data` and combine them; on a regularly oscillating record the
/// two-parameter valve models are fitted too, and where eq 1 finds no band a supported
/// eq 4 or Kano fit counts as the model-based finding (with its
/// [`valve_fit::ValveFit::equivalent_band`]). A finding of stiction is overruled when OP
/// and PV are both sinusoidal (see [`DISTORTION_MIN`]).
pub fn estimate(data: &LoopData, loop_type: LoopType, cutoff: f64) -> Estimate {
    estimate_with(data, loop_type, cutoff, true)
}

/// [`estimate`]; on a regularly oscillating window the fine eq 1 scan
/// ([`hammerstein::sharp_scan`]), the two-parameter valve fits ([`valve_fit`]) and the
/// one-step eq 1 fit ([`one_step`]) run only if `extended` (without them: the paper's two
/// methods and the O(n) stick-slip pass, about ten times faster on 10,000 samples; README
/// "Speed"); a window without a regular oscillation is read the same either way.
///
/// Where the stick-slip evidence overrules any finding of the oscillation methods (the
/// conditions of [`Estimate::no_slip_overrule`]), the extended stage is not run
/// ([`Estimate::extended_skipped`]): it could not change the verdict, and on a long
/// good-valve window it is most of the cost.
pub fn estimate_with(
    data: &LoopData,
    loop_type: LoopType,
    cutoff: f64,
    extended: bool,
) -> Estimate {
    run(data, loop_type, cutoff, extended, true)
}

/// [`estimate_with`], with the extended stage run even where it is moot unless
/// `skip_moot`.
fn run(
    data: &LoopData,
    loop_type: LoopType,
    cutoff: f64,
    extended: bool,
    skip_moot: bool,
) -> Estimate {
    let err = data.error();
    let op_error_r2 = one_step::op_error_r2(&data.op, &err);
    let eo = oscillation::detect(&err, data.ts);
    let oo = oscillation::detect(&data.op, data.ts);
    let oscillating = eo.regular || oo.regular;
    // Stick-slip evidence, on every window; it comes first because it can make the
    // extended stage moot.
    let stick_slip = stickslip::detect(&data.op, &data.pv, loop_type);
    let repeated = (
        stickslip::repeated_share(&data.pv),
        stickslip::repeated_share(&data.op),
    );
    let op_travel = stickslip::robust_range(&data.op);
    // An oscillation is excitation enough if it moves the OP by twice the cutoff; without
    // one the OP must also travel beyond its noise.
    let op_moved = op_travel >= MIN_OP_TRAVEL_CUTOFFS * cutoff;
    let travelled = op_moved && op_travel >= MIN_OP_TRAVEL_SIGMAS * stick_slip.op_noise;
    let shows_stem = matches!(
        loop_type,
        LoopType::Flow | LoopType::Level | LoopType::Other
    );
    // Fewer episodes than a finding needs, not only none: a sticky valve slips at every
    // move of the stem, and a long window holds a few chance episodes with a good valve.
    // On `Other` loops (self-regulating or integrating, unknown) the overrule needs no
    // episode on the PV's slope either. Where this holds, any finding of the oscillation
    // methods is overruled, so the extended stage cannot change the verdict.
    let slips_rule_out = shows_stem
        && travelled
        && stick_slip.resolves()
        && !stick_slip.stiction()
        && (loop_type != LoopType::Other
            || stickslip::detect_on(&data.op, &data.pv, true)
                .episodes
                .is_empty());
    let extended_skipped = skip_moot && extended && oscillating && slips_rule_out;
    // `--quick` (not `extended`): on a regularly oscillating window the paper's two
    // methods and the O(n) stick-slip pass only, without any fit beyond the paper (the
    // one-step fit below included); a window without an oscillation is read as without it.
    let quick = !extended;
    let extended = extended && !extended_skipped;
    let (shape, model) = if oscillating {
        let po = oscillation::detect(&data.pv, data.ts);
        let s = shape::analyse(&data.op, &data.pv, &oo.up, &po.up, loop_type);
        let period = if eo.period.is_finite() {
            Some(eo.period / data.ts)
        } else {
            None
        };
        let fd = hammerstein::FitData::new(&data.op, &data.pv, period);
        let mut m = hammerstein::estimate_with(&fd);
        if extended {
            m.sharpen(&fd);
        }
        (Some(s), Some((m, fd)))
    } else {
        (None, None)
    };
    let (model, fd) = model.unzip();
    let mut detected_by = Vec::new();
    let mut ds = Vec::new();
    // The shape alone is weak evidence when no stem model explains the PV at all (an
    // aggressively tuned level loop driven by noise has the triangular OP of Table 3 too):
    // shape-only detections need the model's best fit to explain at least 10% of the PV
    // variance.
    let model_explains = model
        .as_ref()
        .is_some_and(|m| m.stiction || m.mse <= 0.9 * m.pv_var);
    if let Some(s) = &shape
        && s.stiction
        && model_explains
    {
        detected_by.push("shape");
        ds.push(s.d);
    }
    // The two-parameter valve models on every oscillating record: where eq 1 finds no
    // band, a supported eq 4 or Kano fit is the model-based finding, with its equivalent
    // band.
    let valve_fits = match (&model, &fd) {
        (Some(m), Some(fd)) if extended => valve_fit::fit(fd, m),
        _ => None,
    };
    // A model finding needs its own stem to stick and slip: a fitted stem that slips fewer
    // than MIN_MODEL_SLIPS times holds through nearly the whole window, and a held stem
    // with one step simulates a noisy PV better than a linear valve does, sticky or not.
    // `stands` says whether a model's finding stands, and records the first set aside.
    let mut held_stem = None;
    let mut stands = |name: &'static str, sm: hammerstein::StemModel| {
        let n = hammerstein::slips(&sm.stem(&data.op));
        if n < MIN_MODEL_SLIPS && held_stem.is_none() {
            held_stem = Some((name, n));
        }
        n >= MIN_MODEL_SLIPS
    };
    let eq1_finding = model
        .as_ref()
        .filter(|m| m.stiction && stands("eq 1", hammerstein::StemModel::eq1(m.d, m.x0)));
    let supported_fit = valve_fits
        .as_ref()
        .and_then(|f| f.iter().find(|x| x.supported))
        .filter(|f| stands(f.family.label(), f.stem_model()));
    if let Some(m) = eq1_finding {
        detected_by.push("model");
        ds.push(m.d);
    } else if let Some(f) = supported_fit {
        detected_by.push(match f.family {
            valve_fit::ValveFamily::Asymmetric => "model (eq 4 fit)",
            valve_fit::ValveFamily::Kano => "model (Kano fit)",
        });
        ds.push(f.equivalent_band());
    }
    let period = if oo.period.is_finite() {
        oo.period
    } else {
        eo.period
    } / data.ts;
    let distortion = if oscillating {
        (
            oscillation::distortion(&data.op, period),
            oscillation::distortion(&data.pv, period),
        )
    } else {
        (f64::NAN, f64::NAN)
    };
    // A sharp eq 1 optimum that explains the PV (at least SHARP_EXPLAINED of its variance)
    // is not overruled: an external oscillation through a linear valve has no band that
    // makes the PV follow the OP exactly.
    let sharp_model = model
        .as_ref()
        .is_some_and(|m| m.stiction && m.sharpened && m.mse <= (1.0 - SHARP_EXPLAINED) * m.pv_var);
    let sinusoidal =
        !ds.is_empty() && distortion.0.max(distortion.1) < DISTORTION_MIN && !sharp_model;
    if sinusoidal {
        ds.clear();
    }
    let no_slip_overrule = !ds.is_empty() && slips_rule_out;
    // On a level loop a slip shows as a change of the PV's slope. Where that slope is too
    // noisy to show one and none is seen, and the loop is not in a regular limit cycle (OP
    // and error both regular at one period for LIMIT_CYCLE_CYCLES cycles, the paper's
    // picture of a sticky level loop), the methods' finding rests on the shape of an
    // irregular or passing oscillation, which a PI controller on an integrating process
    // under a drifting load or a set-point ramp makes without stiction too.
    let limit_cycle = eo.regular
        && oo.regular
        && eo.period.max(oo.period) <= LIMIT_CYCLE_PERIODS * eo.period.min(oo.period);
    // The level rule's limit cycle also lasts: a damped answer to a set-point ramp or step
    // is regular for a few cycles.
    let level_limit_cycle = limit_cycle && eo.cycles.min(oo.cycles) >= LIMIT_CYCLE_CYCLES;
    let unseen_slips = !ds.is_empty()
        && loop_type == LoopType::Level
        && !level_limit_cycle
        && stick_slip.episodes.is_empty()
        && !stick_slip.resolves();
    // (The two exclude each other: the overrule needs a signal that resolves slips.)
    if no_slip_overrule || unseen_slips {
        ds.clear();
        detected_by.clear();
    }
    let mut interval = stickslip::extent(&ds);
    let mut d = (!ds.is_empty()).then(|| ds.iter().sum::<f64>() / ds.len() as f64);
    let disagreement = (ds.len() == 2).then(|| (ds[0] - ds[1]).abs() / (0.5 * (ds[0] + ds[1])));
    // Where the methods find stiction and the episodes read the band from slip to slip,
    // on a loop whose PV (or its slope) shows the stem within a few samples, the
    // episodes' band is the one reported: it measures eq 1's band as defined, where the
    // methods infer it from an oscillation's shape or a fit through a noisy loop. (Behind
    // a lag or dead time the slip shows late, after the OP has turned, and the reading
    // runs long: 1.5 d on the FOPTD loop of the known-band table.)
    let band_from_slips = d.is_some() && shows_stem && stick_slip.reads_band();
    if (d.is_none() && stick_slip.stiction() && !sinusoidal) || band_from_slips {
        d = stick_slip.band;
        interval = stick_slip.band_range;
        detected_by.push("stick-slip");
    }
    // Frozen signals come first: compression makes a PV look stuck and then jump, which
    // is what every method reads as stiction.
    let frozen = repeated.0.max(repeated.1) > FROZEN_SHARE;
    // Where nothing else finds a band, eq 1 fitted by one-step prediction on any window
    // whose OP travelled beyond its noise (not only on oscillating ones), accepted when
    // its AIC beats the linear model's by `one_step::MARGIN` with a band beyond the OP's
    // noise. Where the stick-slip episodes give the band outside a limit cycle, the same
    // fit checks it against eq 1's lattice (`LATTICE_TOLERANCE`).
    let from_slips = detected_by.last() == Some(&"stick-slip");
    let lattice_check = from_slips && !limit_cycle;
    // A check of the episodes' band needs more travel than a fit where nothing else
    // found one (`one_step::CHECK_MIN_OP_TRAVEL_SIGMAS`).
    let least_travel = if d.is_none() {
        one_step::MIN_OP_TRAVEL_SIGMAS
    } else {
        one_step::CHECK_MIN_OP_TRAVEL_SIGMAS
    };
    let one_step = ((!quick || !oscillating)
        && (d.is_none() || lattice_check)
        && !frozen
        && op_travel >= least_travel * stick_slip.op_noise)
        .then(|| one_step::fit_window(&data.op, &data.pv, stick_slip.op_noise))
        .flatten()
        // A fit short of the margin is checked on a split of the window, except where the
        // OP is the image of the error (`one_step::SPLIT_MAX_OP_ERROR_R2`).
        .map(|f| {
            if one_step::split_withheld(op_error_r2) {
                f.with_split_withheld(stick_slip.op_noise)
            } else {
                f.with_split(&data.op, &data.pv, stick_slip.op_noise)
            }
        });
    let mut slip_lattice = None;
    if let Some(f) = one_step
        .as_ref()
        .filter(|f| f.supported && stands("one-step eq 1", f.stem_model()))
    {
        let on_lattice = d.is_some_and(|b| (2.0 * b / f.d - 1.0).abs() <= LATTICE_TOLERANCE);
        // Missed slips: the episodes at a whole multiple (2 or more) of the fit's band,
        // a band the window itself rejects against the fit's by the margin. (With a band
        // found, the fit runs only as the check of the episodes' band.)
        let missed = d.is_some_and(|b| {
            near_whole_multiple(b, f.d)
                && one_step::gain_at(&data.op, &data.pv, stick_slip.op_noise, f.decimation, b)
                    .is_none_or(|g| f.aic_gain - g >= one_step::MARGIN)
        });
        if on_lattice || missed {
            slip_lattice = d;
        }
        if d.is_none() || on_lattice || missed {
            d = Some(f.d);
            interval = Some(f.interval);
            detected_by.push("model (one-step eq 1 fit)");
        }
    }
    // The range is at least BAND_ERROR_FLOOR of the band either side: the readings'
    // spread alone covered the true band in 54-68 % of the study's findings.
    if let Some(b) = d {
        let (lo, hi) = interval.unwrap_or((b, b));
        interval = Some((
            lo.min(b * (1.0 - BAND_ERROR_FLOOR)),
            hi.max(b * (1.0 + BAND_ERROR_FLOOR)),
        ));
    }
    let insufficient = |reason| Verdict::InsufficientEvidence { reason };
    let verdict = match d {
        _ if frozen => insufficient(Insufficient::Frozen),
        None if unseen_slips => insufficient(Insufficient::UnseenSlips),
        None if held_stem.is_some() && !slips_rule_out => insufficient(Insufficient::HeldStem),
        Some(d) if d < cutoff => Verdict::StictionBelowCutoff { d },
        Some(d) => Verdict::Stiction { d },
        None if oscillating && op_moved => Verdict::NoStiction,
        None if !travelled => insufficient(Insufficient::LittleOpTravel),
        None if !stick_slip.episodes.is_empty() => insufficient(Insufficient::FewEpisodes),
        None if shows_stem && stick_slip.resolves() => Verdict::NoStiction,
        None if shows_stem => insufficient(Insufficient::Noisy),
        None => insufficient(Insufficient::NoOscillation),
    };
    let ruled_out_below = (verdict == Verdict::NoStiction).then_some(0.5 * op_travel);
    Estimate {
        verdict,
        d,
        disagreement,
        detected_by,
        error_oscillation: eo,
        op_oscillation: oo,
        shape,
        model,
        loop_type,
        cutoff,
        samples: data.pv.len(),
        ts: data.ts,
        had_setpoint: data.sp.is_some(),
        distortion,
        sinusoidal,
        valve_fits,
        one_step,
        slip_lattice,
        stick_slip,
        no_slip_overrule,
        extended_skipped,
        quick,
        unseen_slips,
        held_stem: held_stem.map(|(model, slips)| HeldStem { model, slips }),
        ruled_out_below,
        band_from_slips,
        interval,
        repeated,
        op_travel,
        op_error_r2,
    }
}

impl Estimate {
    /// Whether stiction was detected (above or below the cutoff).
    pub fn stiction(&self) -> bool {
        matches!(
            self.verdict,
            Verdict::Stiction { .. } | Verdict::StictionBelowCutoff { .. }
        )
    }

    /// For a no-stiction verdict, what it does not rule out, in words
    /// ([`Estimate::ruled_out_below`]): "a band above ... % of span (half the OP's travel)
    /// could have held the stem through the whole window and is not ruled out". The one
    /// wording of `estimate`'s report and of `tune`'s reason for no compensation. None for
    /// other verdicts.
    pub fn reach(&self) -> Option<String> {
        (self.verdict == Verdict::NoStiction).then(|| {
            format!(
                "a band above {} % of span (half the OP's travel) could have held the stem through the whole window and is not ruled out",
                crate::fmt::fmt_num(self.ruled_out_below.unwrap_or(f64::NAN))
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Exogenous, Trace, rollout};

    /// The window of `tests/common/study_window.rs` (the study's, with 10,000 samples and a
    /// good valve) written out: `problems/first-order.toml`'s loop with a linear valve (that
    /// file's eq 1 with band 0 gives the same stem: it moves to every OP that differs from
    /// it), an AR(1) input load, a set-point step at 70 % of the run, every 2nd sample of its
    /// last 3/4. Written out because that file names the crate from outside (`knockopt::`),
    /// as the tests, examples and benches that include it do.
    fn good_flow_window(seed: u64) -> LoopData {
        let toml = format!(
            r#"
            [timing]
            h = 0.005
            duration = 133.33
            knocker_on = 133.0
            settle = 0.0
            [process]
            kind = "lti"
            num = [0.4]
            den = [0.1, 1.0]
            u0 = 50.0
            y0 = 0.0
            [controller]
            kc = 0.1
            ti = 0.01
            [valve]
            model = "linear"
            [setpoint]
            value = 0.0
            steps = [{{ t = 93.33, value = 0.4 }}]
            [noise]
            std = 0.01
            seed = {}
            [[disturbances]]
            kind = "ar1"
            at = "input"
            std = 2.0
            tc = 1.5
            "#,
            100 + seed
        );
        let cfg = crate::problem::parse_str(&toml).unwrap();
        let mut tr = Trace::for_config(&cfg);
        rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
        let n = tr.t.len();
        LoopData::from_trace(&tr, cfg.timing.h, true)
            .slice(n / 4, n)
            .every_nth(2)
    }

    /// The skipped extended stage is moot: on long good-valve windows (seed 214 is one on
    /// which eq 1's model finds stiction that the stick-slip evidence overrules) the
    /// verdict, band, interval and methods are those of the run with the extended stage.
    #[test]
    fn the_extended_stage_is_skipped_only_where_it_cannot_change_the_verdict() {
        let mut skipped = 0;
        let mut overruled = 0;
        for seed in [203, 214] {
            let x = good_flow_window(seed);
            assert_eq!(x.pv.len(), 10_000);
            let fast = estimate(&x, LoopType::Flow, 0.5);
            let full = run(&x, LoopType::Flow, 0.5, true, false);
            assert!(!full.extended_skipped);
            assert_eq!(fast.verdict, full.verdict, "seed {seed}");
            assert_eq!(fast.d, full.d, "seed {seed}");
            assert_eq!(fast.interval, full.interval, "seed {seed}");
            assert_eq!(fast.detected_by, full.detected_by, "seed {seed}");
            assert_eq!(fast.no_slip_overrule, full.no_slip_overrule, "seed {seed}");
            skipped += fast.extended_skipped as usize;
            overruled += full.no_slip_overrule as usize;
        }
        assert_eq!(skipped, 2);
        assert!(overruled >= 1);
    }

    #[test]
    fn the_missed_slips_test_takes_either_whole_multiple_of_two_or_more() {
        // |r / k - 1| <= 0.2 for some whole k >= 2: 2.45 is 0.82 of 3 (not 1.22 of 2).
        assert!(super::near_whole_multiple(2.45, 1.0));
        assert!(super::near_whole_multiple(4.9, 2.0));
        assert!(super::near_whole_multiple(1.6, 1.0));
        assert!(super::near_whole_multiple(2.39, 1.0));
        assert!(super::near_whole_multiple(9.0, 1.0));
        // Below 0.8 of 2, and near 1: not a multiple of 2 or more.
        assert!(!super::near_whole_multiple(1.55, 1.0));
        assert!(!super::near_whole_multiple(1.2, 1.0));
        assert!(!super::near_whole_multiple(0.5, 1.0));
    }
}
