//! Figures: line charts (linear or log axes, legends) and heat maps (physical axes, colour bar), drawn with
//! plotters into PNG and SVG, with an embedded font (DejaVu Sans) so no system fonts are needed.
//!
//! ```no_run
//! use optics_core::plot::{LineChart, Series};
//! let chart = LineChart::new("MTF", "spatial frequency (cycles/mm)", "MTF")
//!     .with(Series::line("simulated", vec![(0.0, 1.0), (50.0, 0.5), (100.0, 0.0)]));
//! chart.save(std::path::Path::new("out/mtf")).unwrap(); // out/mtf.png and out/mtf.svg
//! ```

use crate::error::{Error, Result};
use crate::io::{write_bytes, write_png_rgb8_bytes};
use ndarray::Array2;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and known to parse; a failure here would be a build defect.
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).unwrap_or_else(|_| panic!("embedded font does not parse"));
    });
}

/// The eight colours of the Okabe-Ito palette (distinguishable with colour-vision deficiencies).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A solid line.
    Line,
    /// A dashed line (limits, references).
    Dashed,
    /// Markers only.
    Points,
    /// A line with markers.
    LinePoints,
}

/// One labelled curve or point set.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `(x, y)` in the chart's units.
    pub points: Vec<(f64, f64)>,
    /// How to draw it.
    pub style: Style,
    /// Colour; `None` takes the next palette colour.
    pub color: Option<RGBColor>,
}

impl Series {
    /// A solid line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series { label: label.into(), points, style: Style::Line, color: None }
    }
    /// A dashed line.
    pub fn dashed(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series { style: Style::Dashed, ..Self::line(label, points) }
    }
    /// Markers only.
    pub fn points(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series { style: Style::Points, ..Self::line(label, points) }
    }
    /// Line and markers.
    pub fn line_points(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series { style: Style::LinePoints, ..Self::line(label, points) }
    }
    /// The same series in a given colour.
    pub fn color(mut self, c: RGBColor) -> Self {
        self.color = Some(c);
        self
    }
}

/// A line chart with optional log axes and a legend.
#[derive(Clone, Debug)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// x-axis label, with its unit.
    pub x_label: String,
    /// y-axis label, with its unit.
    pub y_label: String,
    /// Logarithmic x axis.
    pub x_log: bool,
    /// Logarithmic y axis.
    pub y_log: bool,
    /// Fixed x range; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; `None` fits the data.
    pub y_range: Option<(f64, f64)>,
    /// The curves.
    pub series: Vec<Series>,
    /// Pixel size of the PNG (and nominal size of the SVG).
    pub size: (u32, u32),
}

