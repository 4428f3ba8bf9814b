//! PI controller, position form, with output limits, bias, action and anti-windup.

use crate::problem::{Action, AntiWindup, PiConfig};

/// PI state. `u_k = bias + Kc (e_k + I_k)`, `I_k = I_{k-1} + (h/Ti) e_k` (backward
/// rectangle), `e = sp - pv` (reverse action) or `pv - sp` (direct action), clamped to
/// `[op_min, op_max]`. Conditional integration freezes `I` while the unclamped output is
/// beyond a limit and the error pushes it further; back-calculation bleeds `I` by
/// `(h/Tt)(u - v)/Kc`.
#[derive(Debug, Clone)]
pub struct Pi {
    kc: f64,
    ki_h: f64,
    sign: f64,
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
            kc: c.kc,
            ki_h: c.ti.map_or(0.0, |ti| h / ti),
            sign: match c.action {
                Action::Reverse => 1.0,
                Action::Direct => -1.0,
            },
            bias: c.bias,
            lo: c.op_min,
            hi: c.op_max,
            integ: 0.0,
            back_calc: c.anti_windup == AntiWindup::BackCalculation,
            h_tt: h / c.tt,
        }
    }

    /// Controller output for set point `sp` and measurement `y`.
    #[inline(always)]
    pub fn step(&mut self, sp: f64, y: f64) -> f64 {
        let e = self.sign * (sp - y);
        if self.back_calc {
            self.integ += self.ki_h * e;
            let v = self.bias + self.kc * (e + self.integ);
            let u = v.clamp(self.lo, self.hi);
            self.integ += self.h_tt * (u - v) / self.kc;
            u
        } else {
            let ni = self.integ + self.ki_h * e;
            let v = self.bias + self.kc * (e + ni);
            let wind = (v > self.hi && e > 0.0) || (v < self.lo && e < 0.0);
            let (ni, v) = if wind {
                (self.integ, self.bias + self.kc * (e + self.integ))
            } else {
                (ni, v)
            };
            self.integ = ni;
            v.clamp(self.lo, self.hi)
        }
    }

    /// Current integral term.
    pub fn integral(&self) -> f64 {
        self.integ
    }
}
