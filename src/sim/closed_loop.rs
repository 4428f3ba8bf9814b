//! One closed-loop rollout: PI -> knocker -> valve -> process, with the metrics accumulated
//! on the fly. The loop body is monomorphised for each (process, valve, recorder) and split
//! into three phases (knocker off / knocker on but not scored / scored) so that the inner
//! loop has no per-step dispatch and no per-step allocation.
//!
//! **Lanes.** The same body steps `K` knocker settings of one scenario in lockstep (same
//! plant, noise and disturbances; per-lane PI, knocker, valve and plant state, held as
//! `[f64; K]` arrays that the compiler vectorises). One rollout is a single step's chain of
//! dependent operations (plant output -> PI -> clamp -> pulse -> clamp -> valve -> plant),
//! so one lane leaves most of the core idle; `K` independent chains fill it. The lone
//! rollout is `K = 1` of the same code, so every lane is bit-identical to it by
//! construction (and tested, `tests/lanes.rs`). The batch entry points compile the lanes
//! for the baseline target and, on x86-64, for AVX2 and AVX-512 through
//! `#[target_feature]`, and pick one at run time ([`Isa::detect`]). Lane counts (4 on the
//! baseline, 8 on AVX2 and AVX-512) were chosen by `cargo bench --bench sweep` against 2/4/8
//! and 8/16/16.

use crate::error::SimError;
use crate::problem::{KnockerSetting, LoopConfig, ProcessConfig, ValveConfig};
use crate::sim::controller::Pi;
use crate::sim::knocker::Knocker;
use crate::sim::noise::Exogenous;
use crate::sim::process::{Cstr, LanePlant, LtiDyn, LtiFixed, Replicated};
use crate::sim::valve::{
    Asymmetric, Kano, LaneValve, LinearValve, OneParameter, Physical, TimeVarying,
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

    /// [`rollout`] with this recorder; there is no need to implement it. The default runs
    /// the simulation generic over the recorder. The library's recorders ([`NoTrace`],
    /// [`Trace`]) override it with the same call, which makes it a function of a concrete
    /// type, compiled once in this crate. Otherwise every crate calling [`rollout`] with
    /// them compiled the whole simulator again for every process and valve model (release
    /// builds do not share generic code between crates). That cost 16-43 s per test file
    /// that calls it.
    #[doc(hidden)]
    fn rollout_into(
        cfg: &LoopConfig,
        exo: &Exogenous,
        setting: Option<KnockerSetting>,
        rec: &mut Self,
    ) -> Result<RolloutStats, SimError>
    where
        Self: Sized,
    {
        generic_rollout(cfg, exo, setting, rec)
    }
}

/// [`Recorder::rollout_into`] for one of the library's recorders: the same call as the
/// default, in an impl for a concrete type, so compiled once here.
macro_rules! concrete_rollout {
    () => {
        fn rollout_into(
            cfg: &LoopConfig,
            exo: &Exogenous,
            setting: Option<KnockerSetting>,
            rec: &mut Self,
        ) -> Result<RolloutStats, SimError> {
            generic_rollout(cfg, exo, setting, rec)
        }
    };
}

/// Records nothing (optimiser rollouts).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoTrace;

impl Recorder for NoTrace {
    #[inline(always)]
    fn record(&mut self, _: usize, _: &Exogenous, _: f64, _: f64, _: f64, _: f64) {}

    concrete_rollout!();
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
    /// First sample kept, and every `stride`-th after it.
    from: usize,
    stride: usize,
}

impl Trace {
    /// Empty trace for `cfg`'s samples, every one kept.
    pub fn for_config(cfg: &LoopConfig) -> Self {
        Trace::window(cfg, 0, 1)
    }

    /// Empty trace keeping only samples `from, from + stride, ...` (`stride` 0 is read as 1):
    /// a figure of the window's end without holding the whole rollout in memory.
    pub fn window(cfg: &LoopConfig, from: usize, stride: usize) -> Self {
        let stride = stride.max(1);
        let n = cfg.timing.n_steps.saturating_sub(from).div_ceil(stride);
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
            from,
            stride,
        }
    }
}

