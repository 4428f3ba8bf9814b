//! PI controller, position form, with output limits, bias, action and anti-windup.

use crate::problem::{Action, AntiWindup, PiConfig};

/// PI state, position form: `v_k = bias + Kc e_k + I_{k-1}`, `u_k = clamp(v_k, op_min,
/// op_max)`, `I_k = I_{k-1} + Kc (h/Ti) e_k` (the integral term in % of span, forward
/// rectangle), with `e = sp - pv` (reverse action) or `pv - sp` (direct action).
/// Anti-windup: conditional integration skips the update while `v` is beyond a limit and
/// the error pushes it further; back-calculation adds `(h/Tt)(u - v)` to `I`.
///
/// For speed the rollout feeds the controller `Kc e` split into a reference part
/// `kref = Kc sign (sp - y0 - disturbance - noise)` and the plant's scaled output
/// `w = Kc sign (pv_model - y0)`, so `Kc e = kref - w`.
#[derive(Debug, Clone)]
pub struct Pi {
    kcs: f64,
    ki_h: f64,
    bias: f64,
    lo: f64,
    hi: f64,
    integ: f64,
    back_calc: bool,
    h_tt: f64,
}

impl Pi {
    /// From configuration and sampling time; integral starts at zero.
    pub fn new(c: &PiConfig, h: f64) -> Self {
        Pi {
            kcs: c.kc * action_sign(c.action),
            ki_h: c.ti.map_or(0.0, |ti| h / ti),
            bias: c.bias,
            lo: c.op_min,
            hi: c.op_max,
            integ: 0.0,
            back_calc: c.anti_windup == AntiWindup::BackCalculation,
            h_tt: h / c.tt,
        }
    }

    /// `Kc * sign(action)`: the scale the plant output is given.
    pub fn signed_gain(&self) -> f64 {
        self.kcs
    }

    /// Controller output from `kref = Kc sign (sp - y0 - d - n)` and `w = Kc sign (y - y0)`.
    #[inline(always)]
    pub fn step_scaled(&mut self, kref: f64, w: f64) -> f64 {
        let g = self.bias + self.integ + kref;
        let v = g - w;
        let u = v.clamp(self.lo, self.hi);
        let ke = kref - w;
        if self.back_calc {
            self.integ += self.ki_h * ke + self.h_tt * (u - v);
        } else {
            let wind = (v > self.hi && ke > 0.0) || (v < self.lo && ke < 0.0);
            self.integ += if wind { 0.0 } else { self.ki_h * ke };
        }
        u
    }

    /// Controller output for set point `sp` and measurement `y` (convenience form).
    pub fn step(&mut self, sp: f64, y: f64) -> f64 {
        self.step_scaled(self.kcs * sp, self.kcs * y)
    }

    /// Current integral term (% of span).
    pub fn integral(&self) -> f64 {
        self.integ
    }
}

/// +1 for reverse action, -1 for direct action.
pub fn action_sign(a: Action) -> f64 {
    match a {
        Action::Reverse => 1.0,
        Action::Direct => -1.0,
    }
}
