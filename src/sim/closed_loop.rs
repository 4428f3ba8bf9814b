//! One closed-loop rollout: PI -> knocker -> valve -> process, with the metrics accumulated
//! on the fly. The loop body is monomorphised for each (process, valve, recorder) and split
//! into three phases (knocker off / knocker on but not scored / scored) so that the inner
//! loop has no per-step dispatch and no per-step allocation.

use crate::error::SimError;
use crate::problem::{KnockerSetting, LoopConfig, ProcessConfig, ValveConfig};
use crate::sim::controller::Pi;
use crate::sim::knocker::Knocker;
use crate::sim::noise::Exogenous;
use crate::sim::process::{Cstr, LtiDyn, LtiFixed, Plant};
use crate::sim::valve::{
    Asymmetric, Kano, LinearValve, OneParameter, Physical, TimeVarying, Valve,
    physical_static_position,
};

/// Raw sums over the scoring window of one rollout.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RolloutStats {
    /// Scored samples.
    pub n: u64,
    /// Sum of squared true error (no `h` factor).
    pub sum_e2: f64,
    /// Sum of absolute true error.
    pub sum_abs_e: f64,
    /// Sign changes of the stem increment (zero increments skipped).
    pub reversals: u64,
    /// Samples in which the stem moved (`|dx| > min_move`).
    pub moves: u64,
    /// Sum of `|dx|` (%).
    pub travel: f64,
    /// Net stem displacement over the window (%).
    pub net_displacement: f64,
    /// Sum of `(pv_true - y0)`.
    pub sum_pv: f64,
    /// Sum of `(pv_true - y0)^2`.
    pub sum_pv2: f64,
    /// Sum of `(op - bias)`.
    pub sum_op: f64,
    /// Sum of `(op - bias)^2`.
    pub sum_op2: f64,
    /// Samples with the compensated output at a limit.
    pub saturated: u64,
    /// Pulses started in the window.
    pub pulses: u64,
}

/// Something that sees every sample (a time-series trace, or nothing).
pub trait Recorder {
    /// Called once per sample with the PV model deviation `y_dev = pv_model - y0`, the PI
    /// output `op`, the compensated output `uc` and the stem position.
    fn record(&mut self, k: usize, exo: &Exogenous, y_dev: f64, op: f64, uc: f64, stem: f64);
}

/// Records nothing (optimiser rollouts).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoTrace;

impl Recorder for NoTrace {
    #[inline(always)]
    fn record(&mut self, _: usize, _: &Exogenous, _: f64, _: f64, _: f64, _: f64) {}
}

/// Full time series of a rollout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Time (time units).
    pub t: Vec<f64>,
    /// Set point.
    pub sp: Vec<f64>,
    /// Measured PV (with noise).
    pub pv: Vec<f64>,
    /// True PV (no measurement noise).
    pub pv_true: Vec<f64>,
    /// PI output.
    pub op: Vec<f64>,
    /// Compensated output (PI + knocker, clamped).
    pub u_compensated: Vec<f64>,
    /// Stem position.
    pub stem: Vec<f64>,
    h: f64,
    y0: f64,
}

impl Trace {
    /// Empty trace for `cfg`'s samples.
    pub fn for_config(cfg: &LoopConfig) -> Self {
        let n = cfg.timing.n_steps;
        Trace {
            t: Vec::with_capacity(n),
            sp: Vec::with_capacity(n),
            pv: Vec::with_capacity(n),
            pv_true: Vec::with_capacity(n),
            op: Vec::with_capacity(n),
            u_compensated: Vec::with_capacity(n),
            stem: Vec::with_capacity(n),
            h: cfg.timing.h,
            y0: cfg.y0,
        }
    }
}

impl Recorder for Trace {
    fn record(&mut self, k: usize, exo: &Exogenous, y_dev: f64, op: f64, uc: f64, stem: f64) {
        let pv_true = self.y0 + y_dev + exo.d_out[k];
        self.t.push(k as f64 * self.h);
        self.sp.push(exo.sp[k]);
        self.pv.push(pv_true + exo.noise[k]);
        self.pv_true.push(pv_true);
        self.op.push(op);
        self.u_compensated.push(uc);
        self.stem.push(stem);
    }
}