impl Recorder for Trace {
    fn record(&mut self, k: usize, exo: &Exogenous, y_dev: f64, op: f64, uc: f64, stem: f64) {
        if k < self.from || (self.stride > 1 && !(k - self.from).is_multiple_of(self.stride)) {
            return;
        }
        let pv_true = self.y0 + y_dev + exo.d_out[k];
        self.t.push(k as f64 * self.h);
        self.sp.push(exo.sp[k]);
        self.pv.push(pv_true + exo.noise[k]);
        self.pv_true.push(pv_true);
        self.op.push(op);
        self.u_compensated.push(uc);
        self.stem.push(stem);
    }

    concrete_rollout!();
}

/// [`RolloutStats`] of `K` lanes, one accumulator per lane.
#[derive(Debug, Clone, Copy)]
struct LaneStats<const K: usize> {
    n: u64,
    sum_e2: [f64; K],
    sum_abs_e: [f64; K],
    reversals: [u64; K],
    moves: [u64; K],
    travel: [f64; K],
    net_displacement: [f64; K],
    sum_pv: [f64; K],
    sum_pv2: [f64; K],
    sum_op: [f64; K],
    sum_op2: [f64; K],
    saturated: [u64; K],
    pulses: [u64; K],
}

impl<const K: usize> Default for LaneStats<K> {
    fn default() -> Self {
        LaneStats {
            n: 0,
            sum_e2: [0.0; K],
            sum_abs_e: [0.0; K],
            reversals: [0; K],
            moves: [0; K],
            travel: [0.0; K],
            net_displacement: [0.0; K],
            sum_pv: [0.0; K],
            sum_pv2: [0.0; K],
            sum_op: [0.0; K],
            sum_op2: [0.0; K],
            saturated: [0; K],
            pulses: [0; K],
        }
    }
}

impl<const K: usize> LaneStats<K> {
    fn lane(&self, l: usize) -> RolloutStats {
        RolloutStats {
            n: self.n,
            sum_e2: self.sum_e2[l],
            sum_abs_e: self.sum_abs_e[l],
            reversals: self.reversals[l],
            moves: self.moves[l],
            travel: self.travel[l],
            net_displacement: self.net_displacement[l],
            sum_pv: self.sum_pv[l],
            sum_pv2: self.sum_pv2[l],
            sum_op: self.sum_op[l],
            sum_op2: self.sum_op2[l],
            saturated: self.saturated[l],
            pulses: self.pulses[l],
        }
    }
    fn widen<const M: usize>(&self) -> LaneStats<M> {
        LaneStats {
            n: self.n,
            sum_e2: [self.sum_e2[0]; M],
            sum_abs_e: [self.sum_abs_e[0]; M],
            reversals: [self.reversals[0]; M],
            moves: [self.moves[0]; M],
            travel: [self.travel[0]; M],
            net_displacement: [self.net_displacement[0]; M],
            sum_pv: [self.sum_pv[0]; M],
            sum_pv2: [self.sum_pv2[0]; M],
            sum_op: [self.sum_op[0]; M],
            sum_op2: [self.sum_op2[0]; M],
            saturated: [self.saturated[0]; M],
            pulses: [self.pulses[0]; M],
        }
    }
}

/// The loop's state: `K` lanes (knocker settings) of one scenario in lockstep; `K = 1` is
/// the lone rollout.
#[derive(Clone)]
struct Core<P, V, const K: usize> {
    plant: P,
    valve: V,
    pi: Pi<K>,
    kn: Knocker<K>,
    x_prev: [f64; K],
    last_dx: [f64; K],
    bias: f64,
    lo: f64,
    hi: f64,
    min_move: f64,
    limit: f64,
    h: f64,
    st: LaneStats<K>,
}

