//! Processes: LTI transfer functions discretised by exact zero-order hold (with exact
//! fractional dead time), and Luyben's jacketed exothermic CSTR integrated by RK4.
//!
//! Every plant follows the same sampled convention: at sample `k` the output `y_k` is read,
//! the controller and valve produce the stem position `x_k`, which is held over
//! `[k h, (k+1) h)` (zero-order hold) while the plant advances to `y_{k+1}`.

pub use crate::linear::{Lti, ZOH_NORM_MAX};
pub use crate::problem::CstrParams;

impl Lti {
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

/// `K` copies of a plant stepped in lockstep: the rollout's lanes, one per knocker setting,
/// all on the same scenario (the same input disturbance). Each lane follows the arithmetic
/// of the lone plant exactly, so a lane's trajectory is bit-identical to a scalar rollout's.
pub trait LanePlant<const K: usize>: Clone + Send + Sync + 'static {
    /// Whether batches run this plant in lanes (false: one rollout after another). Lanes
    /// are kept to the models measured to gain from them (`cargo bench --bench rollout`:
    /// the fixed-order LTI plant with eq 1 gains 2-2.7x; the physical valve and the CSTR,
    /// replicated, lost or gained nothing).
    const LANES_PAY: bool = true;
    /// The same plant with `M` lanes.
    type Wide<const M: usize>: LanePlant<M>;
    /// `M` lanes, each a copy of lane 0's current state.
    fn widen<const M: usize>(&self) -> Self::Wide<M>;
    /// Every lane's scaled output deviation (see [`Plant::output`]).
    fn output(&self) -> [f64; K];
    /// Advance every lane one sample with its stem position `x[l]` and the shared `d_in`.
    fn step(&mut self, x: &[f64; K], d_in: f64);
}

/// `K` independent copies of any plant or valve: lanes for the models with no vectorised
/// form (the general LTI plant, the CSTR, the valves with branching state), stepped one
/// after another within each sample.
#[derive(Debug, Clone)]
pub struct Replicated<T, const K: usize>(pub [T; K]);

impl<T: Clone> Replicated<T, 1> {
    /// One lane holding `t`.
    pub fn one(t: T) -> Self {
        Replicated([t])
    }
}

impl<P: Plant + Clone + Send + Sync + 'static, const K: usize> LanePlant<K> for Replicated<P, K> {
    // Lanes are kept to the models measured to gain from them (the fixed-order LTI plant
    // with eq 1 or the linear valve); replicated models run one rollout after another,
    // which also keeps their lane variants out of the build.
    const LANES_PAY: bool = false;
    type Wide<const M: usize> = Replicated<P, M>;
    fn widen<const M: usize>(&self) -> Replicated<P, M> {
        Replicated(std::array::from_fn(|_| self.0[0].clone()))
    }
    #[inline(always)]
    fn output(&self) -> [f64; K] {
        std::array::from_fn(|l| self.0[l].output())
    }
    #[inline(always)]
    fn step(&mut self, x: &[f64; K], d_in: f64) {
        for (p, &x) in self.0.iter_mut().zip(x) {
            p.step(x, d_in);
        }
    }
}

/// Power-of-two ring buffer of past stem positions for dead time (`K` lanes per slot).
#[derive(Debug, Clone)]
pub struct DelayLine<const K: usize = 1> {
    buf: Box<[[f64; K]]>,
    mask: usize,
    head: usize,
    n: usize,
}

impl DelayLine {
    /// A line delaying by `n` whole samples, filled with `init`.
    pub fn new(n: usize, init: f64) -> Self {
        let cap = (n + 2).next_power_of_two();
        DelayLine {
            buf: vec![[init]; cap].into_boxed_slice(),
            mask: cap - 1,
            head: 0,
            n,
        }
    }
    /// Push `x_k` and return `(x_{k-N-1}, x_{k-N})`.
    #[inline(always)]
    pub fn push(&mut self, x: f64) -> (f64, f64) {
        let (a, b) = self.push_lanes(&[x]);
        (a[0], b[0])
    }
}

