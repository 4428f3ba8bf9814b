//! Validation of a [`ProblemFile`] into a [`LoopConfig`]: one function per section, every
//! rejected field collected (with its dotted path, what was wrong and what is allowed) and
//! reported at once.

use std::path::Path;

use super::*;
use crate::error::{FieldIssue, ProblemError, SampleTimeError};
use crate::fmt::Exact;

/// The timing of `[timing]` in samples (zero where the field was rejected).
struct Steps {
    h_ok: bool,
    h: f64,
    unit: TimeUnit,
    n_steps: usize,
    k_on: usize,
    k_settle: usize,
}

struct Checker {
    issues: Vec<FieldIssue>,
}

impl Checker {
    fn push(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.issues.push(FieldIssue {
            field: field.into(),
            message: message.into(),
        });
    }
    /// Finite and within `[lo, hi]`; returns whether it passed.
    fn range(&mut self, field: &str, v: f64, lo: f64, hi: f64, what: &str) -> bool {
        if !v.is_finite() {
            self.push(
                field,
                format!("must be a finite number ({what}), got {}", Exact(v)),
            );
            false
        } else if v < lo || v > hi {
            self.push(
                field,
                format!("must be in [{lo}, {hi}] ({what}), got {}", Exact(v)),
            );
            false
        } else {
            true
        }
    }
    /// A band in % of span: finite and in [0, 100].
    fn band(&mut self, field: &str, v: f64) -> bool {
        self.range(field, v, 0.0, 100.0, "% of span")
    }
    fn positive(&mut self, field: &str, v: f64, what: &str) -> bool {
        if !v.is_finite() || v <= 0.0 {
            self.push(
                field,
                format!("must be a finite number > 0 ({what}), got {}", Exact(v)),
            );
            false
        } else {
            true
        }
    }
    fn nonneg(&mut self, field: &str, v: f64, what: &str) -> bool {
        if !v.is_finite() || v < 0.0 {
            self.push(
                field,
                format!("must be a finite number >= 0 ({what}), got {}", Exact(v)),
            );
            false
        } else {
            true
        }
    }
}

/// `t / h` as a whole number of samples, or an error saying it is not one.
pub fn whole_samples(t: f64, h: f64) -> Result<u64, SampleTimeError> {
    if !t.is_finite() || t < 0.0 {
        return Err(SampleTimeError(format!(
            "must be a finite time >= 0, got {}",
            Exact(t)
        )));
    }
    let n = t / h;
    let r = n.round();
    if (n - r).abs() > 1e-6 * r.max(1.0) {
        return Err(SampleTimeError(format!(
            "must be a whole multiple of the sampling time h = {}, got {} ({} samples)",
            Exact(h),
            Exact(t),
            crate::fmt::fmt_num(n)
        )));
    }
    if r > 1e12 {
        return Err(SampleTimeError(format!(
            "{} is {} samples, too many",
            Exact(t),
            Exact(r)
        )));
    }
    Ok(r as u64)
}

fn check_points(c: &mut Checker, field: &str, pts: &[[f64; 2]], lo_x: f64) -> Vec<[f64; 2]> {
    let mut ok = true;
    for (i, p) in pts.iter().enumerate() {
        if !p[0].is_finite() || p[0] < lo_x {
            c.push(
                format!("{field}[{i}][0]"),
                format!(
                    "must be a finite number >= {}, got {}",
                    Exact(lo_x),
                    Exact(p[0])
                ),
            );
            ok = false;
        }
        if !p[1].is_finite() || p[1] < 0.0 || p[1] > 100.0 {
            c.push(
                format!("{field}[{i}][1]"),
                format!("band must be in [0, 100] (% of span), got {}", Exact(p[1])),
            );
            ok = false;
        }
        if i > 0 && p[0] <= pts[i - 1][0] {
            c.push(
                format!("{field}[{i}][0]"),
                format!(
                    "points must be strictly increasing in their first value, got {} after {}",
                    Exact(p[0]),
                    Exact(pts[i - 1][0])
                ),
            );
            ok = false;
        }
    }
    if ok { pts.to_vec() } else { Vec::new() }
}