impl<P: LanePlant<K>, V: LaneValve<K>, const K: usize> Core<P, V, K> {
    /// Samples `range` with the knocker on (`KNOCK`) and/or scored (`SCORE`), every lane.
    ///
    /// The sample-to-sample dependency chain is plant output -> PI -> clamp -> pulse ->
    /// clamp -> valve -> plant; everything else (reference, metrics, integral update) hangs
    /// off it and overlaps with the next sample. The lanes' chains are independent, so `K`
    /// of them fill the pipeline (and the SIMD registers) that one chain leaves idle. The
    /// recorder sees lane 0.
    // Lane loops index several per-lane arrays in step: an index reads best.
    #[allow(clippy::needless_range_loop)]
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
        // The state lives in locals for the loop (written back at the end): kept in
        // registers, not stored to and reloaded from the core on the dependency chain.
        let mut st = self.st;
        let mut x_prev = self.x_prev;
        let mut last_dx = self.last_dx;
        let mut plant = self.plant.clone();
        let mut valve = self.valve.clone();
        let mut pi = self.pi.clone();
        let (lo, hi, eps, bias) = (self.lo, self.hi, self.min_move, self.bias);
        let kcs = self.pi.signed_gain();
        let inv_kcs = 1.0 / kcs;
        let w_limit = self.limit * kcs.abs();
        let iter = r_meas.iter().zip(r_true).zip(dout).zip(din).enumerate();
        for (i, (((&rm, &rt), &dout), &din)) in iter {
            let w = plant.output();
            // `bounded` is false for NaN too.
            let mut bounded = true;
            for &wl in &w {
                bounded &= wl.abs() <= w_limit;
            }
            if !bounded {
                let wl = w
                    .iter()
                    .find(|wl| wl.is_nan() || wl.abs() > w_limit)
                    .copied();
                return Err(SimError::Diverged {
                    step: k0 + i,
                    t: (k0 + i) as f64 * self.h,
                    what: "pv - y0",
                    value: wl.unwrap_or(f64::NAN) * inv_kcs,
                    limit: self.limit,
                });
            }
            let u = pi.step_lanes(kcs * rm, &w);
            self.kn.push_lanes(&u);
            let uc = if KNOCK {
                if SCORE {
                    let starts = self.kn.at_period_start();
                    for l in 0..K {
                        st.pulses[l] += starts[l] as u64;
                    }
                }
                let p = self.kn.pulse_lanes();
                let mut uc = [0.0; K];
                for l in 0..K {
                    uc[l] = super::clamp_on(K == 1, u[l] + p[l], lo, hi);
                }
                uc
            } else {
                u
            };
            let x = valve.step(&uc);
            plant.step(&x, din);
            for l in 0..K {
                let dx = x[l] - x_prev[l];
                x_prev[l] = x[l];
                let moved = dx.abs() > eps;
                let cur = if moved { dx } else { last_dx[l] };
                if SCORE {
                    let y_dev = w[l] * inv_kcs;
                    let e = rt - y_dev;
                    st.sum_e2[l] += e * e;
                    st.sum_abs_e[l] += e.abs();
                    st.reversals[l] += (cur * last_dx[l] < 0.0) as u64;
                    st.moves[l] += moved as u64;
                    st.travel[l] += dx.abs();
                    st.net_displacement[l] += dx;
                    let pv = y_dev + dout;
                    st.sum_pv[l] += pv;
                    st.sum_pv2[l] += pv * pv;
                    let du = u[l] - bias;
                    st.sum_op[l] += du;
                    st.sum_op2[l] += du * du;
                    st.saturated[l] += (uc[l] <= lo || uc[l] >= hi) as u64;
                }
                last_dx[l] = cur;
            }
            if SCORE {
                st.n += 1;
            }
            rec.record(k0 + i, exo, w[0] * inv_kcs, u[0], uc[0], x[0]);
        }
        self.st = st;
        self.x_prev = x_prev;
        self.last_dx = last_dx;
        self.plant = plant;
        self.valve = valve;
        self.pi = pi;
        Ok(())
    }

    /// Samples from the switch-on time to the end, with or without the knocker.
    #[inline(always)]
    fn finish<R: Recorder>(
        &mut self,
        cfg: &LoopConfig,
        exo: &Exogenous,
        knock: bool,
        rec: &mut R,
    ) -> Result<(), SimError> {
        let t = &cfg.timing;
        if knock {
            self.run_phase::<true, false, R>(exo, t.k_on..t.k_score, rec)?;
            self.run_phase::<true, true, R>(exo, t.k_score..t.n_steps, rec)
        } else {
            self.run_phase::<false, false, R>(exo, t.k_on..t.k_score, rec)?;
            self.run_phase::<false, true, R>(exo, t.k_score..t.n_steps, rec)
        }
    }
}

impl<P: LanePlant<1>, V: LaneValve<1>> Core<P, V, 1> {
    /// `M` lanes from this loop's state, lane `l` with knocker `settings[l]` switching on
    /// now (pulse train restarting, the recorded PI history kept).
    fn widen<const M: usize>(
        &self,
        settings: &[KnockerSetting; M],
    ) -> Core<P::Wide<M>, V::Wide<M>, M> {
        Core {
            plant: self.plant.widen(),
            valve: self.valve.widen(),
            pi: self.pi.widen(),
            kn: self.kn.widen(settings),
            x_prev: [self.x_prev[0]; M],
            last_dx: [self.last_dx[0]; M],
            bias: self.bias,
            lo: self.lo,
            hi: self.hi,
            min_move: self.min_move,
            limit: self.limit,
            h: self.h,
            st: self.st.widen(),
        }
    }

