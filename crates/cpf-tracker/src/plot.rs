//! Generic PNG plots with plotters' bitmap backend: a heat map with a colour
//! scale and the value printed in every cell, and a line plot of several
//! named series with mean ± std error bars. Plots are drawn into an
//! in-memory RGB image, encoded as PNG and written atomically
//! ([`write_png`]).
//!
//! All text is drawn with DejaVu Sans, embedded in the binary
//! (`assets/fonts/DejaVuSans.ttf`, licence in `assets/fonts/LICENSE-DejaVu.txt`)
//! and rasterised by `ab_glyph`: drawing needs no system fonts or font
//! libraries.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use image::RgbImage;
use plotters::coord::Shift;
use plotters::prelude::*;

mod backend;
pub use backend::PlotBackend;

/// The error of a plotters drawing call, with its cause.
pub type DrawError = Box<dyn std::error::Error + Send + Sync>;

/// A plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The data cannot be plotted as asked.
    #[error("plot {}: {message}", path.display())]
    Invalid {
        /// The file being written.
        path: PathBuf,
        /// What is wrong with the data.
        message: &'static str,
    },
    /// Drawing failed.
    #[error("plot {}: {source}", path.display())]
    Draw {
        /// The file being written.
        path: PathBuf,
        /// The drawing error.
        #[source]
        source: DrawError,
    },
    /// Writing the PNG failed.
    #[error("plot {}: {source}", path.display())]
    Write {
        /// The file being written.
        path: PathBuf,
        /// The I/O (or encoder) error.
        #[source]
        source: io::Error,
    },
}

