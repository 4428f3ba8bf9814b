//! Valve stiction models: each maps the compensated controller output `u` (% of span) to the
//! stem position `x` (% of span), one sample at a time.

use crate::problem::{PhysicalValveParams, ValveConfig};
use crate::sim::process::Replicated;

/// A valve the rollout can step (static dispatch).
pub trait Valve {
    /// New stem position for input `u` at this sample.
    fn step(&mut self, u: f64) -> f64;
    /// Current stem position.
    fn position(&self) -> f64;
}

/// `K` valves of one model and one set of parameters stepped in lockstep (the rollout's
/// lanes, one per knocker setting); each lane follows the lone valve's update exactly.
pub trait LaneValve<const K: usize>: Clone + Send + Sync + 'static {
    /// Whether batches run this valve in lanes (see [`crate::sim::process::LanePlant::LANES_PAY`]).
    const LANES_PAY: bool = true;
    /// The same valve with `M` lanes.
    type Wide<const M: usize>: LaneValve<M>;
    /// `M` lanes, each a copy of lane 0's current state.
    fn widen<const M: usize>(&self) -> Self::Wide<M>;
    /// New stem position of every lane for its input `u[l]`.
    fn step(&mut self, u: &[f64; K]) -> [f64; K];
}

impl<V: Valve + Clone + Send + Sync + 'static, const K: usize> LaneValve<K> for Replicated<V, K> {
    // See `Replicated`'s `LanePlant` impl: lanes only where measured to pay.
    const LANES_PAY: bool = false;
    type Wide<const M: usize> = Replicated<V, M>;
    fn widen<const M: usize>(&self) -> Replicated<V, M> {
        Replicated(std::array::from_fn(|_| self.0[0].clone()))
    }
    #[inline(always)]
    fn step(&mut self, u: &[f64; K]) -> [f64; K] {
        std::array::from_fn(|l| self.0[l].step(u[l]))
    }
}

/// No stiction (`K` lanes; `LinearValve` alone is one).
#[derive(Debug, Clone)]
pub struct LinearValve<const K: usize = 1> {
    x: [f64; K],
}

impl LinearValve {
    /// At position `x0`.
    pub fn new(x0: f64) -> Self {
        LinearValve { x: [x0] }
    }
}

impl Valve for LinearValve {
    #[inline(always)]
    fn step(&mut self, u: f64) -> f64 {
        LaneValve::step(self, &[u])[0]
    }
    fn position(&self) -> f64 {
        self.x[0]
    }
}

impl<const K: usize> LaneValve<K> for LinearValve<K> {
    type Wide<const M: usize> = LinearValve<M>;
    fn widen<const M: usize>(&self) -> LinearValve<M> {
        LinearValve { x: [self.x[0]; M] }
    }
    #[inline(always)]
    fn step(&mut self, u: &[f64; K]) -> [f64; K] {
        self.x = *u;
        *u
    }
}

/// Eq 1, the one update every eq 1 stem in the crate uses (the simulator's
/// [`OneParameter`] and [`TimeVarying`] valves, the estimators' stem reconstruction
/// `crate::estimate::hammerstein::stem_from`, and tune's fits through it): the stem `x`
/// holds while the controller output `u` is within the band `d` of it, else jumps to `u`.
///
/// ```
/// use knockopt::sim::valve::eq1;
/// assert_eq!(eq1(50.0, 51.0, 2.0), 50.0); // inside the band: stuck
/// assert_eq!(eq1(50.0, 52.0, 2.0), 50.0); // on its edge: still stuck
/// assert_eq!(eq1(50.0, 52.5, 2.0), 52.5); // outside: slips to u
/// ```
#[inline(always)]
pub fn eq1(x: f64, u: f64, d: f64) -> f64 {
    // Branch-free select: the stem jumps to u only outside the band.
    if (u - x).abs() <= d { x } else { u }
}