impl LineChart {
    /// An empty chart with a title and axis labels.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        LineChart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_log: false,
            y_log: false,
            x_range: None,
            y_range: None,
            series: Vec::new(),
            size: (900, 600),
        }
    }
    /// Add a series.
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }
    /// Set log axes.
    pub fn log(mut self, x: bool, y: bool) -> Self {
        self.x_log = x;
        self.y_log = y;
        self
    }
    /// Fix the axis ranges.
    pub fn ranges(mut self, x: Option<(f64, f64)>, y: Option<(f64, f64)>) -> Self {
        self.x_range = x;
        self.y_range = y;
        self
    }

    fn data_range(&self, pick: impl Fn(&(f64, f64)) -> f64, log: bool) -> (f64, f64) {
        let vals = self.series.iter().flat_map(|s| s.points.iter().map(&pick)).filter(|v| v.is_finite() && (!log || *v > 0.0));
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !lo.is_finite() {
            return if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            let (lo, hi) = if hi / lo < 1.0001 { (lo / 2.0, hi * 2.0) } else { (lo, hi) };
            (lo / 1.2, hi * 1.2)
        } else {
            let pad = if hi > lo { 0.04 * (hi - lo) } else { lo.abs().max(1.0) * 0.5 };
            (lo - pad, hi + pad)
        }
    }

    /// Write `stem.png` and `stem.svg`; returns the two paths.
    pub fn save(&self, stem: &Path) -> Result<Vec<PathBuf>> {
        let (xr, yr) = self.ranges_or_fit();
        if self.x_log && xr.0 <= 0.0 || self.y_log && yr.0 <= 0.0 {
            return Err(Error::Plot { path: stem.into(), reason: "a log axis needs a positive range".into() });
        }
        save(self, stem)
    }

    fn ranges_or_fit(&self) -> ((f64, f64), (f64, f64)) {
        let xr = self.x_range.unwrap_or_else(|| self.data_range(|p| p.0, self.x_log));
        let yr = self.y_range.unwrap_or_else(|| self.data_range(|p| p.1, self.y_log));
        (xr, yr)
    }

    fn draw_on<DB, X, Y>(&self, root: &DrawingArea<DB, Shift>, xs: X, ys: Y) -> std::result::Result<(), String>
    where
        DB: DrawingBackend,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FAMILY, 26))
            .margin(16)
            .x_label_area_size(56)
            .y_label_area_size(84)
            .build_cartesian_2d(xs, ys)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 19))
            .light_line_style(RGBColor(235, 235, 235))
            .x_label_formatter(&|v| short(*v))
            .y_label_formatter(&|v| short(*v))
            .draw()
            .map_err(|x| e(&x))?;
        let mut auto = 0;
        for s in &self.series {
            let color = s.color.unwrap_or_else(|| {
                auto += 1;
                PALETTE[(auto - 1) % PALETTE.len()]
            });
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
            let line = ShapeStyle::from(&color).stroke_width(2);
            if s.style == Style::LinePoints {
                chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, color.filled()))).map_err(|x| e(&x))?;
            }
            let anno = match s.style {
                Style::Line | Style::LinePoints => chart.draw_series(LineSeries::new(pts.clone(), line)).map_err(|x| e(&x))?,
                Style::Dashed => chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, line)).map_err(|x| e(&x))?,
                Style::Points => chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled()))).map_err(|x| e(&x))?,
            };
            if !s.label.is_empty() {
                anno.label(s.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3)));
            }
        }
        if self.series.iter().any(|s| !s.label.is_empty()) {
            chart
                .configure_series_labels()
                .label_font((FAMILY, 16))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))
    }
}

impl Figure for LineChart {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _: Target) -> std::result::Result<(), String> {
        let (xr, yr) = self.ranges_or_fit();
        match (self.x_log, self.y_log) {
            (false, false) => self.draw_on(root, xr.0..xr.1, yr.0..yr.1),
            (true, false) => self.draw_on(root, (xr.0..xr.1).log_scale(), yr.0..yr.1),
            (false, true) => self.draw_on(root, xr.0..xr.1, (yr.0..yr.1).log_scale()),
            (true, true) => self.draw_on(root, (xr.0..xr.1).log_scale(), (yr.0..yr.1).log_scale()),
        }
    }
}

/// Where row 0 of a heat map's data goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Row 0 at the bottom (smallest y): the convention of [`crate::Grid`] arrays.
    Lower,
    /// Row 0 at the top: the convention of images.
    Upper,
}

/// A colour map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colormap {
    /// Perceptually uniform blue-green-yellow (matplotlib's default).
    Viridis,
    /// Perceptually uniform black-red-yellow, for intensities.
    Inferno,
    /// Linear grey.
    Gray,
}

impl Colormap {
    /// The colour of `t` in `[0, 1]` (clamped).
    ///
    /// Viridis and inferno use the degree-6 polynomial fits of matplotlib's tables by Matt Zucker
    /// (public domain, shadertoy "WlfXRN"), within about 1/255 of the tables.
    pub fn color(self, t: f64) -> RGBColor {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let poly = |c: &[[f64; 3]; 7]| {
            let mut v = [0.0; 3];
            for (ch, out) in v.iter_mut().enumerate() {
                *out = c.iter().rev().fold(0.0, |acc, k| acc * t + k[ch]);
            }
            RGBColor(
                (v[0].clamp(0.0, 1.0) * 255.0).round() as u8,
                (v[1].clamp(0.0, 1.0) * 255.0).round() as u8,
                (v[2].clamp(0.0, 1.0) * 255.0).round() as u8,
            )
        };
        match self {
            Colormap::Viridis => poly(&VIRIDIS),
            Colormap::Inferno => poly(&INFERNO),
            Colormap::Gray => {
                let g = (t * 255.0).round() as u8;
                RGBColor(g, g, g)
            }
        }
    }
}

