//! Constrained subproblems: local quadratic models fitted by least squares (nalgebra) and a
//! trust-region QP with box, linear and second-order-cone constraints solved by clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

/// `min 1/2 x'Px + q'x` s.t. `lower <= x <= upper`, `G x <= h`, `||x - center|| <= radius`.
#[derive(Debug, Clone)]
pub struct TrustRegionQp {
    /// Quadratic term (symmetric positive semidefinite, n x n).
    pub p: DMatrix<f64>,
    /// Linear term.
    pub q: DVector<f64>,
    /// Lower bounds (`-inf` for none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf` for none).
    pub upper: Vec<f64>,
    /// Rows of `G`.
    pub g: Vec<Vec<f64>>,
    /// Right-hand sides `h`.
    pub h: Vec<f64>,
    /// Trust-region centre and radius (second-order cone), if any.
    pub trust: Option<(Vec<f64>, f64)>,
}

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

impl TrustRegionQp {
    /// Solve with clarabel (presolve off, quiet). Returns the minimiser.
    pub fn solve(&self) -> Result<Vec<f64>, QpError> {
        let n = self.q.len();
        if self.p.nrows() != n || self.p.ncols() != n {
            return Err(QpError::Dimensions(format!(
                "P is {}x{}, q has {n}",
                self.p.nrows(),
                self.p.ncols()
            )));
        }
        if self.lower.len() != n || self.upper.len() != n {
            return Err(QpError::Dimensions("bounds must have n entries".into()));
        }
        if self.g.len() != self.h.len() || self.g.iter().any(|r| r.len() != n) {
            return Err(QpError::Dimensions("G must be len(h) x n".into()));
        }
        let mut rows: Vec<Vec<f64>> = Vec::new();
        let mut b = Vec::new();
        for i in 0..n {
            if self.upper[i].is_finite() {
                let mut r = vec![0.0; n];
                r[i] = 1.0;
                rows.push(r);
                b.push(self.upper[i]);
            }
            if self.lower[i].is_finite() {
                let mut r = vec![0.0; n];
                r[i] = -1.0;
                rows.push(r);
                b.push(-self.lower[i]);
            }
        }
        for (r, h) in self.g.iter().zip(&self.h) {
            rows.push(r.clone());
            b.push(*h);
        }
        let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
        if !rows.is_empty() {
            cones.push(NonnegativeConeT(rows.len()));
        }
        if let Some((c, radius)) = &self.trust {
            if c.len() != n {
                return Err(QpError::Dimensions(
                    "trust-region centre must have n entries".into(),
                ));
            }
            rows.push(vec![0.0; n]);
            b.push(*radius);
            for i in 0..n {
                let mut r = vec![0.0; n];
                r[i] = -1.0;
                rows.push(r);
                b.push(-c[i]);
            }
            cones.push(SecondOrderConeT(n + 1));
        }
        let prow: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| if j >= i { self.p[(i, j)] } else { 0.0 })
                    .collect()
            })
            .collect();
        let p = csc(&prow, n);
        let a = csc(&rows, n);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(200)
            .build()
            .map_err(|e| QpError::Solver(format!("{e:?}")))?;
        let mut solver = DefaultSolver::new(&p, self.q.as_slice(), &a, &b, &cones, settings)
            .map_err(|e| QpError::Solver(format!("{e:?}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
            s => Err(QpError::NotSolved(format!("{s:?}"))),
        }
    }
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
