//! The three-way verdict through the public API on hand-made windows (no simulator of the
//! library involved): stick-slip without an oscillation, a good valve under the same OP,
//! frozen signals and too little OP travel.

use std::path::Path;

use knockopt::estimate::data::{LoadOptions, LoopData, parse};
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::{Insufficient, Verdict, estimate};

/// splitmix64 uniform in [-0.5, 0.5).
fn uniform(k: u64) -> f64 {
    let mut z = k.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

fn window(rows: &[(f64, f64, f64)]) -> LoopData {
    let mut text = String::from("t,sp,pv,op\n");
    for (k, (sp, pv, op)) in rows.iter().enumerate() {
        text.push_str(&format!("{},{sp},{pv},{op}\n", 10 * k));
    }
    parse(&text, Path::new("window.csv"), &LoadOptions::default()).unwrap()
}

/// 750 samples of a PI-like OP on a flow loop with band `d` (eq 1): the OP ramps at an
/// irregular rate; after each slip it turns (the PV jumped past the set point) or, one time
/// in two, keeps going (a drifting load); with a good valve (`d` = 0) it turns after an
/// irregular 1.2 to 3 % of travel. No regular oscillation. Flow PV = 2 x stem + noise 0.05.
fn ramps(d: f64) -> LoopData {
    let mut u: f64 = 50.0;
    let mut x: f64 = 50.0;
    let mut rate: f64 = 0.04;
    let mut turn_at = u + 1.5;
    let mut rows = Vec::new();
    for k in 0..750u64 {
        u += rate;
        let mut turn = d == 0.0 && ((rate > 0.0 && u >= turn_at) || (rate < 0.0 && u <= turn_at));
        if (u - x).abs() > d {
            if d > 0.0 {
                turn = uniform(3000 + k) < 0.0;
            }
            x = u;
        }
        if turn || (u - 50.0).abs() > 12.0 && (u - 50.0) * rate > 0.0 {
            rate = -rate.signum() * (0.02 + 0.06 * (uniform(5000 + k) + 0.5));
            turn_at = u + rate.signum() * (1.2 + 1.8 * (uniform(7000 + k) + 0.5));
        }
        let pv = 2.0 * x + 0.05 * uniform(9000 + k);
        rows.push((100.0, pv, u + 0.002 * uniform(20000 + k)));
    }
    window(&rows)
}

#[test]
fn stick_slip_without_an_oscillation_is_stiction_with_its_band() {
    for d in [1.0, 2.0, 4.0] {
        let e = estimate(&ramps(d), LoopType::Flow, 0.5);
        let got = e.d.unwrap_or(f64::NAN);
        assert!(
            matches!(e.verdict, Verdict::Stiction { .. }) && (got - d).abs() <= 0.2 * d,
            "d = {d}: {:?} by {:?}, stick-slip {:?}",
            e.verdict,
            e.detected_by,
            e.stick_slip.band
        );
        let (lo, hi) = e.interval.unwrap();
        assert!(lo <= got && got <= hi, "{got} outside {lo} .. {hi}");
        assert!(e.stick_slip.episodes.len() >= 2);
    }
}

#[test]
fn the_quick_stage_reads_a_window_without_an_oscillation_as_the_default_does() {
    // `--quick` trims the oscillating path only (the fine scan, the valve fits and the
    // one-step fit there): here the one-step fit runs as a check of the episodes' band in
    // both stages, and everything but the stage's own flag is the same.
    let data = ramps(2.0);
    let (e, q) = (
        estimate(&data, LoopType::Flow, 0.5),
        knockopt::estimate::estimate_with(&data, LoopType::Flow, 0.5, false),
    );
    assert!(!e.error_oscillation.regular && !e.op_oscillation.regular);
    assert!(e.one_step.is_some() && !e.quick && q.quick);
    let json = |x: &knockopt::estimate::Estimate| {
        let mut v = serde_json::to_value(x).unwrap();
        v.as_object_mut().unwrap().remove("quick");
        v
    };
    assert_eq!(json(&e), json(&q));
    let text = knockopt::estimate::workflow::describe(Path::new("w.csv"), &data, &q);
    assert!(
        text.contains("quick: no effect without a regular oscillation"),
        "{text}"
    );
}

#[test]
fn a_good_valve_under_the_same_op_is_no_stiction() {
    let e = estimate(&ramps(0.0), LoopType::Flow, 0.5);
    assert_eq!(e.verdict, Verdict::NoStiction, "{:?}", e.stick_slip);
    assert!(e.stick_slip.episodes.is_empty());
    // The PV follows the OP within the sample: as it is, the window prefers the linear
    // model to every band by more than the margin, so the one-step fit does not go on to
    // block means, where eq 1's holds stand in for the timing they blur (a band of 2.2 was
    // supported on block means of 3 before that rule).
    let f = e.one_step.as_ref().expect("the one-step fit ran");
    assert!(!f.supported && f.decimation == 1, "{f:?}");
    assert!(f.aic_gain <= -knockopt::estimate::one_step::MARGIN, "{f:?}");
}

#[test]
fn frozen_signals_and_little_op_travel_are_insufficient_evidence_with_the_reason() {
    // PV frozen by compression: a new value every 5 samples only.
    let rows: Vec<(f64, f64, f64)> = (0..750u64)
        .map(|k| {
            let held = k - k % 5;
            (
                1.0,
                1.0 + 0.1 * uniform(held),
                50.0 + 5.0 * (k as f64 / 40.0).sin() + 0.01 * uniform(k + 7),
            )
        })
        .collect();
    let e = estimate(&window(&rows), LoopType::Flow, 0.5);
    assert_eq!(
        e.verdict,
        Verdict::InsufficientEvidence {
            reason: Insufficient::Frozen
        },
        "repeated {:?}",
        e.repeated
    );
    // The OP moves 0.3 % in all: a band at the cutoff (0.5 %) could not show.
    let rows: Vec<(f64, f64, f64)> = (0..750u64)
        .map(|k| {
            (
                1.0,
                1.0 + 0.1 * uniform(k),
                50.0 + 0.0004 * k as f64 + 0.01 * uniform(k + 7),
            )
        })
        .collect();
    let e = estimate(&window(&rows), LoopType::Flow, 0.5);
    assert_eq!(
        e.verdict,
        Verdict::InsufficientEvidence {
            reason: Insufficient::LittleOpTravel
        },
        "OP travel {}",
        e.op_travel
    );
}
