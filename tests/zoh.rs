//! Exact zero-order-hold discretisation against analytic step responses.

use knockopt::sim::process::Lti;

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn first_order_step_matches_analytic() {
    let (k, tau, h) = (0.4, 0.1, 0.005);
    let l = Lti::from_tf(&[k], &[tau, 1.0], 0.0, h).unwrap();
    let y = l.step_response(400);
    let exact: Vec<f64> = (0..400)
        .map(|i| k * (1.0 - (-(i as f64) * h / tau).exp()))
        .collect();
    assert!(max_err(&y, &exact) < 1e-12, "err {}", max_err(&y, &exact));
    assert!((l.dc_gain - k).abs() < 1e-15);
}

#[test]
fn second_order_overdamped_step_matches_analytic() {
    // 3 / ((2s+1)(5s+1)) = 3 / (10 s^2 + 7 s + 1)
    let (k, t1, t2, h) = (3.0, 2.0, 5.0, 0.1);
    let l = Lti::from_tf(&[k], &[10.0, 7.0, 1.0], 0.0, h).unwrap();
    let y = l.step_response(600);
    let exact: Vec<f64> = (0..600)
        .map(|i| {
            let t = i as f64 * h;
            k * (1.0 - (t1 * (-t / t1).exp() - t2 * (-t / t2).exp()) / (t1 - t2))
        })
        .collect();
    assert!(max_err(&y, &exact) < 1e-11, "err {}", max_err(&y, &exact));
}

#[test]
fn second_order_underdamped_step_matches_analytic() {
    // wn^2 / (s^2 + 2 zeta wn s + wn^2), zeta = 0.2, wn = 1.5
    let (z, wn, h) = (0.2f64, 1.5f64, 0.05);
    let l = Lti::from_tf(&[wn * wn], &[1.0, 2.0 * z * wn, wn * wn], 0.0, h).unwrap();
    let y = l.step_response(800);
    let wd = wn * (1.0 - z * z).sqrt();
    let phi = (1.0 - z * z).sqrt().atan2(z);
    let exact: Vec<f64> = (0..800)
        .map(|i| {
            let t = i as f64 * h;
            1.0 - (-z * wn * t).exp() / (1.0 - z * z).sqrt() * (wd * t + phi).sin()
        })
        .collect();
    assert!(max_err(&y, &exact) < 1e-11, "err {}", max_err(&y, &exact));
}

#[test]
fn fractional_dead_time_is_exact() {
    // 1.54 e^{-1.07 s} / (5.93 s + 1) at h = 0.1: 10 whole samples + 0.7 h.
    let (k, tau, l_d, h) = (1.54, 5.93, 1.07, 0.1);
    let l = Lti::from_tf(&[k], &[tau, 1.0], l_d, h).unwrap();
    assert_eq!(l.delay_samples, 10);
    assert!(l.fractional);
    let y = l.step_response(300);
    let exact: Vec<f64> = (0..300)
        .map(|i| {
            let t = i as f64 * h;
            if t <= l_d {
                0.0
            } else {
                k * (1.0 - (-(t - l_d) / tau).exp())
            }
        })
        .collect();
    assert!(max_err(&y, &exact) < 1e-12, "err {}", max_err(&y, &exact));
    // Not a rounded delay: the 11th sample is already nonzero, the 10th is not.
    assert_eq!(y[10], 0.0);
    assert!(y[11] > 0.0);
}

#[test]
fn whole_sample_dead_time_second_order() {
    let h = 0.5;
    let l = Lti::from_tf(&[2.0], &[3.0, 4.0, 1.0], 1.5, h).unwrap(); // (3s+1)(s+1), L = 3h
    assert_eq!(l.delay_samples, 3);
    assert!(!l.fractional);
    let y = l.step_response(100);
    let exact: Vec<f64> = (0..100)
        .map(|i| {
            let t = i as f64 * h - 1.5;
            if t <= 0.0 {
                0.0
            } else {
                2.0 * (1.0 - (3.0 * (-t / 3.0).exp() - (-t).exp()) / 2.0)
            }
        })
        .collect();
    assert!(max_err(&y, &exact) < 1e-12, "err {}", max_err(&y, &exact));
}

#[test]
fn integrating_process_ramps() {
    // 0.02 / s: a unit step gives y = 0.02 t exactly.
    let h = 1.0;
    let l = Lti::from_tf(&[0.02], &[1.0, 0.0], 0.0, h).unwrap();
    assert_eq!(l.integrators, 1);
    assert!(l.dc_gain.is_infinite());
    let y = l.step_response(50);
    for (i, v) in y.iter().enumerate() {
        assert!((v - 0.02 * i as f64).abs() < 1e-12, "{i}: {v}");
    }
    // Integrator with lag: 1/(s(2s+1)): y = t - 2 (1 - e^{-t/2})
    let l = Lti::from_tf(&[1.0], &[2.0, 1.0, 0.0], 0.0, 0.25).unwrap();
    let y = l.step_response(200);
    for (i, v) in y.iter().enumerate() {
        let t = i as f64 * 0.25;
        let e = t - 2.0 * (1.0 - (-t / 2.0).exp());
        assert!((v - e).abs() < 1e-10, "{i}: {v} vs {e}");
    }
}

#[test]
fn improper_and_degenerate_transfer_functions_are_rejected() {
    let e = Lti::from_tf(&[1.0, 0.0], &[1.0, 1.0], 0.0, 0.1).unwrap_err();
    assert_eq!(e.0, "num");
    assert!(e.1.contains("strictly proper"), "{}", e.1);
    let e = Lti::from_tf(&[1.0], &[0.0, 2.0], 0.0, 0.1).unwrap_err();
    assert_eq!(e.0, "den");
    let e = Lti::from_tf(&[0.0], &[1.0, 1.0], 0.0, 0.1).unwrap_err();
    assert_eq!(e.0, "num");
    let e = Lti::from_tf(&[1.0], &[1.0, f64::NAN], 0.0, 0.1).unwrap_err();
    assert_eq!(e.0, "den");
    let e = Lti::from_tf(&[1.0], &[1.0, 1.0], -1.0, 0.1).unwrap_err();
    assert_eq!(e.0, "dead_time");
}

#[test]
fn fifth_order_uses_the_general_path_and_matches_analytic() {
    // 1/(s+1)^5 = 1/(s^5 + 5 s^4 + 10 s^3 + 10 s^2 + 5 s + 1):
    // y(t) = 1 - e^{-t} sum_{k=0}^{4} t^k / k!
    let l = Lti::from_tf(&[1.0], &[1.0, 5.0, 10.0, 10.0, 5.0, 1.0], 0.0, 0.1).unwrap();
    assert_eq!(l.n, 5);
    let y = l.step_response(300);
    for (i, v) in y.iter().enumerate() {
        let t = i as f64 * 0.1;
        let mut s = 0.0;
        let mut term = 1.0;
        for k in 0..5 {
            if k > 0 {
                term *= t / k as f64;
            }
            s += term;
        }
        let e = 1.0 - (-t).exp() * s;
        assert!((v - e).abs() < 1e-9, "{i}: {v} vs {e}");
    }
}