impl ProblemFile {
    /// Validate into a [`LoopConfig`]; every rejected field is reported at once.
    pub fn check(&self, path: &Path) -> Result<LoopConfig, ProblemError> {
        let mut c = Checker { issues: Vec::new() };
        let cfg = self.check_inner(&mut c);
        match cfg {
            Some(cfg) if c.issues.is_empty() => Ok(cfg),
            _ => Err(ProblemError::Invalid {
                path: path.to_path_buf(),
                issues: c.issues,
            }),
        }
    }

    fn check_inner(&self, c: &mut Checker) -> Option<LoopConfig> {
        // One function per section, in the file's order (the issues are reported in it).
        let st = self.check_timing(c);
        let (h_ok, h) = (st.h_ok, st.h);
        let (process, u0, y0, pv_unit) = self.check_process(c, &st);
        let controller = self.check_controller(c, u0, h);
        let valve = self.check_valve(c, &st);
        let knocker = self.check_knocker(c, h_ok, h, &valve);
        let (sp0, sp_steps) = self.check_setpoint(c, h_ok, h, y0);
        let disturbances = self.check_disturbances(c, h_ok, h);

        // --- noise and metrics
        let noise = self.noise.clone().unwrap_or_default();
        c.nonneg("noise.std", noise.std, "PV units");
        let m = self.metrics.clone().unwrap_or_default();
        let min_move = m.min_move.unwrap_or(0.0);
        c.range("metrics.min_move", min_move, 0.0, 100.0, "% of span");
        let divergence_limit = m.divergence_limit.unwrap_or(1e6);
        c.positive("metrics.divergence_limit", divergence_limit, "PV units");

        let timing = Timing {
            h,
            n_steps: st.n_steps,
            k_on: st.k_on,
            k_score: st.k_on + st.k_settle,
            time_unit: st.unit,
        };
        Some(LoopConfig {
            optimize: self.optimize.clone(),
            name: self.name.clone().unwrap_or_else(|| "loop".into()),
            description: self.description.clone().unwrap_or_default(),
            timing,
            process: process?,
            y0,
            u0,
            pv_unit,
            controller,
            valve,
            knocker,
            sp0,
            sp_steps,
            disturbances,
            noise_std: noise.std,
            seed: noise.seed,
            min_move,
            divergence_limit,
        })
    }

    /// `[timing]`: the sampling time and the run, knocker switch-on and settle in samples.
    fn check_timing(&self, c: &mut Checker) -> Steps {
        let t = &self.timing;
        let h_ok = c.positive("timing.h", t.h, "sampling time, time units");
        let mut n_steps = 0usize;
        let mut k_on = 0usize;
        let mut k_settle = 0usize;
        if h_ok {
            match whole_samples(t.duration, t.h) {
                Ok(n) if n >= 10 => n_steps = n as usize,
                Ok(n) => c.push(
                    "timing.duration",
                    format!("must be at least 10 samples, got {n}"),
                ),
                Err(e) => c.push("timing.duration", e),
            }
            if n_steps > 200_000_000 {
                c.push(
                    "timing.duration",
                    format!("at most 200,000,000 samples per rollout, got {n_steps}"),
                );
                n_steps = 0;
            }
            match whole_samples(t.knocker_on, t.h) {
                Ok(n) => k_on = n as usize,
                Err(e) => c.push("timing.knocker_on", e),
            }
            match whole_samples(t.settle, t.h) {
                Ok(n) => k_settle = n as usize,
                Err(e) => c.push("timing.settle", e),
            }
            if n_steps > 0 && k_on + k_settle + 1 >= n_steps {
                c.push(
                    "timing.knocker_on",
                    format!(
                        "knocker_on + settle ({} samples) must leave at least 2 scored samples before duration ({} samples)",
                        k_on + k_settle,
                        n_steps
                    ),
                );
            }
        }
        let h = t.h;
        let unit = t.time_unit;
        Steps {
            h_ok,
            h,
            unit,
            n_steps,
            k_on,
            k_settle,
        }
    }

