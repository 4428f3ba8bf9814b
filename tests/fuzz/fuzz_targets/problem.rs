//! Problem TOML -> validated config: never a panic; a valid config has finite, positive
//! timing and a knocker with tau < hk.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let p = Path::new("fuzz.toml");
    if let Ok(raw) = knockopt::problem::ProblemFile::from_toml(text, p)
        && let Ok(cfg) = raw.check(p)
    {
        assert!(cfg.timing.h.is_finite() && cfg.timing.h > 0.0);
        if let Some(s) = cfg.knocker.setting {
            assert!(s.tau >= 1 && s.tau < s.hk && s.a.is_finite());
        }
    }
});
