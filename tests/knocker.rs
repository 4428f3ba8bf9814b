//! The knocker's pulse train and sign logic on hand-made control signals.

use knockopt::problem::KnockerSetting;
use knockopt::sim::knocker::Knocker;

fn pulses(k: &mut Knocker, u: &[f64]) -> Vec<f64> {
    u.iter()
        .map(|&x| {
            k.push(x);
            k.pulse()
        })
        .collect()
}

#[test]
fn pulse_train_follows_the_direction_of_the_control_signal() {
    let s = KnockerSetting::new(1.5, 2, 5).unwrap();
    let mut k = Knocker::new(s, 3, 50.0);
    // Rising signal: +a for tau = 2 samples out of every hk = 5.
    let up: Vec<f64> = (1..=10).map(|i| 50.0 + i as f64).collect();
    assert_eq!(
        pulses(&mut k, &up),
        vec![1.5, 1.5, 0.0, 0.0, 0.0, 1.5, 1.5, 0.0, 0.0, 0.0]
    );
    // Falling signal: the sign flips at the next pulse start, and is held for the pulse.
    // (Window [59, 60, 58] at that start: slope weights -1, 0, 1 give -1 < 0.)
    let down: Vec<f64> = (1..=5).map(|i| 60.0 - 2.0 * i as f64).collect();
    assert_eq!(pulses(&mut k, &down), vec![-1.5, -1.5, 0.0, 0.0, 0.0]);
}

#[test]
fn zero_slope_keeps_the_last_sign_and_none_before_any_direction() {
    let s = KnockerSetting::new(1.0, 1, 2).unwrap();
    let mut k = Knocker::new(s, 4, 50.0);
    // Constant signal from the start: no direction known yet -> no pulses.
    assert_eq!(pulses(&mut k, &[50.0; 6]), vec![0.0; 6]);
    // A falling stretch sets the sign to -1 ...
    assert_eq!(
        pulses(&mut k, &[49.0, 48.0, 47.0, 46.0]),
        vec![-1.0, 0.0, -1.0, 0.0]
    );
    // ... which a flat stretch keeps.
    assert_eq!(
        pulses(&mut k, &[46.0; 8]),
        vec![-1.0, 0.0, -1.0, 0.0, -1.0, 0.0, -1.0, 0.0]
    );
}

#[test]
fn slope_is_least_squares_over_the_window() {
    let s = KnockerSetting::new(1.0, 1, 3).unwrap();
    let mut k = Knocker::new(s, 5, 0.0);
    // Window [0, 10, 0, 0, 1]: centred weights -2..2 give 0*-2 + 10*-1 + 0 + 0 + 1*2 = -8:
    // a falling least-squares slope although the last step rises.
    for u in [0.0, 10.0, 0.0, 0.0, 1.0] {
        k.push(u);
    }
    assert_eq!(k.slope_numerator(), -8.0);
    assert_eq!(k.pulse(), -1.0);
}

#[test]
fn energy_is_a_times_tau_in_time_units() {
    let s = KnockerSetting::new(2.96, 2, 5).unwrap();
    assert!((s.energy(0.5) - 2.96).abs() < 1e-15);
    assert!(KnockerSetting::new(1.0, 5, 5).is_err());
    assert!(KnockerSetting::new(1.0, 0, 5).is_err());
    assert!(KnockerSetting::new(-1.0, 1, 5).is_err());
    assert!(KnockerSetting::new(f64::NAN, 1, 5).is_err());
}