    /// `[process]`: the plant (None when its transfer function could not be built), the
    /// nominal OP `u0` and PV `y0`, and the PV unit.
    fn check_process(
        &self,
        c: &mut Checker,
        st: &Steps,
    ) -> (Option<ProcessConfig>, f64, f64, String) {
        let (h_ok, h, unit) = (st.h_ok, st.h, st.unit);
        match &self.process {
            RawProcess::Lti {
                num,
                den,
                dead_time,
                u0,
                y0,
                pv_unit,
            } => {
                c.range("process.u0", *u0, 0.0, 100.0, "% of span");
                c.range("process.y0", *y0, -1e12, 1e12, "PV units");
                let dt_ok = c.nonneg("process.dead_time", *dead_time, "time units");
                let lti = if h_ok && dt_ok {
                    match Lti::from_tf(num, den, *dead_time, h) {
                        Ok(l) => Some(l),
                        Err((field, msg)) => {
                            c.push(format!("process.{field}"), msg);
                            None
                        }
                    }
                } else {
                    None
                };
                (
                    lti.map(ProcessConfig::Lti),
                    *u0,
                    *y0,
                    pv_unit.clone().unwrap_or_default(),
                )
            }
            RawProcess::Cstr {
                coolant_span,
                kv,
                substeps,
                ca0,
                t0,
            } => {
                let mut p = CstrParams::luyben();
                c.positive("process.coolant_span", *coolant_span, "ft3/h at 100% stem");
                c.range("process.kv", *kv, 0.0, 1e6, "level controller gain, 1/h");
                if *substeps < 1 || *substeps > 10_000 {
                    c.push(
                        "process.substeps",
                        format!("must be in [1, 10000] RK4 sub-steps per sample, got {substeps}"),
                    );
                }
                if let Some(v) = ca0 {
                    c.positive("process.ca0", *v, "mol/ft3");
                    p.ca0 = *v;
                }
                if let Some(v) = t0 {
                    c.positive("process.t0", *v, "°R");
                    p.t0 = *v;
                }
                p.coolant_span = *coolant_span;
                p.kv = *kv;
                p.substeps = (*substeps).max(1);
                p.dt_h = h * unit.seconds() / 3600.0;
                let u0 = 100.0 * p.fjs / coolant_span.max(1e-12);
                if h_ok && u0 > 100.0 {
                    c.push(
                        "process.coolant_span",
                        format!(
                            "the steady coolant flow {} ft3/h must fit in the span, got span {}",
                            Exact(p.fjs),
                            Exact(*coolant_span)
                        ),
                    );
                }
                (Some(ProcessConfig::Cstr(p)), u0, p.ts, "°R".to_string())
            }
        }
    }

    /// `[controller]`: the PI law, its limits, bias (default `u0`) and anti-windup.
    fn check_controller(&self, c: &mut Checker, u0: f64, h: f64) -> PiConfig {
        let k = &self.controller;
        if c.positive(
            "controller.kc",
            k.kc,
            "% per PV unit; the sign comes from `action`",
        ) && k.kc > MAX_KC
        {
            c.push(
                "controller.kc",
                format!(
                    "must be at most {MAX_KC:e} % per PV unit (a larger gain only slams the OP between its limits at every sample; rescale the PV's units if the gain is real), got {}",
                    Exact(k.kc)
                ),
            );
        }
        if let Some(ti) = k.ti {
            c.positive("controller.ti", ti, "integral time, time units");
        }
        let op_min = k.op_min.unwrap_or(0.0);
        let op_max = k.op_max.unwrap_or(100.0);
        c.range("controller.op_min", op_min, -1e6, 1e6, "% of span");
        c.range("controller.op_max", op_max, -1e6, 1e6, "% of span");
        if op_min >= op_max {
            c.push(
                "controller.op_max",
                format!(
                    "must be greater than op_min ({}), got {}",
                    Exact(op_min),
                    Exact(op_max)
                ),
            );
        }
        let bias = k.bias.unwrap_or(u0);
        c.range(
            "controller.bias",
            bias,
            op_min,
            op_max,
            "% of span, within the output limits",
        );
        let tt = match (k.anti_windup, k.tt, k.ti) {
            (AntiWindup::BackCalculation, Some(tt), _) => {
                c.positive("controller.tt", tt, "tracking time, time units");
                tt
            }
            (AntiWindup::BackCalculation, None, Some(ti)) => ti.max(h),
            _ => 1.0,
        };
        if k.anti_windup == AntiWindup::BackCalculation && k.ti.is_none() {
            c.push(
                "controller.anti_windup",
                "back_calculation needs an integral time `ti` (a P-only controller has no integral to wind up)",
            );
        }
        PiConfig {
            kc: k.kc,
            ti: k.ti,
            action: k.action,
            bias,
            op_min,
            op_max,
            anti_windup: k.anti_windup,
            tt,
            integration: k.integration,
        }
    }

