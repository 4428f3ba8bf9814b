//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use knockopt::problem::{LoopConfig, ProblemFile};

/// Path of a bundled problem.
pub fn problem_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(name)
}

/// Parse a bundled problem, apply `edit` to the unchecked file, validate.
pub fn load_with(name: &str, edit: impl FnOnce(&mut ProblemFile)) -> LoopConfig {
    let p = problem_path(name);
    let mut raw = ProblemFile::read(&p).expect("read problem");
    edit(&mut raw);
    raw.check(&p).expect("valid problem")
}

/// All paper cases bundled in problems/.
pub const PAPER_CASES: &[&str] = &[
    "first-order.toml",
    "third-order.toml",
    "foptd-physical.toml",
    "level-d4.toml",
    "level-d6.toml",
    "level-asymmetric.toml",
    "cstr-d4.toml",
];
