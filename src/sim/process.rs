//! Processes: LTI transfer functions discretised by exact zero-order hold (with exact
//! fractional dead time), and Luyben's jacketed exothermic CSTR integrated by RK4.
//!
//! Every plant follows the same sampled convention: at sample `k` the output `y_k` is read,
//! the controller and valve produce the stem position `x_k`, which is held over
//! `[k h, (k+1) h)` (zero-order hold) while the plant advances to `y_{k+1}`.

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
                format!("must be a finite time >= 0, got {dead_time}"),
            ));
        }
        let dsamples = dead_time / h;
        if dsamples > 100_000.0 {
            return Err((
                "dead_time",
                format!("at most 100000 samples of dead time, got {dsamples:.0}"),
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
                    "sampling time h = {h} against this process gives a ZOH matrix of 1-norm {norm:e}; at most {ZOH_NORM_MAX:e} (h at most about 1e12 times the process's fastest time scale)"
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

    /// Unit step response `y_k`, k = 0..len, of the discretised plant from rest (test aid and
    /// report helper; the stem steps from 0 to 1 at k = 0).
    pub fn step_response(&self, len: usize) -> Vec<f64> {
        let mut p = LtiDyn::new(self, 0.0, 1.0);
        let mut out = Vec::with_capacity(len);
        for _ in 0..len {
            out.push(p.output());
            p.step(1.0, 0.0);
        }
        out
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

/// A plant the rollout can step: static dispatch, no allocation per step.
///
/// The output is scaled by a constant chosen at construction (`out_scale`): the rollout
/// passes the controller's signed gain so that the PI needs no multiplication on the
/// sample-to-sample dependency chain. `output() / out_scale` is the PV deviation from `y0`.
pub trait Plant {
    /// Scaled output deviation `out_scale * (pv - y0)` at the current sample.
    fn output(&self) -> f64;
    /// Advance one sample with stem position `x` (%) held and input disturbance `d_in` (%).
    fn step(&mut self, x: f64, d_in: f64);
}

/// Power-of-two ring buffer of past stem positions for dead time.
#[derive(Debug, Clone)]
pub struct DelayLine {
    buf: Box<[f64]>,
    mask: usize,
    head: usize,
    n: usize,
}

impl DelayLine {
    /// A line delaying by `n` whole samples, filled with `init`.
    pub fn new(n: usize, init: f64) -> Self {
        let cap = (n + 2).next_power_of_two();
        DelayLine {
            buf: vec![init; cap].into_boxed_slice(),
            mask: cap - 1,
            head: 0,
            n,
        }
    }
    /// Push `x_k` and return `(x_{k-N-1}, x_{k-N})`.
    #[inline(always)]
    pub fn push(&mut self, x: f64) -> (f64, f64) {
        self.head = self.head.wrapping_add(1);
        let m = self.mask;
        self.buf[self.head & m] = x;
        let xb = self.buf[self.head.wrapping_sub(self.n) & m];
        let xa = self.buf[self.head.wrapping_sub(self.n + 1) & m];
        (xa, xb)
    }
}

/// Fixed-order LTI plant (orders 1..=4 in the hot loop), optional dead time.
///
/// Besides the state it keeps the (scaled) output of the next sample, computed from the
/// row `C Phi` and the scalars `C Gamma`, so that the new stem position reaches the output
/// through one multiply-add.
#[derive(Debug, Clone)]
pub struct LtiFixed<const N: usize, const DELAY: bool> {
    phi: [[f64; N]; N],
    ga: [f64; N],
    gb: [f64; N],
    cphi: [f64; N],
    cga: f64,
    cgb: f64,
    s: [f64; N],
    out: f64,
    u0: f64,
    line: DelayLine,
}

impl<const N: usize, const DELAY: bool> LtiFixed<N, DELAY> {
    /// Build from a discretised model; the plant starts at rest at the operating point `u0`;
    /// the output is scaled by `out_scale`.
    pub fn new(l: &Lti, u0: f64, out_scale: f64) -> Self {
        assert_eq!(l.n, N, "order mismatch");
        let mut phi = [[0.0; N]; N];
        let mut ga = [0.0; N];
        let mut gb = [0.0; N];
        let mut cphi = [0.0; N];
        let (mut cga, mut cgb) = (0.0, 0.0);
        for i in 0..N {
            for j in 0..N {
                phi[i][j] = l.phi[i * N + j];
                cphi[j] += out_scale * l.c[i] * l.phi[i * N + j];
            }
            ga[i] = l.gamma_a[i];
            gb[i] = l.gamma_b[i];
            cga += out_scale * l.c[i] * l.gamma_a[i];
            cgb += out_scale * l.c[i] * l.gamma_b[i];
        }
        LtiFixed {
            phi,
            ga,
            gb,
            cphi,
            cga,
            cgb,
            s: [0.0; N],
            out: 0.0,
            u0,
            line: DelayLine::new(if DELAY { l.delay_samples } else { 0 }, 0.0),
        }
    }
}

impl<const N: usize, const DELAY: bool> Plant for LtiFixed<N, DELAY> {
    #[inline(always)]
    fn output(&self) -> f64 {
        self.out
    }
    #[inline(always)]
    fn step(&mut self, x: f64, d_in: f64) {
        // Deviation input; for the undelayed plant the subtraction of u0 and the disturbance
        // are folded into an offset so that x enters through a single multiply-add.
        let (xa, xb, off) = if DELAY {
            let (a, b) = self.line.push(x + d_in - self.u0);
            (a, b, 0.0)
        } else {
            (0.0, x, d_in - self.u0)
        };
        let mut ns = [0.0; N];
        for (i, nsi) in ns.iter_mut().enumerate() {
            let mut acc = self.gb[i] * off;
            if DELAY {
                acc += self.ga[i] * xa;
            }
            for j in 0..N {
                acc += self.phi[i][j] * self.s[j];
            }
            *nsi = acc + self.gb[i] * xb;
        }
        let mut o = self.cgb * off;
        if DELAY {
            o += self.cga * xa;
        }
        for j in 0..N {
            o += self.cphi[j] * self.s[j];
        }
        self.s = ns;
        self.out = o + self.cgb * xb;
    }
}

/// LTI plant of any order (heap vectors allocated once, none per step).
#[derive(Debug, Clone)]
pub struct LtiDyn {
    n: usize,
    phi: Vec<f64>,
    ga: Vec<f64>,
    gb: Vec<f64>,
    c: Vec<f64>,
    s: Vec<f64>,
    tmp: Vec<f64>,
    u0: f64,
    line: DelayLine,
}

impl LtiDyn {
    /// Build from a discretised model, at rest at `u0`, output scaled by `out_scale`.
    pub fn new(l: &Lti, u0: f64, out_scale: f64) -> Self {
        LtiDyn {
            n: l.n,
            phi: l.phi.clone(),
            ga: l.gamma_a.clone(),
            gb: l.gamma_b.clone(),
            c: l.c.iter().map(|c| c * out_scale).collect(),
            s: vec![0.0; l.n],
            tmp: vec![0.0; l.n],
            u0,
            line: DelayLine::new(l.delay_samples, 0.0),
        }
    }
}

impl Plant for LtiDyn {
    fn output(&self) -> f64 {
        self.c.iter().zip(&self.s).map(|(c, s)| c * s).sum()
    }
    fn step(&mut self, x: f64, d_in: f64) {
        let (xa, xb) = self.line.push(x + d_in - self.u0);
        let n = self.n;
        for (i, t) in self.tmp.iter_mut().enumerate() {
            let row = &self.phi[i * n..(i + 1) * n];
            *t = self.ga[i] * xa
                + self.gb[i] * xb
                + row.iter().zip(&self.s).map(|(p, s)| p * s).sum::<f64>();
        }
        std::mem::swap(&mut self.s, &mut self.tmp);
    }
}

/// Parameters of Luyben's jacketed CSTR (paper Table 4), with the level P controller
/// `F = Fs - Kv (Vs - V)` and the coolant valve mapping `Fj = coolant_span * stem / 100`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CstrParams {
    /// Steady holdup (ft3).
    pub vs: f64,
    /// Jacket volume (ft3).
    pub vj: f64,
    /// Steady concentration (mol/ft3).
    pub cas: f64,
    /// Feed concentration (mol/ft3).
    pub ca0: f64,
    /// Feed temperature (°R).
    pub t0: f64,
    /// Steady reactor temperature (°R).
    pub ts: f64,
    /// Coolant inlet temperature (°R).
    pub tj0: f64,
    /// Steady jacket temperature (°R).
    pub tjs: f64,
    /// Feed flow (ft3/h).
    pub f0: f64,
    /// Steady coolant flow (ft3/h).
    pub fjs: f64,
    /// Activation energy (Btu/mol).
    pub e: f64,
    /// Pre-exponential factor (1/h).
    pub k0: f64,
    /// Heat of reaction -dH (Btu/mol).
    pub neg_dh: f64,
    /// Gas constant (Btu/mol/°R).
    pub r: f64,
    /// Heat transfer coefficient (Btu/h/ft2/°R).
    pub u: f64,
    /// Area (ft2).
    pub area: f64,
    /// Reactor heat capacity (Btu/lbm/°R).
    pub cp: f64,
    /// Coolant heat capacity (Btu/lbm/°R).
    pub cj: f64,
    /// Coolant density (lbm/ft3).
    pub rhoj: f64,
    /// Reactor density (lbm/ft3).
    pub rho: f64,
    /// Level controller gain (1/h).
    pub kv: f64,
    /// Coolant flow at 100% stem (ft3/h).
    pub coolant_span: f64,
    /// RK4 sub-steps per sample.
    pub substeps: u32,
    /// Sampling time in hours.
    pub dt_h: f64,
}

impl CstrParams {
    /// Table 4 of the paper (Luyben's values), span 100 ft3/h, Kv = 10, 10 sub-steps, h = 0.01 h.
    pub fn luyben() -> Self {
        CstrParams {
            vs: 48.0,
            vj: 3.85,
            cas: 0.245,
            ca0: 0.5,
            t0: 530.0,
            ts: 600.0,
            tj0: 530.0,
            tjs: 594.6,
            f0: 40.0,
            fjs: 49.9,
            e: 30000.0,
            k0: 7.08e10,
            neg_dh: 30000.0,
            r: 1.99,
            u: 150.0,
            area: 250.0,
            cp: 0.75,
            cj: 1.0,
            rhoj: 62.3,
            rho: 50.0,
            kv: 10.0,
            coolant_span: 100.0,
            substeps: 10,
            dt_h: 0.01,
        }
    }

    /// Right-hand side of eqs 5-8 for state `[V, CA, T, Tj]` and coolant flow `fj` (ft3/h).
    #[inline]
    pub fn rhs(&self, s: &[f64; 4], fj: f64) -> [f64; 4] {
        let [v, ca, t, tj] = *s;
        let f = (self.f0 - self.kv * (self.vs - v)).max(0.0);
        let ra = ca * self.k0 * (-self.e / (self.r * t)).exp();
        let q = self.u * self.area * (t - tj);
        [
            self.f0 - f,
            self.f0 / v * (self.ca0 - ca) - ra,
            self.f0 / v * (self.t0 - t) + ra * self.neg_dh / (self.rho * self.cp)
                - q / (v * self.rho * self.cp),
            fj / self.vj * (self.tj0 - tj) + q / (self.vj * self.rhoj * self.cj),
        ]
    }
}

/// The CSTR as a sampled plant; output is the reactor temperature deviation `T - Ts` (°R).
#[derive(Debug, Clone)]
pub struct Cstr {
    p: CstrParams,
    s: [f64; 4],
    scale: f64,
}

impl Cstr {
    /// Start at the nominal steady state of Table 4; output scaled by `out_scale`.
    pub fn new(p: &CstrParams, out_scale: f64) -> Self {
        Cstr {
            p: *p,
            s: [p.vs, p.cas, p.ts, p.tjs],
            scale: out_scale,
        }
    }
    /// Current state `[V, CA, T, Tj]`.
    pub fn state(&self) -> [f64; 4] {
        self.s
    }
}

impl Plant for Cstr {
    #[inline]
    fn output(&self) -> f64 {
        self.scale * (self.s[2] - self.p.ts)
    }
    fn step(&mut self, x: f64, d_in: f64) {
        let fj = (self.p.coolant_span * (x + d_in) / 100.0).max(0.0);
        let n = self.p.substeps;
        let dt = self.p.dt_h / n as f64;
        let add = |a: &[f64; 4], b: &[f64; 4], k: f64| {
            [
                a[0] + k * b[0],
                a[1] + k * b[1],
                a[2] + k * b[2],
                a[3] + k * b[3],
            ]
        };
        for _ in 0..n {
            let s = self.s;
            let k1 = self.p.rhs(&s, fj);
            let k2 = self.p.rhs(&add(&s, &k1, dt / 2.0), fj);
            let k3 = self.p.rhs(&add(&s, &k2, dt / 2.0), fj);
            let k4 = self.p.rhs(&add(&s, &k3, dt), fj);
            for i in 0..4 {
                self.s[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
}
