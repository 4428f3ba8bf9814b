//! PI controller, position form, with output limits, bias, action, anti-windup and the
//! integral discretised forward, backward or trapezoidally.

use super::clamp_on;
use crate::problem::{Action, AntiWindup, Integration, PiConfig};

/// PI state, position form, with `e = sp - pv` (reverse action) or `pv - sp` (direct
/// action) and the integral term `I` in % of span:
/// - forward (default): `v_k = bias + Kc e_k + I_{k-1}`, then `I_k = I_{k-1} + Kc (h/Ti) e_k`
///   (the output sees the errors up to `k - 1` in its integral);
/// - backward: `v_k = bias + Kc e_k + I_{k-1} + Kc (h/Ti) e_k`, `I_k` the same sum;
/// - trapezoidal: the increment is `Kc (h/Ti) (e_k + e_{k-1}) / 2`, in the output at once.
///
/// `u_k = clamp(v_k, op_min, op_max)`. Anti-windup: conditional integration drops the
/// increment while `v` is beyond a limit and the error pushes it further (for the backward
/// and trapezoidal forms the output is then formed without it); back-calculation adds
/// `(h/Tt)(u - v)` to `I`.
///
/// For speed the rollout feeds the controller `Kc e` split into a reference part
/// `kref = Kc sign (sp - y0 - disturbance - noise)` and the plant's scaled output
/// `w = Kc sign (pv_model - y0)`, so `Kc e = kref - w`.
///
/// `K` controllers with the same tuning step in lockstep (the rollout's lanes, one per
/// knocker setting); each lane's state follows the one law `Law::step`, so a lane is
/// bit-identical to a lone controller. `Pi` alone is `Pi<1>`.
#[derive(Debug, Clone)]
pub struct Pi<const K: usize = 1> {
    law: Law,
    integ: [f64; K],
    /// `Kc sign e` of the previous step.
    ke_prev: [f64; K],
}

/// The tuning and discretisation of a PI, resolved once (no branch per step on the form).
#[derive(Debug, Clone, Copy)]
struct Law {
    kcs: f64,
    bias: f64,
    lo: f64,
    hi: f64,
    back_calc: bool,
    h_tt: f64,
    /// The step's integral increment is `c_now Kc e_k + c_prev Kc e_{k-1}` (both `h/Ti` or
    /// `h/(2 Ti)`), in the output at once in the backward and trapezoidal forms and from the
    /// next step in the forward form.
    c_now: f64,
    c_prev: f64,
    /// The increment's share of this step's output: `c_now`, `c_prev` when it is in the
    /// output at once, 0 in the forward form.
    o_now: f64,
    o_prev: f64,
}

impl Law {
    /// One sample of one controller with integral `integ` and previous `Kc sign e` `ke_prev`.
    ///
    /// The plant output `w` is the sample-to-sample dependency chain's only input here, so
    /// the output is written to reach it in two operations: `v = (base + o_now kref +
    /// o_prev ke_prev) - w - o_now w`, the increment's share expanded. In the forward form
    /// (`o_now = o_prev = 0`) that is `v0 = base - w` exactly.
    ///
    /// `branch` (the lone rollout) takes the anti-windup test and the clamp as predicted
    /// branches, off the dependency chain (see [`clamp_on`]); lanes pass false for the
    /// vectorised selects. Both give the same value bit for bit.
    ///
    /// `back_calc` is `self.back_calc`, passed in so that the lanes test it once per sample
    /// rather than once per lane (which kept their loop from vectorising).
    #[inline(always)]
    fn step(
        &self,
        branch: bool,
        back_calc: bool,
        integ: &mut f64,
        ke_prev: &mut f64,
        kref: f64,
        w: f64,
    ) -> f64 {
        let ke = kref - w;
        let inc = self.c_now * ke + self.c_prev * *ke_prev;
        let base = self.bias + *integ + kref;
        let ahead = base + (self.o_now * kref + self.o_prev * *ke_prev);
        *ke_prev = ke;
        let v0 = base - w;
        let v = (ahead - w) - self.o_now * w;
        if back_calc {
            let u = clamp_on(branch, v, self.lo, self.hi);
            *integ += inc + self.h_tt * (u - v);
            u
        } else {
            // Winding: the increment is dropped, from the integral and from the output.
            // `&` and `|`, not `&&` and `||`: no branches, so the lanes vectorise.
            let wind = (v > self.hi) & (ke > 0.0) | (v < self.lo) & (ke < 0.0);
            if branch {
                if wind {
                    std::hint::cold_path();
                    // What the select form adds (a no-op unless `integ` were -0.0).
                    *integ += 0.0;
                    clamp_on(branch, v0, self.lo, self.hi)
                } else {
                    *integ += inc;
                    clamp_on(branch, v, self.lo, self.hi)
                }
            } else {
                *integ += if wind { 0.0 } else { inc };
                (if wind { v0 } else { v }).clamp(self.lo, self.hi)
            }
        }
    }
}

