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
//!
//! ```
//! use knockopt::{heuristic, metrics::evaluate, problem::parse_str, sim::Exogenous};
//!
//! let cfg = parse_str(r#"
//!     [timing]
//!     h = 0.5
//!     duration = 1800.0
//!     knocker_on = 900.0
//!     settle = 50.0
//!     [process]
//!     kind = "lti"
//!     num = [-4.5]
//!     den = [80.0, 1.0]
//!     [controller]
//!     kc = 0.88
//!     ti = 72.46
//!     action = "direct"
//!     [valve]
//!     model = "one_parameter"
//!     d = 4.0
//!     [setpoint]
//!     steps = [{ t = 20.0, value = 2.0 }]
//!     [noise]
//!     std = 0.15
//!     seed = 1
//! "#).unwrap();
//! let setting = heuristic::paper_setting(cfg.knocker.d_estimate); // a = 2%, tau = 2h, hk = 5h
//! let exo = Exogenous::new(&cfg, cfg.seed);
//! let c = evaluate(&cfg, &exo, Some(setting)).unwrap();
//! assert!(c.ise_reduction > 3.0);                    // quality: ISE_PI / ISE_knocker
//! assert!(c.knocker.reversals > c.baseline.reversals); // ... bought with valve wear
//! ```
//!
//! Each command of the `knockopt` binary is one library call on a settings struct
//! ([`DataSettings`], [`OptimizeSettings`], [`TuneSettings`], [`BatchSettings`],
//! [`MergeSettings`], [`DemoSettings`], [`SweepSettings`]); see README "Use as a library" and `examples/library.rs`. Modules are
//! layered, lowest first: `error`, `fmt`, `linear` -> `output`, `problem` -> `sim` ->
//! `metrics`, `heuristic` -> `estimate`, `optimize`, `sweep` -> `tune`, `reproduce` ->
//! `batch`; nothing imports upward (`tests/layout.rs` checks it).
#![warn(missing_docs)]

pub mod batch;
pub mod error;
pub mod estimate;
pub mod fmt;
pub mod heuristic;
pub mod linear;
pub mod metrics;
pub mod optimize;
pub mod output;
pub mod problem;
pub mod reproduce;
pub mod sim;
pub mod sweep;
pub mod tune;

pub use batch::{BatchSettings, MergeSettings};
pub use error::{
    BatchError, DemoError, EstimateError, OptimizeError, ProblemError, SimError, TuneError,
    ValueError,
};
pub use estimate::workflow::DataSettings;
pub use optimize::run::{OptimizeRun, OptimizeSettings};
pub use problem::{KnockerSetting, LoopConfig, load};
pub use sweep::{Grid, Sweep, SweepSettings};
pub use tune::{DemoSettings, TuneSettings, Tuned};
