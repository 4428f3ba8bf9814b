//! Each valve model on hand-made input sequences.

use knockopt::problem::PhysicalValveParams;
use knockopt::sim::valve::{Asymmetric, Kano, OneParameter, Physical, TimeVarying, Valve};

fn run(v: &mut impl Valve, u: &[f64]) -> Vec<f64> {
    u.iter().map(|&x| v.step(x)).collect()
}

#[test]
fn one_parameter_holds_inside_band_and_jumps_outside() {
    let mut v = OneParameter::new(2.0, 50.0);
    let x = run(&mut v, &[51.0, 52.0, 52.5, 51.0, 50.6, 50.4, 49.0, 48.3]);
    // |u - x| <= 2 holds (52 - 50 = 2 is inside: eq 1 uses <=); 52.5 jumps; back down
    // 51.0 and 50.6 are within 2 of 52.5 ... 50.4 is 2.1 below: jump.
    assert_eq!(x, vec![50.0, 50.0, 52.5, 52.5, 52.5, 50.4, 50.4, 48.3]);
}

#[test]
fn one_parameter_zero_band_is_linear() {
    let mut v = OneParameter::new(0.0, 10.0);
    let u = [10.0, 10.5, 9.0, 9.0, 42.0];
    assert_eq!(run(&mut v, &u), u.to_vec());
}

#[test]
fn asymmetric_bands_differ_up_and_down() {
    let mut v = Asymmetric::new(2.0, 1.0, 50.0);
    let x = run(&mut v, &[51.5, 52.0, 52.1, 51.2, 51.1, 51.0, 53.0, 53.1]);
    // up needs > 2: 52.1 moves; down needs > 1: 51.2 (0.9) and 51.1 (1.0) hold, 51.0 moves;
    // up again: 53.0 is exactly 2 above (holds), 53.1 moves.
    assert_eq!(x, vec![50.0, 50.0, 52.1, 52.1, 52.1, 51.0, 51.0, 53.1]);
}

#[test]
fn time_varying_band_follows_schedule_and_drift() {
    // Band 1% until t = 10, ramps to 3% at t = 20 (h = 1).
    let mut v = TimeVarying::new(0.0, 0.0, &[[10.0, 1.0], [20.0, 3.0]], &[], 1.0, 50.0);
    assert_eq!(v.band(5, 50.0), 1.0);
    assert_eq!(v.band(15, 50.0), 2.0);
    assert_eq!(v.band(25, 50.0), 3.0);
    // At k = 0 the band is 1: 51.5 moves.
    assert_eq!(v.step(51.5), 51.5);
    // Drift: 1% + 0.1%/time unit.
    let d = TimeVarying::new(1.0, 0.1, &[], &[], 1.0, 50.0);
    assert!((d.band(10, 50.0) - 2.0).abs() < 1e-12);
    // Stroke profile: worn near 20% of stroke.
    let s = TimeVarying::new(
        0.0,
        0.0,
        &[],
        &[[0.0, 4.0], [20.0, 4.0], [40.0, 1.0]],
        1.0,
        50.0,
    );
    assert_eq!(s.band(0, 10.0), 4.0);
    assert!((s.band(0, 30.0) - 2.5).abs() < 1e-12);
    assert_eq!(s.band(0, 80.0), 1.0);
}

/// A ramp from `a` to `b` in steps of 0.1.
fn ramp(a: f64, b: f64) -> Vec<f64> {
    let n = ((b - a).abs() / 0.1).round() as usize;
    (1..=n).map(|i| a + (b - a) * i as f64 / n as f64).collect()
}

/// Up from 50 to 60, then down to 40; returns (u, x).
fn kano_up_down(s: f64, j: f64) -> (Vec<f64>, Vec<f64>) {
    let mut v = Kano::new(s, j, 50.0, 0.0, 100.0);
    let mut u = ramp(50.0, 60.0);
    u.extend(ramp(60.0, 40.0));
    let x = run(&mut v, &u);
    (u, x)
}

