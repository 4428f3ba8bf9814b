//! Plots (SVG or PNG) in pure Rust: plotters with the DejaVu Sans font embedded, so no
//! system font or library is needed. Files are written atomically.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::OutputError;
use crate::output::write_atomic;

static FONT: Once = Once::new();

/// Register the embedded font under "sans-serif" (once per process).
pub(crate) fn register_fonts() {
    FONT.call_once(|| {
        // The embedded TTF is valid; a failure here would be a packaging bug.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

/// Something that draws itself on any plotters backend.
pub trait Figure {
    /// Pixel size (width, height).
    fn size(&self) -> (u32, u32);
    /// Draw on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Image format, from a file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// SVG (vector).
    Svg,
    /// PNG (bitmap).
    Png,
}

impl Format {
    /// File extension.
    pub fn ext(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
        }
    }
}

fn err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Serialize {
        path: path.to_path_buf(),
        message: format!("plot: {e}"),
    }
}

/// Render `fig` to `path` (format from the extension: `.svg` or `.png`).
pub fn save<F: Figure>(fig: &F, path: &Path) -> Result<(), OutputError> {
    register_fonts();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("svg") => {
            let mut s = String::new();
            {
                let root = SVGBackend::with_string(&mut s, fig.size()).into_drawing_area();
                root.fill(&WHITE).map_err(|e| err(path, e))?;
                fig.draw(&root).map_err(|e| err(path, e))?;
                root.present().map_err(|e| err(path, e))?;
            }
            write_atomic(path, s.as_bytes())
        }
        Some("png") => {
            let dir = match path.parent() {
                Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                _ => PathBuf::from("."),
            };
            let name = path
                .file_stem()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let tmp = dir.join(format!(".{name}.tmp-{}.png", std::process::id()));
            let r = (|| {
                let root = BitMapBackend::new(&tmp, fig.size()).into_drawing_area();
                root.fill(&WHITE).map_err(|e| err(path, e))?;
                fig.draw(&root).map_err(|e| err(path, e))?;
                root.present().map_err(|e| err(path, e))?;
                drop(root);
                std::fs::File::open(&tmp)
                    .and_then(|f| f.sync_all())
                    .map_err(|e| OutputError::Io {
                        path: path.to_path_buf(),
                        source: e,
                    })
            })();
            if let Err(e) = r {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
            std::fs::rename(&tmp, path)
                .and_then(|_| super::sync_dir(&dir))
                .map_err(|e| OutputError::Io {
                    path: path.to_path_buf(),
                    source: e,
                })
        }
        _ => Err(err(path, "the file name must end in .svg or .png")),
    }
}

/// Viridis-like colour for `t` in [0, 1].
pub(crate) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let m = |p: f64, q: f64| (p + f * (q - p)).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

fn e2s<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

type XyChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// How an axis maps its values.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scale {
    Linear,
    /// log10 of the value (every value positive).
    Log,
}

/// One axis of an x-y chart: its scale, its range in drawn (transformed) coordinates, and
/// whether its values are whole numbers (then only whole-number ticks are labelled).
#[derive(Debug, Clone, Copy)]
struct Axis {
    scale: Scale,
    lo: f64,
    hi: f64,
    integer: bool,
}