    /// `[valve]`: the valve model and its parameters.
    fn check_valve(&self, c: &mut Checker, st: &Steps) -> ValveConfig {
        let (h_ok, h, unit) = (st.h_ok, st.h, st.unit);
        match &self.valve {
            RawValve::Linear => ValveConfig::Linear,
            RawValve::OneParameter { d } => {
                c.band("valve.d", *d);
                ValveConfig::OneParameter { d: *d }
            }
            RawValve::Asymmetric { d_up, d_down } => {
                c.band("valve.d_up", *d_up);
                c.band("valve.d_down", *d_down);
                ValveConfig::Asymmetric {
                    d_up: *d_up,
                    d_down: *d_down,
                }
            }
            RawValve::TimeVarying {
                d0,
                drift,
                schedule,
                stroke,
            } => {
                let d0v = d0.unwrap_or(0.0);
                c.band("valve.d0", d0v);
                c.range("valve.drift", *drift, -1e6, 1e6, "% per time unit");
                if d0.is_none() && schedule.is_empty() && stroke.is_empty() {
                    c.push(
                        "valve.d0",
                        "time_varying needs a band: give d0, a schedule [[t, d], ...] or a stroke profile [[x, d], ...]",
                    );
                }
                if !schedule.is_empty() && !stroke.is_empty() {
                    c.push(
                        "valve.stroke",
                        "give either a time schedule or a stroke profile, not both",
                    );
                }
                let schedule = check_points(c, "valve.schedule", schedule, 0.0);
                let stroke = check_points(c, "valve.stroke", stroke, -1e6);
                ValveConfig::TimeVarying {
                    d0: d0v,
                    drift: *drift,
                    schedule,
                    stroke,
                }
            }
            RawValve::Kano { s, j } => {
                c.band("valve.s", *s);
                c.band("valve.j", *j);
                ValveConfig::Kano { s: *s, j: *j }
            }
            RawValve::Physical {
                m,
                k,
                sa,
                fv,
                fs,
                fc,
                vs,
                delta,
                substeps,
            } => {
                c.positive("valve.m", *m, "stem mass, kg");
                c.positive("valve.k", *k, "spring constant, N/m");
                c.positive("valve.sa", *sa, "diaphragm area, m2");
                c.nonneg("valve.fv", *fv, "viscous friction, N s/m");
                c.nonneg("valve.fs", *fs, "static friction, N");
                c.nonneg("valve.fc", *fc, "Coulomb friction, N");
                if fc > fs {
                    c.push(
                        "valve.fc",
                        format!(
                            "Coulomb friction must not exceed static friction fs = {}, got {}",
                            Exact(*fs),
                            Exact(*fc)
                        ),
                    );
                }
                c.positive("valve.vs", *vs, "Stribeck velocity");
                c.range("valve.delta", *delta, 0.1, 10.0, "Stribeck exponent");
                if *substeps < 1 || *substeps > 100_000 {
                    c.push(
                        "valve.substeps",
                        format!("must be in [1, 100000] sub-steps per sample, got {substeps}"),
                    );
                }
                let p = PhysicalValveParams {
                    m: *m,
                    k: *k,
                    sa: *sa,
                    fv: *fv,
                    fs: *fs,
                    fc: *fc,
                    vs: *vs,
                    delta: *delta,
                    substeps: (*substeps).max(1),
                };
                // Explicit stability of the sub-step integration: omega * dt must be small.
                if h_ok && p.m > 0.0 && p.k > 0.0 {
                    let dt = h * unit.seconds() / p.substeps as f64;
                    let w = (p.k / p.m).sqrt();
                    let damp = p.fv / p.m;
                    if w * dt > 0.2 || damp * dt > 0.5 {
                        c.push(
                            "valve.substeps",
                            format!(
                                "too few sub-steps: the stem's natural frequency {} rad/s needs dt <= {:.3e} s, got {dt:.3e} s; raise substeps to at least {}",
                                crate::fmt::fmt_num(w),
                                0.2 / w,
                                ((h * unit.seconds()) * w / 0.2).ceil() as u64
                            ),
                        );
                    }
                }
                ValveConfig::Physical(p)
            }
        }
    }

