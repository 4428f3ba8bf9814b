//! Exogenous inputs of one rollout: set point, disturbances and measurement noise, generated
//! once per scenario from the problem's seed so that every rollout of a scenario (knocker on
//! or off, any setting) sees the same realisation (common random numbers).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::problem::{Disturbance, DisturbanceEntry, LoopConfig};

/// Per-sample exogenous signals, all of length `n_steps`.
#[derive(Debug, Clone, PartialEq)]
pub struct Exogenous {
    /// Set point (PV units).
    pub sp: Vec<f64>,
    /// Output disturbance (PV units), part of the true PV.
    pub d_out: Vec<f64>,
    /// Input disturbance (% of span), added to the stem at the process input.
    pub d_in: Vec<f64>,
    /// Measurement noise (PV units), seen by the controller only.
    pub noise: Vec<f64>,
    /// `sp - y0 - d_out - noise`: the controller's reference for the model output deviation.
    pub r_meas: Vec<f64>,
    /// `sp - y0 - d_out`: the true error is `r_true - (pv_model - y0)`.
    pub r_true: Vec<f64>,
    /// The seed used.
    pub seed: u64,
}

/// Stream ids: noise uses stream 0, disturbance `i` uses stream `i + 1`.
fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

impl Exogenous {
    /// Generate the signals of `cfg` with `seed` (use `cfg.seed` for the problem's own).
    pub fn new(cfg: &LoopConfig, seed: u64) -> Self {
        let n = cfg.timing.n_steps;
        let h = cfg.timing.h;
        let mut sp = vec![cfg.sp0; n];
        for &(k, v) in &cfg.sp_steps {
            if k < n {
                sp[k..].iter_mut().for_each(|s| *s = v);
            }
        }
        let mut d_out = vec![0.0; n];
        let mut d_in = vec![0.0; n];
        for (i, d) in cfg.disturbances.iter().enumerate() {
            let (at, sig): (DisturbanceEntry, Vec<f64>) = match d {
                Disturbance::Step { at, k, magnitude } => (
                    *at,
                    (0..n)
                        .map(|j| if j >= *k { *magnitude } else { 0.0 })
                        .collect(),
                ),
                Disturbance::Sine {
                    at,
                    amplitude,
                    period,
                    phase,
                    start,
                } => (
                    *at,
                    (0..n)
                        .map(|j| {
                            let t = j as f64 * h;
                            if t >= *start {
                                amplitude
                                    * (2.0 * std::f64::consts::PI * (t - start) / period + phase)
                                        .sin()
                            } else {
                                0.0
                            }
                        })
                        .collect(),
                ),
                Disturbance::Ar1 { at, std, tc } => {
                    let mut r = rng(seed, i as u64 + 1);
                    let phi = (-h / tc).exp();
                    let g = std * (1.0 - phi * phi).sqrt();
                    let mut x: f64 = {
                        let w: f64 = StandardNormal.sample(&mut r);
                        std * w
                    };
                    let mut v = Vec::with_capacity(n);
                    for _ in 0..n {
                        v.push(x);
                        let w: f64 = StandardNormal.sample(&mut r);
                        x = phi * x + g * w;
                    }
                    (*at, v)
                }
            };
            let target = match at {
                DisturbanceEntry::Output => &mut d_out,
                DisturbanceEntry::Input => &mut d_in,
            };
            target.iter_mut().zip(sig).for_each(|(t, s)| *t += s);
        }
        let noise = if cfg.noise_std > 0.0 {
            let mut r = rng(seed, 0);
            (0..n)
                .map(|_| {
                    let w: f64 = StandardNormal.sample(&mut r);
                    cfg.noise_std * w
                })
                .collect()
        } else {
            vec![0.0; n]
        };
        let r_true: Vec<f64> = sp.iter().zip(&d_out).map(|(s, d)| s - cfg.y0 - d).collect();
        let r_meas = r_true.iter().zip(&noise).map(|(r, n)| r - n).collect();
        Exogenous {
            sp,
            d_out,
            d_in,
            noise,
            r_meas,
            r_true,
            seed,
        }
    }
}