impl Pi {
    /// From configuration and sampling time; integral starts at zero.
    pub fn new(c: &PiConfig, h: f64) -> Self {
        let ki_h = c.ti.map_or(0.0, |ti| h / ti);
        Pi {
            law: Law {
                kcs: c.kc * action_sign(c.action),
                bias: c.bias,
                lo: c.op_min,
                hi: c.op_max,
                back_calc: c.anti_windup == AntiWindup::BackCalculation,
                h_tt: h / c.tt,
                c_now: match c.integration {
                    Integration::Trapezoidal => 0.5 * ki_h,
                    _ => ki_h,
                },
                c_prev: match c.integration {
                    Integration::Trapezoidal => 0.5 * ki_h,
                    _ => 0.0,
                },
                o_now: match c.integration {
                    Integration::Forward => 0.0,
                    Integration::Backward => ki_h,
                    Integration::Trapezoidal => 0.5 * ki_h,
                },
                o_prev: match c.integration {
                    Integration::Trapezoidal => 0.5 * ki_h,
                    _ => 0.0,
                },
            },
            integ: [0.0],
            ke_prev: [0.0],
        }
    }

    /// Controller output from `kref = Kc sign (sp - y0 - d - n)` and `w = Kc sign (y - y0)`.
    #[inline(always)]
    pub(crate) fn step_scaled(&mut self, kref: f64, w: f64) -> f64 {
        self.step_lanes(kref, &[w])[0]
    }

    /// Controller output for set point `sp` and measurement `y` (convenience form).
    pub fn step(&mut self, sp: f64, y: f64) -> f64 {
        self.step_scaled(self.law.kcs * sp, self.law.kcs * y)
    }

    /// Current integral term (% of span).
    pub fn integral(&self) -> f64 {
        self.integ[0]
    }
}

impl<const K: usize> Pi<K> {
    /// `Kc * sign(action)`: the scale the plant output is given.
    pub(crate) fn signed_gain(&self) -> f64 {
        self.law.kcs
    }

    /// `M` copies of lane 0's state.
    pub(crate) fn widen<const M: usize>(&self) -> Pi<M> {
        Pi {
            law: self.law,
            integ: [self.integ[0]; M],
            ke_prev: [self.ke_prev[0]; M],
        }
    }

    /// One sample of every lane: a shared reference `kref`, each lane's plant output `w`.
    #[inline(always)]
    pub(crate) fn step_lanes(&mut self, kref: f64, w: &[f64; K]) -> [f64; K] {
        // The scheme is tested once per sample, outside the lane loop, so that loop has no
        // branch and vectorises.
        if self.law.back_calc {
            self.each_lane(true, kref, w)
        } else {
            self.each_lane(false, kref, w)
        }
    }

    // Lane loops index several per-lane arrays in step: an index reads best.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn each_lane(&mut self, back_calc: bool, kref: f64, w: &[f64; K]) -> [f64; K] {
        let law = self.law;
        let mut u = [0.0; K];
        for l in 0..K {
            let (integ, ke_prev) = (&mut self.integ[l], &mut self.ke_prev[l]);
            u[l] = law.step(K == 1, back_calc, integ, ke_prev, kref, w[l]);
        }
        u
    }
}

/// +1 for reverse action, -1 for direct action.
pub(crate) fn action_sign(a: Action) -> f64 {
    match a {
        Action::Reverse => 1.0,
        Action::Direct => -1.0,
    }
}