    /// `[knocker]`: the setting (if given), the slope window, the band estimate and cutoff.
    fn check_knocker(
        &self,
        c: &mut Checker,
        h_ok: bool,
        h: f64,
        valve: &ValveConfig,
    ) -> KnockerConfig {
        let raw_k = self.knocker.clone().unwrap_or_default();
        let mut setting = None;
        if self.knocker.is_some() {
            let tau = samples_field(c, h_ok, h, "knocker.tau", raw_k.tau, raw_k.tau_samples);
            let hk = samples_field(c, h_ok, h, "knocker.hk", raw_k.hk, raw_k.hk_samples);
            c.range(
                "knocker.a",
                raw_k.a,
                0.0,
                100.0,
                "pulse amplitude, % of span",
            );
            if let (Some(tau), Some(hk)) = (tau, hk) {
                // `a` is reported above; here only the tau/hk relation.
                match KnockerSetting::new(0.0, tau, hk) {
                    Ok(_) if raw_k.a.is_finite() && raw_k.a >= 0.0 => {
                        setting = Some(KnockerSetting {
                            a: raw_k.a,
                            tau,
                            hk,
                        })
                    }
                    Ok(_) => {}
                    Err(e) => c.push(format!("knocker.{}", e.field), e.message),
                }
            }
        }
        let slope_window = raw_k.slope_window.unwrap_or(5);
        if !(2..=64).contains(&slope_window) {
            c.push(
                "knocker.slope_window",
                format!("must be in [2, 64] samples, got {slope_window}"),
            );
        }
        let d_estimate = raw_k.d_estimate.unwrap_or_else(|| valve.nominal_band());
        c.band("knocker.d_estimate", d_estimate);
        let cutoff = raw_k.cutoff.unwrap_or(DEFAULT_CUTOFF);
        c.band("knocker.cutoff", cutoff);
        KnockerConfig {
            setting,
            slope_window,
            d_estimate,
            cutoff,
        }
    }

    /// `[setpoint]`: the initial value (default `y0`) and the steps, in samples.
    fn check_setpoint(
        &self,
        c: &mut Checker,
        h_ok: bool,
        h: f64,
        y0: f64,
    ) -> (f64, Vec<(usize, f64)>) {
        let sp = self.setpoint.clone().unwrap_or_default();
        let sp0 = sp.value.unwrap_or(y0);
        c.range("setpoint.value", sp0, -1e12, 1e12, "PV units");
        let mut sp_steps = Vec::new();
        for (i, s) in sp.steps.iter().enumerate() {
            let f = format!("setpoint.steps[{i}].t");
            c.range(
                &format!("setpoint.steps[{i}].value"),
                s.value,
                -1e12,
                1e12,
                "PV units",
            );
            if h_ok {
                match whole_samples(s.t, h) {
                    Ok(k) => {
                        if let Some(&(prev, _)) = sp_steps.last()
                            && (k as usize) <= prev
                        {
                            c.push(&f, "set point steps must be in increasing time order");
                        }
                        sp_steps.push((k as usize, s.value));
                    }
                    Err(e) => c.push(&f, e),
                }
            }
        }
        (sp0, sp_steps)
    }