const VIRIDIS: [[f64; 3]; 7] = [
    [0.277_727_327_223_417_7, 0.005_407_344_544_966_578, 0.334_099_805_335_306_1],
    [0.105_093_043_108_577_4, 1.404_613_529_898_575, 1.384_590_162_594_685],
    [-0.330_861_828_725_556_3, 0.214_847_559_468_213, 0.095_095_163_028_236_59],
    [-4.634_230_498_983_486, -5.799_100_973_351_585, -19.332_440_956_279_87],
    [6.228_269_936_347_081, 14.179_933_366_805_09, 56.690_552_600_681_05],
    [4.776_384_997_670_288, -13.745_145_377_746_01, -65.353_032_633_372_34],
    [-5.435_455_855_934_631, 4.645_852_612_178_535, 26.312_435_249_583_2],
];

const INFERNO: [[f64; 3]; 7] = [
    [0.000_218_940_369_119_226_5, 0.001_651_004_631_001_012, -0.019_480_898_437_091_84],
    [0.106_513_419_485_611_6, 0.563_956_436_788_409_1, 3.932_712_388_889_277],
    [11.602_493_082_471_87, -3.972_853_965_665_698, -15.942_394_106_291_4],
    [-41.703_996_131_394_59, 17.436_398_882_053_13, 44.354_145_198_728_13],
    [77.162_935_699_427, -33.402_358_942_100_92, -81.807_309_257_389_93],
    [-71.319_428_244_992_14, 32.626_064_263_977_23, 73.209_519_858_032_02],
    [25.131_126_224_773_41, -12.242_668_952_385_67, -23.070_325_002_871_72],
];

/// A heat map of a 2-D array over physical axes, with a colour bar.
#[derive(Clone, Debug)]
pub struct Heatmap {
    /// Title above the plot.
    pub title: String,
    /// The values; `data[[row, col]]`.
    pub data: Array2<f64>,
    /// x of the left edge of column 0 and the right edge of the last column, in axis units.
    /// (Both extents are (low, high) edges; the data are not reordered by them.)
    pub x_extent: (f64, f64),
    /// y of the bottom and the top edge of the plot, in axis units; `origin` says which row is at the bottom.
    pub y_extent: (f64, f64),
    /// Where row 0 goes.
    pub origin: Origin,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Colour-bar label with unit.
    pub value_label: String,
    /// Colour map.
    pub colormap: Colormap,
    /// Value range mapped to the colour map; `None` uses the data's min and max.
    pub value_range: Option<(f64, f64)>,
    /// Pixel size of the PNG.
    pub size: (u32, u32),
}

impl Heatmap {
    /// A heat map with row 0 at the bottom, the data's range, and the inferno map.
    pub fn new(title: impl Into<String>, data: Array2<f64>, x_extent: (f64, f64), y_extent: (f64, f64)) -> Self {
        Heatmap {
            title: title.into(),
            data,
            x_extent,
            y_extent,
            origin: Origin::Lower,
            x_label: "x".into(),
            y_label: "y".into(),
            value_label: "value".into(),
            colormap: Colormap::Inferno,
            value_range: None,
            size: (820, 700),
        }
    }
    /// Set the axis and colour-bar labels.
    pub fn labels(mut self, x: impl Into<String>, y: impl Into<String>, value: impl Into<String>) -> Self {
        self.x_label = x.into();
        self.y_label = y.into();
        self.value_label = value.into();
        self
    }

    /// Write `stem.png` and `stem.svg` (the SVG at most 120 x 120 cells, block-averaged, to stay small).
    pub fn save(&self, stem: &Path) -> Result<Vec<PathBuf>> {
        let (rows, cols) = self.data.dim();
        if rows == 0 || cols == 0 {
            return Err(Error::Plot { path: stem.into(), reason: "empty heat map".into() });
        }
        save(self, stem)
    }

    fn value_range_or_fit(&self) -> (f64, f64) {
        let (lo, hi) = self.value_range.unwrap_or_else(|| {
            let f = self.data.iter().copied().filter(|v| v.is_finite());
            f.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
        });
        if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, lo + 0.5)
        }
    }

    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        data: &Array2<f64>,
        lo: f64,
        hi: f64,
        target: Target,
    ) -> std::result::Result<(), String> {
        root.fill(&WHITE).map_err(|x| format!("{x:?}"))?;
        let (w, _) = root.dim_in_pixel();
        let (main, bar) = root.split_horizontally(w.saturating_sub(130));
        let panel = Panel {
            title: &self.title,
            data,
            x_extent: self.x_extent,
            y_extent: self.y_extent,
            origin: self.origin,
            x_label: &self.x_label,
            y_label: &self.y_label,
            colormap: self.colormap,
            range: (lo, hi),
            font: 1.0,
            target,
        };
        panel.draw(&main)?;
        draw_colorbar(&bar, self.colormap, (lo, hi), &self.value_label)?;
        root.present().map_err(|x| format!("{x:?}"))
    }
}