fn invalid(path: &Path, message: &'static str) -> PlotError {
    PlotError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

/// Writes `img` to `path` as a PNG, atomically
/// ([`depth_render::atomic::write_atomic_with`]): the one PNG writer of the
/// plots and overlays.
pub fn write_png(path: &Path, img: &RgbImage) -> io::Result<()> {
    use image::ImageEncoder;
    depth_render::atomic::write_atomic_with(path, |w| {
        image::codecs::png::PngEncoder::new(w)
            .write_image(
                img.as_raw(),
                img.width(),
                img.height(),
                image::ColorType::Rgb8,
            )
            .map_err(io::Error::other)
    })
}

/// DejaVu Sans (Book), the font of every plot's text.
const DEJAVU_SANS: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// The font family names the plots ask for (plotters' default family
/// included). plotters is given [`DEJAVU_SANS`] under each, for the text
/// sizes it estimates itself (legend boxes); [`PlotBackend`] draws every
/// family with it.
const FONT_FAMILIES: [&str; 1] = ["sans-serif"];

/// The embedded plot font could not be loaded.
#[derive(Debug, Clone, thiserror::Error)]
pub enum FontError {
    /// The font file is not a font `ab_glyph` can read.
    #[error("the embedded font DejaVu Sans could not be parsed")]
    Parse(#[source] ab_glyph::InvalidFont),
    /// plotters could not read the font for a family.
    #[error("plotters could not load the embedded font DejaVu Sans as {family:?}")]
    Register {
        /// The font family it was to serve.
        family: &'static str,
    },
}

/// The plot font, DejaVu Sans (embedded), parsed and registered with
/// plotters under every font family name the plots use (`"sans-serif"`).
/// Done once per process: later calls return the first call's outcome.
pub fn plot_font() -> Result<&'static ab_glyph::FontRef<'static>, FontError> {
    static FONT: OnceLock<Result<ab_glyph::FontRef<'static>, FontError>> = OnceLock::new();
    FONT.get_or_init(|| {
        let font = ab_glyph::FontRef::try_from_slice(DEJAVU_SANS).map_err(FontError::Parse)?;
        for family in FONT_FAMILIES {
            plotters::style::register_font(family, FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| FontError::Register { family })?;
        }
        Ok(font)
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// A drawing area of [`render`].
pub type Area<'a> = DrawingArea<PlotBackend<'a>, Shift>;

/// Draws with `draw` on a white `size` canvas in memory and returns the image
/// (text in the embedded font, see [`plot_font`]).
pub fn render(
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), DrawError>,
) -> Result<RgbImage, DrawError> {
    let font = plot_font()?;
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = PlotBackend::with_buffer(&mut buf, size, font).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    RgbImage::from_raw(size.0, size.1, buf).ok_or_else(|| "plot buffer size mismatch".into())
}

/// Renders with `draw` (see [`render`]); errors name `path`.
fn draw_image(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), DrawError>,
) -> Result<RgbImage, PlotError> {
    render(size, draw).map_err(|source| PlotError::Draw {
        path: path.to_path_buf(),
        source,
    })
}

/// [`write_png`] with errors as [`PlotError::Write`].
fn write_file(path: &Path, img: &RgbImage) -> Result<(), PlotError> {
    write_png(path, img).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// A heat map over a grid of categories.
#[derive(Debug, Clone)]
pub struct Heatmap {
    /// Title above the plot.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// Category names along x (columns).
    pub x_ticks: Vec<String>,
    /// Category names along y (rows, bottom to top).
    pub y_ticks: Vec<String>,
    /// `values[row][col]`; NaN cells are drawn grey and left blank.
    pub values: Vec<Vec<f64>>,
    /// Values mapped to the two ends of the colour scale.
    pub range: (f64, f64),
    /// Label of the colour scale.
    pub scale_label: String,
    /// Decimals of the numbers printed in the cells.
    pub decimals: usize,
    /// Colour by log₂ of the value (for ratios; `range` must then be
    /// positive, and the colour bar shows log₂).
    pub log_colours: bool,
}

/// Diverging colour map: blue (t = 0) → white (t = 0.5) → red (t = 1).
pub fn diverging(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.5
    };
    let (lo, mid, hi) = (
        (33.0, 102.0, 172.0),
        (247.0, 247.0, 247.0),
        (178.0, 24.0, 43.0),
    );
    let lerp = |a: f64, b: f64, s: f64| (a + (b - a) * s).round() as u8;
    let (a, b, s): ((f64, f64, f64), (f64, f64, f64), f64) = if t < 0.5 {
        (lo, mid, t * 2.0)
    } else {
        (mid, hi, (t - 0.5) * 2.0)
    };
    RGBColor(lerp(a.0, b.0, s), lerp(a.1, b.1, s), lerp(a.2, b.2, s))
}

/// Draws `hm` to a PNG at `path` (width × height pixels).
pub fn heatmap(path: &Path, hm: &Heatmap, size: (u32, u32)) -> Result<(), PlotError> {
    let (nx, ny) = (hm.x_ticks.len(), hm.y_ticks.len());
    if nx == 0 || ny == 0 || hm.values.len() != ny || hm.values.iter().any(|r| r.len() != nx) {
        return Err(invalid(
            path,
            "heat map values do not match the tick counts",
        ));
    }
    let (lo, hi) = hm.range;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(invalid(path, "heat map range must be increasing"));
    }
    if hm.log_colours && lo <= 0.0 {
        return Err(invalid(
            path,
            "a log-coloured heat map needs a positive range",
        ));
    }
    let scale = |v: f64| if hm.log_colours { v.log2() } else { v };
    let (lo, hi) = (scale(lo), scale(hi));
    // Room for the longest row name (about 8 px a character at size 15).
    let longest = hm
        .y_ticks
        .iter()
        .map(|t| t.chars().count())
        .max()
        .unwrap_or(0);
    let y_label_width = (longest as u32 * 8 + 30).clamp(55, size.0 / 2);
    let img = draw_image(path, size, |root| {
        let (main, bar) = root.split_horizontally(size.0.saturating_sub(110));
        let mut chart = ChartBuilder::on(&main)
            .caption(&hm.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(y_label_width)
            .build_cartesian_2d(
                (0..nx as i32 - 1).into_segmented(),
                (0..ny as i32 - 1).into_segmented(),
            )?;
        let label = |ticks: &[String], v: &SegmentValue<i32>| match v {
            SegmentValue::CenterOf(i) => usize::try_from(*i)
                .ok()
                .and_then(|i| ticks.get(i).cloned())
                .unwrap_or_default(),
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nx)
            .y_labels(ny)
            .x_label_formatter(&|v| label(&hm.x_ticks, v))
            .y_label_formatter(&|v| label(&hm.y_ticks, v))
            .x_desc(&hm.x_label)
            .y_desc(&hm.y_label)
            .label_style(("sans-serif", 15))
            .draw()?;
        for (j, row) in (0i32..).zip(&hm.values) {
            for (i, &v) in (0i32..).zip(row) {
                let colour = if v.is_finite() && (!hm.log_colours || v > 0.0) {
                    diverging((scale(v) - lo) / (hi - lo))
                } else {
                    RGBColor(200, 200, 200)
                };
                chart.draw_series(std::iter::once(Rectangle::new(
                    [
                        (SegmentValue::Exact(i), SegmentValue::Exact(j)),
                        (SegmentValue::Exact(i + 1), SegmentValue::Exact(j + 1)),
                    ],
                    colour.filled(),
                )))?;
                if v.is_finite() {
                    let font = ("sans-serif", 13).into_font().color(&BLACK);
                    let style = font.pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                    chart.draw_series(std::iter::once(Text::new(
                        format!("{v:.*}", hm.decimals),
                        (SegmentValue::CenterOf(i), SegmentValue::CenterOf(j)),
                        style,
                    )))?;
                }
            }
        }
        colour_bar(&bar, lo, hi, &hm.scale_label)
    })?;
    write_file(path, &img)
}

fn colour_bar(area: &Area<'_>, lo: f64, hi: f64, label: &str) -> Result<(), DrawError> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(45)
        .margin_bottom(57)
        .margin_right(10)
        .y_label_area_size(0)
        .right_y_label_area_size(50)
        .build_cartesian_2d(0f64..1f64, lo..hi)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .y_labels(6)
        .label_style(("sans-serif", 13))
        .draw()?;
    let steps = 100;
    chart.draw_series((0..steps).map(|k| {
        let a = lo + (hi - lo) * k as f64 / steps as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        let t = (k as f64 + 0.5) / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], diverging(t).filled())
    }))?;
    Ok(())
}

/// Line colours, in series order (colour-blind-safe Okabe–Ito hues).
const SERIES_COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(213, 94, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
];

/// One named curve of a line plot: mean values, optionally ± std bars.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Mean value per x position.
    pub mean: Vec<f64>,
    /// Standard deviation per x position (drawn as error bars), if any.
    pub std: Option<Vec<f64>>,
}