#[derive(Clone)]
struct Core<P, V> {
    plant: P,
    valve: V,
    pi: Pi,
    kn: Knocker,
    x_prev: f64,
    last_dx: f64,
    bias: f64,
    lo: f64,
    hi: f64,
    min_move: f64,
    limit: f64,
    h: f64,
    st: RolloutStats,
}

impl<P: Plant, V: Valve> Core<P, V> {
    /// Samples `range` with the knocker on (`KNOCK`) and/or scored (`SCORE`).
    ///
    /// The sample-to-sample dependency chain is plant output -> PI -> clamp -> pulse ->
    /// clamp -> valve -> plant; everything else (reference, metrics, integral update) hangs
    /// off it and overlaps with the next sample.
    #[inline(always)]
    fn run_phase<const KNOCK: bool, const SCORE: bool, R: Recorder>(
        &mut self,
        exo: &Exogenous,
        range: std::ops::Range<usize>,
        rec: &mut R,
    ) -> Result<(), SimError> {
        let k0 = range.start;
        let r_meas = &exo.r_meas[range.clone()];
        let r_true = &exo.r_true[range.clone()];
        let dout = &exo.d_out[range.clone()];
        let din = &exo.d_in[range];
        let mut st = self.st;
        let mut x_prev = self.x_prev;
        let mut last_dx = self.last_dx;
        let (lo, hi, eps, bias) = (self.lo, self.hi, self.min_move, self.bias);
        let kcs = self.pi.signed_gain();
        let inv_kcs = 1.0 / kcs;
        let w_limit = self.limit * kcs.abs();
        let iter = r_meas.iter().zip(r_true).zip(dout).zip(din).enumerate();
        for (i, (((&rm, &rt), &dout), &din)) in iter {
            let w = self.plant.output();
            // `bounded` is false for NaN too.
            let bounded = w.abs() <= w_limit;
            if !bounded {
                return Err(SimError::Diverged {
                    step: k0 + i,
                    t: (k0 + i) as f64 * self.h,
                    what: "pv - y0",
                    value: w * inv_kcs,
                    limit: self.limit,
                });
            }
            let u = self.pi.step_scaled(kcs * rm, w);
            self.kn.push(u);
            let uc = if KNOCK {
                if SCORE && self.kn.at_period_start() {
                    st.pulses += 1;
                }
                (u + self.kn.pulse()).clamp(lo, hi)
            } else {
                u
            };
            let x = self.valve.step(uc);
            self.plant.step(x, din);
            let dx = x - x_prev;
            x_prev = x;
            let moved = dx.abs() > eps;
            let cur = if moved { dx } else { last_dx };
            if SCORE {
                let y_dev = w * inv_kcs;
                let e = rt - y_dev;
                st.sum_e2 += e * e;
                st.sum_abs_e += e.abs();
                st.reversals += (cur * last_dx < 0.0) as u64;
                st.moves += moved as u64;
                st.travel += dx.abs();
                st.net_displacement += dx;
                let pv = y_dev + dout;
                st.sum_pv += pv;
                st.sum_pv2 += pv * pv;
                let du = u - bias;
                st.sum_op += du;
                st.sum_op2 += du * du;
                st.saturated += (uc <= lo || uc >= hi) as u64;
                st.n += 1;
            }
            last_dx = cur;
            rec.record(k0 + i, exo, w * inv_kcs, u, uc, x);
        }
        self.st = st;
        self.x_prev = x_prev;
        self.last_dx = last_dx;
        Ok(())
    }
}