    /// From a copy of this switch-on state, the rest of the rollout with `setting`.
    fn resume(
        &self,
        cfg: &LoopConfig,
        exo: &Exogenous,
        setting: Option<KnockerSetting>,
    ) -> Result<RolloutStats, SimError> {
        let mut c = self.clone();
        if let Some(s) = setting {
            c.kn = c.kn.widen(&[s]);
        }
        c.finish(cfg, exo, setting.is_some(), &mut NoTrace)?;
        Ok(c.st.lane(0))
    }

    /// `K` settings in lanes: from this state (the switch-on state, or with `from_start` a
    /// fresh loop whose knocker-off prefix the lanes then simulate). `None` if a lane
    /// diverged (the caller reruns the lanes alone to say which and where).
    #[inline(always)]
    fn lanes<const K: usize>(
        &self,
        cfg: &LoopConfig,
        exo: &Exogenous,
        settings: &[KnockerSetting; K],
        from_start: bool,
    ) -> Option<[RolloutStats; K]> {
        let mut c = self.widen(settings);
        if from_start {
            c.run_phase::<false, false, NoTrace>(exo, 0..cfg.timing.k_on, &mut NoTrace)
                .ok()?;
        }
        c.finish(cfg, exo, true, &mut NoTrace).ok()?;
        Some(std::array::from_fn(|l| c.st.lane(l)))
    }
}

fn new_core<P: LanePlant<1>, V: LaneValve<1>>(
    plant: P,
    valve: V,
    cfg: &LoopConfig,
    setting: Option<KnockerSetting>,
    x0: f64,
) -> Core<P, V, 1> {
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
        x_prev: [x0],
        last_dx: [0.0],
        bias: c.bias,
        lo: c.op_min,
        hi: c.op_max,
        min_move: cfg.min_move,
        limit: cfg.divergence_limit,
        h: t.h,
        st: LaneStats::default(),
    }
}

/// A knocker-less core simulated over `[0, knocker_on)`: the state every setting shares.
fn prefix<P: LanePlant<1>, V: LaneValve<1>>(
    plant: P,
    valve: V,
    cfg: &LoopConfig,
    exo: &Exogenous,
    x0: f64,
) -> Result<Core<P, V, 1>, SimError> {
    let mut core = new_core(plant, valve, cfg, None, x0);
    core.run_phase::<false, false, NoTrace>(exo, 0..cfg.timing.k_on, &mut NoTrace)?;
    Ok(core)
}

/// The instruction set the lanes run on. [`Isa::detect`] picks the widest this CPU has; the
/// release binary is built for baseline x86-64 and carries each variant, chosen at run time.
/// Every choice gives bit-identical results (no fused multiply-add is ever formed: Rust
/// does not contract `a * b + c`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// No lanes: one rollout after another (the reference path).
    Scalar,
    /// Lanes on the baseline target (SSE2 on x86-64; the portable path elsewhere).
    Baseline,
    /// Lanes compiled for AVX2 (x86-64).
    Avx2,
    /// Lanes compiled for AVX-512 F/DQ/VL (x86-64).
    Avx512,
}

impl Isa {
    /// The widest instruction set this CPU supports.
    pub fn detect() -> Isa {
        [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .find(|i| i.available())
            .unwrap_or(Isa::Baseline)
    }
    /// Whether this CPU can run `self`.
    pub fn available(self) -> bool {
        match self {
            Isa::Scalar | Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512dq")
                    && is_x86_feature_detected!("avx512vl")
                    && Isa::Avx2.available()
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
    /// Settings per lane group.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Scalar => 1,
            Isa::Baseline => LANES_BASELINE,
            Isa::Avx2 => LANES_AVX2,
            Isa::Avx512 => LANES_AVX512,
        }
    }
    /// Short name (`scalar`, `baseline`, `avx2`, `avx512`).
    pub fn name(self) -> &'static str {
        match self {
            Isa::Scalar => "scalar",
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }
}

const LANES_BASELINE: usize = 4;
const LANES_AVX2: usize = 8;
const LANES_AVX512: usize = 8;

type Chunk<P, V, const K: usize> = fn(
    &Core<P, V, 1>,
    &LoopConfig,
    &Exogenous,
    &[KnockerSetting; K],
    bool,
) -> Option<[RolloutStats; K]>;

fn chunk_baseline<P: LanePlant<1>, V: LaneValve<1>, const K: usize>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[KnockerSetting; K],
    from_start: bool,
) -> Option<[RolloutStats; K]> {
    core.lanes(cfg, exo, settings, from_start)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn lanes_avx2<P: LanePlant<1>, V: LaneValve<1>, const K: usize>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[KnockerSetting; K],
    from_start: bool,
) -> Option<[RolloutStats; K]> {
    core.lanes(cfg, exo, settings, from_start)
}