impl Axis {
    /// The axis for `values` (non-finite ones ignored): logarithmic when all are positive
    /// and they span more than a factor of 30, padded by 5 % of the drawn range (`pad`).
    fn of(values: &[f64], pad: bool) -> Axis {
        let fin: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if fin.is_empty() {
            return Axis {
                scale: Scale::Linear,
                lo: 0.0,
                hi: 1.0,
                integer: false,
            };
        }
        let lo = fin.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let scale = if lo > 0.0 && hi / lo > 30.0 {
            Scale::Log
        } else {
            Scale::Linear
        };
        let integer =
            scale == Scale::Linear && fin.iter().all(|v| v.fract() == 0.0 && v.abs() < 1e15);
        let t = |v: f64| match scale {
            Scale::Log => v.log10(),
            Scale::Linear => v,
        };
        let (mut l, mut h) = (t(lo), t(hi));
        if l == h {
            let w = if l == 0.0 { 0.5 } else { l.abs() * 0.05 };
            l -= w;
            h += w;
        } else if pad {
            let w = 0.05 * (h - l);
            l -= w;
            h += w;
        }
        Axis {
            scale,
            lo: l,
            hi: h,
            integer,
        }
    }
    /// A value in drawn coordinates.
    fn t(&self, v: f64) -> f64 {
        match self.scale {
            Scale::Log => v.log10(),
            Scale::Linear => v,
        }
    }
    /// Ticks: (drawn coordinate, label).
    fn ticks(&self) -> Vec<(f64, String)> {
        let (lo, hi) = (self.lo, self.hi);
        match self.scale {
            Scale::Log => {
                let decades = hi - lo;
                let mult: &[f64] = if decades <= 2.0 {
                    &[1.0, 2.0, 5.0]
                } else if decades <= 4.0 {
                    &[1.0, 3.0]
                } else {
                    &[1.0]
                };
                let mut out = Vec::new();
                for d in lo.floor() as i32..=hi.ceil() as i32 {
                    for &m in mult {
                        let v = m * 10f64.powi(d);
                        let x = v.log10();
                        if x >= lo && x <= hi {
                            out.push((x, tick_label(v, v)));
                        }
                    }
                }
                out
            }
            Scale::Linear => {
                let raw = (hi - lo) / 6.0;
                let p = 10f64.powf(raw.log10().floor());
                let mut step = [1.0, 2.0, 5.0, 10.0]
                    .iter()
                    .map(|m| m * p)
                    .find(|s| *s >= raw)
                    .unwrap_or(10.0 * p);
                if self.integer {
                    step = step.max(1.0).round();
                }
                let mut out = Vec::new();
                let mut i = (lo / step).ceil();
                while i * step <= hi + step * 1e-9 && out.len() < 40 {
                    let v = i * step;
                    out.push((v, tick_label(v, step)));
                    i += 1.0;
                }
                out
            }
        }
    }
}

/// A tick label for `v` on an axis whose ticks are `step` apart: as many decimals as the
/// step needs, no trailing ".0", no "-0".
fn tick_label(v: f64, step: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        return format!("{v:.0e}");
    }
    let dec = if step > 0.0 {
        (-step.log10().floor()).clamp(0.0, 6.0) as usize
    } else {
        0
    };
    let s = format!("{v:.dec$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" { "0".into() } else { s }
}

/// A captioned x-y chart with a light grid, ticks from [`Axis::ticks`] and labelled axes on
/// `area` (log axes say so in their label).
fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    (x_label, y_label): (&str, &str),
    x: &Axis,
    y: &Axis,
) -> Result<XyChart<'a, DB>, String> {
    let desc = |l: &str, a: &Axis| match a.scale {
        Scale::Log => format!("{l} (log scale)"),
        Scale::Linear => l.to_string(),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 15))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x.lo..x.hi, y.lo..y.hi)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(0)
        .x_desc(desc(x_label, x))
        .y_desc(desc(y_label, y))
        .axis_desc_style(("sans-serif", 13))
        .draw()
        .map_err(e2s)?;
    let grid = RGBColor(225, 225, 225);
    let xt = x.ticks();
    let yt = y.ticks();
    for (v, _) in &xt {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(*v, y.lo), (*v, y.hi)],
                grid,
            )))
            .map_err(e2s)?;
    }
    for (v, _) in &yt {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x.lo, *v), (x.hi, *v)],
                grid,
            )))
            .map_err(e2s)?;
    }
    // Tick labels in the area's pixel coordinates.
    let (bx, by) = area.get_base_pixel();
    let font = ("sans-serif", 12).into_font().color(&BLACK);
    let below = font.clone().pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Center,
        plotters::style::text_anchor::VPos::Top,
    ));
    let left = font.pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Right,
        plotters::style::text_anchor::VPos::Center,
    ));
    for (v, l) in &xt {
        let (px, py) = chart.backend_coord(&(*v, y.lo));
        area.draw(&Text::new(l.clone(), (px - bx, py - by + 5), below.clone()))
            .map_err(e2s)?;
    }
    for (v, l) in &yt {
        let (px, py) = chart.backend_coord(&(x.lo, *v));
        area.draw(&Text::new(l.clone(), (px - bx - 6, py - by), left.clone()))
            .map_err(e2s)?;
    }
    Ok(chart)
}