/// [`eq1`] (the same value, bit for bit), written for the lone rollout (`branch`, a constant
/// where inlined) as a branch the CPU predicts (stuck, the usual sample): the next sample
/// then starts from the held stem without waiting for the band test, which takes the valve
/// off the sample-to-sample dependency chain except where the stem slips. Lanes keep the
/// branch-free select, which vectorises. Measured on the lone rollout (`cargo bench --bench
/// rollout`, README "Speed").
#[inline(always)]
pub(crate) fn eq1_on(branch: bool, x: f64, u: f64, d: f64) -> f64 {
    if branch {
        if (u - x).abs() <= d {
            x
        } else {
            std::hint::cold_path();
            u
        }
    } else {
        eq1(x, u, d)
    }
}

/// Eq 1: `x_t = x_{t-1}` if `|u_t - x_{t-1}| <= d`, else `u_t` ([`eq1`]); `K` lanes with
/// one band (`OneParameter` alone is one).
#[derive(Debug, Clone)]
pub struct OneParameter<const K: usize = 1> {
    d: f64,
    x: [f64; K],
}

impl OneParameter {
    /// Band `d` (%), stem at `x0`.
    pub fn new(d: f64, x0: f64) -> Self {
        OneParameter { d, x: [x0] }
    }
}

impl Valve for OneParameter {
    #[inline(always)]
    fn step(&mut self, u: f64) -> f64 {
        LaneValve::step(self, &[u])[0]
    }
    fn position(&self) -> f64 {
        self.x[0]
    }
}

impl<const K: usize> LaneValve<K> for OneParameter<K> {
    type Wide<const M: usize> = OneParameter<M>;
    fn widen<const M: usize>(&self) -> OneParameter<M> {
        OneParameter {
            d: self.d,
            x: [self.x[0]; M],
        }
    }
    // Lane loops index several per-lane arrays in step: an index reads best.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn step(&mut self, u: &[f64; K]) -> [f64; K] {
        for l in 0..K {
            self.x[l] = eq1_on(K == 1, self.x[l], u[l], self.d);
        }
        self.x
    }
}

/// Eq 4 (asymmetric): the stem holds while `u - x <= d_up` **and** `x - u <= d_down`.
///
/// The paper prints "or" between the two conditions; read literally the stem could never
/// move (one of the two differences is always negative), so we read it as "and": the stem
/// moves up when `u` exceeds `x` by more than `d_up`, down when `u` is below `x` by more
/// than `d_down`.
#[derive(Debug, Clone)]
pub struct Asymmetric {
    d_up: f64,
    d_down: f64,
    x: f64,
}

impl Asymmetric {
    /// Bands and initial position.
    pub fn new(d_up: f64, d_down: f64, x0: f64) -> Self {
        Asymmetric {
            d_up,
            d_down,
            x: x0,
        }
    }
}

impl Valve for Asymmetric {
    #[inline(always)]
    fn step(&mut self, u: f64) -> f64 {
        let hold = (u - self.x) <= self.d_up && (self.x - u) <= self.d_down;
        self.x = if hold { self.x } else { u };
        self.x
    }
    fn position(&self) -> f64 {
        self.x
    }
}

/// Eq 1 as a sampled OP shows it: the stem holds while `|u - x| <= d - delta`, and a slip
/// moves it by at least `d`, to `max(x + d, u - delta)` upward (`min(x - d, u + delta)`
/// downward). A historian keeps every few samples of a controller output that carries
/// the PV's noise; the stem slips on an excursion between the kept samples, at a kept OP
/// about `delta` short of the band, and lands `d` from where it stuck, not at the kept OP.
/// `delta = 0` is eq 1 exactly. An estimation model (`estimate::one_step`), not a
/// simulated valve.
#[derive(Debug, Clone)]
pub struct SampledEq1 {
    d: f64,
    delta: f64,
    x: f64,
}

impl SampledEq1 {
    /// Band `d`, shortfall `delta` (`0 <= delta < d`) and initial position.
    pub fn new(d: f64, delta: f64, x0: f64) -> Self {
        SampledEq1 { d, delta, x: x0 }
    }
}

impl Valve for SampledEq1 {
    #[inline(always)]
    fn step(&mut self, u: f64) -> f64 {
        let reach = self.d - self.delta;
        if u - self.x > reach {
            self.x = (self.x + self.d).max(u - self.delta);
        } else if self.x - u > reach {
            self.x = (self.x - self.d).min(u + self.delta);
        }
        self.x
    }
    fn position(&self) -> f64 {
        self.x
    }
}

