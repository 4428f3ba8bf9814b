//! Beyond the paper: the two-parameter valve models — asymmetric bands (eq 4) and Kano's
//! `S`/`J` model — fitted to the record like eq 1 (stem from the OP by the model, linear part
//! by ARX, score = simulation MSE of the PV).
//!
//! Both parameters are searched on a grid over the OP's range (eq 4: 38 x 38 points, Kano:
//! 20 x 11), then refined on a 9 x 9 grid around the best. For each candidate the unknown
//! initial valve state (9 positions; Kano also both directions) is searched with the
//! linear orders `(na, nb, nk)` of the eq 1 optimum, one least-squares solve per state; the
//! best `TOP` coarse candidates and all refined ones are then scored with the orders
//! chosen by AIC, as eq 1 is. A fit is reported as
//! *supported* by the data only when it explains clearly more than eq 1 does: its MSE at
//! most [`SUPPORT_RATIO`] of eq 1's and at most 70% of the no-stiction baseline (the
//! model-based rule for a band), for the asymmetric model bands that differ by at least
//! [`ASYMMETRY_MIN`] of the larger one, for Kano a deadband part of at least
//! [`DEADBAND_MIN`] of `S`, bands at most 0.95 of the OP range (as eq 1's grid), and, when
//! both pass, only the one with the lower MSE. The fits run on every regularly oscillating
//! record; a supported fit is a model-based stiction finding where eq 1 has none
//! ([`super::estimate`]).
//!
//! Measured (`cargo run --release --example estimate_accuracy -- valve-fits`, README): the
//! MSE over the two parameters has narrow valleys (a stem that jumps to the OP is off by a
//! whole jump when a band is slightly wrong), so recovery is good for eq 4 and for Kano on
//! the FOPTD loop, weak for Kano on the first-order and level loops.

use rayon::prelude::*;
use serde::Serialize;

use super::hammerstein::{FitData, ModelResult, STICTION_RATIO, StemModel};

/// A two-parameter fit counts as supported when its MSE is at most this share of eq 1's.
pub const SUPPORT_RATIO: f64 = 0.8;

/// Coarse-grid candidates (best by the eq 1 optimum's linear orders) rescored with orders
/// chosen by AIC.
pub(crate) const TOP: usize = 96;

/// Smallest relative difference `|d_up - d_down| / max` reported as asymmetric.
pub const ASYMMETRY_MIN: f64 = 0.05;

/// Smallest relative deadband part `(S - J) / S` for a supported Kano fit: with `J = S` the
/// Kano valve on a noisy OP behaves like eq 1 with `d = S` (every noise reversal stops it,
/// and it restarts only past the whole band), so such a fit says nothing eq 1 does not.
pub const DEADBAND_MIN: f64 = 0.1;

/// The two-parameter model families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ValveFamily {
    /// Eq 4: `d_up`, `d_down`.
    Asymmetric,
    /// Kano et al. (2004): `S` (deadband + stickband), `J` (slip jump).
    Kano,
}

impl ValveFamily {
    /// The model's name in reports: `"eq 4"` or `"Kano"`.
    pub fn label(self) -> &'static str {
        match self {
            ValveFamily::Asymmetric => "eq 4",
            ValveFamily::Kano => "Kano",
        }
    }
}

/// One fitted two-parameter valve model.
#[derive(Debug, Clone, Serialize)]
pub struct ValveFit {
    /// Model family.
    pub family: ValveFamily,
    /// `(d_up, d_down)` or `(S, J)`, % of span.
    pub params: (f64, f64),
    /// Initial stem position of the fit.
    pub x0: f64,
    /// Kano only: the initial state, stopped at input `us` after a move in direction
    /// `dir` (+1 up, -1 down).
    pub kano_start: Option<(f64, f64)>,
    /// Simulation MSE of the PV.
    pub mse: f64,
    /// The reference: eq 1's MSE at its band, or the eq 4 fit's when its bands are equal
    /// (a refined eq 1 fit).
    pub mse_one_parameter: f64,
    /// Whether the data support this model over eq 1 (see the module notes).
    pub supported: bool,
}

impl ValveFit {
    /// The eq 1 band this valve is equivalent to for the knocker heuristic: the mean of
    /// the two bands (eq 4), or `S`, the OP travel that reverses the stem (Kano).
    pub fn equivalent_band(&self) -> f64 {
        match self.family {
            ValveFamily::Asymmetric => 0.5 * (self.params.0 + self.params.1),
            ValveFamily::Kano => self.params.0,
        }
    }

