//! Number formatting shared by the reports (lowest layer: used by estimation accounts,
//! optimiser reports and figures alike).

/// Compact number formatting: four decimals with trailing zeros dropped (`0.5`, `12`,
/// `0.0001`).
///
/// ```
/// use knockopt::fmt::fmt_num;
/// assert_eq!(fmt_num(0.5), "0.5");
/// assert_eq!(fmt_num(2.0), "2");
/// assert_eq!(fmt_num(0.0), "0");
/// assert_eq!(fmt_num(1.23456), "1.2346");
/// ```
pub fn fmt_num(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}
