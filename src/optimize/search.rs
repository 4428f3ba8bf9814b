//! The search driver: seeds (the paper's heuristic, Hägglund's defaults, a space-filling
//! design), then rounds of scalarised subproblems (argmin's Brent on the amplitude at fixed
//! integer `tau, hk`), clarabel cone programs (the
//! Chebyshev scalarisation of local quadratic models and the exact energy, in a trust
//! region governed by the actual/predicted improvement; the models are the Taylor models of
//! Gaussian-process surrogates (the default) or least-squares quadratics, [`QpModel`]), and a
//! neighbourhood refinement of
//! the front, its members taken by their exclusive (log-ISE) hypervolume contribution,
//! largest first. Every batch is
//! evaluated in parallel; the result depends only on the inputs and the seed.
//!
//! Each round phase can be switched off (`[optimize] phases`, [`SearchPhase`]): the rounds
//! then go on without it until the budget is spent, so its evaluations go to the others;
//! a round that adds nothing is filled with fresh space-filling points. The surrogates'
//! likelihood fits (`fit`, argmin's other part) can be switched off too: the Gaussian
//! processes then keep their starting hyperparameters.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{Error as ArgminError, Executor, KV};
use argmin::solver::brent::BrentOpt;
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::heuristic;
use crate::optimize::gp::Gp;
use crate::optimize::objective::{
    AmplitudeProblem, Chebyshev, EvalLog, Evaluation, Evaluator, Status, key,
};
use crate::optimize::pareto::{
    hypervolume_3d, hypervolume_contributions, knee, log_ise_hypervolume, non_dominated,
};
use crate::optimize::subproblem::{
    ChebyshevCone, ExpQuadraticTerm, ExpTerm, QuadraticTerm, fit_quadratic,
};
use crate::problem::{KnockerSetting, QpModel, SearchPhase};

/// Options of a search run.
pub struct SearchOptions<'a> {
    /// Stop starting new batches after this wall-clock time (the result then depends on
    /// the machine's speed; without it, only on the inputs).
    pub time_limit: Option<Duration>,
    /// Called with the number of evaluations done.
    pub progress: &'a (dyn Fn(usize) + Sync),
}

impl Default for SearchOptions<'_> {
    fn default() -> Self {
        SearchOptions {
            time_limit: None,
            progress: &|_| {},
        }
    }
}

/// Result of a search.
#[derive(Debug, Clone, Serialize)]
pub struct SearchResult {
    /// Every evaluation, in order.
    pub evaluations: Vec<Evaluation>,
    /// Indices (into `evaluations`) of the Pareto front, sorted by ISE ratio.
    pub front: Vec<usize>,
    /// Hypervolume of the front against `reference`.
    pub hypervolume: f64,
    /// Hypervolume of the front on the log ISE scale
    /// ([`crate::optimize::pareto::log_ise_hypervolume`]), same reference.
    pub log_hypervolume: f64,
    /// Reference point.
    pub reference: [f64; 3],
    /// Index of the knee point.
    pub knee: Option<usize>,
    /// Index of the paper's heuristic setting (clipped into the box).
    pub heuristic: Option<usize>,
    /// Index of Hägglund's defaults (clipped into the box).
    pub hagglund: Option<usize>,
    /// Mean knocker-off reversal rate.
    pub baseline_reversals_per_hour: f64,
    /// Hypervolume after 100, 250, 500, 1000, 2000 evaluations (those reached).
    pub hv_by_budget: Vec<(usize, f64)>,
    /// Whether the time limit stopped the search.
    pub timed_out: bool,
    /// Iterations of argmin's Brent solver, counted by an observer.
    pub solver_iterations: usize,
}

struct Driver<'a> {
    ev: &'a Evaluator,
    cache: BTreeMap<(u64, u32, u32), Evaluation>,
    order: Vec<Evaluation>,
    budget: usize,
    deadline: Option<Instant>,
    progress: &'a (dyn Fn(usize) + Sync),
    timed_out: bool,
}

