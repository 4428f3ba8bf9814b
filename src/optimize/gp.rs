//! Gaussian-process surrogates (squared-exponential kernel with one length scale per axis
//! and a nugget), their hyperparameters fitted by argmin's Nelder-Mead on the negative log
//! marginal likelihood, and the local quadratic (value, gradient, Hessian of the posterior
//! mean) the cone programs use.
//!
//! Reference: C. E. Rasmussen, C. K. I. Williams, *Gaussian Processes for Machine Learning*,
//! MIT Press 2006, ch. 2 (posterior mean) and 5.4 (marginal likelihood).

use argmin::core::{CostFunction, Error as ArgminError, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::{DMatrix, DVector};

use crate::optimize::subproblem::Quadratic;

/// A fitted Gaussian process on inputs `z` scaled per axis by `scale`.
#[derive(Debug, Clone)]
pub(crate) struct Gp {
    scale: Vec<f64>,
    x: Vec<Vec<f64>>,
    alpha: DVector<f64>,
    mean: f64,
    /// Length scales (in scaled units).
    pub(crate) ell: Vec<f64>,
    /// Signal variance.
    pub(crate) sf2: f64,
}

/// The negative log marginal likelihood (up to a constant) of the centred data `y` at `x`,
/// as a function of the log hyperparameters `ln ell_1..ln ell_n, ln sf, ln sn` (clamped
/// into a range relative to the data's spread `sd`, [`unpack`]).
struct Nll<'a> {
    x: &'a [Vec<f64>],
    y: &'a DVector<f64>,
    sd: f64,
}

fn kernel_matrix(x: &[Vec<f64>], ell: &[f64], sf2: f64, sn2: f64) -> DMatrix<f64> {
    let n = x.len();
    let mut k = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        k[(i, i)] = sf2 + sn2;
        for j in 0..i {
            let r2: f64 = (0..ell.len())
                .map(|d| ((x[i][d] - x[j][d]) / ell[d]).powi(2))
                .sum();
            let v = sf2 * (-0.5 * r2).exp();
            k[(i, j)] = v;
            k[(j, i)] = v;
        }
    }
    k
}

/// Clamp the log hyperparameters into a plausible range (relative to the data's spread).
fn unpack(p: &[f64], sd: f64) -> (Vec<f64>, f64, f64) {
    let n = p.len() - 2;
    let ell: Vec<f64> = p[..n].iter().map(|v| v.clamp(-4.0, 2.5).exp()).collect();
    let sf = p[n].clamp((0.05 * sd).ln(), (20.0 * sd).ln()).exp();
    let sn = p[n + 1].clamp((1e-3 * sd).ln(), sd.ln()).exp();
    (ell, sf * sf, sn * sn)
}

impl CostFunction for Nll<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, ArgminError> {
        let (ell, sf2, sn2) = unpack(p, self.sd);
        let k = kernel_matrix(self.x, &ell, sf2, sn2 + 1e-10 * sf2);
        let Some(ch) = k.cholesky() else {
            return Ok(f64::MAX);
        };
        let a = ch.solve(self.y);
        let logdet: f64 = ch.l().diagonal().iter().map(|v| v.ln()).sum();
        Ok(0.5 * self.y.dot(&a) + logdet)
    }
}

