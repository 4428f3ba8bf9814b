//! Hägglund's knocker: every `hk` samples a pulse of amplitude `a` and width `tau` samples
//! is added to the PI output, in the direction of change of the control signal.

use crate::problem::KnockerSetting;

/// Capacity of the slope history (the largest slope window).
pub const MAX_WINDOW: usize = 64;

/// Knocker state. The pulse sign is the sign of the least-squares slope of the last `L` PI
/// outputs, computed when a pulse starts and held for the whole pulse; when the slope is
/// exactly zero the last nonzero sign is kept, and before any nonzero slope has been seen the
/// sign is zero (no pulse: no direction is known yet).
#[derive(Debug, Clone)]
pub struct Knocker {
    a: f64,
    tau: u32,
    hk: u32,
    window: usize,
    hist: [f64; MAX_WINDOW],
    idx: usize,
    phase: u32,
    sign: f64,
    last_sign: f64,
}

impl Knocker {
    /// A knocker with `setting` and slope window `window` (2..=64), history filled with `u0`.
    pub fn new(setting: KnockerSetting, window: usize, u0: f64) -> Self {
        Knocker {
            a: setting.a,
            tau: setting.tau,
            hk: setting.hk,
            window: window.clamp(2, MAX_WINDOW),
            hist: [u0; MAX_WINDOW],
            idx: 0,
            phase: 0,
            sign: 0.0,
            last_sign: 0.0,
        }
    }

    /// Change the setting, keeping the recorded history, with the pulse train restarting
    /// (phase 0, no known sign): the state a fresh knocker has when it switches on.
    pub(crate) fn reconfigure(&mut self, setting: KnockerSetting) {
        self.a = setting.a;
        self.tau = setting.tau;
        self.hk = setting.hk;
        self.phase = 0;
        self.sign = 0.0;
        self.last_sign = 0.0;
    }

    /// Record the PI output of this sample (every sample, knocker on or off).
    #[inline(always)]
    pub fn push(&mut self, u: f64) {
        self.hist[self.idx % MAX_WINDOW] = u;
        self.idx = self.idx.wrapping_add(1);
    }

    /// Least-squares slope numerator `sum (j - (L-1)/2) w_j` over the last `L` outputs
    /// (oldest `j = 0`); its sign is the slope's sign.
    pub fn slope_numerator(&self) -> f64 {
        let l = self.window;
        let mid = (l as f64 - 1.0) / 2.0;
        let mut acc = 0.0;
        for j in 0..l {
            let w = self.hist[self.idx.wrapping_sub(l).wrapping_add(j) % MAX_WINDOW];
            acc += (j as f64 - mid) * w;
        }
        acc
    }

    /// Pulse to add at this sample (call once per sample while the knocker is on, after `push`).
    #[inline(always)]
    pub fn pulse(&mut self) -> f64 {
        if self.phase == 0 {
            let s = self.slope_numerator();
            if s != 0.0 {
                self.last_sign = s.signum();
            }
            self.sign = self.last_sign;
        }
        let p = if self.phase < self.tau {
            self.a * self.sign
        } else {
            0.0
        };
        self.phase += 1;
        if self.phase == self.hk {
            self.phase = 0;
        }
        p
    }

    /// Whether the next call to `pulse` starts a pulse period.
    pub(crate) fn at_period_start(&self) -> bool {
        self.phase == 0
    }
}
