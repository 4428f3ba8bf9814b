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