fn new_core<P: Plant, V: Valve>(
    plant: P,
    valve: V,
    cfg: &LoopConfig,
    setting: Option<KnockerSetting>,
    x0: f64,
) -> Core<P, V> {
    let t = &cfg.timing;
    let c = &cfg.controller;
    let kn_setting = setting.unwrap_or(KnockerSetting {
        a: 0.0,
        tau: 1,
        hk: 2,
    });
    Core {
        plant,
        valve,
        pi: Pi::new(c, t.h),
        kn: Knocker::new(kn_setting, cfg.knocker.slope_window as usize, c.bias),
        x_prev: x0,
        last_dx: 0.0,
        bias: c.bias,
        lo: c.op_min,
        hi: c.op_max,
        min_move: cfg.min_move,
        limit: cfg.divergence_limit,
        h: t.h,
        st: RolloutStats::default(),
    }
}

/// A knocker-less core simulated over `[0, knocker_on)`: the state every setting shares.
fn prefix<P: Plant, V: Valve>(
    plant: P,
    valve: V,
    cfg: &LoopConfig,
    exo: &Exogenous,
    x0: f64,
) -> Result<Core<P, V>, SimError> {
    let mut core = new_core(plant, valve, cfg, None, x0);
    core.run_phase::<false, false, NoTrace>(exo, 0..cfg.timing.k_on, &mut NoTrace)?;
    Ok(core)
}

impl<P: Plant + Clone, V: Valve + Clone> Core<P, V> {
    /// From a copy of this switch-on state, the rest of the rollout with `setting`.
    fn resume(
        &self,
        cfg: &LoopConfig,
        exo: &Exogenous,
        setting: Option<KnockerSetting>,
    ) -> Result<RolloutStats, SimError> {
        let mut c = self.clone();
        if let Some(s) = setting {
            c.kn.reconfigure(s);
        }
        c.finish(cfg, exo, setting.is_some(), &mut NoTrace)
    }
}

impl<P: Plant, V: Valve> Core<P, V> {
    /// Samples from the switch-on time to the end, with or without the knocker.
    fn finish<R: Recorder>(
        &mut self,
        cfg: &LoopConfig,
        exo: &Exogenous,
        knock: bool,
        rec: &mut R,
    ) -> Result<RolloutStats, SimError> {
        let t = &cfg.timing;
        if knock {
            self.run_phase::<true, false, R>(exo, t.k_on..t.k_score, rec)?;
            self.run_phase::<true, true, R>(exo, t.k_score..t.n_steps, rec)?;
        } else {
            self.run_phase::<false, false, R>(exo, t.k_on..t.k_score, rec)?;
            self.run_phase::<false, true, R>(exo, t.k_score..t.n_steps, rec)?;
        }
        Ok(self.st)
    }
}

/// What to do with a freshly built (plant, valve) pair: one rollout, or many sharing the
/// knocker-off prefix.
trait Job {
    type Out;
    fn go<P: Plant + Clone + Send + Sync + 'static, V: Valve + Clone + Send + Sync + 'static>(
        self,
        plant: P,
        valve: V,
        x0: f64,
    ) -> Self::Out;
}

struct Single<'a, R> {
    cfg: &'a LoopConfig,
    exo: &'a Exogenous,
    setting: Option<KnockerSetting>,
    rec: &'a mut R,
}

impl<R: Recorder> Job for Single<'_, R> {
    type Out = Result<RolloutStats, SimError>;
    fn go<P: Plant + Clone + Send + Sync + 'static, V: Valve + Clone + Send + Sync + 'static>(
        self,
        plant: P,
        valve: V,
        x0: f64,
    ) -> Self::Out {
        let mut core = new_core(plant, valve, self.cfg, self.setting, x0);
        core.run_phase::<false, false, R>(self.exo, 0..self.cfg.timing.k_on, self.rec)?;
        core.finish(self.cfg, self.exo, self.setting.is_some(), self.rec)
    }
}

struct Many<'a> {
    cfg: &'a LoopConfig,
    exo: &'a Exogenous,
    settings: &'a [Option<KnockerSetting>],
    progress: &'a (dyn Fn() + Sync),
}