/// A line plot of several series against shared x positions.
#[derive(Debug, Clone)]
pub struct LinePlot {
    /// Title above the plot.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// x value of each point (shared by every series).
    pub x: Vec<f64>,
    /// Draw x on a log scale (x must be positive).
    pub log_x: bool,
    /// The curves.
    pub series: Vec<Series>,
}

/// Draws `plot` to a PNG at `path`.
pub fn line_plot(path: &Path, plot: &LinePlot, size: (u32, u32)) -> Result<(), PlotError> {
    let img = line_plot_image(path, plot, size)?;
    write_file(path, &img)
}

/// Draws `panels` side by side, each `size` pixels, into one PNG at `path`
/// (written atomically).
pub fn side_by_side(path: &Path, panels: &[LinePlot], size: (u32, u32)) -> Result<(), PlotError> {
    let mut canvas = RgbImage::new(size.0 * panels.len().max(1) as u32, size.1);
    for (i, p) in panels.iter().enumerate() {
        let img = line_plot_image(path, p, size)?;
        image::imageops::replace(&mut canvas, &img, i64::from(i as u32 * size.0), 0);
    }
    write_file(path, &canvas)
}

/// The text of a [`trans_rot_plot`]: the title and y label of each panel
/// (translation, then rotation) and the shared x label.
#[derive(Debug, Clone)]
pub struct TransRotText {
    /// Titles: translation, rotation.
    pub titles: [String; 2],
    /// Label of both horizontal axes.
    pub x_label: String,
    /// Labels of the vertical axes: translation, rotation.
    pub y_labels: [String; 2],
}