impl Holds for SampledEq1 {
    #[inline(always)]
    fn holds_within(&self, lo: f64, hi: f64) -> bool {
        let reach = self.d - self.delta;
        hi - self.x <= reach && self.x - lo <= reach
    }
    #[inline(always)]
    fn hold_through(&mut self, _u_last: f64) {}
}

fn interp(points: &[[f64; 2]], t: f64) -> f64 {
    if t <= points[0][0] {
        return points[0][1];
    }
    for w in points.windows(2) {
        if t <= w[1][0] {
            let f = (t - w[0][0]) / (w[1][0] - w[0][0]);
            return w[0][1] + f * (w[1][1] - w[0][1]);
        }
    }
    points[points.len() - 1][1]
}

/// Eq 1 with a band that follows a time schedule (piecewise linear, held outside), drifts
/// linearly in time, or depends on the stem position (wear along the stroke):
/// `d = max(0, base + drift * t)` where `base` is the stroke profile at the current stem
/// position, else the schedule at time `t`, else `d0`.
#[derive(Debug, Clone)]
pub struct TimeVarying {
    d0: f64,
    drift: f64,
    schedule: Vec<[f64; 2]>,
    stroke: Vec<[f64; 2]>,
    h: f64,
    k: u64,
    x: f64,
}

impl TimeVarying {
    /// From the configuration, sampling time `h`, stem at `x0`.
    pub fn new(
        d0: f64,
        drift: f64,
        schedule: &[[f64; 2]],
        stroke: &[[f64; 2]],
        h: f64,
        x0: f64,
    ) -> Self {
        TimeVarying {
            d0,
            drift,
            schedule: schedule.to_vec(),
            stroke: stroke.to_vec(),
            h,
            k: 0,
            x: x0,
        }
    }

    /// Band at sample `k` with stem at `x`.
    pub fn band(&self, k: u64, x: f64) -> f64 {
        let t = k as f64 * self.h;
        let base = if !self.stroke.is_empty() {
            interp(&self.stroke, x)
        } else if !self.schedule.is_empty() {
            interp(&self.schedule, t)
        } else {
            self.d0
        };
        (base + self.drift * t).max(0.0)
    }
}

impl Valve for TimeVarying {
    #[inline]
    fn step(&mut self, u: f64) -> f64 {
        let d = self.band(self.k, self.x);
        self.k += 1;
        self.x = eq1(self.x, u, d);
        self.x
    }
    fn position(&self) -> f64 {
        self.x
    }
}

/// Kano et al. (2004) data-driven model with `S` (deadband + stickband) and `J` (slip jump).
///
/// While moving, `x = u - dir (S - J)/2`. The valve stops when the input reverses or holds
/// (`u_s` = the input at the stop). A stopped valve moves again in the same direction when
/// `dir (u - u_s) > J` (stickband only), or in the opposite direction when
/// `-dir (u - u_s) > S` (deadband plus stickband); at the start (no direction yet) it needs
/// `|u - u_s| > S`. The stem is kept within `[lo, hi]`.
#[derive(Debug, Clone)]
pub struct Kano {
    s: f64,
    j: f64,
    x: f64,
    us: f64,
    u_prev: f64,
    dir: f64,
    stopped: bool,
    lo: f64,
    hi: f64,
}

impl Kano {
    /// Parameters, initial position (also the initial input) and stem limits.
    pub fn new(s: f64, j: f64, x0: f64, lo: f64, hi: f64) -> Self {
        Kano {
            s,
            j,
            x: x0,
            us: x0,
            u_prev: x0,
            dir: 0.0,
            stopped: true,
            lo,
            hi,
        }
    }
}

impl Kano {
    /// Stopped at the input `us` after moving in direction `dir` (+1 up, -1 down): the stem
    /// sits at `us - dir (S - J)/2`. For fits to recorded data, where the valve is found
    /// mid-cycle rather than at rest.
    pub(crate) fn stopped_after(s: f64, j: f64, us: f64, dir: f64, lo: f64, hi: f64) -> Self {
        let dir = dir.signum();
        Kano {
            s,
            j,
            x: (us - dir * (s - j) / 2.0).clamp(lo, hi),
            us,
            u_prev: us,
            dir,
            stopped: true,
            lo,
            hi,
        }
    }
}