impl Job for Many<'_> {
    type Out = Vec<Result<RolloutStats, SimError>>;
    fn go<P: Plant + Clone + Send + Sync + 'static, V: Valve + Clone + Send + Sync + 'static>(
        self,
        plant: P,
        valve: V,
        x0: f64,
    ) -> Self::Out {
        use rayon::prelude::*;
        let core = match prefix(plant, valve, self.cfg, self.exo, x0) {
            Ok(c) => c,
            Err(e) => return vec![Err(e); self.settings.len()],
        };
        let core = &core;
        self.settings
            .par_iter()
            .map(|s| {
                let r = core.resume(self.cfg, self.exo, *s);
                (self.progress)();
                r
            })
            .collect()
    }
}

fn with_valve<P: Plant + Clone + Send + Sync + 'static, J: Job>(
    plant: P,
    cfg: &LoopConfig,
    job: J,
) -> J::Out {
    let x0 = cfg.controller.bias;
    let (lo, hi) = (cfg.controller.op_min, cfg.controller.op_max);
    let h = cfg.timing.h;
    match &cfg.valve {
        ValveConfig::Linear => job.go(plant, LinearValve::new(x0), x0),
        ValveConfig::OneParameter { d } => job.go(plant, OneParameter::new(*d, x0), x0),
        ValveConfig::Asymmetric { d_up, d_down } => {
            job.go(plant, Asymmetric::new(*d_up, *d_down, x0), x0)
        }
        ValveConfig::TimeVarying {
            d0,
            drift,
            schedule,
            stroke,
        } => job.go(
            plant,
            TimeVarying::new(*d0, *drift, schedule, stroke, h, x0),
            x0,
        ),
        ValveConfig::Kano { s, j } => job.go(plant, Kano::new(*s, *j, x0, lo, hi), x0),
        ValveConfig::Physical(p) => {
            let xs = physical_static_position(p, x0);
            let secs = h * cfg.timing.time_unit.seconds();
            job.go(plant, Physical::new(*p, secs, xs, lo, hi), xs)
        }
    }
}

struct Prepare<'a> {
    cfg: &'a LoopConfig,
    exo: &'a Exogenous,
}

struct PreparedCore<P, V> {
    core: Core<P, V>,
    cfg: LoopConfig,
    exo: Exogenous,
}

/// A rollout stopped at the knocker's switch-on time, ready to continue with any setting.
trait Resume: Send + Sync {
    fn resume(&self, setting: Option<KnockerSetting>) -> Result<RolloutStats, SimError>;
}

impl<P: Plant + Clone + Send + Sync, V: Valve + Clone + Send + Sync> Resume for PreparedCore<P, V> {
    fn resume(&self, setting: Option<KnockerSetting>) -> Result<RolloutStats, SimError> {
        self.core.resume(&self.cfg, &self.exo, setting)
    }
}

impl Job for Prepare<'_> {
    type Out = Result<Prepared, SimError>;
    fn go<P: Plant + Clone + Send + Sync + 'static, V: Valve + Clone + Send + Sync + 'static>(
        self,
        plant: P,
        valve: V,
        x0: f64,
    ) -> Self::Out {
        let core = prefix(plant, valve, self.cfg, self.exo, x0)?;
        Ok(Prepared(Box::new(PreparedCore {
            core,
            cfg: self.cfg.clone(),
            exo: self.exo.clone(),
        })))
    }
}

/// A scenario simulated up to the knocker's switch-on time: [`Prepared::run`] continues it
/// with a setting, bit-identical to a full [`rollout`] with that setting, at the cost of
/// the samples after switch-on only. Dispatch is dynamic per rollout, static per sample.
pub struct Prepared(Box<dyn Resume>);

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Prepared(..)")
    }
}

impl Prepared {
    /// Simulate `[0, knocker_on)` of `cfg` on `exo`.
    pub fn new(cfg: &LoopConfig, exo: &Exogenous) -> Result<Prepared, SimError> {
        check_exo(cfg, exo)?;
        dispatch(cfg, Prepare { cfg, exo })
    }
    /// Continue with `setting` (None: knocker off) to the end; returns the window's sums.
    pub fn run(&self, setting: Option<KnockerSetting>) -> Result<RolloutStats, SimError> {
        self.0.resume(setting)
    }
}