    /// `[[disturbances]]`: steps, sines and AR(1) loads.
    fn check_disturbances(&self, c: &mut Checker, h_ok: bool, h: f64) -> Vec<Disturbance> {
        let mut disturbances = Vec::new();
        for (i, d) in self.disturbances.iter().enumerate() {
            let p = format!("disturbances[{i}]");
            match d {
                RawDisturbance::Step { at, t, magnitude } => {
                    c.range(&format!("{p}.magnitude"), *magnitude, -1e9, 1e9, "size");
                    if h_ok {
                        match whole_samples(*t, h) {
                            Ok(k) => disturbances.push(Disturbance::Step {
                                at: *at,
                                k: k as usize,
                                magnitude: *magnitude,
                            }),
                            Err(e) => c.push(format!("{p}.t"), e),
                        }
                    }
                }
                RawDisturbance::Sine {
                    at,
                    amplitude,
                    period,
                    phase,
                    start,
                } => {
                    c.range(&format!("{p}.amplitude"), *amplitude, -1e9, 1e9, "size");
                    c.positive(&format!("{p}.period"), *period, "time units");
                    c.range(&format!("{p}.phase"), *phase, -1e3, 1e3, "rad");
                    c.nonneg(&format!("{p}.start"), *start, "time units");
                    disturbances.push(Disturbance::Sine {
                        at: *at,
                        amplitude: *amplitude,
                        period: *period,
                        phase: *phase,
                        start: *start,
                    });
                }
                RawDisturbance::Ar1 { at, std, tc } => {
                    c.nonneg(&format!("{p}.std"), *std, "standard deviation");
                    c.positive(&format!("{p}.tc"), *tc, "correlation time, time units");
                    disturbances.push(Disturbance::Ar1 {
                        at: *at,
                        std: *std,
                        tc: *tc,
                    });
                }
            }
        }
        disturbances
    }
}

fn samples_field(
    c: &mut Checker,
    h_ok: bool,
    h: f64,
    field: &str,
    time: Option<f64>,
    samples: Option<u32>,
) -> Option<u32> {
    match (time, samples) {
        (Some(_), Some(_)) => {
            c.push(
                field,
                format!("give either {field} (time units) or {field}_samples, not both"),
            );
            None
        }
        (None, None) => {
            c.push(
                field,
                format!("missing: give {field} (time units, a multiple of h) or {field}_samples"),
            );
            None
        }
        (None, Some(n)) => Some(n),
        (Some(t), None) => {
            if !h_ok {
                return None;
            }
            match whole_samples(t, h) {
                Ok(n) if n <= u32::MAX as u64 => Some(n as u32),
                Ok(n) => {
                    c.push(field, format!("{n} samples is too many"));
                    None
                }
                Err(e) => {
                    c.push(field, e);
                    None
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Times become whole samples within a relative 1e-6; anything else names the reason.
    #[test]
    fn times_are_whole_samples_or_refused() {
        assert_eq!(whole_samples(1.5, 0.5).unwrap(), 3);
        assert_eq!(whole_samples(0.3, 0.1).unwrap(), 3); // 2.9999999999999996 samples
        assert!(
            whole_samples(0.25, 0.5)
                .unwrap_err()
                .0
                .contains("whole multiple")
        );
        assert!(whole_samples(-1.0, 0.5).unwrap_err().0.contains(">= 0"));
        assert!(whole_samples(f64::NAN, 0.5).is_err());
        assert!(whole_samples(1e13, 1.0).unwrap_err().0.contains("too many"));
    }

    /// Every rejected field of a section is collected, in order, with its dotted path.
    #[test]
    fn the_checker_collects_every_issue() {
        let mut c = Checker { issues: Vec::new() };
        assert!(c.band("valve.d", 4.0));
        assert!(!c.band("valve.d", 101.0));
        assert!(!c.positive("timing.h", 0.0, "sampling time"));
        assert!(!c.nonneg("noise.std", -1.0, "PV units"));
        let fields: Vec<&str> = c.issues.iter().map(|i| i.field.as_str()).collect();
        assert_eq!(fields, ["valve.d", "timing.h", "noise.std"]);
        assert!(c.issues[0].message.contains("[0, 100]"));
    }
}
