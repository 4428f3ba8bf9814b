//! # knockopt
//!
//! Tune stiction compensation for sticky control valves: simulate a sampled control loop with
//! a sticky valve and Hägglund's knocker, score each knocker setting on output quality (ISE),
//! valve wear (stem reversals, travel) and pulse energy `a * tau`.
//!
//! Data flow: a TOML problem file ([`problem::ProblemFile`]) is checked into a
//! [`problem::LoopConfig`]; [`sim::Exogenous`] draws the set point, disturbances and noise
//! from the problem's seed; [`sim::rollout`] runs one closed loop; [`metrics::evaluate`]
//! compares a setting with the knocker-off loop on the same signals.
#![warn(missing_docs)]

pub mod error;
pub mod heuristic;
pub mod metrics;
pub mod problem;
pub mod report;
pub mod sim;

pub use error::{ProblemError, SimError};
pub use problem::{KnockerSetting, LoopConfig, load};