impl<const K: usize> DelayLine<K> {
    /// `M` lanes, each holding lane 0's history.
    fn widen<const M: usize>(&self) -> DelayLine<M> {
        DelayLine {
            buf: self.buf.iter().map(|s| [s[0]; M]).collect(),
            mask: self.mask,
            head: self.head,
            n: self.n,
        }
    }
    /// Push every lane's `x_k` and return `(x_{k-N-1}, x_{k-N})` per lane.
    #[inline(always)]
    fn push_lanes(&mut self, x: &[f64; K]) -> ([f64; K], [f64; K]) {
        self.head = self.head.wrapping_add(1);
        let m = self.mask;
        self.buf[self.head & m] = *x;
        let xb = self.buf[self.head.wrapping_sub(self.n) & m];
        let xa = self.buf[self.head.wrapping_sub(self.n + 1) & m];
        (xa, xb)
    }
}

/// Fixed-order LTI plant (orders 1..=4 in the hot loop), optional dead time, `K` lanes
/// (`K = 1`: the lone plant).
///
/// Besides the state it keeps the (scaled) output of the next sample, computed from the
/// row `C Phi` and the scalars `C Gamma`, so that the new stem position reaches the output
/// through one multiply-add.
#[derive(Debug, Clone)]
pub struct LtiFixed<const N: usize, const DELAY: bool, const K: usize = 1> {
    phi: [[f64; N]; N],
    ga: [f64; N],
    gb: [f64; N],
    cphi: [f64; N],
    cga: f64,
    cgb: f64,
    /// `s[i][lane]`.
    s: [[f64; K]; N],
    out: [f64; K],
    u0: f64,
    line: DelayLine<K>,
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
            s: [[0.0]; N],
            out: [0.0],
            u0,
            line: DelayLine::new(if DELAY { l.delay_samples } else { 0 }, 0.0),
        }
    }
}

impl<const N: usize, const DELAY: bool> Plant for LtiFixed<N, DELAY> {
    #[inline(always)]
    fn output(&self) -> f64 {
        self.out[0]
    }
    #[inline(always)]
    fn step(&mut self, x: f64, d_in: f64) {
        LanePlant::step(self, &[x], d_in);
    }
}

impl<const N: usize, const DELAY: bool, const K: usize> LanePlant<K> for LtiFixed<N, DELAY, K> {
    type Wide<const M: usize> = LtiFixed<N, DELAY, M>;
    fn widen<const M: usize>(&self) -> LtiFixed<N, DELAY, M> {
        LtiFixed {
            phi: self.phi,
            ga: self.ga,
            gb: self.gb,
            cphi: self.cphi,
            cga: self.cga,
            cgb: self.cgb,
            s: self.s.map(|si| [si[0]; M]),
            out: [self.out[0]; M],
            u0: self.u0,
            line: self.line.widen(),
        }
    }
    #[inline(always)]
    fn output(&self) -> [f64; K] {
        self.out
    }
    // Lane loops index several per-lane arrays in step: an index reads best.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn step(&mut self, x: &[f64; K], d_in: f64) {
        // Deviation input; for the undelayed plant the subtraction of u0 and the disturbance
        // are folded into an offset so that x enters through a single multiply-add.
        let (xa, xb, off) = if DELAY {
            let mut dev = [0.0; K];
            for l in 0..K {
                dev[l] = x[l] + d_in - self.u0;
            }
            let (a, b) = self.line.push_lanes(&dev);
            (a, b, 0.0)
        } else {
            ([0.0; K], *x, d_in - self.u0)
        };
        let mut ns = [[0.0; K]; N];
        for (i, nsi) in ns.iter_mut().enumerate() {
            for l in 0..K {
                let mut acc = self.gb[i] * off;
                if DELAY {
                    acc += self.ga[i] * xa[l];
                }
                for j in 0..N {
                    acc += self.phi[i][j] * self.s[j][l];
                }
                nsi[l] = acc + self.gb[i] * xb[l];
            }
        }
        for l in 0..K {
            let mut o = self.cgb * off;
            if DELAY {
                o += self.cga * xa[l];
            }
            for j in 0..N {
                o += self.cphi[j] * self.s[j][l];
            }
            self.out[l] = o + self.cgb * xb[l];
        }
        self.s = ns;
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

impl CstrParams {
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
