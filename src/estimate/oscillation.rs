//! Oscillation detection: zero crossings with hysteresis, cycle periods and amplitudes, and
//! a regularity index in the manner of Thornhill et al. (2003): `r = mean(T) / (3 std(T))`.

use serde::Serialize;

/// Mean of a slice.
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Standard deviation.
pub fn std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// Centred moving average of width `w` (odd, clipped at the ends).
pub fn smooth(v: &[f64], w: usize) -> Vec<f64> {
    let h = w / 2;
    if h == 0 {
        return v.to_vec();
    }
    let mut pre = vec![0.0; v.len() + 1];
    for i in 0..v.len() {
        pre[i + 1] = pre[i] + v[i];
    }
    (0..v.len())
        .map(|i| {
            let a = i.saturating_sub(h);
            let b = (i + h + 1).min(v.len());
            (pre[b] - pre[a]) / (b - a) as f64
        })
        .collect()
}

/// Oscillation summary of one signal.
#[derive(Debug, Clone, Serialize)]
pub struct Oscillation {
    /// Indices of upward crossings (cycle starts).
    pub up: Vec<usize>,
    /// Full cycles found.
    pub cycles: usize,
    /// Mean period (time units).
    pub period: f64,
    /// Regularity index `mean(T) / (3 std(T))` (> 1: regular).
    pub regularity: f64,
    /// Mean peak-to-peak amplitude per cycle.
    pub amplitude: f64,
    /// Whether the signal oscillates regularly: at least 3 cycles with r > 1 (Thornhill's
    /// test), or at least 10 cycles with r > 0.5 (a stiction limit cycle whose jump times
    /// jitter with the noise: over 10 cycles its mean period is still known to 7%).
    pub regular: bool,
}

/// Dominant period (samples) from the autocorrelation: the lag of its largest peak after
/// its first zero crossing (None for no such peak). Lags up to `n / 2`.
pub(crate) fn acf_period(x: &[f64]) -> Option<usize> {
    let n = x.len();
    let m = mean(x);
    let y: Vec<f64> = x.iter().map(|v| v - m).collect();
    let r0: f64 = y.iter().map(|v| v * v).sum();
    if r0 == 0.0 {
        return None;
    }
    let maxlag = n / 2;
    let r = |l: usize| {
        y[..n - l]
            .iter()
            .zip(&y[l..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / r0
    };
    let mut l = 1;
    while l < maxlag && r(l) > 0.0 {
        l += 1;
    }
    let mut best = (0usize, 0.0f64);
    let mut seen_neg = false;
    for k in l..maxlag {
        let v = r(k);
        if v < 0.0 {
            seen_neg = true;
        } else if seen_neg && v > best.1 {
            best = (k, v);
        } else if seen_neg && best.0 > 0 && v < best.1 * 0.5 {
            break; // past the first peak
        }
    }
    (best.0 > 0 && best.1 > 0.1).then_some(best.0)
}

/// Analyse a signal sampled at `ts`: mean removed, smoothed over an eighth of the dominant
/// (autocorrelation) period, crossings with a hysteresis band of 0.2 standard deviations
/// so that noise does not make crossings.
pub fn detect(x: &[f64], ts: f64) -> Oscillation {
    let m = mean(x);
    let raw: Vec<f64> = x.iter().map(|v| v - m).collect();
    let w = acf_period(&raw).map_or(5, |p| (p / 8).max(1) | 1);
    let y = smooth(&raw, w);
    let band = 0.2 * std(&y);
    let mut up = Vec::new();
    let mut down = Vec::new();
    let mut state = 0i8;
    for (i, &v) in y.iter().enumerate() {
        if v > band && state <= 0 {
            if state < 0 {
                up.push(i);
            }
            state = 1;
        } else if v < -band && state >= 0 {
            if state > 0 {
                down.push(i);
            }
            state = -1;
        }
    }
    let periods: Vec<f64> = up.windows(2).map(|w| (w[1] - w[0]) as f64 * ts).collect();
    let cycles = periods.len();
    let (period, regularity) = if cycles >= 2 {
        let p = mean(&periods);
        let s = std(&periods);
        (
            p,
            if s > 0.0 {
                p / (3.0 * s)
            } else {
                f64::INFINITY
            },
        )
    } else {
        (f64::NAN, 0.0)
    };
    let amps: Vec<f64> = up
        .windows(2)
        .map(|w| {
            let c = &y[w[0]..w[1]];
            c.iter().cloned().fold(f64::MIN, f64::max) - c.iter().cloned().fold(f64::MAX, f64::min)
        })
        .collect();
    Oscillation {
        cycles,
        period,
        regularity: regularity.min(1e6),
        amplitude: if amps.is_empty() { 0.0 } else { mean(&amps) },
        regular: (cycles >= 3 && regularity > 1.0) || (cycles >= 10 && regularity > 0.5),
        up,
    }
}

/// Amplitudes of the harmonics `1..=k` of `x` at the fundamental period `period_samples`
/// (least-squares projections on sine and cosine), the period refined first within ±10%
/// to the one whose fundamental explains most of the variance.
pub fn harmonics(x: &[f64], period_samples: f64, k: usize) -> Vec<f64> {
    let n = x.len();
    if n < 16 || !period_samples.is_finite() || period_samples < 4.0 || k == 0 {
        return vec![0.0; k];
    }
    let m = mean(x);
    let amp = |w: f64| -> f64 {
        let (mut s, mut c) = (0.0, 0.0);
        for (i, v) in x.iter().enumerate() {
            let a = w * i as f64;
            s += (v - m) * a.sin();
            c += (v - m) * a.cos();
        }
        2.0 * (s * s + c * c).sqrt() / n as f64
    };
    let tau = std::f64::consts::TAU;
    let best_p = (0..=40)
        .map(|i| period_samples * (0.9 + 0.2 * i as f64 / 40.0))
        .map(|p| (p, amp(tau / p)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(period_samples, |b| b.0);
    (1..=k).map(|h| amp(tau * h as f64 / best_p)).collect()
}

/// Total harmonic distortion `sqrt(A_2^2 + ... + A_7^2) / A_1` of `x` at its period: near
/// 0 for a sinusoid (what a linear loop driven by a sinusoidal disturbance produces
/// everywhere), about 0.12 for a triangle wave and 0.48 for a square wave (the ramps and
/// jumps of a sticky valve's limit cycle).
pub fn distortion(x: &[f64], period_samples: f64) -> f64 {
    let a = harmonics(x, period_samples, 7);
    if a[0] <= 0.0 {
        return f64::NAN;
    }
    a[1..].iter().map(|v| v * v).sum::<f64>().sqrt() / a[0]
}