impl Gp {
    /// Fit to `(z, y)` samples (`z` divided by `scale` axis by axis), hyperparameters by
    /// Nelder-Mead (at most `iters` iterations) from a length scale of `ell0` on every axis,
    /// the signal's standard deviation and a nugget of 5 % of it; `iters` = 0 keeps that
    /// start.
    pub(crate) fn fit(
        samples: &[(Vec<f64>, f64)],
        scale: &[f64],
        ell0: f64,
        iters: u64,
    ) -> Option<Gp> {
        let n = samples.len();
        let dim = scale.len();
        if n < 4
            || samples
                .iter()
                .any(|(z, y)| !y.is_finite() || z.len() != dim || z.iter().any(|v| !v.is_finite()))
            || scale.iter().any(|s| !(s.is_finite() && *s > 0.0))
        {
            return None;
        }
        let x: Vec<Vec<f64>> = samples
            .iter()
            .map(|(z, _)| z.iter().zip(scale).map(|(a, s)| a / s).collect())
            .collect();
        let mean = samples.iter().map(|s| s.1).sum::<f64>() / n as f64;
        let y = DVector::from_iterator(n, samples.iter().map(|s| s.1 - mean));
        let sd = (y.dot(&y) / n as f64).sqrt().max(1e-9);
        if !sd.is_finite() {
            return None;
        }
        let nll = Nll { x: &x, y: &y, sd };
        let mut p0: Vec<f64> = vec![ell0.ln(); dim];
        p0.push(sd.ln());
        p0.push((0.05 * sd).ln());
        let mut simplex = vec![p0.clone()];
        for i in 0..p0.len() {
            let mut p = p0.clone();
            p[i] += 0.7;
            simplex.push(p);
        }
        let solver = NelderMead::new(simplex).with_sd_tolerance(1e-4).ok()?;
        // No iterations: the starting hyperparameters (the `fit` phase switched off).
        let best = if iters == 0 {
            p0.clone()
        } else {
            Executor::new(nll, solver)
                .configure(|s| s.max_iters(iters))
                .run()
                .ok()
                .and_then(|r| r.state.best_param)
                .unwrap_or(p0)
        };
        let (ell, sf2, sn2) = unpack(&best, sd);
        let k = kernel_matrix(&x, &ell, sf2, sn2 + 1e-10 * sf2);
        let alpha = k.cholesky()?.solve(&y);
        Some(Gp {
            scale: scale.to_vec(),
            x,
            alpha,
            mean,
            ell,
            sf2,
        })
    }

    /// The posterior mean's value, gradient and Hessian at `z0` (unscaled coordinates), as a
    /// quadratic model around `z0`.
    pub(crate) fn taylor(&self, z0: &[f64]) -> Quadratic {
        let dim = self.scale.len();
        let u: Vec<f64> = z0.iter().zip(&self.scale).map(|(a, s)| a / s).collect();
        let mut c = self.mean;
        let mut g = DVector::<f64>::zeros(dim);
        let mut h = DMatrix::<f64>::zeros(dim, dim);
        let il2: Vec<f64> = self.ell.iter().map(|l| 1.0 / (l * l)).collect();
        for (xi, ai) in self.x.iter().zip(self.alpha.iter()) {
            let du: Vec<f64> = (0..dim).map(|d| u[d] - xi[d]).collect();
            let r2: f64 = (0..dim).map(|d| du[d] * du[d] * il2[d]).sum();
            let w = ai * self.sf2 * (-0.5 * r2).exp();
            c += w;
            for d in 0..dim {
                g[d] -= w * du[d] * il2[d];
                for e in 0..dim {
                    let mut v = du[d] * il2[d] * du[e] * il2[e];
                    if d == e {
                        v -= il2[d];
                    }
                    h[(d, e)] += w * v;
                }
            }
        }
        for d in 0..dim {
            g[d] /= self.scale[d];
            for e in 0..dim {
                h[(d, e)] /= self.scale[d] * self.scale[e];
            }
        }
        Quadratic {
            z0: z0.to_vec(),
            c,
            g,
            h,
        }
    }