/// One heat-map panel: axes, cells, no colour bar.
struct Panel<'a> {
    title: &'a str,
    data: &'a Array2<f64>,
    x_extent: (f64, f64),
    y_extent: (f64, f64),
    origin: Origin,
    x_label: &'a str,
    y_label: &'a str,
    colormap: Colormap,
    range: (f64, f64),
    /// Scale of fonts and label areas (1 for a full-size plot).
    font: f64,
    /// The PNG gets its cells as one bitmap, the SVG as rectangles.
    target: Target,
}

impl Panel<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
        let px = |v: f64| (v * self.font).round() as u32;
        let (x0, x1) = self.x_extent;
        let (y0, y1) = self.y_extent;
        let (ylo, yhi) = (y0.min(y1), y0.max(y1));
        let (lo, hi) = self.range;
        let mut chart = ChartBuilder::on(area)
            .caption(self.title, (FAMILY, px(24.0)))
            .margin(px(14.0))
            .x_label_area_size(px(56.0))
            .y_label_area_size(px(80.0))
            .build_cartesian_2d(x0.min(x1)..x0.max(x1), ylo..yhi)
            .map_err(|x| e(&x))?;
        let data = self.data;
        let (rows, cols) = data.dim();
        let (cw, rh) = ((x1 - x0) / cols as f64, (y1 - y0) / rows as f64);
        let row_of = |r: usize| match self.origin {
            Origin::Lower => r,
            Origin::Upper => rows - 1 - r,
        };
        let color_of = |v: f64| self.colormap.color((v - lo) / (hi - lo));
        if self.target == Target::Png {
            // The cells filled into one bitmap, which is blitted once: drawing hundreds of thousands of cells as
            // plotters rectangles took most of a grid's time. Each cell covers the pixels its rectangle would:
            // corners mapped by the chart's own coordinates, from the smaller up to (not including) the larger,
            // as plotters fills a rectangle, later cells over earlier ones.
            let area = chart.plotting_area();
            let xs: Vec<i32> = (0..=cols).map(|c| area.map_coordinate(&(x0 + c as f64 * cw, ylo)).0).collect();
            let ys: Vec<i32> = (0..=rows).map(|r| area.map_coordinate(&(x0, y0 + r as f64 * rh)).1).collect();
            let (ox, oy) = (*xs.iter().min().unwrap_or(&0), *ys.iter().min().unwrap_or(&0));
            let w = (xs.iter().max().unwrap_or(&0) - ox) as usize;
            let h = (ys.iter().max().unwrap_or(&0) - oy) as usize;
            let mut buf = vec![255u8; 3 * w * h]; // white where no cell lies, as the background
            for ((r, c), &v) in data.indexed_iter() {
                let RGBColor(cr, cg, cb) = color_of(v);
                let row = row_of(r);
                let (xa, xb) = (xs[c].min(xs[c + 1]) - ox, xs[c].max(xs[c + 1]) - ox);
                let (ya, yb) = (ys[row].min(ys[row + 1]) - oy, ys[row].max(ys[row + 1]) - oy);
                for y in ya..yb {
                    let line = &mut buf[3 * (y as usize * w + xa as usize)..3 * (y as usize * w + xb as usize)];
                    for p in line.chunks_exact_mut(3) {
                        p.copy_from_slice(&[cr, cg, cb]);
                    }
                }
            }
            let (xl, yt) = (x0.min(x1), yhi);
            debug_assert_eq!(area.map_coordinate(&(xl, yt)), (ox, oy), "the bitmap's corner is the area's top left");
            if let Some(bitmap) = BitMapElement::with_owned_buffer((xl, yt), (w as u32, h as u32), buf) {
                area.draw(&bitmap).map_err(|x| e(&x))?;
            }
        } else {
            // One rectangle per run of equal colours along a row: the same picture, a fraction of the
            // elements where the map is flat (most of a focal map is one dark colour).
            let mut cells = Vec::new();
            for (r, line) in data.rows().into_iter().enumerate() {
                let ya = y0 + row_of(r) as f64 * rh;
                let colors: Vec<RGBColor> = line.iter().map(|&v| color_of(v)).collect();
                let mut start = 0;
                for run in colors.chunk_by(|a, b| a == b) {
                    let (xa, xb) = (x0 + start as f64 * cw, x0 + (start + run.len()) as f64 * cw);
                    cells.push(Rectangle::new([(xa, ya), (xb, ya + rh)], run[0].filled()));
                    start += run.len();
                }
            }
            chart.draw_series(cells).map_err(|x| e(&x))?;
        }
        // The axes over the cells, so that no cell hides an axis line.
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .x_labels(if self.font < 1.0 { 4 } else { 10 })
            .y_labels(if self.font < 1.0 { 4 } else { 10 })
            .label_style((FAMILY, px(16.0)))
            .axis_desc_style((FAMILY, px(19.0)))
            .x_label_formatter(&|v| short(*v))
            .y_label_formatter(&|v| short(*v))
            .draw()
            .map_err(|x| e(&x))?;
        Ok(())
    }
}