impl<'a> Driver<'a> {
    fn remaining(&self) -> usize {
        self.budget.saturating_sub(self.order.len())
    }
    fn out_of_time(&mut self) -> bool {
        if let Some(d) = self.deadline
            && Instant::now() >= d
        {
            self.timed_out = true;
        }
        self.timed_out
    }
    fn push(&mut self, mut e: Evaluation) {
        let k = key(&e.setting);
        if self.cache.contains_key(&k) || self.remaining() == 0 {
            return;
        }
        e.index = self.order.len();
        self.cache.insert(k, e.clone());
        self.order.push(e);
        (self.progress)(self.order.len());
    }
    /// Evaluate new settings in parallel (duplicates and cached ones skipped, truncated to
    /// the budget), appended in the given order.
    fn batch(&mut self, settings: Vec<KnockerSetting>) -> usize {
        let mut todo = Vec::new();
        for s in settings {
            let k = key(&s);
            if !self.cache.contains_key(&k) && !todo.iter().any(|t: &KnockerSetting| key(t) == k) {
                todo.push(s);
            }
        }
        todo.truncate(self.remaining());
        let n = todo.len();
        let ev = self.ev;
        let res: Vec<Evaluation> = ev.evaluate_many(&todo, 0);
        for e in res {
            self.push(e);
        }
        n
    }
    fn merge(&mut self, logs: Vec<Vec<Evaluation>>) -> usize {
        let before = self.order.len();
        for l in logs {
            for e in l {
                self.push(e);
            }
        }
        self.order.len() - before
    }
    /// The non-dominated feasible evaluations, without those the knocker-off loop
    /// (ISE ratio 1, its own reversal rate, no energy) dominates.
    fn front(&self) -> Vec<usize> {
        let off = [1.0, self.ev.baseline_reversals_per_hour(), 0.0];
        let feas: Vec<(usize, [f64; 3])> = self
            .order
            .iter()
            .filter_map(|e| e.objectives().map(|f| (e.index, f)))
            .filter(|(_, f)| !crate::optimize::pareto::dominates(&off, f))
            .collect();
        let pts: Vec<[f64; 3]> = feas.iter().map(|p| p.1).collect();
        let mut idx: Vec<usize> = non_dominated(&pts).into_iter().map(|i| feas[i].0).collect();
        idx.sort_by(|&a, &b| {
            self.order[a]
                .ise_ratio
                .total_cmp(&self.order[b].ise_ratio)
                .then(a.cmp(&b))
        });
        idx
    }
    fn best_under(&self, c: &Chebyshev) -> Option<&Evaluation> {
        self.order
            .iter()
            .filter(|e| e.status == Status::Ok)
            .min_by(|a, b| {
                c.value(a)
                    .total_cmp(&c.value(b))
                    .then(a.index.cmp(&b.index))
            })
    }
}

/// Clip a setting into the box (and the energy limit).
pub(crate) fn clip(s: KnockerSetting, oc: &crate::optimize::OptimizeConfig) -> KnockerSetting {
    let tau = s.tau.clamp(oc.tau_min, oc.tau_max.min(oc.hk_max - 1));
    let hk = s.hk.clamp(oc.hk_min.max(tau + 1), oc.hk_max);
    let a = s.a.clamp(oc.a_min, oc.a_cap(tau).max(oc.a_min));
    KnockerSetting { a, tau, hk }
}

fn weights() -> Vec<[f64; 3]> {
    let mut w = Vec::new();
    let n = 4;
    for i in 0..=n {
        for j in 0..=(n - i) {
            let k = n - i - j;
            let v = [
                i as f64 / n as f64,
                j as f64 / n as f64,
                k as f64 / n as f64,
            ];
            w.push(v.map(|x| x.max(0.02)));
        }
    }
    w
}

/// Counts solver iterations (an argmin observer).
struct IterCounter(std::sync::Arc<AtomicUsize>);