/// Liang-Barsky: the part of the segment `p`-`q` inside the box, if any.
fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (pk, qk) in [
        (-dx, p.0 - x0),
        (dx, x1 - p.0),
        (-dy, p.1 - y0),
        (dy, y1 - p.1),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    // Unclipped ends are returned exactly, so that consecutive segments still join.
    let at = |t: f64| {
        if t == 0.0 {
            p
        } else if t == 1.0 {
            q
        } else {
            (p.0 + t * dx, p.1 + t * dy)
        }
    };
    (t0 <= t1).then(|| (at(t0), at(t1)))
}

/// A polyline clipped to the chart's range, as runs of points inside it (a run breaks
/// where the line leaves the range or at a non-finite point).
fn clipped_runs(pts: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let fin = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    for w in pts.windows(2) {
        if !fin(&w[0]) || !fin(&w[1]) {
            if cur.len() > 1 {
                runs.push(std::mem::take(&mut cur));
            }
            cur.clear();
            continue;
        }
        match clip_segment(w[0], w[1], x, y) {
            Some((a, b)) => {
                if cur.last() != Some(&a) {
                    if cur.len() > 1 {
                        runs.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                    cur.push(a);
                }
                cur.push(b);
            }
            None => {
                if cur.len() > 1 {
                    runs.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() > 1 {
        runs.push(cur);
    }
    runs
}

/// Draw `pts` (drawn coordinates) as a line of `style`, clipped to the chart's range, with
/// consecutive points that fall on one pixel merged (plotters' wide-line polygons go wrong
/// on zero-length segments).
fn draw_line<DB: DrawingBackend>(
    chart: &mut XyChart<'_, DB>,
    pts: &[(f64, f64)],
    (x, y): (&Axis, &Axis),
    style: ShapeStyle,
) -> Result<(), String> {
    for run in clipped_runs(pts, (x.lo, x.hi), (y.lo, y.hi)) {
        let mut kept: Vec<(f64, f64)> = Vec::with_capacity(run.len());
        let mut last = None;
        for p in run {
            let px = chart.backend_coord(&p);
            if last != Some(px) {
                kept.push(p);
                last = Some(px);
            }
        }
        if kept.len() > 1 {
            chart
                .draw_series(std::iter::once(PathElement::new(kept, style)))
                .map_err(e2s)?;
        }
    }
    Ok(())
}

/// One legend entry: its swatch and label.
enum Swatch {
    Line(RGBColor),
    Triangle(RGBColor),
    Band(RGBColor),
}

/// Legend entries listed down `area` (a strip beside the chart, outside the data).
fn legend_column<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Swatch, String)],
) -> Result<(), String> {
    let font = ("sans-serif", 12).into_font().color(&BLACK);
    for (i, (sw, label)) in entries.iter().enumerate() {
        let yy = 48 + 18 * i as i32;
        match sw {
            Swatch::Line(c) => area
                .draw(&PathElement::new(
                    vec![(6, yy), (26, yy)],
                    c.stroke_width(2),
                ))
                .map_err(e2s)?,
            Swatch::Triangle(c) => area
                .draw(&TriangleMarker::new((16, yy), 6, c.filled()))
                .map_err(e2s)?,
            Swatch::Band(c) => area
                .draw(&Rectangle::new(
                    [(6, yy - 5), (26, yy + 5)],
                    c.mix(0.2).filled(),
                ))
                .map_err(e2s)?,
        }
        area.draw(&Text::new(label.clone(), (32, yy - 7), font.clone()))
            .map_err(e2s)?;
    }
    Ok(())
}

/// Legend entries in a row across `area` (a strip above the panels).
fn legend_row<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Swatch, String)],
) -> Result<(), String> {
    let font = ("sans-serif", 12).into_font().color(&BLACK);
    let mut x = 70;
    for (sw, label) in entries {
        match sw {
            Swatch::Line(c) => area
                .draw(&PathElement::new(
                    vec![(x, 12), (x + 20, 12)],
                    c.stroke_width(2),
                ))
                .map_err(e2s)?,
            Swatch::Triangle(c) => area
                .draw(&TriangleMarker::new((x + 10, 12), 6, c.filled()))
                .map_err(e2s)?,
            Swatch::Band(c) => area
                .draw(&Rectangle::new([(x, 7), (x + 20, 17)], c.mix(0.2).filled()))
                .map_err(e2s)?,
        }
        area.draw(&Text::new(label.clone(), (x + 26, 5), font.clone()))
            .map_err(e2s)?;
        x += 26 + 7 * label.chars().count() as i32 + 24;
    }
    Ok(())
}