/// A colour bar for `range` with its label, filling `bar`.
fn draw_colorbar<DB: DrawingBackend>(
    bar: &DrawingArea<DB, Shift>,
    colormap: Colormap,
    (lo, hi): (f64, f64),
    label: &str,
) -> std::result::Result<(), String> {
    let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
    let mut cb = ChartBuilder::on(bar)
        .margin_top(60)
        .margin_bottom(70)
        .margin_right(8)
        .y_label_area_size(0)
        .right_y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(|x| e(&x))?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .y_label_formatter(&|v| short(*v))
        .draw()
        .map_err(|x| e(&x))?;
    let n = 128;
    cb.draw_series((0..n).map(|i| {
        let (a, b) = (lo + (hi - lo) * i as f64 / n as f64, lo + (hi - lo) * (i + 1) as f64 / n as f64);
        Rectangle::new([(0.0, a), (1.0, b)], colormap.color((i as f64 + 0.5) / n as f64).filled())
    }))
    .map_err(|x| e(&x))?;
    Ok(())
}

/// Several heat maps on a grid of panels over the same axes and one colour scale, with one colour bar
/// (the paper's Fig. 2e: the y-z maps of all 16 lenses).
#[derive(Clone, Debug)]
pub struct HeatmapGrid {
    /// Title above the grid.
    pub title: String,
    /// Panels in row-major order (top-left first), each with its own short title.
    pub panels: Vec<(String, Array2<f64>)>,
    /// Panel columns.
    pub columns: usize,
    /// x edges of every panel, in axis units.
    pub x_extent: (f64, f64),
    /// y edges of every panel, in axis units.
    pub y_extent: (f64, f64),
    /// Where row 0 of each panel goes.
    pub origin: Origin,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Colour-bar label with unit.
    pub value_label: String,
    /// Colour map.
    pub colormap: Colormap,
    /// Value range shared by all panels.
    pub value_range: (f64, f64),
    /// Pixel size of the PNG.
    pub size: (u32, u32),
}

impl HeatmapGrid {
    /// Write `stem.png` and `stem.svg` (each panel at most 60 x 60 cells in the SVG).
    pub fn save(&self, stem: &Path) -> Result<Vec<PathBuf>> {
        if self.panels.is_empty() || self.columns == 0 || self.panels.iter().any(|(_, d)| d.is_empty()) {
            return Err(Error::Plot { path: stem.into(), reason: "empty heat-map grid".into() });
        }
        let (lo, hi) = self.value_range;
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(Error::Plot { path: stem.into(), reason: format!("value range must be finite and increasing, got {lo}..{hi}") });
        }
        save(self, stem)
    }
}

impl Figure for HeatmapGrid {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, target: Target) -> std::result::Result<(), String> {
        let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let (w, _) = root.dim_in_pixel();
        let titled = root.titled(&self.title, (FAMILY, 26)).map_err(|x| e(&x))?;
        let (main, bar) = titled.split_horizontally(w.saturating_sub(130));
        let rows = self.panels.len().div_ceil(self.columns);
        let areas = main.split_evenly((rows, self.columns));
        let cells = match target {
            Target::Png => 400,
            Target::Svg => 60,
        };
        for ((title, data), area) in self.panels.iter().zip(areas.iter()) {
            let reduced = block_average(data, cells, cells);
            let panel = Panel {
                title,
                data: &reduced,
                x_extent: self.x_extent,
                y_extent: self.y_extent,
                origin: self.origin,
                x_label: &self.x_label,
                y_label: &self.y_label,
                colormap: self.colormap,
                range: self.value_range,
                font: 0.6,
                target,
            };
            panel.draw(area)?;
        }
        draw_colorbar(&bar, self.colormap, self.value_range, &self.value_label)?;
        root.present().map_err(|x| e(&x))
    }
}