/// Valves whose holding through a range of inputs can be decided from the range's ends
/// (for stems of recorded OP computed block by block, `estimate::hammerstein`).
pub trait Holds: Valve {
    /// Whether the stem stays where it is for every input in `[lo, hi]` (the comparisons
    /// of [`Valve::step`] at the interval's ends, so exactly as stepping would decide).
    fn holds_within(&self, lo: f64, hi: f64) -> bool;
    /// The state after inputs that [`Self::holds_within`] says leave the stem in place,
    /// the last of them `u_last`.
    fn hold_through(&mut self, u_last: f64);
}

impl Holds for Asymmetric {
    #[inline(always)]
    fn holds_within(&self, lo: f64, hi: f64) -> bool {
        hi - self.x <= self.d_up && self.x - lo <= self.d_down
    }
    #[inline(always)]
    fn hold_through(&mut self, _u_last: f64) {}
}

impl Holds for Kano {
    /// Only a stopped valve holds.
    #[inline]
    fn holds_within(&self, lo: f64, hi: f64) -> bool {
        if !self.stopped {
            return false;
        }
        let (up, down) = if self.dir == 0.0 {
            (self.s, self.s)
        } else if self.dir > 0.0 {
            (self.j, self.s)
        } else {
            (self.s, self.j)
        };
        hi - self.us <= up && self.us - lo <= down
    }

    /// Only the remembered previous input changes.
    #[inline]
    fn hold_through(&mut self, u_last: f64) {
        self.x = self.x.clamp(self.lo, self.hi);
        self.u_prev = u_last;
    }
}

impl Valve for Kano {
    #[inline]
    fn step(&mut self, u: f64) -> f64 {
        let half = (self.s - self.j) / 2.0;
        if !self.stopped {
            let du = u - self.u_prev;
            if du * self.dir > 0.0 {
                self.x = u - self.dir * half;
            } else {
                self.stopped = true;
                self.us = self.u_prev;
            }
        }
        if self.stopped {
            let diff = u - self.us;
            let go = if self.dir == 0.0 {
                if diff.abs() > self.s {
                    self.dir = diff.signum();
                    true
                } else {
                    false
                }
            } else if self.dir * diff > self.j {
                true
            } else if -self.dir * diff > self.s {
                self.dir = -self.dir;
                true
            } else {
                false
            };
            if go {
                self.stopped = false;
                self.x = u - self.dir * half;
            }
        }
        self.x = self.x.clamp(self.lo, self.hi);
        self.u_prev = u;
        self.x
    }
    fn position(&self) -> f64 {
        self.x
    }
}

/// Eqs 2-3: `m x'' = Sa u - k x - F - Fv v`, with the friction force `F` of the Stribeck
/// model while moving and the static law while stuck (`v = 0`): the stem stays stuck while
/// the net applied force `|Sa u - k x| < Fs`, and breaks away in the direction of that force
/// otherwise. Integrated with semi-implicit Euler on `substeps` sub-steps per sample; a
/// velocity that would change sign within a sub-step is set to zero (the stem sticks), so
/// kinetic friction never reverses the motion by itself and stick/slip transitions are
/// resolved to one sub-step. The stem is kept within `[lo, hi]` (end stops, velocity zeroed).
#[derive(Debug, Clone)]
pub struct Physical {
    p: PhysicalValveParams,
    dt: f64,
    x: f64,
    v: f64,
    lo: f64,
    hi: f64,
}

impl Physical {
    /// Parameters, sub-step length in seconds (`h * unit / substeps`), stem at `x0` at rest.
    pub fn new(p: PhysicalValveParams, sample_seconds: f64, x0: f64, lo: f64, hi: f64) -> Self {
        Physical {
            p,
            dt: sample_seconds / p.substeps as f64,
            x: x0,
            v: 0.0,
            lo,
            hi,
        }
    }
    /// Current stem velocity (% / s).
    pub fn velocity(&self) -> f64 {
        self.v
    }
    #[inline(always)]
    fn friction(&self, v: f64) -> f64 {
        let p = &self.p;
        let r = v.abs() / p.vs;
        // delta = 2 (the usual Stribeck exponent) without the cost of powf.
        let rd = if p.delta == 2.0 {
            r * r
        } else {
            r.powf(p.delta)
        };
        let st = (p.fs - p.fc) * (-rd).exp();
        (p.fc + st) * v.signum()
    }
}

