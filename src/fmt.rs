//! Number formatting shared by the reports (lowest layer: used by estimation accounts,
//! optimiser reports and figures alike).

/// Compact number formatting: four decimals with trailing zeros dropped (`0.5`, `12`,
/// `0.0001`); magnitudes of 1e9 and above, and non-zero ones below 1e-4 (which four
/// decimals would print as 0), in scientific notation with up to four decimals of the
/// mantissa (`1.3e14`, `2.5e-7`).
///
/// ```
/// use knockopt::fmt::fmt_num;
/// assert_eq!(fmt_num(0.5), "0.5");
/// assert_eq!(fmt_num(2.0), "2");
/// assert_eq!(fmt_num(0.0), "0");
/// assert_eq!(fmt_num(1.23456), "1.2346");
/// assert_eq!(fmt_num(123456789.0), "123456789");
/// assert_eq!(fmt_num(1.3e14), "1.3e14");
/// assert_eq!(fmt_num(-2.5e-7), "-2.5e-7");
/// assert_eq!(fmt_num(f64::NAN), "NaN");
/// ```
pub fn fmt_num(x: f64) -> String {
    if x.is_finite() && x != 0.0 && (x.abs() >= 1e9 || x.abs() < 1e-4) {
        let s = format!("{x:.4e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{e}");
    }
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A number as messages echo it back: exact (Rust's shortest representation that reads
/// back to the same `f64`, so a refused `0.40001` is not shown as `0.4`), in scientific
/// notation from 1e16 up and below 1e-6 (where plain `{}` prints every digit: 1e300 as a
/// 301-digit number).
///
/// ```
/// use knockopt::fmt::Exact;
/// assert_eq!(Exact(0.40001).to_string(), "0.40001");
/// assert_eq!(Exact(-1.0).to_string(), "-1");
/// assert_eq!(Exact(1e300).to_string(), "1e300");
/// assert_eq!(Exact(-2.5e-7).to_string(), "-2.5e-7");
/// assert_eq!(Exact(123456789.0).to_string(), "123456789");
/// assert_eq!(Exact(f64::INFINITY).to_string(), "inf");
/// assert_eq!(Exact(f64::NAN).to_string(), "NaN");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exact(pub f64);

impl std::fmt::Display for Exact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if x.is_finite() && x != 0.0 && (x.abs() >= 1e16 || x.abs() < 1e-6) {
            write!(f, "{x:e}")
        } else {
            write!(f, "{x}")
        }
    }
}