impl<I> Observe<I> for IterCounter {
    fn observe_iter(&mut self, _state: &I, _kv: &KV) -> Result<(), ArgminError> {
        self.0.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}

fn space_filling(
    oc: &crate::optimize::OptimizeConfig,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<KnockerSetting> {
    // Latin hypercube in (ln a, tau, hk) with random permutations per axis.
    let perm = |rng: &mut ChaCha8Rng| {
        let mut p: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            p.swap(i, j);
        }
        p
    };
    let (pa, pt, ph) = (perm(rng), perm(rng), perm(rng));
    let pairs = oc.pairs();
    (0..n)
        .map(|i| {
            let ua = (pa[i] as f64 + rng.random::<f64>()) / n as f64;
            let ut = (pt[i] as f64 + rng.random::<f64>()) / n as f64;
            let uh = (ph[i] as f64 + rng.random::<f64>()) / n as f64;
            let tau = oc.tau_min + ((oc.tau_max - oc.tau_min + 1) as f64 * ut).floor() as u32;
            let tau = tau.min(oc.tau_max);
            let hk = oc.hk_min + ((oc.hk_max - oc.hk_min + 1) as f64 * uh).floor() as u32;
            let hk = hk.min(oc.hk_max);
            let (tau, hk) = if tau < hk && pairs.contains(&(tau, hk)) {
                (tau, hk)
            } else {
                pairs[(ut * pairs.len() as f64) as usize % pairs.len()]
            };
            let lo = oc.a_min.ln();
            let hi = oc.a_cap(tau).max(oc.a_min).ln();
            clip(
                KnockerSetting {
                    a: (lo + (hi - lo) * ua).exp(),
                    tau,
                    hk,
                },
                oc,
            )
        })
        .collect()
}

fn reference_hv(order: &[Evaluation], upto: usize, r: [f64; 3]) -> f64 {
    let pts: Vec<[f64; 3]> = order[..upto.min(order.len())]
        .iter()
        .filter_map(|e| e.objectives())
        .collect();
    let nd: Vec<[f64; 3]> = non_dominated(&pts).into_iter().map(|i| pts[i]).collect();
    hypervolume_3d(&nd, r)
}

fn finish(d: Driver, heur: Option<KnockerSetting>, hag: Option<KnockerSetting>) -> SearchResult {
    let front = d.front();
    let r = d.ev.oc.reference_point(d.ev.unit_seconds);
    let pts: Vec<[f64; 3]> = front
        .iter()
        .filter_map(|&i| d.order[i].objectives())
        .collect();
    let hv = hypervolume_3d(&pts, r);
    let log_hv = log_ise_hypervolume(&pts, r);
    let k = knee(&pts).map(|i| front[i]);
    let find = |s: Option<KnockerSetting>| s.and_then(|s| d.cache.get(&key(&s)).map(|e| e.index));
    let hv_by_budget = [100, 250, 500, 1000, 2000]
        .iter()
        .filter(|&&b| b <= d.order.len())
        .map(|&b| (b, reference_hv(&d.order, b, r)))
        .collect();
    SearchResult {
        heuristic: find(heur),
        hagglund: find(hag),
        baseline_reversals_per_hour: d.ev.baseline_reversals_per_hour(),
        evaluations: d.order,
        front,
        hypervolume: hv,
        log_hypervolume: log_hv,
        reference: r,
        knee: k,
        hv_by_budget,
        timed_out: d.timed_out,
        solver_iterations: 0,
    }
}

fn ln_tau_hk_pair(z: &[f64], oc: &crate::optimize::OptimizeConfig) -> Vec<(u32, u32)> {
    let t = z[1].exp();
    let h = z[2].exp();
    let mut v = Vec::new();
    for tt in [t.floor(), t.ceil()] {
        for hh in [h.floor(), h.ceil()] {
            let tau = (tt.max(1.0) as u32).clamp(oc.tau_min, oc.tau_max);
            let hk = (hh as u32).clamp(oc.hk_min.max(tau + 1), oc.hk_max);
            if tau < hk && !v.contains(&(tau, hk)) {
                v.push((tau, hk));
            }
        }
    }
    v
}

/// Evaluations the cone programs' local models are fitted to: the nearest to the incumbent
/// in (`ln a`, `ln tau`, `ln hk`), each axis scaled by the box's span (a full quadratic in
/// three variables has 10 coefficients). Chosen among 12, 13, 15, 18 and 25 (the earlier
/// value) on optimiser seeds 0-39, judged on seeds 200-239 (README, "Quality of the search").
const QP_NEAREST: usize = 15;

/// Evaluations the Gaussian-process surrogates ([`QpModel::Gp`]) are fitted to, the
/// nearest as for [`QP_NEAREST`]: 40 chosen against 80 on optimiser seeds 0-39
/// (third-order) and 100-139 (level-d4, first-order), then judged on held-out seeds
/// (README, "Gaussian-process surrogates").
const GP_NEAREST: usize = 40;

/// The least change of `ln a` (3 %) between a [`QpModel::Gp`] step and any amplitude
/// already evaluated at the step's (`tau`, `hk`): a step that rounds closer is moved that far
/// from the nearest one, on the side the cone program stepped to ([`away_from_evaluated`]).
/// Late in a run most `gp` steps are amplitude changes of 1-2 % at the incumbent's pair,
/// which Brent has already sampled; chosen among 0, 0.03, 0.05 and 0.1 on optimiser seeds
/// 0-39 (third-order) and 100-139 (level-d4, first-order), then judged on held-out seeds
/// (README, "Gaussian-process surrogates").
const GP_MIN_AMPLITUDE_STEP: f64 = 0.03;

/// The surrogates' starting length scale, in units of the box's span on each axis.
const GP_LENGTH_SCALE: f64 = 0.3;

/// Nelder-Mead iterations on the surrogates' marginal likelihood.
const GP_ITERATIONS: u64 = 150;

/// The peer of the cone programs ([`QpModel::Random`]): a point drawn uniformly from the
/// trust-region ball of `radius` around the incumbent `z0` in (`ln a`, `ln tau`, `ln hk`),
/// clipped to the box with `tau` and `hk` rounded, drawn again (up to 30 times) while it is
/// outside the box or already evaluated. The draw is seeded by the optimiser's seed, the
/// weight and the number of evaluations so far. The returned prediction is just below the
/// incumbent's value, so that the radius doubles after an improvement and halves otherwise.
fn random_step(
    d: &Driver,
    cheb: &Chebyshev,
    radius: f64,
    z0: &[f64; 3],
    inc: &Evaluation,
) -> Option<(KnockerSetting, f64)> {
    let oc = &d.ev.oc;
    let h = cheb.w.iter().fold(0u64, |a, w| {
        a.wrapping_mul(1_000_003).wrapping_add((w * 1e6) as u64)
    });
    let mut rng = ChaCha8Rng::seed_from_u64(oc.seed ^ h ^ ((d.order.len() as u64) << 32));
    for _ in 0..30 {
        let v: [f64; 3] = loop {
            let v = [0, 1, 2].map(|_| rng.random::<f64>() * 2.0 - 1.0);
            if v.iter().map(|x| x * x).sum::<f64>() <= 1.0 {
                break v;
            }
        };
        let s = clip(
            KnockerSetting {
                a: (z0[0] + radius * v[0]).exp(),
                tau: (z0[1] + radius * v[1]).exp().round().max(1.0) as u32,
                hk: (z0[2] + radius * v[2]).exp().round().max(2.0) as u32,
            },
            oc,
        );
        if oc.contains(s.a, s.tau, s.hk) && !d.cache.contains_key(&key(&s)) {
            return Some((s, cheb.value(inc) - 1e-9));
        }
    }
    None
}

/// The shift of the reversal model's logarithm, `ln(rate + shift)`, as a fraction of the
/// Chebyshev scale of the reversal rate (the reference point's wear).
const REVERSAL_SHIFT: f64 = 0.01;

/// One clarabel step for the weight `w` around the incumbent: the Chebyshev scalarisation of
/// local quadratic models of `ln` ISE ratio and of `ln` reversal rate (with [`QpModel::Gp`],
/// the default, the Taylor models of Gaussian processes on the [`GP_NEAREST`] nearest
/// evaluations; with [`QpModel::Quadratic`] least-squares quadratics fitted to the
/// [`QP_NEAREST`] nearest; the rate enters as the exponential of
/// its model) and the exact energy `h e^{ln a + ln tau}` as a cone program in a trust
/// region. Returns the rounded setting the model predicts best, with that prediction
/// (with [`QpModel::Gp`] kept [`GP_MIN_AMPLITUDE_STEP`] from the amplitudes evaluated at its
/// pair). [`QpModel::Random`] draws the step instead ([`random_step`]).
fn qp_step(d: &Driver, cheb: &Chebyshev, radius: f64) -> Option<(KnockerSetting, f64)> {
    let oc = &d.ev.oc;
    let inc = d.best_under(cheb)?;
    let zs = |s: &KnockerSetting| [s.a.ln(), (s.tau as f64).ln(), (s.hk as f64).ln()];
    let z0 = zs(&inc.setting);
    // The surrogate of the two models that fit one; the random peer draws its step instead.
    let gp = match oc.qp_model {
        QpModel::Random => return random_step(d, cheb, radius, &z0, inc),
        QpModel::Gp => true,
        QpModel::Quadratic => false,
    };
    let span = [
        (oc.a_max.ln() - oc.a_min.ln()).max(1e-6),
        ((oc.tau_max as f64).ln() - (oc.tau_min as f64).ln()).max(0.5),
        ((oc.hk_max as f64).ln() - (oc.hk_min as f64).ln()).max(0.5),
    ];
    let mut near: Vec<(f64, &Evaluation)> = d
        .order
        .iter()
        .filter(|e| e.status == Status::Ok)
        .map(|e| {
            let z = zs(&e.setting);
            let dist: f64 = (0..3).map(|i| ((z[i] - z0[i]) / span[i]).powi(2)).sum();
            (dist, e)
        })
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.index.cmp(&b.1.index)));
    let n_near = if gp { GP_NEAREST } else { QP_NEAREST };
    near.truncate(n_near);
    if near.len() < 12 {
        return None;
    }
    let fit = |f: &dyn Fn(&Evaluation) -> f64| {
        let s: Vec<(Vec<f64>, f64)> = near
            .iter()
            .map(|(_, e)| (zs(&e.setting).to_vec(), f(e)))
            .collect();
        if gp {
            // Without the `fit` phase the surrogates keep their starting hyperparameters.
            let iters = if oc.runs(SearchPhase::Fit) {
                GP_ITERATIONS
            } else {
                0
            };
            Gp::fit(&s, &span, GP_LENGTH_SCALE, iters).map(|g| g.taylor(&z0))
        } else {
            fit_quadratic(&s, &z0)
        }
    };
    let m1 = fit(&|e| e.ise_ratio.ln())?;
    // The reversal rate spans orders of magnitude across the box (a few per hour to tens of
    // thousands): modelled on the log scale, shifted by 1 % of its scale so that a rate of
    // 0 stays finite.
    let shift = REVERSAL_SHIFT * cheb.s[1];
    let m2 = fit(&|e| (e.reversals_per_hour + shift).ln())?;
    let mut g = Vec::new();
    let mut h = Vec::new();
    if let Some(e) = oc.max_energy {
        g.push(vec![1.0, 1.0, 0.0]);
        h.push((e / oc.h).ln());
    }
    // tau <= hk - 1, i.e. ln tau <= ln(exp(ln hk) - 1), linearised at the incumbent's hk.
    let y0 = z0[2].max(2f64.ln() + 1e-9);
    let dgy = y0.exp() / (y0.exp() - 1.0);
    g.push(vec![0.0, 1.0, -dgy]);
    h.push((y0.exp() - 1.0).ln() - dgy * y0);
    if let Some(rmax) = oc.max_reversals_per_hour {
        // Linearised wear limit.
        g.push(m2.g.iter().copied().collect());
        h.push((rmax + shift).ln() - m2.c + m2.g.dot(&DVector::from_row_slice(&z0)));
    }
    let p = ChebyshevCone {
        quadratic: vec![QuadraticTerm {
            model: m1,
            weight: cheb.w[0] / cheb.s[0],
            ideal: cheb.z[0],
        }],
        exp_quadratic: vec![ExpQuadraticTerm {
            model: m2,
            shift,
            weight: cheb.w[1] / cheb.s[1],
            ideal: cheb.z[1],
        }],
        exponential: vec![ExpTerm {
            coef: vec![1.0, 1.0, 0.0],
            log_k: oc.h.ln(),
            weight: cheb.w[2] / cheb.s[2],
            ideal: cheb.z[2],
        }],
        lower: vec![
            oc.a_min.ln(),
            (oc.tau_min as f64).ln(),
            (oc.hk_min as f64).ln(),
        ],
        upper: vec![
            oc.a_max.ln(),
            (oc.tau_max as f64).ln(),
            (oc.hk_max as f64).ln(),
        ],
        g,
        h,
        trust: Some((z0.to_vec(), radius)),
    };
    let (z, _) = p.solve().ok()?;
    ln_tau_hk_pair(&z, oc)
        .into_iter()
        .map(|(tau, hk)| {
            clip(
                KnockerSetting {
                    a: z[0].exp(),
                    tau,
                    hk,
                },
                oc,
            )
        })
        .map(|s| (s, p.value(&zs(&s))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(s, v)| {
            if gp {
                let moved = away_from_evaluated(d, s, GP_MIN_AMPLITUDE_STEP, oc);
                (moved, p.value(&zs(&moved)))
            } else {
                (s, v)
            }
        })
}

