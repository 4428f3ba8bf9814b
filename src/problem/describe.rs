//! A checked loop in words (what `knockopt check` prints).

use super::{LoopConfig, ProcessConfig};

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
            t.h,
            t.n_steps,
            t.n_steps as f64 * t.h,
            t.k_on,
            t.k_on as f64 * t.h,
            t.k_score,
            t.k_score as f64 * t.h,
            t.window_hours()
        );
        match &self.process {
            ProcessConfig::Lti(l) => {
                s += &format!("process: {}\n", l.describe(u));
                s += &format!(
                    "  operating point: stem {}% -> PV {} {}\n",
                    self.u0, self.y0, self.pv_unit
                );
            }
            ProcessConfig::Cstr(p) => {
                s += &format!(
                    "process: Luyben jacketed exothermic CSTR (Table 4), PV = reactor temperature (°R), level P controller Kv = {} 1/h, coolant valve linear 0-100% = 0-{} ft3/h, RK4 with {} sub-steps per sample\n",
                    p.kv, p.coolant_span, p.substeps
                );
                s += &format!(
                    "  operating point: stem {:.2}% (Fj = {} ft3/h) -> T = {} °R\n",
                    self.u0, p.fjs, p.ts
                );
            }
        }
        let c = &self.controller;
        s += &format!(
            "controller: PI, Kc = {}, Ti = {}, {:?} action, bias {}%, output limits [{}, {}]%, anti-windup {:?}, {} integral\n",
            c.kc,
            c.ti.map_or("none (P only)".to_string(), |v| format!("{v} {u}")),
            c.action,
            c.bias,
            c.op_min,
            c.op_max,
            c.anti_windup,
            c.integration.name()
        );
        s += &format!("valve: {}\n", self.valve.describe());
        let k = &self.knocker;
        match k.setting {
            Some(ks) => {
                s += &format!(
                    "knocker: a = {}%, tau = {} samples ({} {u}), hk = {} samples ({} {u}), a*tau = {} %·{u}, slope window {} samples\n",
                    ks.a,
                    ks.tau,
                    ks.tau as f64 * t.h,
                    ks.hk,
                    ks.hk as f64 * t.h,
                    ks.energy(t.h),
                    k.slope_window
                )
            }
            None => s += "knocker: none in the file\n",
        }
        s += &format!(
            "logic switch: stiction estimate d = {}% vs cutoff {}% -> {}\n",
            k.d_estimate,
            k.cutoff,
            if k.switch_on() {
                "compensate"
            } else {
                "no compensation (pulses suppressed)"
            }
        );
        s += &format!("set point: {} {}", self.sp0, self.pv_unit);
        for (kk, v) in &self.sp_steps {
            s += &format!(", {} at {} {u}", v, *kk as f64 * t.h);
        }
        s += "\n";
        for d in &self.disturbances {
            s += &format!("disturbance: {d:?}\n");
        }
        s += &format!(
            "noise: white Gaussian, std {} {} on the measured PV, seed {}\n",
            self.noise_std, self.pv_unit, self.seed
        );
        s
    }
}
