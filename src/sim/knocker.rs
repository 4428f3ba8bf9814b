//! Hägglund's knocker: every `hk` samples a pulse of amplitude `a` and width `tau` samples
//! is added to the PI output, in the direction of change of the control signal.

use crate::problem::KnockerSetting;

/// Capacity of the slope history (the largest slope window).
pub const MAX_WINDOW: usize = 64;

/// Knocker state. The pulse sign is the sign of the least-squares slope of the last `L` PI
/// outputs, computed when a pulse starts and held for the whole pulse; when the slope is
/// exactly zero the last nonzero sign is kept, and before any nonzero slope has been seen the
/// sign is zero (no pulse: no direction is known yet).
///
/// `K` knockers with their own settings and histories step in lockstep (the rollout's lanes);
/// every lane follows the same arithmetic as a lone knocker, which is `Knocker<1>`.
#[derive(Debug, Clone)]
pub struct Knocker<const K: usize = 1> {
    a: [f64; K],
    tau: [u32; K],
    hk: [u32; K],
    window: usize,
    /// The least-squares weights `j - (L-1)/2`, `j = 0..L` (the rest unused), computed once.
    weights: [f64; MAX_WINDOW],
    /// `hist[slot][lane]`: one store per sample for all lanes.
    hist: [[f64; K]; MAX_WINDOW],
    idx: usize,
    phase: [u32; K],
    sign: [f64; K],
    last_sign: [f64; K],
}

impl Knocker {
    /// A knocker with `setting` and slope window `window` (2..=64), history filled with `u0`.
    pub fn new(setting: KnockerSetting, window: usize, u0: f64) -> Self {
        let window = window.clamp(2, MAX_WINDOW);
        let mid = (window as f64 - 1.0) / 2.0;
        Knocker {
            a: [setting.a],
            tau: [setting.tau],
            hk: [setting.hk],
            window,
            weights: std::array::from_fn(|j| j as f64 - mid),
            hist: [[u0]; MAX_WINDOW],
            idx: 0,
            phase: [0],
            sign: [0.0],
            last_sign: [0.0],
        }
    }

    /// Record the PI output of this sample (every sample, knocker on or off).
    #[inline(always)]
    pub fn push(&mut self, u: f64) {
        self.push_lanes(&[u]);
    }

    /// Least-squares slope numerator `sum (j - (L-1)/2) w_j` over the last `L` outputs
    /// (oldest `j = 0`); its sign is the slope's sign.
    pub fn slope_numerator(&self) -> f64 {
        self.slope_numerator_of(0)
    }

    /// Pulse to add at this sample (call once per sample while the knocker is on, after `push`).
    #[inline(always)]
    pub fn pulse(&mut self) -> f64 {
        self.pulse_lanes()[0]
    }
}

impl<const K: usize> Knocker<K> {
    /// `M` knockers with lane 0's recorded history and the given settings, each pulse
    /// train restarting (phase 0, no known sign): the state a fresh knocker has when it
    /// switches on.
    pub(crate) fn widen<const M: usize>(&self, settings: &[KnockerSetting; M]) -> Knocker<M> {
        let mut hist = [[0.0; M]; MAX_WINDOW];
        for (h, mine) in hist.iter_mut().zip(&self.hist) {
            *h = [mine[0]; M];
        }
        Knocker {
            a: settings.map(|s| s.a),
            tau: settings.map(|s| s.tau),
            hk: settings.map(|s| s.hk),
            window: self.window,
            weights: self.weights,
            hist,
            idx: self.idx,
            phase: [0; M],
            sign: [0.0; M],
            last_sign: [0.0; M],
        }
    }

    /// Record every lane's PI output of this sample.
    #[inline(always)]
    pub(crate) fn push_lanes(&mut self, u: &[f64; K]) {
        self.hist[self.idx % MAX_WINDOW] = *u;
        self.idx = self.idx.wrapping_add(1);
    }

    /// [`Knocker::slope_numerator`] of lane `l`.
    #[inline(always)]
    fn slope_numerator_of(&self, l: usize) -> f64 {
        let n = self.window;
        let mut acc = 0.0;
        for (j, &c) in self.weights[..n].iter().enumerate() {
            let w = self.hist[self.idx.wrapping_sub(n).wrapping_add(j) % MAX_WINDOW][l];
            acc += c * w;
        }
        acc
    }

    /// Every lane's pulse at this sample (after `push_lanes`).
    // Lane loops index several per-lane arrays in step: an index reads best.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    pub(crate) fn pulse_lanes(&mut self) -> [f64; K] {
        let starts = self.at_period_start();
        if starts.iter().any(|&s| s) {
            for (l, &s) in starts.iter().enumerate() {
                if s {
                    let slope = self.slope_numerator_of(l);
                    if slope != 0.0 {
                        self.last_sign[l] = slope.signum();
                    }
                    self.sign[l] = self.last_sign[l];
                }
            }
        }
        let mut p = [0.0; K];
        for l in 0..K {
            p[l] = if self.phase[l] < self.tau[l] {
                self.a[l] * self.sign[l]
            } else {
                0.0
            };
            self.phase[l] += 1;
            if self.phase[l] == self.hk[l] {
                self.phase[l] = 0;
            }
        }
        p
    }

    /// Per lane, whether the next call to `pulse_lanes` starts a pulse period.
    #[inline(always)]
    pub(crate) fn at_period_start(&self) -> [bool; K] {
        self.phase.map(|p| p == 0)
    }
}
