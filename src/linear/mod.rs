//! Linear processes: transfer functions `num(s)/den(s) e^{-L s}` and their exact
//! zero-order-hold discretisation (augmented matrix exponential, exact fractional dead
//! time). The lowest layer beside [`crate::problem`]: the problem check builds an [`Lti`]
//! from the file's transfer function, the simulator steps it.

use nalgebra::DMatrix;

/// A discretised LTI process `G(s) = num(s)/den(s) e^{-L s}` in state space.
///
/// `s_{k+1} = Phi s_k + Gamma_a x_{k-N-1} + Gamma_b x_{k-N}`, `y_k = C s_k`, where the dead
/// time is `L = N h + theta`, `0 <= theta < h`: during the first `theta` of each sample the
/// plant still sees the input of one sample earlier. With `theta = 0`, `Gamma_a = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lti {
    /// Order n.
    pub n: usize,
    /// Row-major n x n transition matrix.
    pub phi: Vec<f64>,
    /// Input matrix for the older input (fractional delay part).
    pub gamma_a: Vec<f64>,
    /// Input matrix for the newer input.
    pub gamma_b: Vec<f64>,
    /// Output row.
    pub c: Vec<f64>,
    /// Whole samples of dead time N.
    pub delay_samples: usize,
    /// Whether the dead time has a fractional part (`theta > 0`).
    pub fractional: bool,
    /// Steady-state gain `num(0)/den(0)` (infinite for integrating processes).
    pub dc_gain: f64,
    /// Number of poles at the origin.
    pub integrators: usize,
    /// Numerator and denominator as given (descending powers of s), for reports.
    pub num: Vec<f64>,
    /// Denominator.
    pub den: Vec<f64>,
    /// Dead time (time units).
    pub dead_time: f64,
}

fn trim_leading_zeros(v: &[f64]) -> &[f64] {
    let first = v.iter().position(|&x| x != 0.0).unwrap_or(v.len());
    &v[first..]
}

/// Largest 1-norm of `[[A, B], [0, 0]] t` the ZOH accepts. nalgebra's Padé exponential
/// raises the norm to the 8th and 10th power to choose its scaling; past about 1e30 that
/// overflows to infinity and the squaring count saturates (the call never returns). 1e12
/// is a sampling time a million million times the process's fastest time scale, which no
/// control loop has.
pub const ZOH_NORM_MAX: f64 = 1e12;

