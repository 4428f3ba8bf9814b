//! `estimate` on odd but valid data: records the loader accepts (so non-constant, finite,
//! regularly sampled), built from the input bytes with historian quirks (tiny or huge
//! magnitudes, quantised or frozen stretches, spikes, steps, with or without a set point).
//! Never a panic; a band, when given, is finite and >= 0, and a stiction verdict carries it.
#![no_main]
use knockopt::estimate::data::{LoadOptions, parse};
use knockopt::estimate::shape::LoopType;
use knockopt::estimate::{Verdict, estimate_with};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if data.len() < 8 {
        return;
    }
    let byte = |i: usize| data[i % data.len()];
    let n = 200 + byte(0) as usize;
    let scale = [1e-6, 1e-3, 0.1, 1.0, 10.0, 1e3, 1e6][byte(1) as usize % 7];
    let quantum = [0.0, 1e-3, 0.1, 1.0][byte(2) as usize % 4] * scale;
    let loop_type = [
        LoopType::Flow,
        LoopType::Pressure,
        LoopType::Temperature,
        LoopType::Level,
        LoopType::Other,
    ][byte(3) as usize % 5];
    let with_sp = byte(4) & 1 == 1;
    // The extended estimate (fine scan, eq 4 and Kano fits) on a quarter of the inputs: it
    // is some 30 times slower under the fuzzing instrumentation.
    let full = byte(4) & 6 == 6;
    let q = |x: f64| {
        if quantum > 0.0 {
            (x / quantum).round() * quantum
        } else {
            x
        }
    };
    // OP: a walk whose steps come from the bytes (a byte of 0 freezes a stretch); PV: a
    // stuck-then-jump follower of OP (a crude band from byte 5) plus byte-driven spikes.
    let band = (byte(5) % 16) as f64 * 0.5 * scale;
    let (mut op, mut stem) = (50.0 * scale, 50.0 * scale);
    let mut text = String::from("t,sp,pv,op\n");
    for k in 0..n {
        let b = byte(8 + k);
        let step = (b as f64 - 127.5) / 127.5 * scale;
        if b != 0 {
            op += step;
        }
        if (op - stem).abs() > band {
            stem = op;
        }
        let spike = if b == 255 { 100.0 * scale } else { 0.0 };
        let pv = q(stem + spike + 0.01 * scale * ((k * 7919) % 13) as f64);
        let sp = if with_sp {
            format!("{}", 50.0 * scale + if k > n / 2 { scale } else { 0.0 })
        } else {
            String::new()
        };
        text += &format!("{k},{sp},{pv},{}\n", q(op));
    }
    let o = LoadOptions {
        min_samples: 200,
        ..LoadOptions::default()
    };
    let Ok(d) = parse(&text, Path::new("fuzz.csv"), &o) else {
        return;
    };
    let e = estimate_with(&d, loop_type, 0.5, full);
    if let Some(b) = e.d {
        assert!(b.is_finite() && b >= 0.0, "band {b}");
    }
    match e.verdict {
        Verdict::Stiction { d } | Verdict::StictionBelowCutoff { d } => {
            assert!(d.is_finite() && d >= 0.0, "verdict band {d}")
        }
        Verdict::InsufficientEvidence { .. } | Verdict::NoStiction => {}
    }
});