/// `s` with its amplitude kept `delta` in `ln a` from the amplitudes evaluated at its
/// (`tau`, `hk`) ([`keep_off`]; clipped to the box where moved, `s` itself otherwise).
fn away_from_evaluated(
    d: &Driver,
    s: KnockerSetting,
    delta: f64,
    oc: &crate::optimize::OptimizeConfig,
) -> KnockerSetting {
    let at_pair = d
        .order
        .iter()
        .filter(|e| e.setting.tau == s.tau && e.setting.hk == s.hk)
        .map(|e| e.setting.a.ln());
    match keep_off(s.a.ln(), at_pair, delta) {
        Some(z) => clip(KnockerSetting { a: z.exp(), ..s }, oc),
        None => s,
    }
}

/// `z` moved to `delta` from the nearest of `evaluated` where it is closer than that, on
/// `z`'s side of it (upward on a tie); `None` where it is not that close to any.
fn keep_off(z: f64, evaluated: impl Iterator<Item = f64>, delta: f64) -> Option<f64> {
    let za = evaluated.min_by(|x, y| (x - z).abs().total_cmp(&(y - z).abs()))?;
    ((z - za).abs() < delta).then(|| za + if z >= za { delta } else { -delta })
}

/// `front` (indices into the evaluations) ordered by each member's exclusive log-ISE
/// hypervolume contribution against `r` ([`hypervolume_contributions`]), largest first
/// (ties by index).
fn by_contribution(d: &Driver, front: Vec<usize>, r: [f64; 3]) -> Vec<usize> {
    let pts: Vec<[f64; 3]> = front
        .iter()
        .map(|&i| {
            let f = d.order[i].objectives().unwrap_or([1.0, r[1], r[2]]);
            [f[0].max(1e-300).ln(), f[1], f[2]]
        })
        .collect();
    let c = hypervolume_contributions(&pts, [r[0].ln(), r[1], r[2]]);
    let mut c: Vec<(f64, usize)> = c.into_iter().zip(front).collect();
    c.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    c.into_iter().map(|x| x.1).collect()
}

