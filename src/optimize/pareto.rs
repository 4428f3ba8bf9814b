//! Pareto archive, exact hypervolume (2-D and 3-D) and the knee point, for minimisation.

/// True when `a` dominates `b`: no worse in every objective, better in at least one.
pub fn dominates<const M: usize>(a: &[f64; M], b: &[f64; M]) -> bool {
    let mut better = false;
    for i in 0..M {
        if a[i] > b[i] {
            return false;
        }
        if a[i] < b[i] {
            better = true;
        }
    }
    better
}

/// Indices of the non-dominated points of `pts` (duplicates: the first is kept).
pub fn non_dominated<const M: usize>(pts: &[[f64; M]]) -> Vec<usize> {
    let mut keep = Vec::new();
    'outer: for (i, p) in pts.iter().enumerate() {
        for (j, q) in pts.iter().enumerate() {
            if j != i && (dominates(q, p) || (j < i && q == p)) {
                continue 'outer;
            }
        }
        keep.push(i);
    }
    keep
}

/// A non-dominated archive: every point offered is either kept or dominated by a kept one.
#[derive(Debug, Clone, Default)]
pub struct Archive<T> {
    items: Vec<([f64; 3], T)>,
}

impl<T: Clone> Archive<T> {
    /// Empty archive.
    pub fn new() -> Self {
        Archive { items: Vec::new() }
    }
    /// Offer a point; returns true if it entered the archive (it is not dominated by, nor
    /// equal to, a member). Members it dominates are removed.
    pub fn insert(&mut self, f: [f64; 3], item: T) -> bool {
        if f.iter().any(|x| !x.is_finite()) {
            return false;
        }
        if self.items.iter().any(|(g, _)| dominates(g, &f) || *g == f) {
            return false;
        }
        self.items.retain(|(g, _)| !dominates(&f, g));
        self.items.push((f, item));
        true
    }
    /// Objective vectors of the members.
    pub fn points(&self) -> Vec<[f64; 3]> {
        self.items.iter().map(|(f, _)| *f).collect()
    }
    /// Number of members.
    pub fn len(&self) -> usize {
        self.items.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

/// Exact 2-D hypervolume dominated by `pts` and bounded by `r` (points not strictly better
/// than `r` in both objectives contribute nothing).
pub fn hypervolume_2d(pts: &[[f64; 2]], r: [f64; 2]) -> f64 {
    let mut p: Vec<[f64; 2]> = pts
        .iter()
        .copied()
        .filter(|q| q[0] < r[0] && q[1] < r[1])
        .collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let mut hv = 0.0;
    let mut best_y = r[1];
    for q in p {
        if q[1] < best_y {
            hv += (r[0] - q[0]) * (best_y - q[1]);
            best_y = q[1];
        }
    }
    hv
}

/// The hypervolume a reader can compare: `pts` as `(ISE ratio, reversals/h, energy)` on a
/// log ISE scale, `(ln ISE ratio, reversals/h, energy)`, against `(ln r[0], r[1], r[2])`
/// (with the default reference, `ln 1 = 0`: no improvement). On the linear scale every
/// setting that halves the ISE or better fills the same sliver near 0, so fronts that
/// differ tenfold in the ISE they reach differ by a few per mille; on the log scale each
/// halving adds the same volume. Non-positive ISE ratios are left out.
pub fn log_ise_hypervolume(pts: &[[f64; 3]], r: [f64; 3]) -> f64 {
    let logged: Vec<[f64; 3]> = pts
        .iter()
        .filter(|p| p[0] > 0.0)
        .map(|p| [p[0].ln(), p[1], p[2]])
        .collect();
    let nd: Vec<[f64; 3]> = non_dominated(&logged)
        .into_iter()
        .map(|i| logged[i])
        .collect();
    hypervolume_3d(&nd, [r[0].ln(), r[1], r[2]])
}

/// Exact 3-D hypervolume dominated by `pts` and bounded by the reference point `r`, by
/// slicing along the third objective (O(n^2 log n)).
pub fn hypervolume_3d(pts: &[[f64; 3]], r: [f64; 3]) -> f64 {
    let mut p: Vec<[f64; 3]> = pts
        .iter()
        .copied()
        .filter(|q| q[0] < r[0] && q[1] < r[1] && q[2] < r[2])
        .collect();
    p.sort_by(|a, b| a[2].total_cmp(&b[2]));
    let mut hv = 0.0;
    let mut slice: Vec<[f64; 2]> = Vec::with_capacity(p.len());
    for i in 0..p.len() {
        slice.push([p[i][0], p[i][1]]);
        let z_next = if i + 1 < p.len() { p[i + 1][2] } else { r[2] };
        let dz = z_next - p[i][2];
        if dz > 0.0 {
            hv += dz * hypervolume_2d(&slice, [r[0], r[1]]);
        }
    }
    hv
}

/// Each point's exclusive contribution to the 3-D hypervolume of `pts` against `r`: the
/// volume lost when it alone is removed (0, up to rounding, for a dominated or duplicated
/// point, or one outside the reference box). One [`hypervolume_3d`] per point, in parallel
/// (O(n^3 log n)); the result does not depend on the thread count.
pub fn hypervolume_contributions(pts: &[[f64; 3]], r: [f64; 3]) -> Vec<f64> {
    use rayon::prelude::*;
    let all = hypervolume_3d(pts, r);
    (0..pts.len())
        .into_par_iter()
        .map(|k| {
            let rest: Vec<[f64; 3]> = pts
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != k)
                .map(|(_, p)| *p)
                .collect();
            all - hypervolume_3d(&rest, r)
        })
        .collect()
}

/// The knee of a front: the member closest (Euclidean) to the ideal point after scaling each
/// objective to [0, 1] over the front. Returns its index.
pub fn knee(pts: &[[f64; 3]]) -> Option<usize> {
    if pts.is_empty() {
        return None;
    }
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    for p in pts {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    let d = |p: &[f64; 3]| -> f64 {
        (0..3)
            .map(|i| {
                let w = hi[i] - lo[i];
                let x = if w > 0.0 { (p[i] - lo[i]) / w } else { 0.0 };
                x * x
            })
            .sum()
    };
    (0..pts.len()).min_by(|&a, &b| d(&pts[a]).total_cmp(&d(&pts[b])))
}
