//! The data CSV loader: never a panic; loaded data are finite, equally long and have a
//! positive sampling time.
#![no_main]
use knockopt::estimate::data::{LoadOptions, Missing, parse};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for missing in [Missing::Reject, Missing::Interpolate, Missing::Drop] {
        let o = LoadOptions {
            missing,
            min_samples: 3,
            ..LoadOptions::default()
        };
        if let Ok(d) = parse(text, Path::new("fuzz.csv"), &o) {
            assert!(d.ts.is_finite() && d.ts > 0.0);
            assert_eq!(d.pv.len(), d.op.len());
            assert!(d.pv.iter().chain(&d.op).all(|v| v.is_finite()));
        }
    }
});