fn neighbours(e: &Evaluation, oc: &crate::optimize::OptimizeConfig) -> Vec<KnockerSetting> {
    let s = e.setting;
    let mut v = vec![
        KnockerSetting { a: s.a * 0.9, ..s },
        KnockerSetting { a: s.a * 1.1, ..s },
    ];
    if s.tau > oc.tau_min {
        v.push(KnockerSetting {
            tau: s.tau - 1,
            ..s
        });
    }
    if s.tau + 1 < s.hk && s.tau < oc.tau_max {
        v.push(KnockerSetting {
            tau: s.tau + 1,
            ..s
        });
    }
    if s.hk > oc.hk_min && s.hk - 1 > s.tau {
        v.push(KnockerSetting { hk: s.hk - 1, ..s });
    }
    if s.hk < oc.hk_max {
        v.push(KnockerSetting { hk: s.hk + 1, ..s });
    }
    v.into_iter()
        .map(|x| clip(x, oc))
        .filter(|x| oc.contains(x.a, x.tau, x.hk))
        .collect()
}

/// Run the search on `ev` (budget, seed and limits from `ev.oc`).
pub fn optimize(ev: &Evaluator, opt: &SearchOptions) -> SearchResult {
    let oc = &ev.oc;
    let mut d = Driver {
        ev,
        cache: BTreeMap::new(),
        order: Vec::new(),
        budget: oc.budget,
        deadline: opt.time_limit.map(|t| Instant::now() + t),
        progress: opt.progress,
        timed_out: false,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(oc.seed);
    let dest = ev.scenarios[0].cfg.knocker.d_estimate;
    let heur = (dest > 0.0).then(|| clip(heuristic::paper_setting(dest), oc));
    let hag = Some(clip(heuristic::hagglund(), oc));
    let mut seeds: Vec<KnockerSetting> = heur.into_iter().chain(hag).collect();
    let n0 = (oc.budget / 6).clamp(10, 80);
    seeds.extend(space_filling(oc, n0, &mut rng));
    d.batch(seeds);

    let ws = weights();
    let mut radius = vec![0.7f64; ws.len()];
    let iters = std::sync::Arc::new(AtomicUsize::new(0));
    while d.remaining() > 0 && !d.out_of_time() {
        let before = d.order.len();
        let ideal = {
            let m = d
                .order
                .iter()
                .filter_map(|e| e.objectives())
                .map(|f| f[0].ln())
                .fold(0.0f64, f64::min);
            [m - 0.05, 0.0, 0.0]
        };
        let r = oc.reference_point(ev.unit_seconds);
        let chebs: Vec<Chebyshev> = ws
            .iter()
            .map(|w| Chebyshev {
                w: *w,
                z: ideal,
                s: [1.0, r[1], r[2]],
            })
            .collect();

        // (a) Brent on ln a at the incumbent's (tau, hk), one per weight, in parallel.
        let per = 6usize.min(d.remaining().div_ceil(ws.len()).max(1));
        let jobs: Vec<(Chebyshev, u32, u32)> = chebs
            .iter()
            .filter(|_| oc.runs(SearchPhase::Brent))
            .filter_map(|c| d.best_under(c).map(|e| (*c, e.setting.tau, e.setting.hk)))
            .collect();
        let cache = &d.cache;
        let logs: Vec<Vec<Evaluation>> = jobs
            .par_iter()
            .map(|(c, tau, hk)| {
                let log = EvalLog::new(ev, cache, per);
                let lo = oc.a_min.ln();
                let hi = oc.a_cap(*tau).max(oc.a_min).ln();
                if hi > lo {
                    let prob = AmplitudeProblem {
                        log: &log,
                        cheb: *c,
                        tau: *tau,
                        hk: *hk,
                    };
                    let solver = BrentOpt::new(lo, hi);
                    let run = || {
                        Executor::new(prob, solver)
                            .configure(|s| s.max_iters(per as u64))
                            .add_observer(IterCounter(iters.clone()), ObserverMode::Always)
                            .run()
                    };
                    // A solver failure (error or panic inside argmin) ends this subproblem
                    // only; its evaluations so far are kept.
                    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run));
                }
                log.into_new()
            })
            .collect();
        d.merge(logs);
        if d.remaining() == 0 || d.out_of_time() {
            break;
        }

        // (b) clarabel: the Chebyshev scalarisation of local models as a cone program in a
        // trust region, one per weight; the radius follows the ratio of the actual to the
        // predicted improvement.
        if oc.runs(SearchPhase::Qp) {
            // The cone programs are independent: solved in parallel, collected in order.
            let dr = &d;
            let steps: Vec<Option<(KnockerSetting, f64, f64)>> = chebs
                .par_iter()
                .zip(radius.par_iter())
                .map(|(c, rad)| {
                    let inc = dr.best_under(c).map(|e| c.value(e))?;
                    qp_step(dr, c, *rad).map(|(s, pred)| (s, pred, inc))
                })
                .collect();
            d.batch(steps.iter().flatten().map(|x| x.0).collect());
            for (i, c) in chebs.iter().enumerate() {
                let Some((s, pred, inc)) = steps[i] else {
                    radius[i] = (radius[i] * 0.5).max(0.05);
                    continue;
                };
                let actual = d.cache.get(&key(&s)).map_or(f64::MAX, |e| c.value(e));
                let rho = if inc - pred > 1e-12 {
                    (inc - actual) / (inc - pred)
                } else {
                    -1.0
                };
                radius[i] = if rho >= 0.75 {
                    (radius[i] * 2.0).min(2.0)
                } else if rho < 0.25 {
                    (radius[i] * 0.5).max(0.05)
                } else {
                    radius[i]
                };
            }
        }
        if d.remaining() == 0 || d.out_of_time() {
            break;
        }

        // (c) Refine the front: amplitude +-10%, tau +-1, hk +-1 around every member, the
        // members taken in the order of their hypervolume contribution.
        let front = if oc.runs(SearchPhase::Refine) {
            d.front()
        } else {
            Vec::new()
        };
        // Largest exclusive hypervolume contribution first: the cap below keeps the
        // neighbourhoods of the members that carry the front, wherever they sit on it.
        let front = by_contribution(&d, front, r);
        let mut cand = Vec::new();
        for &i in &front {
            cand.extend(neighbours(&d.order[i], oc));
        }
        let cap = (d.remaining() / 2).max(20);
        cand.retain(|s| !d.cache.contains_key(&key(s)));
        cand.truncate(cap);
        d.batch(cand);
        if d.order.len() == before {
            // Nothing new in a whole round: the neighbourhood is exhausted; fill the
            // remaining budget with fresh space-filling points.
            let n = d.remaining().min(50);
            if n == 0 {
                break;
            }
            let fresh = space_filling(oc, n, &mut rng);
            if d.batch(fresh) == 0 {
                break;
            }
        }
    }
    let mut r = finish(d, heur, hag);
    r.solver_iterations = iters.load(Ordering::Relaxed);
    r
}