impl Figure for Heatmap {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, target: Target) -> std::result::Result<(), String> {
        let (lo, hi) = self.value_range_or_fit();
        let cells = match target {
            Target::Png => self.size.0 as usize,
            Target::Svg => 120,
        };
        self.draw_on(root, &block_average(&self.data, cells, cells), lo, hi, target)
    }
}

/// Reduce an array to at most `max_rows x max_cols` by averaging blocks (finite values only).
fn block_average(a: &Array2<f64>, max_rows: usize, max_cols: usize) -> Array2<f64> {
    let (rows, cols) = a.dim();
    let (fr, fc) = (rows.div_ceil(max_rows.max(1)), cols.div_ceil(max_cols.max(1)));
    if fr <= 1 && fc <= 1 {
        return a.clone();
    }
    let (or, oc) = (rows.div_ceil(fr), cols.div_ceil(fc));
    Array2::from_shape_fn((or, oc), |(r, c)| {
        let (mut s, mut n) = (0.0, 0usize);
        for rr in r * fr..((r + 1) * fr).min(rows) {
            for cc in c * fc..((c + 1) * fc).min(cols) {
                let v = a[[rr, cc]];
                if v.is_finite() {
                    s += v;
                    n += 1;
                }
            }
        }
        if n == 0 { f64::NAN } else { s / n as f64 }
    })
}

/// Tick labels: few significant digits, exponent form for very large or small values.
fn short(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Which file a figure is being drawn into (a figure may draw less detail into the vector file).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// The PNG bitmap.
    Png,
    /// The SVG vector file.
    Svg,
}

/// Anything that can draw itself on a plotters drawing area; [`save`] writes it as PNG and SVG.
pub trait Figure {
    /// Pixel size of the PNG (and nominal size of the SVG).
    fn size(&self) -> (u32, u32);
    /// Draw on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, target: Target) -> std::result::Result<(), String>;
}