/// `exp([[A, B], [0, 0]] t)`: returns `(e^{At}, int_0^t e^{As} ds B)`, or the 1-norm of the
/// scaled block matrix when it is not finite or exceeds [`ZOH_NORM_MAX`].
fn zoh(a: &DMatrix<f64>, b: &[f64], t: f64) -> Result<(DMatrix<f64>, Vec<f64>), f64> {
    let n = a.nrows();
    let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
    for i in 0..n {
        for j in 0..n {
            m[(i, j)] = a[(i, j)] * t;
        }
        m[(i, n)] = b[i] * t;
    }
    let norm = (0..=n)
        .map(|j| m.column(j).iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if !norm.is_finite() || norm > ZOH_NORM_MAX {
        return Err(norm);
    }
    let e = m.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gam = (0..n).map(|i| e[(i, n)]).collect();
    Ok((phi, gam))
}

impl Lti {
    /// Discretise `num/den` (descending powers of `s`) with dead time `dead_time` at sampling
    /// time `h`. Errors name the offending field (`num`, `den`, `dead_time`) and why.
    pub fn from_tf(
        num: &[f64],
        den: &[f64],
        dead_time: f64,
        h: f64,
    ) -> Result<Lti, (&'static str, String)> {
        for (name, v) in [("num", num), ("den", den)] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err((
                    name,
                    format!("coefficients must be finite numbers, got {x}"),
                ));
            }
        }
        let den_t = trim_leading_zeros(den);
        let num_t = trim_leading_zeros(num);
        if den_t.len() < 2 {
            return Err((
                "den",
                format!(
                    "must have degree >= 1 in s (at least two coefficients, the first nonzero), got {den:?}"
                ),
            ));
        }
        if num_t.is_empty() {
            return Err((
                "num",
                "must have a nonzero coefficient (a zero process cannot be controlled)".into(),
            ));
        }
        let n = den_t.len() - 1;
        if n > 12 {
            return Err(("den", format!("order at most 12, got {n}")));
        }
        if num_t.len() > n {
            return Err((
                "num",
                format!(
                    "the process must be strictly proper (degree of num < degree of den = {n}): direct feedthrough makes an algebraic loop with the controller; got degree {}",
                    num_t.len() - 1
                ),
            ));
        }
        if !dead_time.is_finite() || dead_time < 0.0 {
            return Err((
                "dead_time",
                format!(
                    "must be a finite time >= 0, got {}",
                    crate::fmt::Exact(dead_time)
                ),
            ));
        }
        let dsamples = dead_time / h;
        if dsamples > 100_000.0 {
            return Err((
                "dead_time",
                format!(
                    "at most 100000 samples of dead time, got {}",
                    crate::fmt::Exact(dsamples.round())
                ),
            ));
        }
        // Controllable canonical form of the monic denominator.
        let a0 = den_t[0];
        let dn: Vec<f64> = den_t.iter().map(|x| x / a0).collect(); // dn[0] = 1
        let mut nn = vec![0.0; n]; // numerator padded to length n (descending, degree n-1..0)
        for (i, &x) in num_t.iter().enumerate() {
            nn[n - num_t.len() + i] = x / a0;
        }
        // States: s_1 = z, s_2 = z', ..., s_n = z^{(n-1)}; z^{(n)} = -sum dn[n-i] s_{i+1} + u.
        let mut a = DMatrix::<f64>::zeros(n, n);
        for i in 0..n - 1 {
            a[(i, i + 1)] = 1.0;
        }
        for j in 0..n {
            a[(n - 1, j)] = -dn[n - j];
        }
        let mut b = vec![0.0; n];
        b[n - 1] = 1.0;
        // y = sum_j nn[n-1-j] s_{j+1}
        let c: Vec<f64> = (0..n).map(|j| nn[n - 1 - j]).collect();

        let whole = dsamples.floor();
        let mut theta = (dsamples - whole) * h;
        if theta < 1e-9 * h {
            theta = 0.0;
        }
        let too_slow = |norm: f64| {
            (
                "den",
                format!(
                    "sampling time h = {} against this process gives a ZOH matrix of 1-norm {norm:e}; at most {ZOH_NORM_MAX:e} (h at most about 1e12 times the process's fastest time scale)",
                    crate::fmt::Exact(h)
                ),
            )
        };
        let (phi, gamma_b, gamma_a) = if theta == 0.0 {
            let (phi, g) = zoh(&a, &b, h).map_err(too_slow)?;
            (phi, g, vec![0.0; n])
        } else {
            let (phi, _) = zoh(&a, &b, h).map_err(too_slow)?;
            let (phi_late, gb) = zoh(&a, &b, h - theta).map_err(too_slow)?;
            let (_, g_theta) = zoh(&a, &b, theta).map_err(too_slow)?;
            let ga = (&phi_late * nalgebra::DVector::from_vec(g_theta))
                .iter()
                .copied()
                .collect();
            (phi, gb, ga)
        };
        if phi.iter().any(|x| !x.is_finite()) {
            return Err((
                "den",
                "the discretised process is not finite (time constants far too small for h?)"
                    .into(),
            ));
        }
        let integrators = den_t.iter().rev().take_while(|&&x| x == 0.0).count();
        let num0 = *num_t.last().unwrap();
        let den0 = *den_t.last().unwrap();
        let dc_gain = if den0 == 0.0 {
            f64::INFINITY
        } else {
            num0 / den0
        };
        let mut phi_rm = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                phi_rm[i * n + j] = phi[(i, j)];
            }
        }
        Ok(Lti {
            n,
            phi: phi_rm,
            gamma_a,
            gamma_b,
            c,
            delay_samples: whole as usize,
            fractional: theta > 0.0,
            dc_gain,
            integrators,
            num: num.to_vec(),
            den: den.to_vec(),
            dead_time,
        })
    }

    /// A human description.
    pub fn describe(&self, unit: &str) -> String {
        let mut s = format!(
            "LTI order {}: num = {:?}, den = {:?}",
            self.n, self.num, self.den
        );
        if self.dead_time > 0.0 {
            s += &format!(
                ", dead time {} {unit} ({} whole samples{})",
                self.dead_time,
                self.delay_samples,
                if self.fractional {
                    " + a fraction, exact"
                } else {
                    ""
                }
            );
        }
        if self.integrators > 0 {
            s += &format!(", integrating ({} pole(s) at 0)", self.integrators);
        } else {
            s += &format!(", steady-state gain {}", self.dc_gain);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// K/(T s + 1) sampled by ZOH has the closed form `Phi = e^{-h/T}`, and the output
    /// `C Gamma = K (1 - e^{-h/T})` one sample after a unit step.
    #[test]
    fn first_order_zoh_matches_its_closed_form() {
        let (k, t, h) = (2.0, 5.0, 0.5);
        let l = Lti::from_tf(&[k], &[t, 1.0], 0.0, h).unwrap();
        assert_eq!(l.n, 1);
        let a = (-h / t).exp();
        assert!((l.phi[0] - a).abs() < 1e-12, "{}", l.phi[0]);
        let step = l.c[0] * l.gamma_b[0];
        assert!((step - k * (1.0 - a)).abs() < 1e-12, "{step}");
        assert!(l.gamma_a.iter().all(|&g| g == 0.0));
        assert_eq!((l.delay_samples, l.fractional), (0, false));
        assert!((l.dc_gain - k).abs() < 1e-12);
    }

    /// A dead time of 2.3 samples is 2 whole samples plus a fractional part split between
    /// the two input matrices (their sum is the undelayed input matrix).
    #[test]
    fn fractional_dead_time_splits_the_input_over_two_samples() {
        let h = 0.5;
        let plain = Lti::from_tf(&[1.0], &[4.0, 1.0], 0.0, h).unwrap();
        let l = Lti::from_tf(&[1.0], &[4.0, 1.0], 2.3 * h, h).unwrap();
        assert_eq!((l.delay_samples, l.fractional), (2, true));
        let sum = l.gamma_a[0] + l.gamma_b[0];
        assert!((sum - plain.gamma_b[0]).abs() < 1e-12, "{sum}");
        assert!(l.gamma_a[0] > 0.0 && l.gamma_b[0] > 0.0);
    }

    /// An integrator is counted and has an infinite steady-state gain.
    #[test]
    fn integrators_are_counted() {
        let l = Lti::from_tf(&[1.0], &[2.0, 1.0, 0.0], 0.0, 0.1).unwrap();
        assert_eq!(l.integrators, 1);
        assert!(l.dc_gain.is_infinite());
    }
}