/// Uniform random search with the same budget (for benchmarks): `ln a` uniform, `(tau, hk)`
/// uniform over the valid pairs.
pub fn random_search(ev: &Evaluator, budget: usize, seed: u64) -> SearchResult {
    let oc = &ev.oc;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pairs = oc.pairs();
    let settings: Vec<KnockerSetting> = (0..budget * 2)
        .map(|_| {
            let (tau, hk) = pairs[rng.random_range(0..pairs.len())];
            let lo = oc.a_min.ln();
            let hi = oc.a_cap(tau).max(oc.a_min).ln();
            KnockerSetting {
                a: (lo + (hi - lo) * rng.random::<f64>()).exp(),
                tau,
                hk,
            }
        })
        .collect();
    let mut d = Driver {
        ev,
        cache: BTreeMap::new(),
        order: Vec::new(),
        budget,
        deadline: None,
        progress: &|_| {},
        timed_out: false,
    };
    d.batch(settings);
    finish(d, None, None)
}

/// Dense enumeration: every valid `(tau, hk)` pair of the box x `n_a` log-spaced amplitudes.
pub fn enumerate(ev: &Evaluator, n_a: usize) -> SearchResult {
    let oc = &ev.oc;
    let mut settings = Vec::new();
    for (tau, hk) in oc.pairs() {
        let lo = oc.a_min.ln();
        let hi = oc.a_cap(tau).max(oc.a_min).ln();
        for i in 0..n_a {
            let t = if n_a == 1 {
                0.5
            } else {
                i as f64 / (n_a - 1) as f64
            };
            settings.push(KnockerSetting {
                a: (lo + (hi - lo) * t).exp(),
                tau,
                hk,
            });
        }
    }
    let mut d = Driver {
        ev,
        cache: BTreeMap::new(),
        order: Vec::new(),
        budget: settings.len(),
        deadline: None,
        progress: &|_| {},
        timed_out: false,
    };
    d.batch(settings);
    finish(d, None, None)
}

pub use super::pick::{Costs, Pick, hourly_cost, pick};

#[cfg(test)]
mod tests {
    use super::keep_off;

    #[test]
    fn a_step_is_kept_off_the_evaluated_amplitudes() {
        let ev = [0.0, 1.0];
        // Closer than delta to the nearest (1.0): moved to delta from it, on its own side.
        assert_eq!(keep_off(1.125, ev.into_iter(), 0.25), Some(1.25));
        assert_eq!(keep_off(0.875, ev.into_iter(), 0.25), Some(0.75));
        // On an evaluated amplitude: upward.
        assert_eq!(keep_off(0.0, ev.into_iter(), 0.25), Some(0.25));
        // Far enough from every one, or nothing evaluated at the pair: unchanged.
        assert_eq!(keep_off(0.5, ev.into_iter(), 0.25), None);
        assert_eq!(keep_off(1.25, ev.into_iter(), 0.25), None);
        assert_eq!(keep_off(0.5, std::iter::empty(), 0.25), None);
    }
}
