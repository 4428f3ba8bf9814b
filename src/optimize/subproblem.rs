//! The search's constrained subproblem, solved by clarabel: local quadratic models fitted by
//! least squares (nalgebra), and the Chebyshev scalarisation of such models with an exact
//! exponential term, under box, linear and trust-region constraints, as a cone program
//! ([`ChebyshevCone`]).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

/// Why a QP could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QpError {
    /// Dimensions do not agree.
    #[error("QP dimensions: {0}")]
    Dimensions(String),
    /// The solver did not reach a solution.
    #[error("QP not solved: {0}")]
    NotSolved(String),
    /// Clarabel refused the problem data or settings.
    #[error("clarabel: {0}")]
    Solver(String),
}

fn csc(rows: &[Vec<f64>], n: usize) -> CscMatrix<f64> {
    let m = rows.len();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for (i, r) in rows.iter().enumerate() {
            if r[j] != 0.0 {
                rowval.push(i);
                nzval.push(r[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// A quadratic model `m(z) = c + g'(z - z0) + 1/2 (z - z0)' H (z - z0)`.
#[derive(Debug, Clone)]
pub struct Quadratic {
    /// Centre.
    pub z0: Vec<f64>,
    /// Value at the centre.
    pub c: f64,
    /// Gradient at the centre.
    pub g: DVector<f64>,
    /// Hessian.
    pub h: DMatrix<f64>,
}

impl Quadratic {
    /// Value at `z`.
    pub fn eval(&self, z: &[f64]) -> f64 {
        let dz = DVector::from_iterator(z.len(), z.iter().zip(&self.z0).map(|(a, b)| a - b));
        self.c + self.g.dot(&dz) + 0.5 * dz.dot(&(&self.h * &dz))
    }

    /// Value at `z` of the convex model the cone program uses: the Hessian projected onto
    /// the PSD cone (eigenvalues clipped at 0).
    pub(crate) fn eval_convex(&self, z: &[f64]) -> f64 {
        let dz = DVector::from_iterator(z.len(), z.iter().zip(&self.z0).map(|(a, b)| a - b));
        let hp = psd_projection(&self.h, 0.0);
        self.c + self.g.dot(&dz) + 0.5 * dz.dot(&(&hp * &dz))
    }
}

/// Least-squares fit of a full quadratic in `n` variables around `z0` to `(z, value)`
/// samples (at least `(n+1)(n+2)/2` needed); a tiny ridge keeps rank-deficient designs solvable.
pub fn fit_quadratic(samples: &[(Vec<f64>, f64)], z0: &[f64]) -> Option<Quadratic> {
    let n = z0.len();
    let nf = (n + 1) * (n + 2) / 2;
    if samples.len() < nf {
        return None;
    }
    let mut x = DMatrix::<f64>::zeros(samples.len(), nf);
    let mut y = DVector::<f64>::zeros(samples.len());
    for (r, (z, v)) in samples.iter().enumerate() {
        let dz: Vec<f64> = z.iter().zip(z0).map(|(a, b)| a - b).collect();
        let mut c = 0;
        x[(r, c)] = 1.0;
        c += 1;
        for d in &dz {
            x[(r, c)] = *d;
            c += 1;
        }
        for i in 0..n {
            for j in i..n {
                x[(r, c)] = if i == j {
                    0.5 * dz[i] * dz[i]
                } else {
                    dz[i] * dz[j]
                };
                c += 1;
            }
        }
        y[r] = *v;
    }
    let xtx = x.transpose() * &x + DMatrix::<f64>::identity(nf, nf) * 1e-10;
    let xty = x.transpose() * y;
    let beta = xtx.cholesky()?.solve(&xty);
    let g = DVector::from_iterator(n, (0..n).map(|i| beta[1 + i]));
    let mut h = DMatrix::<f64>::zeros(n, n);
    let mut c = 1 + n;
    for i in 0..n {
        for j in i..n {
            h[(i, j)] = beta[c];
            h[(j, i)] = beta[c];
            c += 1;
        }
    }
    Some(Quadratic {
        z0: z0.to_vec(),
        c: beta[0],
        g,
        h,
    })
}

/// Project a symmetric matrix onto the positive semidefinite cone (eigenvalues clipped at `eps`).
pub(crate) fn psd_projection(m: &DMatrix<f64>, eps: f64) -> DMatrix<f64> {
    let sym = (m + m.transpose()) * 0.5;
    let e = sym.symmetric_eigen();
    let vals = e.eigenvalues.map(|v| v.max(eps));
    &e.eigenvectors * DMatrix::from_diagonal(&vals) * e.eigenvectors.transpose()
}

/// One term of a [`ChebyshevCone`]: `weight * (m(z) - ideal) <= t`, with `m` a convex
/// quadratic model (its Hessian is projected onto the PSD cone before use).
#[derive(Debug, Clone)]
pub struct QuadraticTerm {
    /// The model.
    pub model: Quadratic,
    /// Weight over scale (`w_i / s_i`, > 0).
    pub weight: f64,
    /// Ideal point of the objective.
    pub ideal: f64,
}

/// The exact exponential term `weight * (exp(coef'z + log_k) - ideal) <= t` (the pulse
/// energy `h a tau = exp(ln a + ln tau + ln h)` in the log variables).
#[derive(Debug, Clone)]
pub struct ExpTerm {
    /// Coefficients of `z` in the exponent.
    pub coef: Vec<f64>,
    /// Constant of the exponent.
    pub log_k: f64,
    /// Weight over scale (> 0).
    pub weight: f64,
    /// Ideal point of the objective.
    pub ideal: f64,
}

/// The term `weight * (exp(m(z)) - shift - ideal) <= t`, with `m` a convex quadratic model of
/// `ln(f + shift)` (its Hessian projected onto the PSD cone): a model of an objective `f`
/// fitted on the log scale. It becomes `m(z) <= v` (a rotated second-order cone, as a
/// [`QuadraticTerm`]) and `e^v <= shift + ideal + t / weight` (an exponential cone).
#[derive(Debug, Clone)]
pub struct ExpQuadraticTerm {
    /// The model of `ln(f + shift)`.
    pub model: Quadratic,
    /// The shift (>= 0) that keeps the logarithm finite where `f` is 0.
    pub shift: f64,
    /// Weight over scale (> 0).
    pub weight: f64,
    /// Ideal point of the objective.
    pub ideal: f64,
}

/// The weighted Chebyshev scalarisation of quadratic models, exponentials of quadratic
/// models ([`ExpQuadraticTerm`], one auxiliary variable each) and exact exponential terms
/// as a cone program, solved exactly by clarabel:
/// `min t` over `(z, t, v)` s.t. every term `<= t`, `lower <= z <= upper`, `G z <= h` and
/// `||z - centre|| <= radius`. A quadratic term `1/2 dz'H dz + g'dz + c - ideal <=
/// t / weight` becomes, with `H = L L'`, the rotated cone `||L'dz||^2 <= 2 u`, written as
/// the second-order cone `||(sqrt 2 L'dz, u - 1)|| <= u + 1`; the exponential term is
/// clarabel's exponential cone `(x, 1, r)`: `e^x <= r`.
#[derive(Debug, Clone)]
pub struct ChebyshevCone {
    /// Quadratic terms.
    pub quadratic: Vec<QuadraticTerm>,
    /// Exponential terms.
    pub exponential: Vec<ExpTerm>,
    /// Exponentials of quadratic models.
    pub exp_quadratic: Vec<ExpQuadraticTerm>,
    /// Lower bounds of `z`.
    pub lower: Vec<f64>,
    /// Upper bounds of `z`.
    pub upper: Vec<f64>,
    /// Rows of `G` (over `z`).
    pub g: Vec<Vec<f64>>,
    /// Right-hand sides `h`.
    pub h: Vec<f64>,
    /// Trust-region centre and radius.
    pub trust: Option<(Vec<f64>, f64)>,
}

impl ChebyshevCone {
    /// Solve; returns the minimiser `z` and the optimal `t` (the model's scalarised value).
    pub fn solve(&self) -> Result<(Vec<f64>, f64), QpError> {
        let n = self.lower.len();
        let nv = self.exp_quadratic.len();
        let nx = n + 1 + nv; // (z, t, v)
        let bad_model = |m: &Quadratic| {
            m.z0.len() != n || m.g.len() != n || m.h.nrows() != n || m.h.ncols() != n
        };
        if self.upper.len() != n
            || self.g.len() != self.h.len()
            || self.g.iter().any(|r| r.len() != n)
            || self.quadratic.iter().any(|q| bad_model(&q.model))
            || self.exponential.iter().any(|e| e.coef.len() != n)
            || self.exp_quadratic.iter().any(|q| bad_model(&q.model))
            || self.trust.as_ref().is_some_and(|(c, _)| c.len() != n)
        {
            return Err(QpError::Dimensions(
                "bounds, G, models and centre must all have n entries".into(),
            ));
        }
        if self.quadratic.is_empty() && self.exponential.is_empty() && self.exp_quadratic.is_empty()
        {
            return Err(QpError::Dimensions("no term to minimise".into()));
        }
        if self
            .quadratic
            .iter()
            .map(|q| q.weight)
            .chain(self.exponential.iter().map(|e| e.weight))
            .chain(self.exp_quadratic.iter().map(|e| e.weight))
            .any(|w| !(w.is_finite() && w > 0.0))
        {
            return Err(QpError::Dimensions("weights must be finite and > 0".into()));
        }
        if self
            .exp_quadratic
            .iter()
            .any(|e| !(e.shift.is_finite() && e.shift >= 0.0))
        {
            return Err(QpError::Dimensions(
                "the shift of a log-scale term must be finite and >= 0".into(),
            ));
        }
        // Rows of A and b with s = b - A x in the cones, in cone order.
        let mut rows: Vec<Vec<f64>> = Vec::new();
        let mut b: Vec<f64> = Vec::new();
        let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
        // Affine expression alpha + beta'x as a cone component: b = alpha, A row = -beta.
        let push = |rows: &mut Vec<Vec<f64>>, b: &mut Vec<f64>, alpha: f64, beta: &[f64]| {
            let mut r: Vec<f64> = beta.iter().map(|x| -x).collect();
            r.resize(nx, 0.0);
            rows.push(r);
            b.push(alpha);
        };
        let unit = |i: usize, s: f64| {
            let mut r = vec![0.0; nx];
            r[i] = s;
            r
        };
        let lin = rows.len();
        for i in 0..n {
            if self.upper[i].is_finite() {
                push(&mut rows, &mut b, self.upper[i], &unit(i, -1.0)); // upper - z_i >= 0
            }
            if self.lower[i].is_finite() {
                push(&mut rows, &mut b, -self.lower[i], &unit(i, 1.0)); // z_i - lower >= 0
            }
        }
        for (r, h) in self.g.iter().zip(&self.h) {
            let mut beta: Vec<f64> = r.iter().map(|x| -x).collect();
            beta.push(0.0);
            push(&mut rows, &mut b, *h, &beta); // h - G z >= 0
        }
        if rows.len() > lin {
            cones.push(NonnegativeConeT(rows.len() - lin));
        }
        // `1/2 dz'H dz <= u` for `u = alpha + beta'x` (H projected onto the PSD cone, `H =
        // L L'`) as the second-order cone `||(sqrt 2 L'dz, u - 1)|| <= u + 1`.
        let rotated = |rows: &mut Vec<Vec<f64>>,
                       b: &mut Vec<f64>,
                       cones: &mut Vec<SupportedConeT<f64>>,
                       m: &Quadratic,
                       alpha: f64,
                       beta: &[f64]| {
            let hp = psd_projection(&m.h, 0.0);
            let e = hp.symmetric_eigen();
            push(rows, b, alpha + 1.0, beta);
            for k in 0..n {
                let lam = e.eigenvalues[k].max(0.0);
                // y_k = sqrt(lam) v_k'(z - z0), scaled by sqrt 2.
                let s = (2.0 * lam).sqrt();
                let v = e.eigenvectors.column(k);
                let row: Vec<f64> = v.iter().map(|x| s * x).collect();
                let off: f64 = row.iter().zip(&m.z0).map(|(a, z)| a * z).sum();
                push(rows, b, -off, &row);
            }
            push(rows, b, alpha - 1.0, beta);
            cones.push(SecondOrderConeT(n + 2));
        };
        for q in &self.quadratic {
            let m = &q.model;
            // u = t / weight + ideal - c + g'z0 - g'z.
            let g0 = m.g.dot(&DVector::from_row_slice(&m.z0));
            let mut beta: Vec<f64> = m.g.iter().map(|x| -x).collect();
            beta.push(1.0 / q.weight);
            rotated(&mut rows, &mut b, &mut cones, m, q.ideal - m.c + g0, &beta);
        }
        for e in &self.exponential {
            let mut beta = e.coef.clone();
            beta.push(0.0);
            push(&mut rows, &mut b, e.log_k, &beta);
            push(&mut rows, &mut b, 1.0, &vec![0.0; nx]);
            push(&mut rows, &mut b, e.ideal, &unit(n, 1.0 / e.weight));
            cones.push(SupportedConeT::ExponentialConeT());
        }
        for (j, q) in self.exp_quadratic.iter().enumerate() {
            let m = &q.model;
            let vj = n + 1 + j;
            // u = v_j - c + g'z0 - g'z.
            let g0 = m.g.dot(&DVector::from_row_slice(&m.z0));
            let mut beta: Vec<f64> = m.g.iter().map(|x| -x).collect();
            beta.resize(nx, 0.0);
            beta[vj] = 1.0;
            rotated(&mut rows, &mut b, &mut cones, m, g0 - m.c, &beta);
            // e^{v_j} <= shift + ideal + t / weight.
            push(&mut rows, &mut b, 0.0, &unit(vj, 1.0));
            push(&mut rows, &mut b, 1.0, &vec![0.0; nx]);
            push(
                &mut rows,
                &mut b,
                q.shift + q.ideal,
                &unit(n, 1.0 / q.weight),
            );
            cones.push(SupportedConeT::ExponentialConeT());
        }
        if let Some((c, radius)) = &self.trust {
            push(&mut rows, &mut b, *radius, &vec![0.0; nx]);
            for (i, ci) in c.iter().enumerate() {
                push(&mut rows, &mut b, -ci, &unit(i, 1.0));
            }
            cones.push(SecondOrderConeT(n + 1));
        }
        let p = CscMatrix::new(nx, nx, vec![0; nx + 1], Vec::new(), Vec::new());
        let a = csc(&rows, nx);
        let mut q = vec![0.0; nx];
        q[n] = 1.0;
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(200)
            .build()
            .map_err(|e| QpError::Solver(format!("{e:?}")))?;
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|e| QpError::Solver(format!("{e:?}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let x = &solver.solution.x;
                Ok((x[..n].to_vec(), x[n]))
            }
            s => Err(QpError::NotSolved(format!("{s:?}"))),
        }
    }

    /// The scalarised model value at `z`: the largest weighted term.
    pub fn value(&self, z: &[f64]) -> f64 {
        let q = self
            .quadratic
            .iter()
            .map(|q| q.weight * (q.model.eval_convex(z) - q.ideal));
        let e = self.exponential.iter().map(|e| {
            let x: f64 = e.coef.iter().zip(z).map(|(c, z)| c * z).sum::<f64>() + e.log_k;
            e.weight * (x.exp() - e.ideal)
        });
        let x = self
            .exp_quadratic
            .iter()
            .map(|q| q.weight * (q.model.eval_convex(z).exp() - q.shift - q.ideal));
        q.chain(e).chain(x).fold(f64::MIN, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(z0: &[f64], c: f64, g: &[f64], h: &[f64]) -> Quadratic {
        let n = z0.len();
        Quadratic {
            z0: z0.to_vec(),
            c,
            g: DVector::from_row_slice(g),
            h: DMatrix::from_row_slice(n, n, h),
        }
    }

    /// The minimum of `f` over the points of an 801 x 801 grid of `[-1, 1]^2` that are `inside`.
    fn grid_minimum(inside: impl Fn(f64, f64) -> bool, f: impl Fn(f64, f64) -> f64) -> f64 {
        let n = 801;
        let mut best = f64::MAX;
        for i in 0..n {
            for j in 0..n {
                let x = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                let y = -1.0 + 2.0 * j as f64 / (n - 1) as f64;
                if inside(x, y) {
                    best = best.min(f(x, y));
                }
            }
        }
        best
    }

    /// The cone program's optimum equals a brute-force minimum of the max of the terms over
    /// a fine grid of the feasible set (box, linear row, trust region), and the minimiser's
    /// model value is the returned `t`.
    #[test]
    fn chebyshev_cone_matches_a_grid_minimum() {
        let p = ChebyshevCone {
            quadratic: vec![
                QuadraticTerm {
                    model: quad(&[0.0, 0.0], 0.3, &[1.0, -0.5], &[2.0, 0.3, 0.3, 1.0]),
                    weight: 1.0,
                    ideal: 0.0,
                },
                QuadraticTerm {
                    model: quad(&[0.0, 0.0], 0.1, &[-0.8, 0.6], &[1.0, 0.0, 0.0, 3.0]),
                    weight: 2.0,
                    ideal: -0.2,
                },
            ],
            exponential: vec![ExpTerm {
                coef: vec![1.0, 1.0],
                log_k: -1.0,
                weight: 0.5,
                ideal: 0.0,
            }],
            lower: vec![-1.0, -1.0],
            upper: vec![1.0, 1.0],
            g: vec![vec![1.0, 1.0]],
            h: vec![0.8],
            exp_quadratic: vec![],
            trust: Some((vec![0.1, -0.1], 0.9)),
        };
        let (z, t) = p.solve().unwrap();
        assert!((p.value(&z) - t).abs() < 1e-5, "{} vs {t}", p.value(&z));
        let best = grid_minimum(
            |x, y| x + y <= 0.8 && ((x - 0.1).powi(2) + (y + 0.1).powi(2)).sqrt() <= 0.9,
            |x, y| p.value(&[x, y]),
        );
        assert!(t <= best + 1e-6, "cone {t} above grid {best}");
        assert!(t >= best - 1e-2, "cone {t} far below grid {best}");
    }

    /// A term on the log scale, `w (exp(m(z)) - shift - ideal)`, beside a plain quadratic
    /// one: the cone program's optimum equals a brute-force grid minimum of the terms written
    /// out here by hand (both Hessians positive definite, so no projection is involved).
    #[test]
    fn exp_quadratic_term_matches_a_grid_minimum() {
        let p = ChebyshevCone {
            quadratic: vec![QuadraticTerm {
                model: quad(&[0.0, 0.0], 0.2, &[0.8, -0.3], &[1.5, 0.2, 0.2, 0.8]),
                weight: 1.0,
                ideal: -0.5,
            }],
            exponential: vec![],
            exp_quadratic: vec![ExpQuadraticTerm {
                model: quad(&[0.2, 0.0], 1.0, &[-1.2, 0.9], &[0.6, -0.1, -0.1, 0.4]),
                shift: 0.3,
                weight: 0.4,
                ideal: 0.1,
            }],
            lower: vec![-1.0, -1.0],
            upper: vec![1.0, 1.0],
            g: vec![],
            h: vec![],
            trust: Some((vec![0.0, 0.0], 1.2)),
        };
        let f = |x: f64, y: f64| {
            let a = 0.2 + 0.8 * x - 0.3 * y + 0.5 * (1.5 * x * x + 0.4 * x * y + 0.8 * y * y);
            let (u, v) = (x - 0.2, y);
            let l = 1.0 - 1.2 * u + 0.9 * v + 0.5 * (0.6 * u * u - 0.2 * u * v + 0.4 * v * v);
            (a + 0.5).max(0.4 * (l.exp() - 0.3 - 0.1))
        };
        let (z, t) = p.solve().unwrap();
        assert!((f(z[0], z[1]) - t).abs() < 1e-5, "{} vs {t}", f(z[0], z[1]));
        let best = grid_minimum(|x, y| (x * x + y * y).sqrt() <= 1.2, f);
        assert!(t <= best + 1e-6, "cone {t} above grid {best}");
        assert!(t >= best - 1e-2, "cone {t} far below grid {best}");
        assert!((p.value(&z) - t).abs() < 1e-5);
    }

    #[test]
    fn chebyshev_cone_refuses_bad_data() {
        let p = ChebyshevCone {
            quadratic: vec![],
            exponential: vec![],
            exp_quadratic: vec![],
            lower: vec![0.0],
            upper: vec![1.0],
            g: vec![],
            h: vec![],
            trust: None,
        };
        assert!(matches!(p.solve(), Err(QpError::Dimensions(_))));
        // A log-scale term needs a shift >= 0 (the logarithm's argument is `f + shift`).
        let bad = ChebyshevCone {
            exp_quadratic: vec![ExpQuadraticTerm {
                model: quad(&[0.0], 0.0, &[1.0], &[1.0]),
                shift: -1.0,
                weight: 1.0,
                ideal: 0.0,
            }],
            ..p
        };
        assert!(
            matches!(bad.solve(), Err(QpError::Dimensions(ref m)) if m.contains("shift")),
            "{:?}",
            bad.solve()
        );
    }
}
