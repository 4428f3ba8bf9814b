//! The batch manifest: never a panic; every accepted row names an existing file and has
//! finite non-negative numbers.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // Relative to the crate's problems/ folder, so that rows can name real files.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../problems/manifest.csv");
    if let Ok(rows) = knockopt::batch::parse_manifest_text(text, &p) {
        for (f, j) in rows {
            assert!(f.is_file());
            for v in [
                j.kc,
                j.ti,
                j.ts,
                j.cost_per_1000_reversals,
                j.variability_cost,
            ]
            .into_iter()
            .flatten()
            {
                assert!(v.is_finite() && v >= 0.0);
            }
        }
    }
});