/// A vertical viridis colour bar from `lo` to `hi` on `bar`.
fn colour_bar<DB: DrawingBackend>(
    bar: &DrawingArea<DB, Shift>,
    (lo, hi): (f64, f64),
    label: &str,
) -> Result<(), String> {
    let mut cb = ChartBuilder::on(bar)
        .margin_top(40)
        .margin_bottom(45)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(e2s)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .draw()
        .map_err(e2s)?;
    let n = 100;
    cb.draw_series((0..n).map(|i| {
        let a = lo + (hi - lo) * i as f64 / n as f64;
        let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            viridis(i as f64 / (n - 1) as f64).filled(),
        )
    }))
    .map_err(e2s)?;
    Ok(())
}

fn edges(v: &[f64]) -> Vec<f64> {
    // Cell boundaries halfway between neighbours.
    let n = v.len();
    if n == 1 {
        let w = if v[0] == 0.0 { 0.5 } else { v[0].abs() * 0.1 };
        return vec![v[0] - w, v[0] + w];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(v[0] - (v[1] - v[0]) / 2.0);
    for i in 0..n - 1 {
        e.push((v[i] + v[i + 1]) / 2.0);
    }
    e.push(v[n - 1] + (v[n - 1] - v[n - 2]) / 2.0);
    e
}

/// One heat-map panel: `z[iy][ix]` over `x` and `y` (NaN = no value, drawn grey).
#[derive(Debug, Clone)]
pub struct HeatPanel {
    /// Panel caption.
    pub caption: String,
    /// x values (sorted).
    pub x: Vec<f64>,
    /// y values (sorted).
    pub y: Vec<f64>,
    /// Values, rows by y.
    pub z: Vec<Vec<f64>>,
    /// Cells to mark with a dot (same shape as `z`; e.g. a wide spread over seeds). Empty:
    /// none.
    pub marked: Vec<Vec<bool>>,
}

/// Heat maps sharing one colour scale, one panel each, with a colour bar.
#[derive(Debug, Clone)]
pub struct HeatMaps {
    /// Figure title.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// Colour bar label.
    pub z_label: String,
    /// Panels.
    pub panels: Vec<HeatPanel>,
    /// Use a log10 colour scale.
    pub log: bool,
}

impl HeatMaps {
    fn range(&self) -> (f64, f64) {
        let mut lo = f64::MAX;
        let mut hi = f64::MIN;
        for p in &self.panels {
            for r in &p.z {
                for &v in r {
                    let v = if self.log { v.log10() } else { v };
                    if v.is_finite() {
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
            }
        }
        if lo > hi {
            (0.0, 1.0)
        } else if lo == hi {
            (lo - 0.5, hi + 0.5)
        } else {
            (lo, hi)
        }
    }
    fn cols(&self) -> usize {
        match self.panels.len() {
            0..=1 => 1,
            2..=4 => 2,
            5..=9 => 3,
            _ => 4,
        }
    }
}

impl Figure for HeatMaps {
    fn size(&self) -> (u32, u32) {
        let c = self.cols() as u32;
        let r = self.panels.len().div_ceil(self.cols()).max(1) as u32;
        (c * 380 + 120, r * 300 + 70)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (w, _) = self.size();
        let root = root.titled(&self.title, ("sans-serif", 22)).map_err(e2s)?;
        let (main, bar) = root.split_horizontally(w - 120);
        let cols = self.cols();
        let rows = self.panels.len().div_ceil(cols).max(1);
        let areas = main.split_evenly((rows, cols));
        let (lo, hi) = self.range();
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let ex = edges(&p.x);
            let ey = edges(&p.y);
            let mut chart = ChartBuilder::on(area)
                .caption(&p.caption, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(38)
                .y_label_area_size(50)
                .build_cartesian_2d(ex[0]..ex[ex.len() - 1], ey[0]..ey[ey.len() - 1])
                .map_err(e2s)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(("sans-serif", 12))
                .axis_desc_style(("sans-serif", 13))
                .draw()
                .map_err(e2s)?;
            let mut cells = Vec::new();
            for (iy, row) in p.z.iter().enumerate() {
                for (ix, &v) in row.iter().enumerate() {
                    let vv = if self.log { v.log10() } else { v };
                    let color = if vv.is_finite() {
                        viridis((vv - lo) / (hi - lo))
                    } else {
                        RGBColor(200, 200, 200)
                    };
                    cells.push(Rectangle::new(
                        [(ex[ix], ey[iy]), (ex[ix + 1], ey[iy + 1])],
                        color.filled(),
                    ));
                }
            }
            chart.draw_series(cells).map_err(e2s)?;
            let mut dots = Vec::new();
            for (iy, row) in p.marked.iter().enumerate() {
                for (ix, &m) in row.iter().enumerate() {
                    if m && ix + 1 < ex.len() && iy + 1 < ey.len() {
                        let c = ((ex[ix] + ex[ix + 1]) / 2.0, (ey[iy] + ey[iy + 1]) / 2.0);
                        dots.push(Circle::new(c, 3, WHITE.filled()));
                        dots.push(Circle::new(c, 3, BLACK.stroke_width(1)));
                    }
                }
            }
            chart.draw_series(dots).map_err(e2s)?;
        }
        let label = if self.log {
            format!("log10 {}", self.z_label)
        } else {
            self.z_label.clone()
        };
        colour_bar(&bar, (lo, hi), &label)?;
        Ok(())
    }
}

/// A line series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Colour index into a fixed palette.
    pub color: usize,
    /// Draw point markers.
    pub markers: bool,
}

/// Palette for series.
pub(crate) fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(90, 90, 90),
    ];
    P[i % P.len()]
}

