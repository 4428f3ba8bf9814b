//! Self-contained HTML reports (`report.html`, `summary.html`): one file with inline CSS and
//! JavaScript and the report's data as JSON; the page draws its SVG figures itself, needs no
//! network and works from a `file://` URL.
//!
//! The page kinds (chosen by the data's `kind` field):
//! - `front` (optimize, tune, demo): the three projections of the validated front, linked
//!   (hover or click a point: its setting, training, validation and hold-out figures with
//!   spreads, and its PV/OP/stem trace against the knocker-off loop), and two inputs, the
//!   value of quality per hour and the cost per 1,000 reversals, that move the cost-weighted
//!   pick live with the library's formula ([`crate::optimize::validate::pick`]).
//! - `batch`: the loops in a table sortable by any column, by default by hourly cost saved.
//! - `text`: a titled text (a tuning run that stopped before the optimiser).
//!
//! The page marks `<body data-ready="1">` when drawn, and exposes `#pick` (`data-k`: the
//! pick's position in the candidates, or `off`), `#value-per-hour`, `#cost-per-1000`, and
//! the point circles `circle.pt.front[data-k]` of each projection, for tests.

use std::path::Path;

use crate::error::OutputError;
use crate::output::write_atomic;

const CSS: &str = include_str!("report.css");
const JS: &str = include_str!("report.js");

/// Escape text for HTML element content and attribute values.
pub(crate) fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// The page for `data` (a JSON object with a `kind` field), titled `title`.
pub(crate) fn page<T: serde::Serialize>(
    path: &Path,
    title: &str,
    data: &T,
) -> Result<String, OutputError> {
    let json = serde_json::to_string(data).map_err(|e| OutputError::Serialize {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    // Inside <script> only "</" (and "<!--") could end or confuse the element; JSON allows
    // "<" to be written as \u003c anywhere it occurs (in strings).
    let json = json.replace('<', "\\u003c");
    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{}</title>\n<style>\n{CSS}</style>\n</head>\n<body>\n<div id=\"report\"></div>\n<noscript>This report draws itself with JavaScript; the same figures are in the CSV and JSON files beside it.</noscript>\n<script type=\"application/json\" id=\"data\">{json}</script>\n<script>\n{JS}</script>\n</body>\n</html>\n",
        escape(title)
    ))
}

/// Write the page for `data` to `path` atomically.
pub(crate) fn write_page<T: serde::Serialize>(
    path: &Path,
    title: &str,
    data: &T,
) -> Result<(), OutputError> {
    let p = page(path, title, data)?;
    write_atomic(path, p.as_bytes())
}

/// The data of a `text` page.
#[derive(Debug, serde::Serialize)]
pub(crate) struct TextPage<'a> {
    /// Always "text".
    pub kind: &'static str,
    /// Heading.
    pub title: &'a str,
    /// One line under the heading.
    pub summary: &'a str,
    /// Preformatted text.
    pub text: &'a str,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_cannot_close_the_script_element() {
        let d = TextPage {
            kind: "text",
            title: "</script><b>x",
            summary: "a & b",
            text: "<!-- -->",
        };
        let p = page(Path::new("x.html"), "t <1>", &d).unwrap();
        let start = p.find("id=\"data\">").unwrap();
        let end = p[start..].find("</script>").unwrap() + start;
        let json = &p[start + "id=\"data\">".len()..end];
        assert!(!json.contains('<'), "{json}");
        let v: serde_json::Value = serde_json::from_str(json).unwrap();
        assert_eq!(v["title"], "</script><b>x");
        assert_eq!(v["text"], "<!-- -->");
        assert!(p.contains("<title>t &lt;1&gt;</title>"));
    }
}
