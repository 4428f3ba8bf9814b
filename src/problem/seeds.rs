//! The default noise seeds of a problem's scenarios: training, validation (and hold-out)
//! seeds as the optimiser draws them when the `[optimize]` section does not list them, and
//! the validation seeds other workflows judge on (`sweep`).

use super::LoopConfig;

/// Default number of validation seeds.
pub const DEFAULT_VALIDATION_SEEDS: usize = 16;
/// Default number of training seeds.
pub const DEFAULT_TRAINING_SEEDS: u64 = 4;

/// The default training seeds: `seed, seed + 1, ...` (4 of them, wrapping at `u64::MAX`).
pub fn default_training_seeds(seed: u64) -> Vec<u64> {
    (0..DEFAULT_TRAINING_SEEDS)
        .map(|i| seed.wrapping_add(i))
        .collect()
}

/// The default validation (or hold-out) seeds: the `n` smallest seeds above the largest of
/// `training` (wrapping), none of them in `training`.
pub fn default_validation_seeds(training: &[u64], n: usize) -> Vec<u64> {
    let mut s = training.iter().copied().max().unwrap_or(0);
    let mut v = Vec::with_capacity(n);
    while v.len() < n {
        s = s.wrapping_add(1);
        if !training.contains(&s) && !v.contains(&s) {
            v.push(s);
        }
    }
    v
}

/// The validation seeds of `cfg` as the optimiser uses them with no overrides: the
/// `[optimize]` section's `validation_seeds`, else the [`DEFAULT_VALIDATION_SEEDS`] seeds
/// after its training seeds (`seeds`, else [`default_training_seeds`] of the problem's
/// seed). Not checked here (the optimiser checks them with the rest of its section).
pub fn validation_seeds(cfg: &LoopConfig) -> Vec<u64> {
    let raw = cfg.optimize.as_ref();
    raw.and_then(|r| r.validation_seeds.clone())
        .unwrap_or_else(|| {
            let training = raw
                .and_then(|r| r.seeds.clone())
                .unwrap_or_else(|| default_training_seeds(cfg.seed));
            default_validation_seeds(&training, DEFAULT_VALIDATION_SEEDS)
        })
}