#[cfg(target_arch = "x86_64")]
fn chunk_avx2<P: LanePlant<1>, V: LaneValve<1>, const K: usize>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[KnockerSetting; K],
    from_start: bool,
) -> Option<[RolloutStats; K]> {
    // SAFETY: `batch` picks this variant only when `Isa::Avx2.available()` holds.
    unsafe { lanes_avx2(core, cfg, exo, settings, from_start) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn lanes_avx512<P: LanePlant<1>, V: LaneValve<1>, const K: usize>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[KnockerSetting; K],
    from_start: bool,
) -> Option<[RolloutStats; K]> {
    core.lanes(cfg, exo, settings, from_start)
}

#[cfg(target_arch = "x86_64")]
fn chunk_avx512<P: LanePlant<1>, V: LaneValve<1>, const K: usize>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[KnockerSetting; K],
    from_start: bool,
) -> Option<[RolloutStats; K]> {
    // SAFETY: `batch` picks this variant only when `Isa::Avx512.available()` holds.
    unsafe { lanes_avx512(core, cfg, exo, settings, from_start) }
}

/// How a batch of settings on one scenario is run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchOptions {
    /// Simulate the knocker-off prefix once and continue every setting from it (default
    /// true); false runs each lane group from `t = 0` (full rollouts, for benches).
    pub share_prefix: bool,
    /// Instruction set of the lanes (default [`Isa::detect`]; one not available on this CPU
    /// falls back to [`Isa::Baseline`]). Only the fixed-order LTI plants with the eq 1 or the
    /// linear valve run in lanes; other models run one after another
    /// ([`crate::sim::process::LanePlant::LANES_PAY`]).
    pub isa: Isa,
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            share_prefix: true,
            isa: Isa::detect(),
        }
    }
}

/// Settings of one scenario in lane groups of `K` (in parallel), the knocker-off ones and
/// the lanes of a diverged group alone; results in input order.
fn batch_k<P: LanePlant<1>, V: LaneValve<1>, const K: usize>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
    from_start: bool,
    chunk: Chunk<P, V, K>,
    progress: &(dyn Fn() + Sync),
) -> Vec<Result<RolloutStats, SimError>> {
    use rayon::prelude::*;
    let alone = |s: Option<KnockerSetting>| {
        let r = if from_start {
            let mut c = core.clone();
            if let Some(s) = s {
                c.kn = c.kn.widen(&[s]);
            }
            c.run_phase::<false, false, NoTrace>(exo, 0..cfg.timing.k_on, &mut NoTrace)
                .and_then(|_| c.finish(cfg, exo, s.is_some(), &mut NoTrace))
                .map(|_| c.st.lane(0))
        } else {
            core.resume(cfg, exo, s)
        };
        progress();
        r
    };
    if K == 1 {
        return settings.par_iter().map(|s| alone(*s)).collect();
    }
    let on: Vec<usize> = (0..settings.len())
        .filter(|&i| settings[i].is_some())
        .collect();
    let mut out: Vec<Option<Result<RolloutStats, SimError>>> = vec![None; settings.len()];
    let groups: Vec<Vec<(usize, Result<RolloutStats, SimError>)>> = on
        .par_chunks(K)
        .map(|idx| {
            let last = settings[idx[idx.len() - 1]].expect("knocker on");
            let arr: [KnockerSetting; K] =
                std::array::from_fn(|l| idx.get(l).map_or(last, |&i| settings[i].expect("on")));
            match chunk(core, cfg, exo, &arr, from_start) {
                Some(st) => idx
                    .iter()
                    .zip(st)
                    .map(|(&i, st)| {
                        progress();
                        (i, Ok(st))
                    })
                    .collect(),
                None => idx.iter().map(|&i| (i, alone(settings[i]))).collect(),
            }
        })
        .collect();
    for (i, r) in groups.into_iter().flatten() {
        out[i] = Some(r);
    }
    let off: Vec<(usize, Result<RolloutStats, SimError>)> = (0..settings.len())
        .into_par_iter()
        .filter(|&i| settings[i].is_none())
        .map(|i| (i, alone(None)))
        .collect();
    for (i, r) in off {
        out[i] = Some(r);
    }
    out.into_iter()
        .map(|r| r.expect("every setting run"))
        .collect()
}