/// Largest single-sample stem jump after the reversal at index `from`.
fn largest_jump(x: &[f64], from: usize) -> f64 {
    x[from..]
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn kano_case_1_no_stiction() {
    let (u, x) = kano_up_down(0.0, 0.0);
    for (a, b) in u.iter().zip(&x) {
        assert!((a - b).abs() < 1e-12);
    }
}

#[test]
fn kano_case_2_pure_deadband() {
    // J = 0: no jump, the stem lags the input by S/2 once moving, reversal costs S.
    let (u, x) = kano_up_down(2.0, 0.0);
    let top = 100; // index of u = 60
    assert!((x[top - 1] - (60.0 - 1.0)).abs() < 1e-9);
    // Going down the stem stays until u < 60 - S = 58.
    for i in top..top + 20 {
        assert_eq!(x[i], x[top - 1], "moved at u = {}", u[i]);
    }
    assert!((x[top + 25] - (u[top + 25] + 1.0)).abs() < 1e-9);
    assert!(largest_jump(&x, top) < 0.1 + 1e-9);
}

#[test]
fn kano_case_3_stiction_undershoot() {
    // S > J: after a reversal the stem jumps by about J and lags by (S - J)/2.
    let (u, x) = kano_up_down(3.0, 1.0);
    let top = 100;
    let jump = largest_jump(&x, top);
    assert!((jump - 1.0).abs() <= 0.1 + 1e-9, "jump {jump}");
    let last = x.len() - 1;
    assert!((x[last] - (u[last] + 1.0)).abs() < 1e-9);
}

#[test]
fn kano_case_4_no_offset() {
    // S = J: pure stick-slip, the moving stem follows u exactly.
    let (u, x) = kano_up_down(2.0, 2.0);
    let top = 100;
    let jump = largest_jump(&x, top);
    assert!((jump - 2.0).abs() <= 0.1 + 1e-9, "jump {jump}");
    let last = x.len() - 1;
    assert!((x[last] - u[last]).abs() < 1e-9);
}

#[test]
fn kano_case_5_overshoot() {
    // J > S: the stem overshoots the input by (J - S)/2.
    let (u, x) = kano_up_down(1.0, 2.0);
    let last = x.len() - 1;
    assert!(
        (x[last] - (u[last] - 0.5)).abs() < 1e-9,
        "{} vs {}",
        x[last],
        u[last]
    );
    let jump = largest_jump(&x, 100);
    assert!((jump - 2.0).abs() <= 0.1 + 1e-9, "jump {jump}");
}

#[test]
fn kano_same_direction_restart_needs_only_j() {
    let mut v = Kano::new(3.0, 1.0, 50.0, 0.0, 100.0);
    for u in ramp(50.0, 55.0) {
        v.step(u);
    }
    let x_moving = v.position();
    // Hold: the valve stops at u_s = 55.
    assert_eq!(v.step(55.0), x_moving);
    // Continue up: within J = 1 it stays, beyond J it moves.
    assert_eq!(v.step(55.9), x_moving);
    let x = v.step(56.1);
    assert!((x - (56.1 - 1.0)).abs() < 1e-12, "{x}");
}

fn paper_valve() -> PhysicalValveParams {
    PhysicalValveParams {
        m: 0.1,
        k: 2.0,
        sa: 2.0,
        fv: 0.1,
        fs: 0.25,
        fc: 0.15,
        vs: 0.01,
        delta: 2.0,
        substeps: 100,
    }
}

#[test]
fn physical_valve_sticks_below_static_friction() {
    let p = paper_valve();
    let mut v = Physical::new(p, 0.1, 50.0, 0.0, 100.0);
    // Net force Sa*(u) - k*x = 2 * 0.12 = 0.24 N < Fs = 0.25 N: no motion at all.
    for _ in 0..200 {
        assert_eq!(v.step(50.12), 50.0);
    }
    assert_eq!(v.velocity(), 0.0);
}

#[test]
fn physical_valve_slips_above_static_friction_and_sticks_again() {
    let p = paper_valve();
    let mut v = Physical::new(p, 0.1, 50.0, 0.0, 100.0);
    // 2 * 0.2 = 0.4 N > 0.25 N: breaks away, then comes to rest with |net force| < Fs.
    let xs: Vec<f64> = (0..600).map(|_| v.step(50.2)).collect();
    assert!(xs[0] > 50.0, "no break-away");
    assert_eq!(v.velocity(), 0.0, "still moving after 60 s");
    let fe = p.sa * 50.2 - p.k * v.position();
    assert!(fe.abs() < p.fs, "rests with net force {fe}");
    // Rest position is within the friction band around the frictionless position 50.2.
    assert!((v.position() - 50.2).abs() < p.fs / p.k + 1e-9);
    assert!(v.position() > 50.0);
}

#[test]
fn physical_valve_reversal_needs_fs_plus_fc() {
    let p = paper_valve();
    let mut v = Physical::new(p, 0.1, 50.0, 0.0, 100.0);
    for _ in 0..600 {
        v.step(51.0);
    }
    let rest = v.position();
    assert_eq!(v.velocity(), 0.0);
    // Decrease the input just short of the reversal threshold: no motion.
    let fe_rest = p.sa * 51.0 - p.k * rest;
    let u_hold = (p.k * rest - p.fs + 0.01) / p.sa; // net force -Fs + 0.01
    assert!(u_hold < 51.0);
    for _ in 0..100 {
        assert_eq!(v.step(u_hold), rest);
    }
    let u_go = (p.k * rest - p.fs - 0.01) / p.sa;
    v.step(u_go);
    assert!(
        v.position() < rest,
        "did not reverse (rest force {fe_rest})"
    );
}