/// A line of a [`trans_rot_plot`]: its legend name and, per x position, the
/// (mean, error bar) of translation and of rotation.
pub type TransRotLine = (String, Vec<[(f64, f64); 2]>);

/// Draws translation (left) and rotation (right) side by side, 720×520
/// pixels each, into one PNG at `path`: one line per entry of `lines`
/// against the shared positions `x` (linear axis), with error bars.
pub fn trans_rot_plot(
    path: &Path,
    text: TransRotText,
    x: Vec<f64>,
    lines: &[TransRotLine],
) -> Result<(), PlotError> {
    let series = |k: usize| -> Vec<Series> {
        lines
            .iter()
            .map(|(name, points)| Series {
                name: name.clone(),
                mean: points.iter().map(|p| p[k].0).collect(),
                std: Some(points.iter().map(|p| p[k].1).collect()),
            })
            .collect()
    };
    let [trans_title, rot_title] = text.titles;
    let [trans_y, rot_y] = text.y_labels;
    let panels = [
        LinePlot {
            title: trans_title,
            x_label: text.x_label.clone(),
            y_label: trans_y,
            x: x.clone(),
            log_x: false,
            series: series(0),
        },
        LinePlot {
            title: rot_title,
            x_label: text.x_label,
            y_label: rot_y,
            x,
            log_x: false,
            series: series(1),
        },
    ];
    side_by_side(path, &panels, (720, 520))
}

/// Draws `plot` into an image in memory; `path` is the file it is for,
/// named in errors.
pub fn line_plot_image(
    path: &Path,
    plot: &LinePlot,
    size: (u32, u32),
) -> Result<RgbImage, PlotError> {
    let n = plot.x.len();
    if n == 0
        || plot
            .series
            .iter()
            .any(|s| s.mean.len() != n || s.std.as_ref().is_some_and(|d| d.len() != n))
    {
        return Err(invalid(path, "every series needs one value per x position"));
    }
    if plot.log_x && plot.x.iter().any(|&x| x.is_nan() || x <= 0.0) {
        return Err(invalid(path, "log-scale x values must be positive"));
    }
    let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &plot.series {
        for k in 0..n {
            let d = s.std.as_ref().map_or(0.0, |d| d[k]);
            if s.mean[k].is_finite() && d.is_finite() {
                ymin = ymin.min(s.mean[k] - d);
                ymax = ymax.max(s.mean[k] + d);
            }
        }
    }
    if !ymin.is_finite() {
        (ymin, ymax) = (0.0, 1.0);
    }
    let pad = ((ymax - ymin) * 0.06).max(1e-9);
    let y_range = (ymin - pad).min(0.0f64.max(ymin - pad))..ymax + pad;
    let xmin = plot.x.iter().copied().fold(f64::INFINITY, f64::min);
    let xmax = plot.x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    draw_image(path, size, |root| {
        if plot.log_x {
            // Log axis: ticks exactly at the data's x values.
            let range = (xmin / 1.15..xmax * 1.15)
                .log_scale()
                .with_key_points(plot.x.clone());
            draw_lines(root, plot, range, y_range)
        } else {
            let pad = ((xmax - xmin) * 0.04).max(0.05);
            draw_lines(root, plot, xmin - pad..xmax + pad, y_range)
        }
    })
}

