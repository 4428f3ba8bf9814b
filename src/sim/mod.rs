//! The closed-loop simulator: process, valve, controller, knocker, exogenous signals, and
//! the rollout that ties them together.

pub mod closed_loop;
pub mod controller;
pub mod figure;
pub mod knocker;
pub mod noise;
pub mod process;
pub mod valve;

pub use closed_loop::{
    BatchOptions, Isa, NoTrace, Prepared, Recorder, RolloutStats, Trace, effective_setting,
    rollout, rollout_batch, rollout_many, rollout_many_with_progress,
};
pub use noise::Exogenous;

/// Bytes of input signals a scenario holds per sample (six `f64` series, see [`Exogenous`]).
pub const SCENARIO_BYTES_PER_SAMPLE: usize = 48;

/// `v.clamp(lo, hi)` (same result, bit for bit, NaN passing through), written for the lone
/// rollout (`branch`, a constant where inlined) as branches the CPU predicts: a value inside
/// the limits, the usual case, then reaches the next operation without waiting for the
/// comparison, which takes the clamp off the sample-to-sample dependency chain. Lanes
/// (`branch` false) keep the branch-free min/max, which vectorises.
#[inline(always)]
pub(crate) fn clamp_on(branch: bool, v: f64, lo: f64, hi: f64) -> f64 {
    if branch {
        if v < lo {
            std::hint::cold_path();
            lo
        } else if v > hi {
            std::hint::cold_path();
            hi
        } else {
            v
        }
    } else {
        v.clamp(lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::clamp_on;
    use super::valve::{eq1, eq1_on};

    const EDGES: [f64; 11] = [
        -1e300,
        -1.0,
        -0.0,
        0.0,
        0.5,
        1.0,
        2.0,
        2.5,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
    ];

    #[test]
    fn the_branching_clamp_is_std_clamp_bit_for_bit() {
        for &v in &EDGES {
            for (lo, hi) in [(0.0, 2.0), (-0.0, 0.0), (1.0, 1.0), (-1.0, 2.5)] {
                let want = v.clamp(lo, hi).to_bits();
                assert_eq!(
                    clamp_on(true, v, lo, hi).to_bits(),
                    want,
                    "{v} in [{lo}, {hi}]"
                );
                assert_eq!(clamp_on(false, v, lo, hi).to_bits(), want);
            }
        }
    }

    #[test]
    fn the_branching_eq1_is_eq1_bit_for_bit() {
        for &x in &EDGES {
            for &u in &EDGES {
                for d in [0.0, 0.5, 2.0] {
                    let want = eq1(x, u, d).to_bits();
                    assert_eq!(eq1_on(true, x, u, d).to_bits(), want, "x {x}, u {u}, d {d}");
                    assert_eq!(eq1_on(false, x, u, d).to_bits(), want);
                }
            }
        }
    }
}
