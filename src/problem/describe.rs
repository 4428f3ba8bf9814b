//! A checked loop in words (what `knockopt check` prints).

use super::{LoopConfig, ProcessConfig};
use crate::fmt::Exact as E;

impl LoopConfig {
    /// The loop in words: timing, process, controller, valve, knocker, set point,
    /// disturbances and noise, one line each.
    pub fn describe(&self) -> String {
        let t = &self.timing;
        let u = t.time_unit.name();
        let mut s = String::new();
        s += &format!("loop: {}\n", self.name);
        if !self.description.is_empty() {
            for line in self.description.trim().lines() {
                s += &format!("  {line}\n");
            }
        }
        s += &format!(
            "timing: h = {} {u}, {} samples ({} {u}); knocker on at sample {} ({} {u}); scored from sample {} ({} {u}), {:.4} h scored\n",
            E(t.h),
            t.n_steps,
            E(t.n_steps as f64 * t.h),
            t.k_on,
            E(t.k_on as f64 * t.h),
            t.k_score,
            E(t.k_score as f64 * t.h),
            t.window_hours()
        );
        match &self.process {
            ProcessConfig::Lti(l) => {
                s += &format!("process: {}\n", l.describe(u));
                s += &format!(
                    "  operating point: stem {}% -> PV {} {}\n",
                    E(self.u0),
                    E(self.y0),
                    self.pv_unit
                );
            }
            ProcessConfig::Cstr(p) => {
                s += &format!(
                    "process: Luyben jacketed exothermic CSTR (Table 4), PV = reactor temperature (°R), level P controller Kv = {} 1/h, coolant valve linear 0-100% = 0-{} ft3/h, RK4 with {} sub-steps per sample\n",
                    E(p.kv),
                    E(p.coolant_span),
                    p.substeps
                );
                s += &format!(
                    "  operating point: stem {:.2}% (Fj = {} ft3/h) -> T = {} °R\n",
                    self.u0,
                    E(p.fjs),
                    E(p.ts)
                );
            }
        }
        let c = &self.controller;
        s += &format!(
            "controller: PI, Kc = {}, Ti = {}, {:?} action, bias {}%, output limits [{}, {}]%, anti-windup {:?}, {} integral\n",
            E(c.kc),
            c.ti.map_or("none (P only)".to_string(), |v| format!("{} {u}", E(v))),
            c.action,
            E(c.bias),
            E(c.op_min),
            E(c.op_max),
            c.anti_windup,
            c.integration.name()
        );
        s += &format!("valve: {}\n", self.valve.describe());
        let k = &self.knocker;
        match k.setting {
            Some(ks) => {
                s += &format!(
                    "knocker: a = {}%, tau = {} samples ({} {u}), hk = {} samples ({} {u}), a*tau = {} %·{u}, slope window {} samples\n",
                    E(ks.a),
                    ks.tau,
                    E(ks.tau as f64 * t.h),
                    ks.hk,
                    E(ks.hk as f64 * t.h),
                    E(ks.energy(t.h)),
                    k.slope_window
                )
            }
            None => s += "knocker: none in the file\n",
        }
        s += &format!(
            "logic switch: stiction estimate d = {}% vs cutoff {}% -> {}\n",
            E(k.d_estimate),
            E(k.cutoff),
            if k.switch_on() {
                "compensate"
            } else {
                "no compensation (pulses suppressed)"
            }
        );
        s += &format!("set point: {} {}", E(self.sp0), self.pv_unit);
        for (kk, v) in &self.sp_steps {
            s += &format!(", {} at {} {u}", E(*v), E(*kk as f64 * t.h));
        }
        s += "\n";
        for d in &self.disturbances {
            s += &format!("disturbance: {d:?}\n");
        }
        s += &format!(
            "noise: white Gaussian, std {} {} on the measured PV, seed {}\n",
            E(self.noise_std),
            self.pv_unit,
            self.seed
        );
        s
    }
}
