//! Routine operating data: a CSV of `t, sp, pv, op` (column names configurable), checked
//! line by line.

use crate::fmt::Exact;
use std::path::{Path, PathBuf};

/// Largest magnitude accepted in a PV, OP or set-point cell: the estimators square the
/// signals and sum the squares over the window (beyond about 1e154 a square overflows to
/// infinity, and the figures built on it say nothing). No signal in % of span or in
/// engineering units comes near it.
pub const MAX_MAGNITUDE: f64 = 1e100;

/// Smallest sampling time accepted (`ts`, or the time column's step): the methods square
/// periods and lags in time units, and below about 1e-154 a square underflows to 0 (a
/// step of 1e-300 made an irregular oscillation read as perfectly regular). The reciprocal
/// of [`MAX_MAGNITUDE`]; no clock comes near it.
pub const MIN_SAMPLING_TIME: f64 = 1e-100;

/// What to do with empty or non-numeric cells in `pv`/`op`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub enum Missing {
    /// Refuse the file, naming the first bad line.
    #[default]
    Reject,
    /// Fill by linear interpolation between the neighbouring good samples.
    Interpolate,
    /// Drop the rows (the remaining samples are treated as consecutive).
    Drop,
}

/// What to do with rows whose time stamp equals the previous row's (historian exports
/// that truncate sub-second changes to one stamp, or repeat a row on compression).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub enum DuplicateTimes {
    /// Keep the last row of each repeated stamp (the state at the end of that stamp), and
    /// say how many rows were merged.
    #[default]
    Last,
    /// Keep the first row of each repeated stamp.
    First,
    /// Average the rows of each repeated stamp.
    Mean,
    /// Refuse the file, naming the line.
    Reject,
}

/// Options for reading a data file.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Column names of time, set point, PV and OP.
    pub columns: [String; 4],
    /// Sampling time (overrides the time column, which is then not needed); within
    /// [`MIN_SAMPLING_TIME`]..=[`MAX_MAGNITUDE`], as the time column's step must be.
    pub ts: Option<f64>,
    /// Keep samples with `t >= from` (not NaN; `-inf` keeps all).
    pub from: Option<f64>,
    /// Keep samples with `t <= to` (not NaN; `inf` keeps all).
    pub to: Option<f64>,
    /// Missing-cell policy.
    pub missing: Missing,
    /// Fewest samples accepted.
    pub min_samples: usize,
    /// Factor applied to the OP column after reading (1 for OP in % of span, 100 for an
    /// export in 0-1). Must be finite and > 0, and keep every OP value within
    /// [`MAX_MAGNITUDE`].
    pub op_scale: f64,
    /// Rows repeating the previous row's time stamp.
    pub duplicate_times: DuplicateTimes,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            columns: ["t".into(), "sp".into(), "pv".into(), "op".into()],
            ts: None,
            from: None,
            to: None,
            missing: Missing::Reject,
            min_samples: 200,
            op_scale: 1.0,
            duplicate_times: DuplicateTimes::Last,
        }
    }
}

/// A loaded loop record.
#[derive(Debug, Clone)]
pub struct LoopData {
    /// Source.
    pub path: PathBuf,
    /// Sampling time.
    pub ts: f64,
    /// Time stamps (or `k ts`).
    pub t: Vec<f64>,
    /// Set point, if recorded.
    pub sp: Option<Vec<f64>>,
    /// Process variable.
    pub pv: Vec<f64>,
    /// Controller output (% of span).
    pub op: Vec<f64>,
    /// Rows dropped or interpolated because of missing cells.
    pub repaired: usize,
    /// What the loader noticed and did not change (e.g. an OP that looks exported as 0-1).
    pub notes: Vec<String>,
}

/// OP range (after `op_scale`) inside which a record looks exported as a 0-1 fraction rather
/// than in % of span: every sample in [-0.01, 1.01]. A valve really travelling less than 1 %
/// of its span is possible, so this is a warning, not a rescaling.
pub const FRACTION_OP_RANGE: (f64, f64) = (-0.01, 1.01);

pub use crate::error::DataError;

fn err(path: &Path, line: Option<usize>, m: impl Into<String>) -> DataError {
    DataError {
        path: path.display().to_string(),
        line,
        message: m.into(),
    }
}