impl Valve for Physical {
    fn step(&mut self, u: f64) -> f64 {
        let p = self.p;
        let inv_m = 1.0 / p.m;
        let dt = self.dt;
        let fa = p.sa * u;
        for _ in 0..p.substeps {
            let fe = fa - p.k * self.x;
            if self.v == 0.0 {
                if fe.abs() < p.fs {
                    continue; // stuck: static friction balances the net force
                }
                // Break-away: friction at v = 0+ is Fs opposing the motion.
                let acc = (fe - p.fs * fe.signum()) * inv_m;
                self.v = acc * dt;
            } else {
                let acc = (fe - self.friction(self.v) - p.fv * self.v) * inv_m;
                let nv = self.v + acc * dt;
                self.v = if nv * self.v < 0.0 { 0.0 } else { nv };
            }
            self.x += self.v * dt;
            if self.x < self.lo || self.x > self.hi {
                self.x = self.x.clamp(self.lo, self.hi);
                self.v = 0.0;
            }
        }
        self.x
    }
    fn position(&self) -> f64 {
        self.x
    }
}

/// Steady stem position of the physical valve for input `u` with no friction: `Sa u / k`.
pub(crate) fn physical_static_position(p: &PhysicalValveParams, u: f64) -> f64 {
    p.sa * u / p.k
}

/// Build the stateful valve for a configuration (used by tests and tools that step a valve
/// directly; the rollout builds its own statically typed valve).
#[derive(Debug, Clone)]
pub enum AnyValve {
    /// Linear.
    Linear(LinearValve),
    /// Eq 1.
    OneParameter(OneParameter),
    /// Eq 4.
    Asymmetric(Asymmetric),
    /// Varying band.
    TimeVarying(TimeVarying),
    /// Kano.
    Kano(Kano),
    /// Physical.
    Physical(Physical),
}

impl AnyValve {
    /// Build from configuration; `h_seconds` is the sampling time in seconds.
    pub fn new(cfg: &ValveConfig, h: f64, h_seconds: f64, x0: f64, lo: f64, hi: f64) -> Self {
        match cfg {
            ValveConfig::Linear => AnyValve::Linear(LinearValve::new(x0)),
            ValveConfig::OneParameter { d } => AnyValve::OneParameter(OneParameter::new(*d, x0)),
            ValveConfig::Asymmetric { d_up, d_down } => {
                AnyValve::Asymmetric(Asymmetric::new(*d_up, *d_down, x0))
            }
            ValveConfig::TimeVarying {
                d0,
                drift,
                schedule,
                stroke,
            } => AnyValve::TimeVarying(TimeVarying::new(*d0, *drift, schedule, stroke, h, x0)),
            ValveConfig::Kano { s, j } => AnyValve::Kano(Kano::new(*s, *j, x0, lo, hi)),
            ValveConfig::Physical(p) => {
                AnyValve::Physical(Physical::new(*p, h_seconds, x0, lo, hi))
            }
        }
    }
}

impl Valve for AnyValve {
    fn step(&mut self, u: f64) -> f64 {
        match self {
            AnyValve::Linear(v) => Valve::step(v, u),
            AnyValve::OneParameter(v) => Valve::step(v, u),
            AnyValve::Asymmetric(v) => Valve::step(v, u),
            AnyValve::TimeVarying(v) => Valve::step(v, u),
            AnyValve::Kano(v) => Valve::step(v, u),
            AnyValve::Physical(v) => Valve::step(v, u),
        }
    }
    fn position(&self) -> f64 {
        match self {
            AnyValve::Linear(v) => v.position(),
            AnyValve::OneParameter(v) => v.position(),
            AnyValve::Asymmetric(v) => v.position(),
            AnyValve::TimeVarying(v) => v.position(),
            AnyValve::Kano(v) => v.position(),
            AnyValve::Physical(v) => v.position(),
        }
    }
}