    /// The fitted valve as a stem model, from its fitted initial state.
    pub fn stem_model(&self) -> StemModel {
        match (self.family, self.kano_start) {
            (ValveFamily::Kano, Some((us, dir))) => StemModel::Kano {
                s: self.params.0,
                j: self.params.1,
                us,
                dir,
            },
            _ => StemModel::Bands {
                up: self.params.0,
                down: self.params.1,
                x0: self.x0,
            },
        }
    }

    /// Names of the two parameters.
    pub fn names(&self) -> (&'static str, &'static str) {
        match self.family {
            ValveFamily::Asymmetric => ("d_up", "d_down"),
            ValveFamily::Kano => ("S", "J"),
        }
    }
}

/// Best of a grid: `(p1, p2, state, mse)` minimising the MSE (first on ties, in grid order;
/// parallel, but the result does not depend on the thread count).
fn best_of<S: Copy + Send>(
    points: &[(f64, f64)],
    score: impl Fn(f64, f64) -> (f64, S) + Sync,
) -> Option<(f64, f64, S, f64)> {
    points
        .par_iter()
        .map(|&(a, b)| {
            let (mse, st) = score(a, b);
            (a, b, st, mse)
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold(None, |best: Option<(f64, f64, S, f64)>, c| match best {
            Some(b) if b.3 <= c.3 => Some(b),
            _ if c.3.is_finite() => Some(c),
            _ => best,
        })
}

/// The `k` best points of a grid by `score` (ascending, ties in grid order), each rescored
/// by `rescore`; the `r` best after rescoring (ascending, ties in grid order).
fn best_rescored<S: Copy + Send>(
    points: &[(f64, f64)],
    k: usize,
    r: usize,
    score: impl Fn(f64, f64) -> (f64, S) + Sync,
    rescore: impl Fn(f64, f64) -> (f64, S) + Sync,
) -> Vec<(f64, f64)> {
    let top = top_by(points, k, |a, b| score(a, b).0);
    top_by(&top, r, |a, b| rescore(a, b).0)
}

/// The `n` best of `pts` by `f` (ascending, ties in grid order, infinite values left out).
fn top_by(pts: &[(f64, f64)], n: usize, f: impl Fn(f64, f64) -> f64 + Sync) -> Vec<(f64, f64)> {
    let mut all: Vec<(usize, f64)> = pts
        .par_iter()
        .map(|&(a, b)| f(a, b))
        .collect::<Vec<_>>()
        .into_iter()
        .enumerate()
        .filter(|c| c.1.is_finite())
        .collect();
    all.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    all.iter().take(n).map(|c| pts[c.0]).collect()
}

/// Candidates refined on a fine grid: the best of the coarse grid after rescoring.
pub(crate) const REFINE: usize = 4;

/// Points `(c1 + i s1, c2 + k s2)` for `i, k` in `-4..=4`.
fn around(c1: f64, s1: f64, c2: f64, s2: f64) -> Vec<(f64, f64)> {
    (-4..=4)
        .flat_map(|i| (-4..=4).map(move |k| (c1 + s1 * i as f64, c2 + s2 * k as f64)))
        .collect()
}

/// Fit the asymmetric and Kano models, with the eq 1 result `m` as the reference (its
/// band may be 0 when only the shape method found stiction). None when `m` has no
/// identified linear part or the OP does not move.
pub fn fit(fd: &FitData, m: &ModelResult) -> Option<[ValveFit; 2]> {
    let lm = m.model.as_ref()?;
    if !m.d.is_finite() || fd.span <= 0.0 {
        return None;
    }
    let (na, nb, nk) = (lm.a.len(), lm.b.len(), lm.nk);
    let op = fd.op;
    let (d, u0) = (m.d, op[0]);
    let orders = Some((na, nb, nk));
    let mse1 = m.mse;
    // Initial states: 9 positions across `[u0 - lo, u0 + hi]` (the first OP value).
    let across = |lo: f64, hi: f64| {
        (0..9).map(move |i| u0 - 0.999 * lo + 0.999 * (lo + hi) * i as f64 / 8.0)
    };
    // Each candidate: the initial state searched with the linear orders of the eq 1
    // optimum, then the best state scored with the orders chosen by AIC (as eq 1 is).
    // Eq 4: the stem starts anywhere within its band around u0.
    let asym = |du: f64, dd: f64, full: bool| {
        let stem = |x0: f64| StemModel::Bands {
            up: du,
            down: dd,
            x0,
        };
        let (v, x0) = fd.best_start(across(du, dd), u0, orders, stem);
        if full {
            (fd.fit(stem(x0), &mut fd.scratch()), x0)
        } else {
            (v, x0)
        }
    };
    // Kano: stopped at an input within S of u0, after an upward or a downward move.
    let kano = |s: f64, j: f64, full: bool| {
        let states = [1.0, -1.0]
            .into_iter()
            .flat_map(|dir| across(s, s).map(move |us| (us, dir)));
        let stem = |st: (f64, f64)| StemModel::Kano {
            s,
            j,
            us: st.0,
            dir: st.1,
        };
        let (v, st) = fd.best_start(states, (u0, 1.0), orders, stem);
        if full {
            (fd.fit(stem(st), &mut fd.scratch()), st)
        } else {
            (v, st)
        }
    };
    let w = fd.span;
    // Eq 4: both bands over [0.025, 0.95] of the OP range (38 x 38), then +-0.02 of the
    // range in steps of 0.005 around the best; eq 1's own optimum (d, d) is a candidate,
    // so the fit is never worse than eq 1.
    let coarse: Vec<(f64, f64)> = (1..39)
        .flat_map(|i| (1..39).map(move |k| (0.025 * i as f64 * w, 0.025 * k as f64 * w)))
        .collect();
    let eq1 = (d, d, m.x0, mse1);
    let pick = |a: Option<(f64, f64, f64, f64)>| match a {
        Some(a) if a.3 < eq1.3 || !eq1.3.is_finite() => a,
        _ => eq1,
    };
    // The coarse grid is scored with the eq 1 optimum's linear orders; its best TOP
    // points are rescored with orders chosen by AIC, and the fine grid is laid around
    // the REFINE best of those and around eq 1's optimum.
    let seeds = best_rescored(
        &coarse,
        TOP,
        REFINE,
        |a, b| asym(a, b, false),
        |a, b| asym(a, b, true),
    );
    let fine: Vec<(f64, f64)> = seeds
        .iter()
        .chain([(d, d)].iter())
        .flat_map(|&(a0, b0)| around(a0, 0.005 * w, b0, 0.005 * w))
        .filter(|&(a, b)| a > 0.0 && b > 0.0)
        .collect();
    let (du, dd, ax0, amse) = pick(best_of(&fine, |a, b| asym(a, b, true)));
    // Kano: S over [0.05, 1] of the OP range (20), J in [0, 1] S (11); then +-0.02 of the
    // range and +-0.1 S around the REFINE best.
    let coarse: Vec<(f64, f64)> = (1..21)
        .flat_map(|i| (0..11).map(move |k| (0.05 * i as f64 * w, 0.1 * k as f64)))
        .map(|(s, jf)| (s, jf * s))
        .collect();
    let seeds = best_rescored(
        &coarse,
        TOP,
        REFINE,
        |s, j| kano(s, j, false),
        |s, j| kano(s, j, true),
    );
    let fine: Vec<(f64, f64)> = seeds
        .iter()
        .flat_map(|&(s0, j0)| around(s0, 0.005 * w, j0, 0.025 * s0))
        .filter(|&(s, j)| s > 0.0 && (0.0..=s).contains(&j))
        .collect();
    let kano_fit = best_of(&fine, |s, j| kano(s, j, true));
    let (s, j, (us, dir), kmse) = kano_fit.unwrap_or((d, d, (u0, 1.0), f64::INFINITY));
    let asym_differs = (du - dd).abs() >= ASYMMETRY_MIN * du.max(dd);
    // An eq 4 fit with (nearly) equal bands is a refined eq 1 fit: it is the reference
    // the Kano fit must beat.
    let mse1 = if asym_differs { mse1 } else { mse1.min(amse) };
    // Better than eq 1, and by itself a stiction finding by the model-based rule (at most
    // 70% of the no-stiction baseline), as eq 1's band must be.
    let better = |mse: f64| {
        mse.is_finite()
            && mse1.is_finite()
            && mse <= SUPPORT_RATIO * mse1
            && mse <= STICTION_RATIO * m.mse_linear
    };
    // Bands up to 0.95 of the OP range, as eq 1's grid: a valve that needs the whole range
    // to move is not identified by the record.
    let inside = |p: f64| p <= 0.95 * w;
    let asym_ok = better(amse) && asym_differs && inside(du.max(dd));
    let kano_ok = better(kmse) && s - j >= DEADBAND_MIN * s && inside(s);
    // When both beat eq 1, only the better of the two is supported.
    let (asym_ok, kano_ok) = match (asym_ok, kano_ok) {
        (true, true) => (amse <= kmse, kmse < amse),
        other => other,
    };
    Some([
        ValveFit {
            family: ValveFamily::Asymmetric,
            params: (du, dd),
            x0: ax0,
            kano_start: None,
            mse: amse,
            mse_one_parameter: mse1,
            supported: asym_ok,
        },
        ValveFit {
            family: ValveFamily::Kano,
            params: (s, j),
            x0: us - dir * (s - j) / 2.0,
            kano_start: Some((us, dir)),
            mse: kmse,
            mse_one_parameter: mse1,
            supported: kano_ok,
        },
    ])
}
