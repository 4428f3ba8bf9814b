//! Lanes: settings stepped in lockstep (SIMD) give, on every lane, exactly the scalar
//! rollout's figures, on every instruction set this CPU has, with the prefix shared or not,
//! with one thread or two.

mod common;

use common::{PAPER_CASES, load_with};
use knockopt::problem::{AntiWindup, Integration, KnockerSetting, LoopConfig, RawValve};
use knockopt::sim::{
    BatchOptions, Exogenous, Isa, NoTrace, RolloutStats, Trace, rollout, rollout_batch,
};

/// Every field as bits: `==` on f64 would let `-0.0` pass for `0.0`.
fn bits(s: &RolloutStats) -> Vec<u64> {
    vec![
        s.n,
        s.sum_e2.to_bits(),
        s.sum_abs_e.to_bits(),
        s.reversals,
        s.moves,
        s.travel.to_bits(),
        s.net_displacement.to_bits(),
        s.sum_pv.to_bits(),
        s.sum_pv2.to_bits(),
        s.sum_op.to_bits(),
        s.sum_op2.to_bits(),
        s.saturated,
        s.pulses,
    ]
}

/// 19 settings (not a multiple of any lane count), knocker off among them, amplitudes from
/// nothing to far beyond the band, widths and periods from the smallest.
fn settings(cfg: &LoopConfig) -> Vec<Option<KnockerSetting>> {
    let d = cfg.knocker.d_estimate.max(0.1);
    let mut v = vec![None];
    for (i, (tau, hk)) in [(1, 2), (2, 5), (3, 7), (1, 20), (5, 6), (2, 3)]
        .into_iter()
        .enumerate()
    {
        for m in [0.0, 0.5, 2.5] {
            let a = d * (m + 0.1 * i as f64);
            v.push(Some(KnockerSetting::new(a, tau, hk).unwrap()));
        }
    }
    assert_eq!(v.len(), 19);
    v
}

fn check(label: &str, cfg: &LoopConfig) {
    let exo = Exogenous::new(cfg, cfg.seed);
    let set = settings(cfg);
    let want: Vec<_> = set
        .iter()
        .map(|s| rollout(cfg, &exo, *s, &mut NoTrace).map(|st| bits(&st)))
        .collect();
    let isas: Vec<Isa> = [Isa::Scalar, Isa::Baseline, Isa::Avx2, Isa::Avx512]
        .into_iter()
        .filter(|i| i.available())
        .collect();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        for &isa in &isas {
            for share_prefix in [true, false] {
                let opts = BatchOptions { share_prefix, isa };
                let got = pool.install(|| rollout_batch(cfg, &exo, &set, opts, &|| {}));
                assert_eq!(got.len(), set.len());
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    let g = g.as_ref().map(bits);
                    match (&g, w) {
                        (Ok(g), Ok(w)) => assert_eq!(
                            g,
                            w,
                            "{label}: setting {i} {:?} differs on {} (prefix shared \
                             {share_prefix}, {threads} threads)",
                            set[i],
                            isa.name()
                        ),
                        (Err(g), Err(w)) => assert_eq!(g.to_string(), w.to_string()),
                        _ => panic!("{label}: setting {i}: {g:?} against {w:?}"),
                    }
                }
            }
        }
    }
}

#[test]
fn every_lane_equals_the_scalar_rollout_in_every_paper_case() {
    for name in PAPER_CASES {
        check(name, &load_with(name, |_| {}));
    }
}

#[test]
fn every_valve_model_and_a_general_order_plant_in_lanes() {
    let valves = [
        RawValve::Linear,
        RawValve::Asymmetric {
            d_up: 0.3,
            d_down: 0.1,
        },
        RawValve::TimeVarying {
            d0: Some(0.2),
            drift: 1e-4,
            schedule: vec![],
            stroke: vec![],
        },
        RawValve::Kano { s: 0.4, j: 0.1 },
    ];
    for v in valves {
        let label = format!("third-order with {v:?}");
        check(
            &label,
            &load_with("third-order.toml", |p| p.valve = v.clone()),
        );
    }
    // Order 5 has no fixed-size form: the general plant in replicated lanes.
    let cfg = load_with("third-order.toml", |p| {
        p.process = toml::from_str(
            "kind = \"lti\"\nnum = [6.0]\nden = [48.0, 44.0, 12.0, 1.0, 0.1, 0.01]\nu0 = 50.0\ny0 = 0.0",
        )
        .unwrap();
    });
    check("fifth-order", &cfg);
}

/// The lone rollout takes the PI's and the knocker's output limits, the anti-windup test
/// and the eq 1 band test as predicted branches, the lanes as branch-free selects: on a loop
/// held against tight output limits (every anti-windup scheme and integral form) the two
/// must still agree bit for bit, and the limits must actually be hit.
#[test]
fn saturating_loops_agree_between_lanes_and_the_lone_rollout() {
    for anti_windup in [AntiWindup::Conditional, AntiWindup::BackCalculation] {
        for integration in [
            Integration::Forward,
            Integration::Backward,
            Integration::Trapezoidal,
        ] {
            let cfg = load_with("first-order.toml", |p| {
                p.controller.op_min = Some(49.7);
                p.controller.op_max = Some(50.3);
                p.controller.anti_windup = anti_windup;
                p.controller.integration = integration;
            });
            let exo = Exogenous::new(&cfg, cfg.seed);
            let saturated: u64 = settings(&cfg)
                .iter()
                .map(|s| rollout(&cfg, &exo, *s, &mut NoTrace).map_or(0, |st| st.saturated))
                .sum();
            assert!(
                saturated > 1000,
                "{anti_windup:?}/{integration:?}: the limits are hit only {saturated} times"
            );
            check(
                &format!("first-order {anti_windup:?} {integration:?}"),
                &cfg,
            );
        }
    }
}

#[test]
fn a_diverging_lane_reports_its_own_error_and_spares_the_others() {
    // A tight divergence limit that the largest amplitudes break and the smallest do not.
    // No set-point step: the knocker-off loop only limit-cycles around its operating point.
    let cfg = load_with("third-order.toml", |p| p.setpoint = None);
    let exo = Exogenous::new(&cfg, cfg.seed);
    let mut tr = Trace::for_config(&cfg);
    rollout(&cfg, &exo, None, &mut tr).unwrap();
    let peak = (0..tr.t.len())
        .map(|k| (tr.pv_true[k] - cfg.y0 - exo.d_out[k]).abs())
        .fold(0.0, f64::max);
    // The knocker-off excursion (which a zero amplitude repeats) stays inside the limit;
    // big pulses cross it.
    let mut tight = cfg.clone();
    tight.divergence_limit = peak * 1.05;
    let set = settings(&tight);
    let got = rollout_batch(&tight, &exo, &set, BatchOptions::default(), &|| {});
    let mut errs = 0;
    for (s, g) in set.iter().zip(&got) {
        let w = rollout(&tight, &exo, *s, &mut NoTrace);
        match (g, &w) {
            (Ok(g), Ok(w)) => assert_eq!(bits(g), bits(w)),
            (Err(g), Err(w)) => {
                errs += 1;
                assert_eq!(g.to_string(), w.to_string())
            }
            _ => panic!("{s:?}: {g:?} against {w:?}"),
        }
    }
    assert!(
        errs > 0 && errs < set.len(),
        "the test needs some diverging lanes and some not: {errs}"
    );
}
