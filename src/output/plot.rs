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

/// A captioned x-y chart with a light grid and labelled axes on `area`.
fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    (x_label, y_label): (&str, &str),
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Result<XyChart<'a, DB>, String> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 15))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .light_line_style(RGBColor(235, 235, 235))
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .draw()
        .map_err(e2s)?;
    Ok(chart)
}

/// The legend box, upper right.
fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut XyChart<'a, DB>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e2s)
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

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x0 == x1 {
        x0 -= 0.5;
        x1 += 0.5;
    }
    let pad = if y1 > y0 {
        0.05 * (y1 - y0)
    } else {
        0.5_f64.max(y0.abs() * 0.05)
    };
    ((x0, x1), (y0 - pad, y1 + pad))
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
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let ((x0, x1), (y0, y1)) =
                bounds(p.series.iter().flat_map(|s| s.points.iter().copied()));
            let mut chart = xy_chart(
                area,
                &p.caption,
                (&p.x_label, &p.y_label),
                (x0, x1),
                (y0, y1),
            )?;
            for (x, label) in &p.vlines {
                chart
                    .draw_series(LineSeries::new(
                        vec![(*x, y0), (*x, y1)],
                        BLACK.stroke_width(1),
                    ))
                    .map_err(e2s)?
                    .label(label.clone())
                    .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 18, b)], BLACK));
            }
            for s in &p.series {
                let c = palette(s.color);
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect();
                let drawn = chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(e2s)?;
                // Series without a label stay out of the legend.
                if !s.label.is_empty() {
                    drawn.label(s.label.clone()).legend(move |(a, b)| {
                        PathElement::new(vec![(a, b), (a + 18, b)], c.stroke_width(2))
                    });
                }
                if s.markers {
                    chart
                        .draw_series(pts.iter().map(|&(x, y)| Circle::new((x, y), 3, c.filled())))
                        .map_err(e2s)?;
                }
            }
            legend(&mut chart)?;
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
        (self.panels.len() as u32 * 520 + 110, 520)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (w, _) = self.size();
        let root = root.titled(&self.title, ("sans-serif", 20)).map_err(e2s)?;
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
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let all = p
                .background
                .iter()
                .copied()
                .chain(p.points.iter().map(|q| (q.0, q.1)))
                .chain(p.marks.iter().map(|m| (m.0, m.1)));
            let ((x0, x1), (y0, y1)) = bounds(all);
            let mut chart = xy_chart(
                area,
                &p.caption,
                (&p.x_label, &p.y_label),
                (x0, x1),
                (y0, y1),
            )?;
            chart
                .draw_series(
                    p.background
                        .iter()
                        .filter(|q| q.0.is_finite() && q.1.is_finite())
                        .map(|&(x, y)| Circle::new((x, y), 2, RGBColor(200, 200, 200).filled())),
                )
                .map_err(e2s)?;
            chart
                .draw_series(
                    p.points
                        .iter()
                        .filter(|q| q.0.is_finite() && q.1.is_finite())
                        .map(|&(x, y, c)| {
                            Circle::new((x, y), 4, viridis((c - clo) / (chi - clo)).filled())
                        }),
                )
                .map_err(e2s)?;
            for (i, (x, y, label)) in p.marks.iter().enumerate() {
                let col = palette(i + 1);
                chart
                    .draw_series(std::iter::once(TriangleMarker::new(
                        (*x, *y),
                        8,
                        col.filled(),
                    )))
                    .map_err(e2s)?
                    .label(label.clone())
                    .legend(move |(a, b)| TriangleMarker::new((a + 8, b), 6, col.filled()));
            }
            if !p.marks.is_empty() {
                legend(&mut chart)?;
            }
        }
        colour_bar(&bar, (clo, chi), &self.c_label)?;
        Ok(())
    }
}