    /// The posterior mean at `z`.
    #[cfg(test)]
    pub(crate) fn mean_at(&self, z: &[f64]) -> f64 {
        let u: Vec<f64> = z.iter().zip(&self.scale).map(|(a, s)| a / s).collect();
        self.mean
            + self
                .x
                .iter()
                .zip(self.alpha.iter())
                .map(|(xi, ai)| {
                    let r2: f64 = (0..u.len())
                        .map(|d| ((u[d] - xi[d]) / self.ell[d]).powi(2))
                        .sum();
                    ai * self.sf2 * (-0.5 * r2).exp()
                })
                .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taylor_matches_finite_differences_of_the_mean() {
        // A smooth function sampled on a small grid.
        let f = |z: &[f64]| (z[0] - 0.3).powi(2) + 0.5 * z[0] * z[1] + (2.0 * z[1]).sin();
        let mut s = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                let z = vec![i as f64 * 0.2, j as f64 * 0.2];
                s.push((z.clone(), f(&z)));
            }
        }
        let gp = Gp::fit(&s, &[1.0, 1.0], 0.5, 200).unwrap();
        let z0 = [0.45, 0.55];
        let q = gp.taylor(&z0);
        let e = 1e-4;
        for d in 0..2 {
            let mut zp = z0;
            let mut zm = z0;
            zp[d] += e;
            zm[d] -= e;
            let fd = (gp.mean_at(&zp) - gp.mean_at(&zm)) / (2.0 * e);
            assert!(
                (fd - q.g[d]).abs() < 1e-5,
                "gradient {d}: {fd} vs {}",
                q.g[d]
            );
        }
        // The Hessian against central differences of the (checked) analytic gradient.
        for d in 0..2 {
            let mut zp = z0;
            let mut zm = z0;
            zp[d] += e;
            zm[d] -= e;
            let (gp_, gm) = (gp.taylor(&zp).g, gp.taylor(&zm).g);
            for k in 0..2 {
                let fd = (gp_[k] - gm[k]) / (2.0 * e);
                assert!(
                    (fd - q.h[(d, k)]).abs() < 1e-4 * (1.0 + fd.abs()),
                    "Hessian {d},{k}: {fd} vs {}",
                    q.h[(d, k)]
                );
            }
        }
        assert!(
            (gp.mean_at(&z0) - q.c).abs() < 1e-8,
            "{} vs {}",
            gp.mean_at(&z0),
            q.c
        );
        // The mean interpolates a smooth function closely inside the grid.
        assert!((q.c - f(&z0)).abs() < 0.02, "{} vs {}", q.c, f(&z0));
    }

    #[test]
    fn fit_refuses_what_it_cannot_model() {
        let s: Vec<(Vec<f64>, f64)> = (0..6).map(|i| (vec![i as f64], i as f64)).collect();
        assert!(
            Gp::fit(&s[..3], &[1.0], 0.5, 50).is_none(),
            "too few samples"
        );
        assert!(Gp::fit(&s, &[0.0], 0.5, 50).is_none(), "zero scale");
        let mut bad = s.clone();
        bad[2].1 = f64::NAN;
        assert!(Gp::fit(&bad, &[1.0], 0.5, 50).is_none(), "a NaN value");
        let mut bad = s.clone();
        bad[1].0 = vec![1.0, 2.0];
        assert!(
            Gp::fit(&bad, &[1.0], 0.5, 50).is_none(),
            "a sample of another dimension"
        );
        assert!(Gp::fit(&s, &[1.0], 0.5, 50).is_some());
    }

    #[test]
    fn no_iterations_keep_the_starting_hyperparameters() {
        // y = sin(2 z) on 12 points: the likelihood prefers another length scale than the
        // start, so the fit moves it; without iterations (the `fit` phase off) it stays.
        let s: Vec<(Vec<f64>, f64)> = (0..12)
            .map(|i| {
                let z = i as f64 * 0.25;
                (vec![z], (2.0 * z).sin())
            })
            .collect();
        let start = Gp::fit(&s, &[1.0], 0.05, 0).unwrap();
        assert!((start.ell[0] - 0.05).abs() < 1e-12, "{:?}", start.ell);
        let mean = s.iter().map(|p| p.1).sum::<f64>() / 12.0;
        let var = s.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / 12.0;
        assert!(
            (start.sf2 - var).abs() < 1e-9 * var,
            "{} vs {var}",
            start.sf2
        );
        let fitted = Gp::fit(&s, &[1.0], 0.05, 200).unwrap();
        assert!(fitted.ell[0] > 0.2, "{:?}", fitted.ell);
    }
}