fn batch<P: LanePlant<1>, V: LaneValve<1>>(
    core: &Core<P, V, 1>,
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
    opts: BatchOptions,
    progress: &(dyn Fn() + Sync),
) -> Vec<Result<RolloutStats, SimError>> {
    let fs = !opts.share_prefix;
    if !P::LANES_PAY || !V::LANES_PAY {
        // A constant per (plant, valve): the lane variants below are not built for them.
        return batch_k::<P, V, 1>(core, cfg, exo, settings, fs, chunk_baseline, progress);
    }
    let isa = if opts.isa.available() {
        opts.isa
    } else {
        Isa::Baseline
    };
    match isa {
        Isa::Scalar => batch_k::<P, V, 1>(core, cfg, exo, settings, fs, chunk_baseline, progress),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            batch_k::<P, V, LANES_AVX2>(core, cfg, exo, settings, fs, chunk_avx2, progress)
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            batch_k::<P, V, LANES_AVX512>(core, cfg, exo, settings, fs, chunk_avx512, progress)
        }
        _ => {
            batch_k::<P, V, LANES_BASELINE>(core, cfg, exo, settings, fs, chunk_baseline, progress)
        }
    }
}

/// What to do with a freshly built (plant, valve) pair: one rollout, or many sharing the
/// knocker-off prefix.
trait Job {
    type Out;
    fn go<P: LanePlant<1>, V: LaneValve<1>>(self, plant: P, valve: V, x0: f64) -> Self::Out;
}

struct Single<'a, R> {
    cfg: &'a LoopConfig,
    exo: &'a Exogenous,
    setting: Option<KnockerSetting>,
    rec: &'a mut R,
}

impl<R: Recorder> Job for Single<'_, R> {
    type Out = Result<RolloutStats, SimError>;
    fn go<P: LanePlant<1>, V: LaneValve<1>>(self, plant: P, valve: V, x0: f64) -> Self::Out {
        let mut core = new_core(plant, valve, self.cfg, self.setting, x0);
        core.run_phase::<false, false, R>(self.exo, 0..self.cfg.timing.k_on, self.rec)?;
        core.finish(self.cfg, self.exo, self.setting.is_some(), self.rec)?;
        Ok(core.st.lane(0))
    }
}

struct Many<'a> {
    cfg: &'a LoopConfig,
    exo: &'a Exogenous,
    settings: &'a [Option<KnockerSetting>],
    opts: BatchOptions,
    progress: &'a (dyn Fn() + Sync),
}

impl Job for Many<'_> {
    type Out = Vec<Result<RolloutStats, SimError>>;
    fn go<P: LanePlant<1>, V: LaneValve<1>>(self, plant: P, valve: V, x0: f64) -> Self::Out {
        let core = if self.opts.share_prefix {
            prefix(plant, valve, self.cfg, self.exo, x0)
        } else {
            Ok(new_core(plant, valve, self.cfg, None, x0))
        };
        match core {
            Ok(c) => batch(
                &c,
                self.cfg,
                self.exo,
                self.settings,
                self.opts,
                self.progress,
            ),
            Err(e) => vec![Err(e); self.settings.len()],
        }
    }
}