/// One panel of line series.
#[derive(Debug, Clone)]
pub struct LinePanel {
    /// Caption.
    pub caption: String,
    /// x label.
    pub x_label: String,
    /// y label.
    pub y_label: String,
    /// Series.
    pub series: Vec<Series>,
    /// Vertical marker lines (x, label).
    pub vlines: Vec<(f64, String)>,
    /// Shaded bands (e.g. the 10-90 % spread of a series), drawn under the series.
    pub bands: Vec<Band>,
}

/// A shaded band between two curves over the same x values.
#[derive(Debug, Clone)]
pub struct Band {
    /// Legend label (empty: none).
    pub label: String,
    /// Points `(x, low, high)`, sorted by x.
    pub points: Vec<(f64, f64, f64)>,
    /// Colour index into the series palette (drawn light).
    pub color: usize,
}

/// Line plots stacked vertically, sharing nothing but the title.
#[derive(Debug, Clone)]
pub struct LinePlots {
    /// Title.
    pub title: String,
    /// Panels.
    pub panels: Vec<LinePanel>,
    /// Width.
    pub width: u32,
    /// Height of one panel.
    pub panel_height: u32,
}

impl Figure for LinePlots {
    fn size(&self) -> (u32, u32) {
        (
            self.width,
            self.panel_height * self.panels.len() as u32 + 40,
        )
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, ("sans-serif", 20)).map_err(e2s)?;
        let areas = root.split_evenly((self.panels.len(), 1));
        // Legends go in a strip right of the charts, never over the data.
        let strip = if self
            .panels
            .iter()
            .any(|p| !p.vlines.is_empty() || p.series.iter().any(|s| !s.label.is_empty()))
        {
            200.min(self.width / 3)
        } else {
            0
        };
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let (w, _) = area.dim_in_pixel();
            let (plot, side) = area.split_horizontally(w.saturating_sub(strip));
            // The range from every plotted point (and the marker lines' x).
            let xs: Vec<f64> = p
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|q| q.0))
                .chain(p.vlines.iter().map(|v| v.0))
                .collect();
            let ys: Vec<f64> = p
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|q| q.1))
                .chain(
                    p.bands
                        .iter()
                        .flat_map(|b| b.points.iter().flat_map(|q| [q.1, q.2])),
                )
                .collect();
            let x = Axis::of(&xs, false);
            let y = Axis::of(&ys, true);
            let mut chart = xy_chart(&plot, &p.caption, (&p.x_label, &p.y_label), &x, &y)?;
            let mut entries = Vec::new();
            for b in &p.bands {
                let c = palette(b.color);
                let light = c.mix(0.2);
                let clamp = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi);
                let fin: Vec<&(f64, f64, f64)> = b
                    .points
                    .iter()
                    .filter(|q| q.0.is_finite() && q.1.is_finite() && q.2.is_finite())
                    .collect();
                let mut poly: Vec<(f64, f64)> = fin
                    .iter()
                    .map(|q| (clamp(x.t(q.0), x.lo, x.hi), clamp(y.t(q.2), y.lo, y.hi)))
                    .collect();
                poly.extend(
                    fin.iter()
                        .rev()
                        .map(|q| (clamp(x.t(q.0), x.lo, x.hi), clamp(y.t(q.1), y.lo, y.hi))),
                );
                if poly.len() >= 4 {
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, light.filled())))
                        .map_err(e2s)?;
                }
                if !b.label.is_empty() {
                    entries.push((Swatch::Band(c), b.label.clone()));
                }
            }
            for (vx, label) in &p.vlines {
                let t = x.t(*vx);
                draw_line(
                    &mut chart,
                    &[(t, y.lo), (t, y.hi)],
                    (&x, &y),
                    BLACK.stroke_width(1),
                )?;
                entries.push((Swatch::Line(BLACK), label.clone()));
            }
            for s in &p.series {
                let c = palette(s.color);
                let pts: Vec<(f64, f64)> =
                    s.points.iter().map(|&(a, b)| (x.t(a), y.t(b))).collect();
                // Dense series are drawn thin.
                let width = if pts.len() > 600 { 1 } else { 2 };
                draw_line(&mut chart, &pts, (&x, &y), c.stroke_width(width))?;
                if !s.label.is_empty() {
                    entries.push((Swatch::Line(c), s.label.clone()));
                }
                if s.markers {
                    let inside =
                        |q: &&(f64, f64)| q.0 >= x.lo && q.0 <= x.hi && q.1 >= y.lo && q.1 <= y.hi;
                    chart
                        .draw_series(
                            pts.iter()
                                .filter(inside)
                                .map(|&(a, b)| Circle::new((a, b), 3, c.filled())),
                        )
                        .map_err(e2s)?;
                }
            }
            if strip > 0 {
                legend_column(&side, &entries)?;
            }
        }
        Ok(())
    }
}