fn draw_lines<X>(
    root: &Area<'_>,
    plot: &LinePlot,
    x_range: X,
    y_range: std::ops::Range<f64>,
) -> Result<(), DrawError>
where
    X: plotters::coord::ranged1d::AsRangedCoord<Value = f64>,
    X::CoordDescType: plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x_range, y_range)?;
    chart
        .configure_mesh()
        .x_labels(plot.x.len().clamp(2, 12))
        .x_label_formatter(&|v: &f64| format!("{}", (v * 1e6).round() / 1e6))
        .x_desc(&plot.x_label)
        .y_desc(&plot.y_label)
        .label_style(("sans-serif", 15))
        .draw()?;
    for (i, s) in plot.series.iter().enumerate() {
        let colour = SERIES_COLOURS[i % SERIES_COLOURS.len()].to_rgba();
        let pts: Vec<(f64, f64)> = plot.x.iter().copied().zip(s.mean.iter().copied()).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
            .label(&s.name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
        if let Some(std) = &s.std {
            chart.draw_series(plot.x.iter().zip(&s.mean).zip(std).map(|((&x, &m), &d)| {
                ErrorBar::new_vertical(x, m - d, m, m + d, colour.stroke_width(1), 8)
            }))?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 15))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_map_ends_and_middle() {
        assert_eq!(diverging(0.5), RGBColor(247, 247, 247));
        assert_eq!(diverging(0.0), RGBColor(33, 102, 172));
        assert_eq!(diverging(2.0), diverging(1.0));
        assert_eq!(diverging(f64::NAN), diverging(0.5));
    }

    #[test]
    fn text_is_drawn_in_the_embedded_font() {
        let img = render((120, 40), |root| {
            let font = ("sans-serif", 20).into_font().color(&BLACK);
            root.draw(&Text::new("Hg 0.5", (10, 10), font))?;
            Ok(())
        })
        .unwrap();
        let dark: Vec<(u32, u32)> = img
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0[0] < 128)
            .map(|(x, y, _)| (x, y))
            .collect();
        assert!(dark.len() > 50, "{} dark pixels", dark.len());
        // Size 20 is an em of 16 px: "Hg 0.5" is about 53 px wide, its
        // capitals start about 1.4 px below the box top (y = 10) and the
        // descender of the g ends about 17 px below it.
        let (x0, x1) = (
            dark.iter().map(|p| p.0).min().unwrap(),
            dark.iter().map(|p| p.0).max().unwrap(),
        );
        let (y0, y1) = (
            dark.iter().map(|p| p.1).min().unwrap(),
            dark.iter().map(|p| p.1).max().unwrap(),
        );
        assert!(
            (10..=12).contains(&x0) && (60..=66).contains(&x1),
            "x {x0}..{x1}"
        );
        assert!(
            (10..=13).contains(&y0) && (25..=28).contains(&y1),
            "y {y0}..{y1}"
        );
    }

    #[test]
    fn draws_both_plots_and_rejects_bad_shapes() {
        let dir = tempfile::tempdir().unwrap();
        let hm = Heatmap {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_ticks: vec!["a".into(), "b".into()],
            y_ticks: vec!["1".into()],
            values: vec![vec![0.2, f64::NAN]],
            range: (0.0, 1.0),
            scale_label: "P".into(),
            decimals: 2,
            log_colours: false,
        };
        let p = dir.path().join("h.png");
        heatmap(&p, &hm, (400, 300)).unwrap();
        let img = image::open(&p).unwrap();
        assert_eq!((img.width(), img.height()), (400, 300));
        let mut bad = hm.clone();
        bad.values = vec![vec![0.1]];
        assert!(heatmap(&dir.path().join("bad.png"), &bad, (400, 300)).is_err());
        assert!(!dir.path().join("bad.png").exists());
        let lp = LinePlot {
            title: "l".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x: vec![1.0, 2.0, 5.0],
            log_x: true,
            series: vec![Series {
                name: "s".into(),
                mean: vec![1.0, 2.0, 1.5],
                std: Some(vec![0.1, 0.2, 0.1]),
            }],
        };
        let p = dir.path().join("l.png");
        line_plot(&p, &lp, (500, 350)).unwrap();
        assert!(image::open(&p).is_ok());
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 2, "temporary files left behind");
    }
}