fn with_valve<P: LanePlant<1>, J: Job>(plant: P, cfg: &LoopConfig, job: J) -> J::Out {
    let x0 = cfg.controller.bias;
    let (lo, hi) = (cfg.controller.op_min, cfg.controller.op_max);
    let h = cfg.timing.h;
    match &cfg.valve {
        ValveConfig::Linear => job.go(plant, LinearValve::new(x0), x0),
        ValveConfig::OneParameter { d } => job.go(plant, OneParameter::new(*d, x0), x0),
        ValveConfig::Asymmetric { d_up, d_down } => job.go(
            plant,
            Replicated::one(Asymmetric::new(*d_up, *d_down, x0)),
            x0,
        ),
        ValveConfig::TimeVarying {
            d0,
            drift,
            schedule,
            stroke,
        } => job.go(
            plant,
            Replicated::one(TimeVarying::new(*d0, *drift, schedule, stroke, h, x0)),
            x0,
        ),
        ValveConfig::Kano { s, j } => {
            job.go(plant, Replicated::one(Kano::new(*s, *j, x0, lo, hi)), x0)
        }
        ValveConfig::Physical(p) => {
            let xs = physical_static_position(p, x0);
            let secs = h * cfg.timing.time_unit.seconds();
            job.go(
                plant,
                Replicated::one(Physical::new(*p, secs, xs, lo, hi)),
                xs,
            )
        }
    }
}

struct Prepare<'a> {
    cfg: &'a LoopConfig,
    exo: &'a Exogenous,
}

struct PreparedCore<P, V> {
    core: Core<P, V, 1>,
    cfg: LoopConfig,
    exo: Exogenous,
}

/// A rollout stopped at the knocker's switch-on time, ready to continue with any setting.
trait Resume: Send + Sync {
    fn resume(&self, setting: Option<KnockerSetting>) -> Result<RolloutStats, SimError>;
    fn resume_many(
        &self,
        settings: &[Option<KnockerSetting>],
        isa: Isa,
    ) -> Vec<Result<RolloutStats, SimError>>;
}

impl<P: LanePlant<1>, V: LaneValve<1>> Resume for PreparedCore<P, V> {
    fn resume(&self, setting: Option<KnockerSetting>) -> Result<RolloutStats, SimError> {
        self.core.resume(&self.cfg, &self.exo, setting)
    }
    fn resume_many(
        &self,
        settings: &[Option<KnockerSetting>],
        isa: Isa,
    ) -> Vec<Result<RolloutStats, SimError>> {
        let opts = BatchOptions {
            share_prefix: true,
            isa,
        };
        batch(&self.core, &self.cfg, &self.exo, settings, opts, &|| {})
    }
}

impl Job for Prepare<'_> {
    type Out = Result<Prepared, SimError>;
    fn go<P: LanePlant<1>, V: LaneValve<1>>(self, plant: P, valve: V, x0: f64) -> Self::Out {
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
    /// [`Prepared::run`] for many settings at once, in SIMD lanes on `isa` (groups in
    /// parallel); each result bit-identical to `run` with that setting.
    pub fn run_many(
        &self,
        settings: &[Option<KnockerSetting>],
        isa: Isa,
    ) -> Vec<Result<RolloutStats, SimError>> {
        self.0.resume_many(settings, isa)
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
                _ => with_valve(Replicated::one(LtiDyn::new(l, u0, g)), cfg, job),
            }
        }
        ProcessConfig::Cstr(p) => with_valve(Replicated::one(Cstr::new(p, g)), cfg, job),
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
    R::rollout_into(cfg, exo, setting, rec)
}

/// [`rollout`] generic over the recorder (see [`Recorder::rollout_into`]).
fn generic_rollout<R: Recorder>(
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

/// Rollouts of many settings on one scenario, in SIMD lanes and in parallel (rayon),
/// results in input order.
///
/// The knocker-off prefix `[0, knocker_on)` is the same for every setting, so it is
/// simulated once and each setting continues from a copy of the loop's state at switch-on;
/// settings with the knocker on run in lane groups on the CPU's widest instruction set
/// ([`Isa::detect`]). Each result is bit-identical to [`rollout`] with that setting.
pub fn rollout_many(
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
) -> Vec<Result<RolloutStats, SimError>> {
    rollout_batch(cfg, exo, settings, BatchOptions::default(), &|| {})
}

/// [`rollout_many`] calling `progress` once per finished rollout (from worker threads).
pub fn rollout_many_with_progress(
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
    progress: &(dyn Fn() + Sync),
) -> Vec<Result<RolloutStats, SimError>> {
    rollout_batch(cfg, exo, settings, BatchOptions::default(), progress)
}

/// [`rollout_many`] with the prefix sharing and the instruction set chosen (`opts`).
pub fn rollout_batch(
    cfg: &LoopConfig,
    exo: &Exogenous,
    settings: &[Option<KnockerSetting>],
    opts: BatchOptions,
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
            opts,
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