/// One scatter panel: grey background points, front points coloured by a third value, and
/// labelled marks.
#[derive(Debug, Clone)]
pub struct ScatterPanel {
    /// Caption.
    pub caption: String,
    /// x label.
    pub x_label: String,
    /// y label.
    pub y_label: String,
    /// Background points (e.g. every evaluation).
    pub background: Vec<(f64, f64)>,
    /// Coloured points `(x, y, c)`.
    pub points: Vec<(f64, f64, f64)>,
    /// Marks `(x, y, label)`, drawn as black-edged triangles with their label.
    pub marks: Vec<(f64, f64, String)>,
}

/// Scatter panels side by side sharing one colour scale.
#[derive(Debug, Clone)]
pub struct Scatter {
    /// Title.
    pub title: String,
    /// Colour bar label.
    pub c_label: String,
    /// Panels.
    pub panels: Vec<ScatterPanel>,
}

impl Figure for Scatter {
    fn size(&self) -> (u32, u32) {
        (self.panels.len() as u32 * 520 + 110, 550)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (w, _) = self.size();
        let root = root.titled(&self.title, ("sans-serif", 20)).map_err(e2s)?;
        // The marks' legend in a strip under the title, outside the data.
        let (strip, root) = root.split_vertically(28);
        let (main, bar) = root.split_horizontally(w - 110);
        let areas = main.split_evenly((1, self.panels.len().max(1)));
        let (mut clo, mut chi) = (f64::MAX, f64::MIN);
        for p in &self.panels {
            for q in &p.points {
                if q.2.is_finite() {
                    clo = clo.min(q.2);
                    chi = chi.max(q.2);
                }
            }
        }
        if clo > chi {
            clo = 0.0;
            chi = 1.0;
        } else if clo == chi {
            chi = clo + 1.0;
        }
        let mut entries: Vec<(Swatch, String)> = Vec::new();
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let xs: Vec<f64> = p
                .background
                .iter()
                .map(|q| q.0)
                .chain(p.points.iter().map(|q| q.0))
                .chain(p.marks.iter().map(|m| m.0))
                .collect();
            let ys: Vec<f64> = p
                .background
                .iter()
                .map(|q| q.1)
                .chain(p.points.iter().map(|q| q.1))
                .chain(p.marks.iter().map(|m| m.1))
                .collect();
            let x = Axis::of(&xs, true);
            let y = Axis::of(&ys, true);
            let mut chart = xy_chart(area, &p.caption, (&p.x_label, &p.y_label), &x, &y)?;
            let fin = |a: f64, b: f64| a.is_finite() && b.is_finite();
            chart
                .draw_series(p.background.iter().filter(|q| fin(x.t(q.0), y.t(q.1))).map(
                    |&(a, b)| Circle::new((x.t(a), y.t(b)), 2, RGBColor(200, 200, 200).filled()),
                ))
                .map_err(e2s)?;
            chart
                .draw_series(p.points.iter().filter(|q| fin(x.t(q.0), y.t(q.1))).map(
                    |&(a, b, c)| {
                        Circle::new(
                            (x.t(a), y.t(b)),
                            4,
                            viridis((c - clo) / (chi - clo)).filled(),
                        )
                    },
                ))
                .map_err(e2s)?;
            for (i, (mx, my, label)) in p.marks.iter().enumerate() {
                let col = palette(i + 1);
                if fin(x.t(*mx), y.t(*my)) {
                    chart
                        .draw_series(std::iter::once(TriangleMarker::new(
                            (x.t(*mx), y.t(*my)),
                            8,
                            col.filled(),
                        )))
                        .map_err(e2s)?;
                }
                if !entries.iter().any(|(_, l)| l == label) {
                    entries.push((Swatch::Triangle(col), label.clone()));
                }
            }
        }
        legend_row(&strip, &entries)?;
        colour_bar(&bar, (clo, chi), &self.c_label)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_have_no_spurious_decimals() {
        assert_eq!(tick_label(500.0, 100.0), "500");
        assert_eq!(tick_label(0.25, 0.05), "0.25");
        assert_eq!(tick_label(-0.0, 0.5), "0");
        assert_eq!(tick_label(1.5, 0.5), "1.5");
        assert_eq!(tick_label(2.0, 0.5), "2");
        assert_eq!(tick_label(3e7, 1e7), "3e7");
    }

