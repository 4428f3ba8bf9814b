//! Property tests of the simulator and the metrics (proptest).

mod common;

use common::load_with;
use knockopt::metrics::{Metrics, stem_motion};
use knockopt::problem::{KnockerSetting, RawNoise, RawValve};
use knockopt::sim::valve::{OneParameter, Valve};
use knockopt::sim::{Exogenous, Trace, rollout};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(1), ..ProptestConfig::default() })]

    /// Eq 1: the stem never moves while the input stays within the band of it, and after a
    /// move it sits exactly on the input.
    #[test]
    fn stem_never_moves_inside_the_band(d in 0.0f64..10.0, u in proptest::collection::vec(0.0f64..100.0, 1..200)) {
        let mut v = OneParameter::new(d, 50.0);
        let mut x = 50.0;
        for &ui in &u {
            let nx = v.step(ui);
            if (ui - x).abs() <= d {
                prop_assert_eq!(nx, x);
            } else {
                prop_assert_eq!(nx, ui);
            }
            x = nx;
        }
    }

    /// Reversals <= moves <= samples, travel >= |net displacement|, on any stem sequence.
    #[test]
    fn motion_counts_are_ordered(x in proptest::collection::vec(-5.0f64..5.0, 0..300), eps in 0.0f64..1.0) {
        let m = stem_motion(&x, 0.0, eps);
        prop_assert!(m.reversals <= m.moves);
        prop_assert!(m.moves as usize <= x.len());
        prop_assert!(m.travel + 1e-9 >= m.net.abs());
    }

    /// Closed loop with random knocker settings and seeds: metrics are finite and ordered,
    /// the energy is exactly a * tau * h, and the window counts agree with the trace.
    #[test]
    fn rollout_metrics_are_consistent(
        a in 0.0f64..8.0, tau in 1u32..6, extra in 1u32..8, seed in 0u64..1000, d in 0.0f64..6.0
    ) {
        let cfg = load_with("level-d4.toml", |p| {
            p.valve = RawValve::OneParameter { d };
            p.noise = Some(RawNoise { std: 0.15, seed });
        });
        let s = KnockerSetting::new(a, tau, tau + extra).unwrap();
        let exo = Exogenous::new(&cfg, seed);
        let mut tr = Trace::for_config(&cfg);
        let st = rollout(&cfg, &exo, Some(s), &mut tr).unwrap();
        let m = Metrics::from_stats(&st, &cfg, Some(s));
        prop_assert!(m.ise >= 0.0 && m.ise.is_finite());
        prop_assert!(m.iae >= 0.0 && m.iae.is_finite());
        prop_assert!(m.reversals <= m.moves && m.moves <= m.samples);
        prop_assert!(m.travel + 1e-9 >= m.net_displacement.abs());
        prop_assert_eq!(m.pulse_energy, a * tau as f64 * 0.5);
        prop_assert_eq!(m.samples as usize, cfg.timing.n_steps - cfg.timing.k_score);
        // Every compensated output lies within the output limits, and the stem follows eq 1.
        let mut x = cfg.controller.bias;
        for (uc, st) in tr.u_compensated.iter().zip(&tr.stem) {
            prop_assert!((0.0..=100.0).contains(uc));
            if (uc - x).abs() <= d { prop_assert_eq!(*st, x); } else { prop_assert_eq!(st, uc); }
            x = *st;
        }
    }
}
