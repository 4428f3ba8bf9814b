//! Shape-based stiction detection (paper section 3.1.1, Table 3): split OP and PV into
//! cycles, compare each with templates by dynamic time warping, and report stiction when
//! the OP/PV pair matches the loop type's sticky pattern.

use serde::Serialize;

use crate::estimate::oscillation::{mean, smooth};

/// Template shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// Square wave.
    Square,
    /// Triangle with sharp corners.
    TriangularSharp,
    /// Triangle with rounded corners.
    TriangularSmooth,
    /// Sine.
    Sinusoidal,
    /// Rectangular pulse (30% duty).
    Rectangular,
    /// Parabolic arches.
    Parabolic,
}

/// All templates.
pub const SHAPES: [Shape; 6] = [
    Shape::Square,
    Shape::TriangularSharp,
    Shape::TriangularSmooth,
    Shape::Sinusoidal,
    Shape::Rectangular,
    Shape::Parabolic,
];

/// Loop types of Table 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopType {
    /// Fast process (flow).
    Flow,
    /// Slow process (pressure).
    Pressure,
    /// Slow process (temperature).
    Temperature,
    /// Integrating process (level), also level with PI control.
    Level,
    /// Anything else (concentration, analyser, unknown): any sticky pattern of Table 3.
    Other,
}

impl LoopType {
    /// Every loop type, in the order of Table 3.
    pub const ALL: [LoopType; 5] = [
        LoopType::Flow,
        LoopType::Pressure,
        LoopType::Temperature,
        LoopType::Level,
        LoopType::Other,
    ];

    /// The name (`flow`, `pressure`, `temperature`, `level`, `other`).
    pub fn name(self) -> &'static str {
        match self {
            LoopType::Flow => "flow",
            LoopType::Pressure => "pressure",
            LoopType::Temperature => "temperature",
            LoopType::Level => "level",
            LoopType::Other => "other",
        }
    }

    /// From its name, ignoring case.
    pub fn parse(name: &str) -> Option<LoopType> {
        LoopType::ALL
            .into_iter()
            .find(|t| t.name().eq_ignore_ascii_case(name.trim()))
    }

    /// From the one-letter codes of the ISDB metadata (F, P, T, L, Q, A).
    pub fn from_code(c: &str) -> LoopType {
        match c.trim().to_ascii_uppercase().as_str() {
            "F" => LoopType::Flow,
            "P" => LoopType::Pressure,
            "T" => LoopType::Temperature,
            "L" => LoopType::Level,
            _ => LoopType::Other,
        }
    }

    /// The sticky (OP, PV) patterns of Table 3 for this loop type.
    pub(crate) fn sticky_patterns(self) -> Vec<(Shape, Shape)> {
        use Shape::*;
        let flow = vec![(TriangularSharp, Square), (Rectangular, Rectangular)];
        let slow = vec![(TriangularSmooth, Sinusoidal)];
        let level = vec![
            (TriangularSharp, TriangularSharp),
            (TriangularSharp, Parabolic),
        ];
        match self {
            LoopType::Flow => flow,
            LoopType::Pressure | LoopType::Temperature => slow,
            LoopType::Level => level,
            LoopType::Other => [flow, slow, level].concat(),
        }
    }
}

/// Template of `shape` with `n` samples, one period starting at an upward zero crossing,
/// scaled to peak 1.
pub fn template(shape: Shape, n: usize) -> Vec<f64> {
    let tri = |p: f64| {
        let q = (p + 0.25).rem_euclid(1.0);
        if q < 0.5 {
            4.0 * q - 1.0
        } else {
            3.0 - 4.0 * q
        }
    };
    let v: Vec<f64> = (0..n)
        .map(|i| {
            let p = i as f64 / n as f64;
            let s = (2.0 * std::f64::consts::PI * p).sin();
            match shape {
                Shape::Sinusoidal => s,
                Shape::Square => {
                    if p < 0.5 {
                        1.0
                    } else {
                        -1.0
                    }
                }
                Shape::TriangularSharp => tri(p),
                Shape::TriangularSmooth => 0.5 * (tri(p) + s),
                Shape::Rectangular => {
                    if p < 0.3 {
                        1.0
                    } else {
                        -3.0 / 7.0
                    }
                }
                Shape::Parabolic => {
                    let q = (2.0 * p).fract();
                    let a = 4.0 * q * (1.0 - q);
                    if p < 0.5 { a } else { -a }
                }
            }
        })
        .collect();
    normalize(&v)
}