    #[test]
    fn axes_go_log_over_decades_and_whole_numbers_get_whole_ticks() {
        let rev = [8.0, 40.0, 900.0, 26_000.0];
        let a = Axis::of(&rev, true);
        assert_eq!(a.scale, Scale::Log);
        let labels: Vec<String> = a.ticks().into_iter().map(|t| t.1).collect();
        // Under 4 decades: 1 and 3 per decade.
        assert_eq!(
            labels,
            ["10", "30", "100", "300", "1000", "3000", "10000", "30000"],
            "{labels:?}"
        );
        // Spans under a factor of 30, or zero or negative values: linear.
        assert_eq!(Axis::of(&[1.0, 29.0], true).scale, Scale::Linear);
        assert_eq!(Axis::of(&[0.0, 1e4], true).scale, Scale::Linear);
        // Counts: whole-number ticks only, even over a short range.
        let c = Axis::of(&[0.0, 1.0, 2.0, 3.0], true);
        assert!(c.integer);
        let t = c.ticks();
        assert!(
            t.iter().all(|(v, l)| v.fract() == 0.0 && !l.contains('.')),
            "{t:?}"
        );
        assert!(t.len() >= 3, "{t:?}");
        // Not whole numbers: finer ticks.
        let f = Axis::of(&[0.0, 0.3], false);
        assert!(!f.integer);
        assert_eq!(f.ticks().len(), 7, "{:?}", f.ticks());
    }