fn parse_cell(s: &str, decimal_comma: bool) -> Option<f64> {
    let s = s.trim().trim_matches('"');
    if s.is_empty() {
        return None;
    }
    let v: f64 = if decimal_comma {
        s.replace(',', ".").parse().ok()?
    } else {
        s.parse().ok()?
    };
    v.is_finite().then_some(v)
}

/// Parse CSV text (comma- or semicolon-separated; with `;` a decimal comma is accepted;
/// CRLF and a UTF-8 byte-order mark are accepted).
pub fn parse(text: &str, path: &Path, o: &LoadOptions) -> Result<LoopData, DataError> {
    parse_lines(
        text.lines().map(|l| Ok::<_, std::io::Error>(l.to_string())),
        path,
        o,
    )
}

/// Parse from a stream of lines (numbered from 1): the file is never held whole in
/// memory; per sample the loader keeps 4 numbers and a line number (36 bytes).
pub fn parse_lines<I>(lines: I, path: &Path, o: &LoadOptions) -> Result<LoopData, DataError>
where
    I: Iterator<Item = Result<String, std::io::Error>>,
{
    let mut lines = lines.enumerate().filter_map(|(i, l)| match l {
        Ok(l) if l.trim().is_empty() => None,
        Ok(l) => Some(Ok((i, l))),
        Err(e) => Some(Err(err(path, Some(i + 1), format!("cannot read: {e}")))),
    });
    let (_, header) = lines
        .next()
        .ok_or_else(|| err(path, None, "the file is empty"))??;
    let header = header
        .strip_prefix('\u{feff}')
        .unwrap_or(&header)
        .to_string();
    let sep = if header.contains(';') && !header.contains(',') {
        ';'
    } else {
        ','
    };
    let names: Vec<String> = header
        .split(sep)
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect();
    let find = |n: &str| names.iter().position(|h| h.eq_ignore_ascii_case(n));
    let [ct, csp, cpv, cop] = &o.columns;
    let it = find(ct);
    let isp = find(csp);
    let ipv = find(cpv).ok_or_else(|| {
        err(
            path,
            Some(1),
            format!("no '{cpv}' column in the header {names:?} (set the PV column name)"),
        )
    })?;
    let iop = find(cop).ok_or_else(|| {
        err(
            path,
            Some(1),
            format!("no '{cop}' column in the header {names:?} (set the OP column name)"),
        )
    })?;
    if it.is_none() && o.ts.is_none() {
        return Err(err(
            path,
            Some(1),
            format!(
                "no '{ct}' time column in the header {names:?}: give the sampling time (ts, --ts)"
            ),
        ));
    }
    // One header column read in two roles (e.g. the OP named as the PV's column) would be
    // analysed as both: refused, naming the roles. The time column is not read with ts.
    let roles = [
        ("time", it.filter(|_| o.ts.is_none())),
        ("set point", isp),
        ("PV", Some(ipv)),
        ("OP", Some(iop)),
    ];
    for (i, (r1, c1)) in roles.iter().enumerate() {
        for (r2, c2) in &roles[i + 1..] {
            if let (Some(a), Some(b)) = (c1, c2)
                && a == b
            {
                return Err(err(
                    path,
                    Some(1),
                    format!(
                        "the {r1} and {r2} columns are both '{}': each role needs its own column (columns, --columns t,sp,pv,op)",
                        names[*a]
                    ),
                ));
            }
        }
    }
    for (name, flag, v) in [("from", "--from", o.from), ("to", "--to", o.to)] {
        if v.is_some_and(f64::is_nan) {
            return Err(err(
                path,
                None,
                format!(
                    "{name} ({flag}) is NaN: it must be a time in the time column's units (or left out)"
                ),
            ));
        }
    }
    if let (Some(f), Some(t)) = (o.from, o.to)
        && f > t
    {
        return Err(err(
            path,
            None,
            format!(
                "from (--from) {} is after to (--to) {}: no sample can be kept",
                Exact(f),
                Exact(t)
            ),
        ));
    }
    let dc = sep == ';';
    // Missing cells are NaN here (parsed cells are finite by construction).
    let mut t = Vec::new();
    let mut sp: Vec<f64> = Vec::new();
    let mut pv: Vec<f64> = Vec::new();
    let mut op: Vec<f64> = Vec::new();
    let mut lineno: Vec<u32> = Vec::new();
    let mut row_k: u64 = 0;
    // The first and last time of the file (every row's, kept or not), for a window that
    // keeps too few samples.
    let mut span: Option<(f64, f64)> = None;
    let mut seen = |tv: f64| span = Some(span.map_or((tv, tv), |(a, _)| (a, tv)));
    for item in lines {
        let (i, l) = item?;
        let cells: Vec<&str> = l.split(sep).collect();
        let line = i + 1;
        if cells.len() != names.len() {
            return Err(err(
                path,
                Some(line),
                format!(
                    "{} fields, the header has {} (a quoted decimal comma such as \"49,5\" in a comma-separated file shifts the columns: export with ';' as separator or '.' as decimal mark)",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        // With --ts the time of a row is its index times ts (the time column unread), and
        // --from / --to select on that time.
        if let Some(ts) = o.ts {
            let tv = row_k as f64 * ts;
            row_k += 1;
            seen(tv);
            if o.from.is_some_and(|f| tv < f) || o.to.is_some_and(|x| tv > x) {
                continue;
            }
        }
        let get = |c: Option<usize>| c.and_then(|c| cells.get(c).copied());
        let tv = match it {
            Some(c) if o.ts.is_none() => {
                Some(parse_cell(get(Some(c)).unwrap_or(""), dc).ok_or_else(|| {
                    err(
                        path,
                        Some(line),
                        format!(
                            "time cell '{}' is not a finite number",
                            get(Some(c)).unwrap_or("")
                        ),
                    )
                })?)
            }
            _ => None,
        };
        if let Some(tv) = tv {
            seen(tv);
            if o.from.is_some_and(|f| tv < f) || o.to.is_some_and(|x| tv > x) {
                continue;
            }
            t.push(tv);
        }
        lineno.push(u32::try_from(line).unwrap_or(u32::MAX));
        sp.push(get(isp).and_then(|s| parse_cell(s, dc)).unwrap_or(f64::NAN));
        let p = get(Some(ipv)).and_then(|s| parse_cell(s, dc));
        let u = get(Some(iop)).and_then(|s| parse_cell(s, dc));
        if (p.is_none() || u.is_none()) && o.missing == Missing::Reject {
            return Err(err(
                path,
                Some(line),
                format!(
                    "empty or non-numeric {} cell (choose missing = interpolate or drop to repair: --missing)",
                    if p.is_none() { "pv" } else { "op" }
                ),
            ));
        }
        let spv = sp.last().copied().filter(|x| !x.is_nan());
        for (name, v) in [("pv", p), ("op", u), ("sp", spv)] {
            if let Some(x) = v.filter(|x| x.abs() > MAX_MAGNITUDE) {
                return Err(err(
                    path,
                    Some(line),
                    format!(
                        "{name} cell {x:e} is beyond {MAX_MAGNITUDE:e} in magnitude: the methods square and sum the signals, which would overflow (rescale the column)"
                    ),
                ));
            }
        }
        pv.push(p.unwrap_or(f64::NAN));
        op.push(u.unwrap_or(f64::NAN));
    }
    let window = match (o.from, o.to) {
        (Some(f), Some(t)) => Some(format!(
            "between from (--from) {} and to (--to) {}",
            Exact(f),
            Exact(t)
        )),
        (Some(f), None) => Some(format!("from (--from) {} on", Exact(f))),
        (None, Some(t)) => Some(format!("up to (--to) {}", Exact(t))),
        (None, None) => None,
    };
    if let Some(window) = window
        && pv.len() < o.min_samples
    {
        return Err(err(
            path,
            None,
            format!(
                "{} samples {window}: at least {} needed ({})",
                pv.len(),
                o.min_samples,
                span.map_or("the file has no data rows".to_string(), |(a, b)| format!(
                    "the file's time runs from {} to {}",
                    Exact(a),
                    Exact(b)
                ))
            ),
        ));
    }
    let mut notes = Vec::new();
    if o.ts.is_none() && t.len() > 1 {
        let merged = merge_repeated_stamps(
            &mut t,
            [&mut sp, &mut pv, &mut op],
            &mut lineno,
            o.duplicate_times,
        )
        .map_err(|line| {
            err(
                path,
                Some(line as usize),
                "time repeats the previous row's stamp (duplicate_times last|first|mean merges such rows: --duplicate-times)",
            )
        })?;
        if merged > 0 {
            notes.push(format!(
                "{merged} row(s) repeated an earlier row's time stamp: kept the {} of each (duplicate_times last|first|mean|reject: --duplicate-times)",
                match o.duplicate_times {
                    DuplicateTimes::First => "first",
                    DuplicateTimes::Mean => "mean",
                    DuplicateTimes::Last | DuplicateTimes::Reject => "last",
                }
            ));
        }
    }
    let n0 = pv.len();
    // Sampling time and time checks.
    let ts = match o.ts {
        Some(ts) => {
            if !ts.is_finite() || !(MIN_SAMPLING_TIME..=MAX_MAGNITUDE).contains(&ts) {
                return Err(err(
                    path,
                    None,
                    format!(
                        "the sampling time (ts, --ts) must be at least {MIN_SAMPLING_TIME:e} and at most {MAX_MAGNITUDE:e}, got {}",
                        Exact(ts)
                    ),
                ));
            }
            ts
        }
        None => {
            for k in 1..t.len() {
                if t[k] <= t[k - 1] {
                    return Err(err(
                        path,
                        Some(lineno[k] as usize),
                        format!(
                            "time {} is not after the previous {}: time must increase",
                            Exact(t[k]),
                            Exact(t[k - 1])
                        ),
                    ));
                }
            }
            if t.len() < 2 {
                return Err(err(
                    path,
                    None,
                    format!("{} samples: at least {} needed", t.len(), o.min_samples),
                ));
            }
            let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            d.sort_by(f64::total_cmp);
            let med = d[d.len() / 2];
            if o.missing != Missing::Drop {
                for k in 1..t.len() {
                    let dt = t[k] - t[k - 1];
                    if (dt - med).abs() > 0.01 * med {
                        return Err(err(
                            path,
                            Some(lineno[k] as usize),
                            format!(
                                "irregular sampling: step {dt} against the usual {med} (resample the data, or give ts (--ts) to ignore the time column)"
                            ),
                        ));
                    }
                }
            }
            // The methods square periods and lags in time units: a step beyond
            // MAX_MAGNITUDE would overflow them (nanosecond epoch stamps, steps of 1e9, are
            // far inside). A given ts is checked above.
            if med > MAX_MAGNITUDE {
                return Err(err(
                    path,
                    None,
                    format!(
                        "the time column's step {med:e} is beyond {MAX_MAGNITUDE:e}: periods in its units would overflow (rescale the time column, or give the sampling time: ts, --ts)"
                    ),
                ));
            }
            if med < MIN_SAMPLING_TIME {
                return Err(err(
                    path,
                    None,
                    format!(
                        "the time column's step {med:e} is below {MIN_SAMPLING_TIME:e}: squared periods in its units would underflow to 0 (rescale the time column, or give the sampling time: ts, --ts)"
                    ),
                ));
            }
            med
        }
    };
    let mut repaired = 0;
    // Linear interpolation over NaN gaps, in place (ends: the nearest good value).
    let fix = |mut v: Vec<f64>, name: &str| -> Result<(Vec<f64>, usize), DataError> {
        let Some(first) = v.iter().position(|x| !x.is_nan()) else {
            return Err(err(
                path,
                None,
                format!("the {name} column has no numeric value"),
            ));
        };
        let mut n = 0;
        let fill = v[first];
        for x in &mut v[..first] {
            *x = fill;
            n += 1;
        }
        let mut last = first;
        let mut i = first + 1;
        while i < v.len() {
            if v[i].is_nan() {
                let next = (i..v.len()).find(|&k| !v[k].is_nan());
                let end = next.unwrap_or(v.len());
                for k in i..end {
                    v[k] = match next {
                        Some(b) => {
                            let f = (k - last) as f64 / (b - last) as f64;
                            v[last] + f * (v[b] - v[last])
                        }
                        None => v[last],
                    };
                    n += 1;
                }
                i = end;
            } else {
                last = i;
                i += 1;
            }
        }
        Ok((v, n))
    };
    let (mut pvv, mut opv, mut tv) = (Vec::new(), Vec::new(), Vec::new());
    let mut spv: Vec<f64> = Vec::new();
    if o.missing == Missing::Drop {
        for i in 0..n0 {
            let (p, u) = (pv[i], op[i]);
            if !p.is_nan() && !u.is_nan() {
                pvv.push(p);
                opv.push(u);
                spv.push(sp[i]);
                if !t.is_empty() {
                    tv.push(t[i]);
                }
            } else {
                repaired += 1;
            }
        }
    } else {
        let (p, n1) = fix(pv, "pv")?;
        let (u, n2) = fix(op, "op")?;
        repaired = n1.max(n2);
        pvv = p;
        opv = u;
        spv = sp;
        tv = t;
    }
    if !(o.op_scale.is_finite() && o.op_scale > 0.0) {
        return Err(err(
            path,
            None,
            format!(
                "op_scale (--op-scale) must be a finite factor > 0, got {}",
                Exact(o.op_scale)
            ),
        ));
    }
    if o.op_scale != 1.0 {
        opv.iter_mut().for_each(|u| *u *= o.op_scale);
        if let Some(x) = opv.iter().copied().find(|x| x.abs() > MAX_MAGNITUDE) {
            return Err(err(
                path,
                None,
                format!(
                    "op_scale (--op-scale) {} takes an op value to {x:.4e}, beyond {MAX_MAGNITUDE:e} in magnitude (the methods square and sum the signals); 100 converts a 0-1 export to % of span",
                    Exact(o.op_scale)
                ),
            ));
        }
    }
    let n = pvv.len();
    if n < o.min_samples {
        return Err(err(
            path,
            None,
            format!("{n} usable samples: at least {} needed", o.min_samples),
        ));
    }
    // Denormal numbers: an unset historian tag often exports as values like 4.9e-324. A
    // set-point column of them is treated as absent; a PV or OP column of nothing but zeros
    // and denormals is refused; elsewhere they are flushed to zero (they mean "unset", and
    // they slow every computation that touches them).
    let denormal = |x: &f64| *x != 0.0 && x.abs() < f64::MIN_POSITIVE;
    let unset = |v: &[f64]| v.iter().all(|x| x.abs() < f64::MIN_POSITIVE);
    for (name, v) in [("pv", &pvv), ("op", &opv)] {
        if unset(v) && v.iter().any(denormal) {
            return Err(err(
                path,
                None,
                format!(
                    "the {name} column holds only zeros and denormal numbers (such as 4.9e-324): an unset tag? (check the column names)"
                ),
            ));
        }
    }
    if !spv.is_empty() && unset(&spv) && spv.iter().any(denormal) {
        notes.push(format!(
            "the {} column holds only zeros and denormal numbers (an unset tag): treated as absent, the mean-removed PV is used",
            o.columns[1]
        ));
        spv.iter_mut().for_each(|x| *x = f64::NAN);
    }
    let mut flushed = 0usize;
    for v in [&mut pvv, &mut opv, &mut spv] {
        for x in v.iter_mut().filter(|x| denormal(x)) {
            *x = 0.0;
            flushed += 1;
        }
    }
    if flushed > 0 {
        notes.push(format!(
            "{flushed} denormal number(s) (below {:e} in magnitude) read as 0",
            f64::MIN_POSITIVE
        ));
    }
    let spread = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    if spread(&pvv) == 0.0 {
        return Err(err(
            path,
            None,
            "the pv signal is constant: nothing to analyse",
        ));
    }
    if spread(&opv) == 0.0 {
        return Err(err(
            path,
            None,
            "the op signal is constant: the valve input never moves",
        ));
    }
    let sp_all = spv.iter().all(|s| !s.is_nan());
    let sp = (sp_all && !spv.is_empty()).then_some(spv);
    if tv.is_empty() {
        tv = (0..n).map(|k| k as f64 * ts).collect();
    }
    let (lo, hi) = opv
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &u| (l.min(u), h.max(u)));
    if lo >= FRACTION_OP_RANGE.0 && hi <= FRACTION_OP_RANGE.1 {
        notes.push(format!(
            "the {} column stays within [{lo:.4}, {hi:.4}]: it looks exported as a 0-1 fraction, not in % of span; bands and amplitudes would then read 100 times too small (set op_scale 100 if so: --op-scale 100)",
            o.columns[3]
        ));
    }
    Ok(LoopData {
        path: path.to_path_buf(),
        ts,
        t: tv,
        sp,
        pv: pvv,
        op: opv,
        repaired,
        notes,
    })
}

/// Merge runs of rows with equal time stamps in place by `policy`; returns how many rows
/// were merged away, or the line of the first repeat when the policy is `Reject`.
fn merge_repeated_stamps(
    t: &mut Vec<f64>,
    cols: [&mut Vec<f64>; 3],
    lineno: &mut Vec<u32>,
    policy: DuplicateTimes,
) -> Result<usize, u32> {
    let n = t.len();
    let [sp, pv, op] = cols;
    let mut w = 0; // write index
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && t[j] == t[i] {
            j += 1;
        }
        if j - i > 1 && policy == DuplicateTimes::Reject {
            return Err(lineno[i + 1]);
        }
        let pick = |v: &[f64]| match policy {
            DuplicateTimes::First | DuplicateTimes::Reject => v[i],
            DuplicateTimes::Last => v[j - 1],
            DuplicateTimes::Mean => v[i..j].iter().sum::<f64>() / (j - i) as f64,
        };
        let (a, b, c) = (pick(sp), pick(pv), pick(op));
        t[w] = t[i];
        sp[w] = a;
        pv[w] = b;
        op[w] = c;
        lineno[w] = lineno[if policy == DuplicateTimes::Last {
            j - 1
        } else {
            i
        }];
        w += 1;
        i = j;
    }
    for v in [&mut *t, &mut *sp, &mut *pv, &mut *op] {
        v.truncate(w);
    }
    lineno.truncate(w);
    Ok(n - w)
}

/// Read and parse a data file.
pub fn load(path: &Path, o: &LoadOptions) -> Result<LoopData, DataError> {
    use std::io::BufRead;
    let f = std::fs::File::open(path).map_err(|e| err(path, None, format!("cannot read: {e}")))?;
    parse_lines(
        std::io::BufReader::with_capacity(1 << 16, f).lines(),
        path,
        o,
    )
}

impl LoopData {
    /// The control error `sp - pv`, or the mean-removed PV (negated) when there is no set point.
    pub fn error(&self) -> Vec<f64> {
        match &self.sp {
            Some(sp) => sp.iter().zip(&self.pv).map(|(s, p)| s - p).collect(),
            None => {
                let m = self.pv.iter().sum::<f64>() / self.pv.len() as f64;
                self.pv.iter().map(|p| m - p).collect()
            }
        }
    }
}

impl LoopData {
    /// Data from a simulated trace (for tests and the demo): `t, sp, pv (measured), op`.
    pub fn from_trace(tr: &crate::sim::Trace, ts: f64, with_setpoint: bool) -> LoopData {
        LoopData {
            path: PathBuf::from("<simulation>"),
            ts,
            t: tr.t.clone(),
            sp: with_setpoint.then(|| tr.sp.clone()),
            pv: tr.pv.clone(),
            op: tr.op.clone(),
            repaired: 0,
            notes: Vec::new(),
        }
    }

    /// Keep every `q`-th sample from the first (as a historian that samples `q` times slower
    /// than the controller keeps them); the sampling time becomes `q ts`. `q` 0 counts as 1.
    pub fn every_nth(&self, q: usize) -> LoopData {
        let q = q.max(1);
        let pick = |v: &[f64]| -> Vec<f64> { v.iter().step_by(q).copied().collect() };
        LoopData {
            path: self.path.clone(),
            ts: self.ts * q as f64,
            t: pick(&self.t),
            sp: self.sp.as_deref().map(pick),
            pv: pick(&self.pv),
            op: pick(&self.op),
            repaired: self.repaired,
            notes: self.notes.clone(),
        }
    }

    /// Keep samples `from..to` (indices).
    pub fn slice(&self, from: usize, to: usize) -> LoopData {
        let to = to.min(self.pv.len());
        LoopData {
            path: self.path.clone(),
            ts: self.ts,
            t: self.t[from..to].to_vec(),
            sp: self.sp.as_ref().map(|s| s[from..to].to_vec()),
            pv: self.pv[from..to].to_vec(),
            op: self.op[from..to].to_vec(),
            repaired: self.repaired,
            notes: self.notes.clone(),
        }
    }
}

/// Split one CSV line at commas outside double quotes (quotes removed): enough for
/// metadata tables such as the ISDB `metadata.csv`.
pub fn split_quoted(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}
