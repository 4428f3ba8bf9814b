//! The PI's integral discretisations (`[controller] integration`): step responses against
//! their closed forms, anti-windup in each form, the problem-file field, and the default.

mod common;

use common::load_with;
use knockopt::problem::{Action, AntiWindup, Integration, PiConfig};
use knockopt::sim::controller::Pi;
use knockopt::sim::{Exogenous, NoTrace, rollout};

fn pi(integration: Integration, op_min: f64, op_max: f64, aw: AntiWindup) -> PiConfig {
    PiConfig {
        kc: 2.0,
        ti: Some(5.0),
        action: Action::Reverse,
        bias: 0.0,
        op_min,
        op_max,
        anti_windup: aw,
        tt: 5.0,
        integration,
    }
}

#[test]
fn step_responses_equal_their_closed_forms() {
    // Unit error step at k = 0, h = 1, Kc = 2, Ti = 5 (h/Ti = 0.2), no limits reached:
    // continuous PI u(t) = Kc (1 + t/Ti); forward u_k = Kc (1 + k h/Ti), backward
    // Kc (1 + (k+1) h/Ti), trapezoidal Kc (1 + (k+1/2) h/Ti).
    for (form, offset) in [
        (Integration::Forward, 0.0),
        (Integration::Backward, 1.0),
        (Integration::Trapezoidal, 0.5),
    ] {
        let mut c = Pi::new(&pi(form, -1e9, 1e9, AntiWindup::Conditional), 1.0);
        for k in 0..200 {
            let u = c.step(1.0, 0.0);
            let want = 2.0 * (1.0 + (k as f64 + offset) * 0.2);
            assert!(
                (u - want).abs() <= 1e-12 * want,
                "{form:?} k = {k}: {u} vs {want}"
            );
            // Within one step's integral of the continuous PI at t = k h.
            let cont = 2.0 * (1.0 + k as f64 * 0.2);
            assert!((u - cont).abs() <= 2.0 * 0.2 + 1e-12);
        }
    }
}

#[test]
fn a_ramp_error_separates_the_three_forms_as_their_formulas_say() {
    // e_k = k: forward I_k = Kc h/Ti sum_{j<k} j, backward sum_{j<=k} j, trapezoidal the
    // mean of the two.
    let mut forms = Vec::new();
    for form in [
        Integration::Forward,
        Integration::Backward,
        Integration::Trapezoidal,
    ] {
        let mut c = Pi::new(&pi(form, -1e12, 1e12, AntiWindup::Conditional), 1.0);
        let u: Vec<f64> = (0..50).map(|k| c.step(k as f64, 0.0)).collect();
        forms.push(u);
    }
    for (k, ((fw, bw), tr)) in forms[0].iter().zip(&forms[1]).zip(&forms[2]).enumerate() {
        let kf = k as f64;
        let below = 0.4 * (kf * (kf - 1.0) / 2.0); // Kc h/Ti = 0.4
        let upto = 0.4 * (kf * (kf + 1.0) / 2.0);
        assert!((fw - (2.0 * kf + below)).abs() < 1e-9, "forward {k}");
        assert!((bw - (2.0 * kf + upto)).abs() < 1e-9, "backward {k}");
        assert!(
            (tr - (2.0 * kf + 0.5 * (below + upto))).abs() < 1e-9,
            "trapezoidal {k}"
        );
    }
}

#[test]
fn conditional_anti_windup_holds_the_integral_in_every_form() {
    for form in [
        Integration::Forward,
        Integration::Backward,
        Integration::Trapezoidal,
    ] {
        let mut c = Pi::new(&pi(form, 0.0, 10.0, AntiWindup::Conditional), 1.0);
        // Error +1 for 100 steps: the output saturates at 10 after a few steps.
        for _ in 0..100 {
            assert!(c.step(1.0, 0.0) <= 10.0);
        }
        // The integral stopped near the limit (not 100 x 0.4 = 40 above zero).
        assert!(
            c.integral() < 10.0,
            "{form:?}: integral wound up to {}",
            c.integral()
        );
        // The error reverses: the output leaves the limit at once.
        let u = c.step(-1.0, 0.0);
        assert!(u < 10.0, "{form:?}: still saturated at {u}");
        // Back-calculation keeps the integral bounded too.
        let mut b = Pi::new(&pi(form, 0.0, 10.0, AntiWindup::BackCalculation), 1.0);
        for _ in 0..1000 {
            b.step(1.0, 0.0);
        }
        assert!(b.integral() < 20.0, "{form:?}: {}", b.integral());
    }
}

#[test]
fn the_problem_field_selects_the_form_and_the_default_is_forward() {
    let base = load_with("first-order.toml", |_| {});
    assert_eq!(base.controller.integration, Integration::Forward);
    let exo = Exogenous::new(&base, base.seed);
    let s = base.knocker.setting;
    let run = |form: Integration| {
        let cfg = load_with("first-order.toml", |p| p.controller.integration = form);
        rollout(&cfg, &exo, s, &mut NoTrace).unwrap()
    };
    let def = rollout(&base, &exo, s, &mut NoTrace).unwrap();
    let fwd = run(Integration::Forward);
    assert_eq!(def.sum_e2.to_bits(), fwd.sum_e2.to_bits());
    // h/Ti = 1 on this loop: the three forms give different loops.
    let bwd = run(Integration::Backward);
    let trap = run(Integration::Trapezoidal);
    assert_ne!(fwd.sum_e2, bwd.sum_e2);
    assert_ne!(fwd.sum_e2, trap.sum_e2);
    assert_ne!(bwd.sum_e2, trap.sum_e2);
    // In TOML, and a bad value is refused with the field.
    let text = std::fs::read_to_string(common::problem_path("first-order.toml")).unwrap();
    let with = |v: &str| {
        text.replacen(
            "[controller]",
            &format!("[controller]\nintegration = {v}"),
            1,
        )
    };
    let p = std::path::Path::new("x.toml");
    let cfg = knockopt::problem::ProblemFile::from_toml(&with("\"trapezoidal\""), p)
        .unwrap()
        .check(p)
        .unwrap();
    assert_eq!(cfg.controller.integration, Integration::Trapezoidal);
    let e = knockopt::problem::ProblemFile::from_toml(&with("\"tustin\""), p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("integration") && e.contains("forward") && e.contains("trapezoidal"),
        "{e}"
    );
}