    #[test]
    fn lines_are_clipped_to_the_axes() {
        let bx = (0.0, 1.0);
        // Inside: unchanged; outside: gone; crossing: cut at the edge.
        assert_eq!(
            clip_segment((0.2, 0.2), (0.8, 0.8), bx, bx),
            Some(((0.2, 0.2), (0.8, 0.8)))
        );
        assert_eq!(clip_segment((2.0, 2.0), (3.0, 2.5), bx, bx), None);
        assert_eq!(
            clip_segment((0.5, 0.5), (1.5, 0.5), bx, bx),
            Some(((0.5, 0.5), (1.0, 0.5)))
        );
        assert_eq!(
            clip_segment((-1.0, 0.5), (2.0, 0.5), bx, bx),
            Some(((0.0, 0.5), (1.0, 0.5)))
        );
        // A polyline that leaves and re-enters becomes two runs, every point inside.
        let pts = [(0.1, 0.1), (0.5, 0.5), (0.5, 3.0), (0.9, 0.5), (0.9, 0.1)];
        let runs = clipped_runs(&pts, bx, bx);
        assert_eq!(runs.len(), 2, "{runs:?}");
        assert_eq!(runs[0].len(), 3, "{runs:?}");
        assert_eq!(runs[1].len(), 3, "{runs:?}");
        for r in &runs {
            assert!(
                r.iter()
                    .all(|p| (0.0..=1.0).contains(&p.0) && (0.0..=1.0).contains(&p.1))
            );
        }
        assert_eq!(runs[0].first(), Some(&(0.1, 0.1)));
        assert_eq!(runs[1].last(), Some(&(0.9, 0.1)));
        // A non-finite point breaks the line.
        let runs = clipped_runs(
            &[
                (0.1, 0.1),
                (0.2, 0.2),
                (f64::NAN, 0.3),
                (0.4, 0.4),
                (0.5, 0.5),
            ],
            bx,
            bx,
        );
        assert_eq!(runs.len(), 2);
    }
}