/// Remove the mean and scale to unit peak magnitude.
pub(crate) fn normalize(v: &[f64]) -> Vec<f64> {
    let m = mean(v);
    let c: Vec<f64> = v.iter().map(|x| x - m).collect();
    let a = c.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    if a == 0.0 {
        c
    } else {
        c.iter().map(|x| x / a).collect()
    }
}

/// Linear resampling of one cycle `v` (samples at phases `i / len`) to `n` points at phases
/// `i / n`, the convention of [`template`]; the last interval is extrapolated linearly.
pub fn resample(v: &[f64], n: usize) -> Vec<f64> {
    if v.len() == 1 {
        return vec![v[0]; n];
    }
    (0..n)
        .map(|i| {
            let x = i as f64 * v.len() as f64 / n as f64;
            let k = (x.floor() as usize).min(v.len() - 2);
            let f = x - k as f64;
            v[k] + f * (v[k + 1] - v[k])
        })
        .collect()
}

/// Dynamic time warping distance between `a` and `b` with cost `|a_i - b_j|` and a
/// Sakoe-Chiba window of half-width `w` (widened to `|len a - len b|` when needed).
pub fn dtw(a: &[f64], b: &[f64], w: usize) -> f64 {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return if n == m { 0.0 } else { f64::INFINITY };
    }
    let w = w.max(n.abs_diff(m));
    let inf = f64::INFINITY;
    let mut prev = vec![inf; m + 1];
    let mut cur = vec![inf; m + 1];
    prev[0] = 0.0;
    for i in 1..=n {
        cur.iter_mut().for_each(|c| *c = inf);
        let lo = i.saturating_sub(w).max(1);
        let hi = (i + w).min(m);
        for j in lo..=hi {
            let c = (a[i - 1] - b[j - 1]).abs();
            cur[j] = c + prev[j].min(cur[j - 1]).min(prev[j - 1]);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[m]
}

/// The alignment behind [`dtw`]: the warping path from `(0, 0)` to `(len a - 1, len b - 1)`
/// as index pairs `(i, j)` (`a[i]` matched with `b[j]`), and its cost, equal to
/// `dtw(a, b, w)`. Ties prefer the diagonal step. Empty inputs give an empty path.
pub fn dtw_path(a: &[f64], b: &[f64], w: usize) -> (Vec<(usize, usize)>, f64) {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return (Vec::new(), if n == m { 0.0 } else { f64::INFINITY });
    }
    let w = w.max(n.abs_diff(m));
    let inf = f64::INFINITY;
    let at = |i: usize, j: usize| i * (m + 1) + j;
    let mut d = vec![inf; (n + 1) * (m + 1)];
    d[0] = 0.0;
    for i in 1..=n {
        let lo = i.saturating_sub(w).max(1);
        let hi = (i + w).min(m);
        for j in lo..=hi {
            let c = (a[i - 1] - b[j - 1]).abs();
            d[at(i, j)] = c + d[at(i - 1, j)]
                .min(d[at(i, j - 1)])
                .min(d[at(i - 1, j - 1)]);
        }
    }
    let mut path = vec![(n - 1, m - 1)];
    let (mut i, mut j) = (n, m);
    while (i, j) != (1, 1) {
        let diag = if i > 1 && j > 1 {
            d[at(i - 1, j - 1)]
        } else {
            inf
        };
        let up = if i > 1 { d[at(i - 1, j)] } else { inf };
        let left = if j > 1 { d[at(i, j - 1)] } else { inf };
        if diag <= up && diag <= left {
            i -= 1;
            j -= 1;
        } else if up <= left {
            i -= 1;
        } else {
            j -= 1;
        }
        path.push((i - 1, j - 1));
    }
    path.reverse();
    (path, d[at(n, m)])
}

/// Samples per cycle at which [`classify`] compares a cycle with the templates.
pub const CLASSIFY_SAMPLES: usize = 64;