/// Write `stem.png` and `stem.svg` (each atomically) and return their paths.
pub fn save<F: Figure>(fig: &F, stem: &Path) -> Result<Vec<PathBuf>> {
    let with_ext = |ext: &str| {
        let name = stem.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        stem.with_file_name(format!("{name}.{ext}"))
    };
    let (png_path, svg_path) = (with_ext("png"), with_ext("svg"));
    let size = fig.size();
    register_font();
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        fig.draw(&root, Target::Png).map_err(|reason| Error::Plot { path: png_path.clone(), reason })?;
    }
    write_png_rgb8_bytes(&png_path, size.0, size.1, buf)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        fig.draw(&root, Target::Svg).map_err(|reason| Error::Plot { path: svg_path.clone(), reason })?;
    }
    write_bytes(&svg_path, svg.as_bytes())?;
    Ok(vec![png_path, svg_path])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormaps_hit_their_end_points() {
        // matplotlib's viridis(0) = (68, 1, 84), viridis(1) = (253, 231, 37); inferno(1) = (252, 255, 164).
        let close = |c: RGBColor, w: (u8, u8, u8)| {
            (c.0 as i32 - w.0 as i32).abs() <= 4 && (c.1 as i32 - w.1 as i32).abs() <= 4 && (c.2 as i32 - w.2 as i32).abs() <= 6
        };
        assert!(close(Colormap::Viridis.color(0.0), (68, 1, 84)), "{:?}", Colormap::Viridis.color(0.0));
        assert!(close(Colormap::Viridis.color(1.0), (253, 231, 37)), "{:?}", Colormap::Viridis.color(1.0));
        assert!(close(Colormap::Inferno.color(1.0), (252, 255, 164)), "{:?}", Colormap::Inferno.color(1.0));
        assert_eq!(Colormap::Gray.color(f64::NAN), RGBColor(0, 0, 0));
    }

    #[test]
    fn charts_and_heatmaps_write_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let chart = LineChart::new("test", "z (mm)", "error")
            .log(true, true)
            .with(Series::line("a", vec![(1.0, 1e-3), (10.0, 1e-6)]))
            .with(Series::dashed("b", vec![(1.0, 1e-4), (10.0, 1e-5)]))
            .with(Series::points("", vec![(3.0, 1e-5)]));
        let files = chart.save(&dir.path().join("c_0.5")).unwrap();
        assert!(files[0].ends_with("c_0.5.png") && files[1].ends_with("c_0.5.svg"), "{files:?}");
        assert_eq!(files.len(), 2);
        let png = crate::io::read_png(&files[0]).unwrap();
        assert_eq!(png.data.dim(), (600, 900, 3));
        // Something other than white was drawn (axes, text, curves).
        assert!(png.data.iter().filter(|v| **v < 0.5).count() > 1000);
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        assert!(svg.contains("z (mm)") && svg.contains("<svg"));
        let h = Heatmap::new("h", Array2::from_shape_fn((300, 200), |(r, c)| (r * c) as f64), (-1.0, 1.0), (0.0, 3.0))
            .labels("x (um)", "y (um)", "I (a.u.)");
        let files = h.save(&dir.path().join("h")).unwrap();
        assert!(std::fs::read_to_string(&files[1]).unwrap().contains("I (a.u.)"));
        assert!(LineChart::new("bad", "x", "y").log(true, false).ranges(Some((-1.0, 1.0)), None).save(&dir.path().join("bad")).is_err());
        assert!(!dir.path().join("bad.png").exists());
    }

    #[test]
    fn heatmap_origin_puts_row_zero_where_it_says() {
        let dir = tempfile::tempdir().unwrap();
        let mut data = Array2::zeros((4, 4));
        data.row_mut(0).fill(1.0);
        let brightness = |origin: Origin| {
            let mut h = Heatmap::new("o", data.clone(), (0.0, 1.0), (0.0, 1.0));
            h.origin = origin;
            let files = h.save(&dir.path().join(format!("{origin:?}"))).unwrap();
            let img = crate::io::read_png(&files[0]).unwrap().data;
            // Mean over the middle of the plot area, upper and lower halves.
            let mean = |r0: usize, r1: usize| img.slice(ndarray::s![r0..r1, 150..550, ..]).mean().unwrap();
            (mean(100, 330), mean(330, 600))
        };
        let (up, low) = brightness(Origin::Upper);
        assert!(up > low + 0.1, "Upper: row 0 should be at the top ({up} vs {low})");
        let (up, low) = brightness(Origin::Lower);
        assert!(low > up + 0.1, "Lower: row 0 should be at the bottom ({up} vs {low})");
    }

    /// The PNG's one-bitmap heat map against the rectangles it replaced (still the SVG's path), drawn into
    /// the same bitmap: the same pixels, for either origin and reversed extents.
    #[test]
    fn the_heatmap_bitmap_matches_its_cells_drawn_as_rectangles() {
        let data = Array2::from_shape_fn((37, 53), |(r, c)| ((r as f64 * 0.37).sin() * (c as f64 * 0.21).cos() + 1.0) / 2.0);
        register_font();
        for (origin, x_extent, y_extent) in
            [(Origin::Lower, (0.0, 5.0), (-2.0, 2.0)), (Origin::Upper, (5.0, 0.0), (-2.0, 2.0)), (Origin::Lower, (0.0, 5.0), (2.0, -2.0))]
        {
            let mut h = Heatmap::new("t", data.clone(), x_extent, y_extent);
            h.origin = origin;
            let (w, hgt) = (800u32, 700u32);
            let draw = |target: Target| {
                let mut buf = vec![0u8; (w * hgt * 3) as usize];
                {
                    let root = BitMapBackend::with_buffer(&mut buf, (w, hgt)).into_drawing_area();
                    h.draw_on(&root, &data, 0.0, 1.0, target).unwrap();
                }
                buf
            };
            let (bitmap, rects) = (draw(Target::Png), draw(Target::Svg));
            let differ = bitmap.chunks(3).zip(rects.chunks(3)).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{origin:?} {x_extent:?} {y_extent:?}: {differ} pixels differ");
        }
    }

    #[test]
    fn block_average_keeps_the_mean() {
        let a = Array2::from_shape_fn((10, 9), |(r, c)| (r + c) as f64);
        let b = block_average(&a, 5, 3);
        assert_eq!(b.dim(), (5, 3));
        assert_eq!(b[[0, 0]], a.slice(ndarray::s![0..2, 0..3]).mean().unwrap());
    }
}