fn check_exo(cfg: &LoopConfig, exo: &Exogenous) -> Result<(), SimError> {
    let n = cfg.timing.n_steps;
    if exo.r_meas.len() != n || exo.r_true.len() != n || exo.d_in.len() != n || exo.d_out.len() != n
    {
        return Err(SimError::Knocker(format!(
            "exogenous signals have {} samples, the problem has {n}",
            exo.r_meas.len()
        )));
    }
    Ok(())
}

fn dispatch<J: Job>(cfg: &LoopConfig, job: J) -> J::Out {
    let u0 = cfg.u0;
    let g = Pi::new(&cfg.controller, cfg.timing.h).signed_gain();
    match &cfg.process {
        ProcessConfig::Lti(l) => {
            let delay = l.delay_samples > 0 || l.fractional;
            match (l.n, delay) {
                (1, false) => with_valve(LtiFixed::<1, false>::new(l, u0, g), cfg, job),
                (2, false) => with_valve(LtiFixed::<2, false>::new(l, u0, g), cfg, job),
                (3, false) => with_valve(LtiFixed::<3, false>::new(l, u0, g), cfg, job),
                (4, false) => with_valve(LtiFixed::<4, false>::new(l, u0, g), cfg, job),
                (1, true) => with_valve(LtiFixed::<1, true>::new(l, u0, g), cfg, job),
                (2, true) => with_valve(LtiFixed::<2, true>::new(l, u0, g), cfg, job),
                (3, true) => with_valve(LtiFixed::<3, true>::new(l, u0, g), cfg, job),
                _ => with_valve(LtiDyn::new(l, u0, g), cfg, job),
            }
        }
        ProcessConfig::Cstr(p) => with_valve(Cstr::new(p, g), cfg, job),
    }
}

/// Run one rollout of `cfg` on the exogenous signals `exo`, with the knocker `setting`
/// switched on at `timing.knocker_on` (None = knocker off throughout). The caller applies
/// the logic switch (see [`effective_setting`]).
pub fn rollout<R: Recorder>(
    cfg: &LoopConfig,
    exo: &Exogenous,
    setting: Option<KnockerSetting>,
    rec: &mut R,
) -> Result<RolloutStats, SimError> {
    check_exo(cfg, exo)?;
    dispatch(
        cfg,
        Single {
            cfg,
            exo,
            setting,
            rec,
        },
    )
}

/// Rollouts of many settings on one scenario, in parallel (rayon), results in input order.
///
/// The knocker-off prefix `[0, knocker_on)` is the same for every setting, so it is
/// simulated once and each setting continues from a copy of the loop's state at switch-on.
/// Each result is bit-identical to [`rollout`] with that setting.
pub fn rollout_many(
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
) -> Vec<Result<RolloutStats, SimError>> {
    rollout_many_with_progress(cfg, exo, settings, &|| {})
}

/// [`rollout_many`] calling `progress` once per finished rollout (from worker threads).
pub fn rollout_many_with_progress(
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
    progress: &(dyn Fn() + Sync),
) -> Vec<Result<RolloutStats, SimError>> {
    if let Err(e) = check_exo(cfg, exo) {
        return vec![Err(e); settings.len()];
    }
    dispatch(
        cfg,
        Many {
            cfg,
            exo,
            settings,
            progress,
        },
    )
}

/// Apply the paper's logic switch: no pulses when the stiction estimate (`knocker.d_estimate`)
/// is below the cutoff. A zero amplitude is passed through: it is a real, pulse-free knocker.
pub fn effective_setting(
    cfg: &LoopConfig,
    setting: Option<KnockerSetting>,
) -> Option<KnockerSetting> {
    if cfg.knocker.switch_on() {
        setting
    } else {
        None
    }
}