/// The closest template of a cycle and its DTW distance.
pub fn classify(cycle: &[f64]) -> (Shape, f64) {
    const N: usize = CLASSIFY_SAMPLES;
    let c = normalize(&resample(cycle, N));
    SHAPES
        .iter()
        .map(|&s| (s, dtw(&c, &template(s, N), N / 10)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

/// Shape-based result.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeResult {
    /// Cycles analysed.
    pub cycles: usize,
    /// Class of each analysed cycle: (OP, PV).
    pub classes: Vec<(Shape, Shape)>,
    /// Share of sticky cycles.
    pub confidence: f64,
    /// Stiction detected (confidence >= 0.5 over at least 3 cycles).
    pub stiction: bool,
    /// Largest peak-to-peak OP amplitude over the analysed cycles (% of span).
    pub d: f64,
    /// Median peak-to-peak OP amplitude.
    pub d_median: f64,
    /// Sample ranges `[start, end)` of the analysed OP cycles.
    pub op_cycles: Vec<(usize, usize)>,
    /// Sample ranges of the analysed PV cycles (paired in order with `op_cycles`).
    pub pv_cycles: Vec<(usize, usize)>,
}

/// Classify the OP cycles (split at the OP's own upward crossings `up_op`) and the PV
/// cycles (split at the PV's own upward crossings `up_pv`), at most 50 of each, pair them in
/// order, and compare with the sticky patterns of `loop_type`.
pub fn analyse(
    op: &[f64],
    pv: &[f64],
    up_op: &[usize],
    up_pv: &[usize],
    loop_type: LoopType,
) -> ShapeResult {
    let pats = loop_type.sticky_patterns();
    let cyc = |v: &[f64], up: &[usize]| -> Vec<(usize, usize)> {
        up.windows(2)
            .filter(|w| w[1] - w[0] >= 8)
            .map(|w| (w[0], w[1]))
            .take(50)
            .collect::<Vec<_>>()
            .into_iter()
            .map(|(a, b)| (a, b.min(v.len())))
            .collect()
    };
    let co = cyc(op, up_op);
    let cp = cyc(pv, up_pv);
    let mut classes = Vec::new();
    let mut p2p = Vec::new();
    let pairs = co.len().min(cp.len());
    for (&(a, b), &(c, d)) in co.iter().zip(&cp) {
        let opc = &op[a..b];
        let (so, _) = classify(opc);
        let (sp, _) = classify(&pv[c..d]);
        classes.push((so, sp));
        let sm = smooth(opc, ((b - a) / 20) | 1);
        p2p.push(
            sm.iter().cloned().fold(f64::MIN, f64::max)
                - sm.iter().cloned().fold(f64::MAX, f64::min),
        );
    }
    let sticky = classes.iter().filter(|c| pats.contains(c)).count();
    let n = classes.len();
    let confidence = if n > 0 { sticky as f64 / n as f64 } else { 0.0 };
    let mut s = p2p.clone();
    s.sort_by(f64::total_cmp);
    ShapeResult {
        cycles: n,
        classes,
        confidence,
        stiction: n >= 3 && confidence >= 0.5,
        d: s.last().copied().unwrap_or(0.0),
        d_median: if s.is_empty() { 0.0 } else { s[s.len() / 2] },
        op_cycles: co[..pairs].to_vec(),
        pv_cycles: cp[..pairs].to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dtw_path_is_a_warping_path_whose_cost_is_the_dtw_distance() {
        // Deterministic pseudo-random cycles of several lengths.
        let mut x = 12345u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (n, m, w) in [(64, 64, 6), (40, 64, 3), (64, 50, 10), (1, 5, 0), (7, 7, 0)] {
            let a: Vec<f64> = (0..n).map(|_| next()).collect();
            let b: Vec<f64> = (0..m).map(|_| next()).collect();
            let (path, cost) = dtw_path(&a, &b, w);
            assert_eq!(path.first(), Some(&(0, 0)));
            assert_eq!(path.last(), Some(&(n - 1, m - 1)));
            for s in path.windows(2) {
                let (di, dj) = (s[1].0 - s[0].0, s[1].1 - s[0].1);
                assert!(di <= 1 && dj <= 1 && di + dj >= 1, "{s:?}");
            }
            // The cost summed along the path, independently of the recursion.
            let along: f64 = path.iter().map(|&(i, j)| (a[i] - b[j]).abs()).sum();
            assert!(
                (along - cost).abs() <= 1e-12 * along.max(1.0),
                "{along} {cost}"
            );
            assert_eq!(cost.to_bits(), dtw(&a, &b, w).to_bits(), "{n} {m} {w}");
        }
    }
}
