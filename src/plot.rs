//! Labelled scatter plots (PNG) for the evaluation reports, drawn with `plotters` into an
//! in-memory RGB buffer: a title, axis names with units, ticks, a zero line and a legend naming
//! each series by its colour.
//!
//! Text is set in DejaVu Sans, embedded in the binary (`assets/fonts/DejaVuSans.ttf`, licence
//! beside it), so the plots look the same on a machine with no system fonts.

use std::sync::OnceLock;

use image::RgbImage;
use plotters::backend::{BitMapBackend, DrawingBackend, RGBPixel};
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::{
    ChartBuilder, Circle, DrawingArea, FontStyle, IntoDrawingArea, IntoFont, LineSeries, RGBColor,
    ShapeStyle, TextStyle, WHITE,
};
use plotters::style::Color;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// One series: its name in the legend, its colour and its points `(x, y)` in the plot's units.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The name shown in the legend beside a dot of `rgb`.
    pub label: String,
    /// Colour.
    pub rgb: [u8; 3],
    /// Points, in the units of the axes; non-finite points are skipped.
    pub points: Vec<[f64; 2]>,
}

/// What a plot shows: its title, the names of its axes (with their units, e.g. `"sensor depth
/// (m)"`) and the ranges of the axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Axes {
    /// The title above the plot.
    pub title: String,
    /// The name of the horizontal axis, with its unit.
    pub x_label: String,
    /// The name of the vertical axis, with its unit.
    pub y_label: String,
    /// `[low, high]` of the horizontal axis; points outside are drawn on the border.
    pub x_range: [f64; 2],
    /// `[low, high]` of the vertical axis; points outside are drawn on the border.
    pub y_range: [f64; 2],
}

/// Series colours, in order.
pub const PALETTE: [[u8; 3]; 6] = [
    [214, 39, 40],
    [255, 127, 14],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
];

/// The smallest plot that has room for its title, axis names and ticks, in pixels.
pub const MIN_SIZE_PX: [u32; 2] = [320, 240];
/// The largest plot drawn, in pixels per side.
pub const MAX_SIDE_PX: u32 = 8192;

/// Why a plot could not be drawn. Each message ends with the cause (as the evaluation's errors
/// do), so that printing it once says everything.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The image is too small for the labels, or too large.
    #[error(
        "plot size {width_px}×{height_px} px: must be from {}×{} to {MAX_SIDE_PX}×{MAX_SIDE_PX}",
        MIN_SIZE_PX[0],
        MIN_SIZE_PX[1]
    )]
    Size {
        /// Width asked for (px).
        width_px: u32,
        /// Height asked for (px).
        height_px: u32,
    },
    /// An axis range is not finite, or its low end is above its high end.
    #[error("{axis}: range [{low}, {high}] must be finite with low ≤ high")]
    Range {
        /// `"x_range"` or `"y_range"`.
        axis: &'static str,
        /// The low end given.
        low: f64,
        /// The high end given.
        high: f64,
    },
    /// The embedded font was refused by the font loader.
    #[error("the embedded font {file} could not be loaded")]
    Font {
        /// The font's file name.
        file: &'static str,
    },
    /// The bitmap backend refused the buffer (a bug: the buffer is sized here).
    #[error("setting up the plot's bitmap: {cause}")]
    Backend {
        /// What the backend said.
        cause: BackendError,
    },
    /// Plotters failed at one step of the drawing.
    #[error("drawing the plot's {step}: {cause}")]
    Draw {
        /// What was being drawn (`"title"`, `"grid"`, `"points"`, …).
        step: &'static str,
        /// What plotters said.
        cause: Box<DrawingAreaErrorKind<BackendError>>,
    },
    /// The drawn buffer did not match the image size (a bug).
    #[error("the drawn buffer of {len} bytes does not fit {width_px}×{height_px} px")]
    Buffer {
        /// Bytes drawn.
        len: usize,
        /// Width (px).
        width_px: u32,
        /// Height (px).
        height_px: u32,
    },
    /// The image could not be encoded as PNG.
    #[error("encoding the plot as PNG: {cause}")]
    Encode {
        /// What the encoder said.
        cause: image::ImageError,
    },
}

/// What plotters' bitmap backend reports.
pub type BackendError = <BitMapBackend<'static, RGBPixel> as DrawingBackend>::ErrorType;

/// Opacity of a point, so that overlapping series stay visible.
const POINT_ALPHA: f64 = 0.7;

/// The family name the embedded font is registered under (plotters' default family, so every
/// text plotters draws uses it).
const FAMILY: &str = "sans-serif";
/// The embedded font's file name (for the error).
const FONT_FILE: &str = "DejaVuSans.ttf";
/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static FONT_TTF: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font with plotters, once per process.
fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT_TTF).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font { file: FONT_FILE })
    }
}

/// `range`, checked; an empty range (`low == high`) is widened to `low ± 0.5` so that a plot of
/// no spread still draws.
fn checked_range(axis: &'static str, range: [f64; 2]) -> Result<[f64; 2], PlotError> {
    let [low, high] = range;
    if !(low.is_finite() && high.is_finite() && low <= high) {
        return Err(PlotError::Range { axis, low, high });
    }
    if high > low {
        Ok([low, high])
    } else {
        Ok([low - 0.5, high + 0.5])
    }
}

/// Wraps a plotters error with the step it happened at.
fn draw_err(step: &'static str) -> impl Fn(DrawingAreaErrorKind<BackendError>) -> PlotError {
    move |cause| PlotError::Draw {
        step,
        cause: Box::new(cause),
    }
}

/// Text sizes (px) and point radius, scaled with the image's smaller side (a 640 px side gets the
/// numbers below).
struct TextSizes {
    title: f64,
    axis_name: f64,
    tick: f64,
    legend: f64,
    dot_px: u32,
}

/// The sizes for a `width_px × height_px` plot.
fn text_sizes(width_px: u32, height_px: u32) -> TextSizes {
    let scale = f64::from(width_px.min(height_px)) / 640.0;
    TextSizes {
        title: (26.0 * scale).max(14.0),
        axis_name: (20.0 * scale).max(11.0),
        tick: (17.0 * scale).max(10.0),
        legend: (17.0 * scale).max(10.0),
        // Radius (px): 2, or 3 from a smaller side of 1440 px.
        dot_px: if scale >= 2.25 { 3 } else { 2 },
    }
}

/// A `width_px × height_px` scatter plot of `series` on `axes`: the title, the axis names, ticks
/// and a light grid, a dark line at y = 0 when it is in range, and a legend naming each series
/// that has a label (a dot of its colour and the label, in rows between the title and the plot, so
/// it hides no point). Points outside the ranges are drawn on the border; text and dots scale with
/// the smaller side (sized for 640 px, e.g. 960 × 640).
///
/// # Errors
/// [`PlotError::Size`] outside [`MIN_SIZE_PX`]…[`MAX_SIDE_PX`], [`PlotError::Range`] for a
/// non-finite or inverted range, [`PlotError::Font`] or [`PlotError::Draw`] if plotters fails.
pub fn scatter(
    series: &[Series],
    axes: &Axes,
    width_px: u32,
    height_px: u32,
) -> Result<RgbImage, PlotError> {
    if width_px < MIN_SIZE_PX[0]
        || height_px < MIN_SIZE_PX[1]
        || width_px > MAX_SIDE_PX
        || height_px > MAX_SIDE_PX
    {
        return Err(PlotError::Size {
            width_px,
            height_px,
        });
    }
    let x_range = checked_range("x_range", axes.x_range)?;
    let y_range = checked_range("y_range", axes.y_range)?;
    ensure_font()?;
    // Both sides are at most MAX_SIDE_PX, so this fits in usize.
    let len = width_px as usize * height_px as usize * 3;
    let mut buf = vec![255u8; len];
    {
        let backend =
            BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut buf, (width_px, height_px))
                .map_err(|cause| PlotError::Backend { cause })?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("background"))?;
        draw(
            &root,
            series,
            axes,
            x_range,
            y_range,
            &text_sizes(width_px, height_px),
        )?;
        root.present().map_err(draw_err("present"))?;
    }
    RgbImage::from_raw(width_px, height_px, buf).ok_or(PlotError::Buffer {
        len,
        width_px,
        height_px,
    })
}

/// [`scatter`], encoded as PNG.
///
/// # Errors
/// Those of [`scatter`], and [`PlotError::Encode`].
pub fn scatter_png(
    series: &[Series],
    axes: &Axes,
    width_px: u32,
    height_px: u32,
) -> Result<Vec<u8>, PlotError> {
    let img = scatter(series, axes, width_px, height_px)?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|cause| PlotError::Encode { cause })?;
    Ok(bytes)
}

/// A tick label: the value with at most 3 decimals, trailing zeros dropped (`10`, `0.2`, `-2.5`).
fn tick_label(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

/// One legend entry placed in the legend strip: the series index, its left edge and row (px).
struct Entry {
    series: usize,
    x_px: i32,
    row: i32,
}

/// Lays the labelled series out in a grid of as few rows as fit in `width_px` (columns aligned,
/// the grid centred); returns the entries and the number of rows.
fn legend_layout(
    root: &DrawingArea<BitMapBackend<'_, RGBPixel>, Shift>,
    series: &[Series],
    style: &TextStyle<'_>,
    sizes: &TextSizes,
    width_px: i32,
) -> Result<(Vec<Entry>, i32), PlotError> {
    let (dot_d, gap, spacing) = legend_spacing(sizes);
    // (series index, entry width in px) of each labelled series.
    let mut items: Vec<(usize, i32)> = Vec::new();
    for (i, s) in series
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.label.is_empty())
    {
        let (text_w, _) = root
            .estimate_text_size(&s.label, style)
            .map_err(draw_err("legend layout"))?;
        items.push((i, dot_d + gap + i32::try_from(text_w).unwrap_or(width_px)));
    }
    if items.is_empty() {
        return Ok((Vec::new(), 0));
    }
    // Column widths of a grid of `cols` columns, filled row by row.
    let column_widths = |cols: usize| -> Vec<i32> {
        let mut widths = vec![0; cols];
        for (k, (_, w)) in items.iter().enumerate() {
            if let Some(c) = widths.get_mut(k % cols) {
                *c = (*c).max(*w);
            }
        }
        widths
    };
    let grid_width =
        |widths: &[i32]| widths.iter().sum::<i32>() + spacing * (widths.len() as i32 - 1);
    // The fewest rows that fit, then as few columns as give that many rows (2 × 2, not 3 + 1).
    let n = items.len();
    let rows = (1..=n)
        .find(|rows| grid_width(&column_widths(n.div_ceil(*rows))) <= width_px)
        .unwrap_or(n);
    let cols = n.div_ceil(rows).max(1);
    let widths = column_widths(cols);
    let left = ((width_px - grid_width(&widths)) / 2).max(0);
    let mut entries = Vec::with_capacity(n);
    for (k, (i, _)) in items.iter().enumerate() {
        let col = k % cols;
        let x_px =
            left + widths.iter().take(col).sum::<i32>() + spacing * i32::try_from(col).unwrap_or(0);
        entries.push(Entry {
            series: *i,
            x_px,
            row: i32::try_from(k / cols).unwrap_or(0),
        });
    }
    Ok((entries, i32::try_from(rows).unwrap_or(0)))
}

/// Legend dot diameter, dot–text gap and entry spacing (px).
fn legend_spacing(sizes: &TextSizes) -> (i32, i32, i32) {
    let d = (sizes.legend * 0.7).round() as i32;
    (
        d,
        (sizes.legend * 0.4).round() as i32,
        (sizes.legend * 1.6).round() as i32,
    )
}

/// Draws the title, the legend strip below it and the chart on `root`.
fn draw(
    root: &DrawingArea<BitMapBackend<'_, RGBPixel>, Shift>,
    series: &[Series],
    axes: &Axes,
    x_range: [f64; 2],
    y_range: [f64; 2],
    sizes: &TextSizes,
) -> Result<(), PlotError> {
    let dark = RGBColor(60, 60, 60);
    let font = |size: f64| -> TextStyle<'static> { (FAMILY, size).into_font().color(&dark) };
    let below_title = if axes.title.is_empty() {
        root.clone()
    } else {
        root.margin(6, 0, 0, 0)
            .titled(
                &axes.title,
                (FAMILY, sizes.title)
                    .into_font()
                    .color(&RGBColor(20, 20, 20)),
            )
            .map_err(draw_err("title"))?
    };
    // The legend sits in a strip between the title and the plot, so it never hides points (the
    // clipped ones lie along the top and bottom borders).
    let legend_style = font(sizes.legend);
    let (width_px, _) = root.dim_in_pixel();
    let (entries, rows) = legend_layout(
        root,
        series,
        &legend_style,
        sizes,
        i32::try_from(width_px).unwrap_or(i32::MAX) - 24,
    )?;
    let row_h = (sizes.legend * 1.5).round() as i32;
    let strip_h = if rows > 0 {
        rows * row_h + row_h / 3
    } else {
        0
    };
    let (legend_area, chart_area) = below_title.split_vertically(strip_h);
    let (dot_d, gap, _) = legend_spacing(sizes);
    let text_style = legend_style.pos(Pos::new(HPos::Left, VPos::Center));
    for e in &entries {
        let Some(s) = series.get(e.series) else {
            continue;
        };
        let y = e.row * row_h + row_h / 2;
        let colour = RGBColor(s.rgb[0], s.rgb[1], s.rgb[2]);
        legend_area
            .draw(&Circle::new(
                (12 + e.x_px + dot_d / 2, y),
                dot_d / 2,
                colour.filled(),
            ))
            .map_err(draw_err("legend"))?;
        legend_area
            .draw_text(&s.label, &text_style, (12 + e.x_px + dot_d + gap, y))
            .map_err(draw_err("legend"))?;
    }
    let mut chart = ChartBuilder::on(&chart_area)
        .margin_top(8)
        .margin_left(12)
        .margin_right(24)
        .margin_bottom(8)
        .x_label_area_size(sizes.tick * 1.4 + sizes.axis_name * 1.8)
        .y_label_area_size(sizes.tick * 3.2 + sizes.axis_name * 1.8)
        .build_cartesian_2d(x_range[0]..x_range[1], y_range[0]..y_range[1])
        .map_err(draw_err("axes"))?;
    chart
        .configure_mesh()
        .x_desc(&axes.x_label)
        .y_desc(&axes.y_label)
        .x_labels(10)
        .y_labels(10)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style(font(sizes.tick))
        .axis_desc_style(font(sizes.axis_name))
        .axis_style(dark)
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(242, 242, 242))
        .max_light_lines(1)
        .draw()
        .map_err(draw_err("grid"))?;
    if y_range[0] < 0.0 && y_range[1] > 0.0 {
        chart
            .draw_series(LineSeries::new(
                [(x_range[0], 0.0), (x_range[1], 0.0)],
                dark.stroke_width(1),
            ))
            .map_err(draw_err("zero line"))?;
    }
    let clamp = |v: f64, r: [f64; 2]| v.clamp(r[0], r[1]);
    let dot_px = sizes.dot_px;
    for s in series {
        let style: ShapeStyle = RGBColor(s.rgb[0], s.rgb[1], s.rgb[2])
            .mix(POINT_ALPHA)
            .filled();
        chart
            .draw_series(
                s.points
                    .iter()
                    .filter(|p| p[0].is_finite() && p[1].is_finite())
                    .map(|p| {
                        Circle::new((clamp(p[0], x_range), clamp(p[1], y_range)), dot_px, style)
                    }),
            )
            .map_err(draw_err("points"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axes(title: &str) -> Axes {
        Axes {
            title: title.to_owned(),
            x_label: "sensor depth (m)".to_owned(),
            y_label: "signed depth error (%)".to_owned(),
            x_range: [0.0, 2.0],
            y_range: [-10.0, 10.0],
        }
    }

    fn two_series() -> Vec<Series> {
        (0..2)
            .map(|k| Series {
                label: format!("method {k}"),
                rgb: PALETTE[k],
                points: (0..200)
                    .map(|i| {
                        let x = f64::from(i) * 0.01;
                        [x, (x * 3.0).sin() * 5.0 + k as f64]
                    })
                    .collect(),
            })
            .collect()
    }

    /// Pixels darker than mid grey in rows `rows` (text is near-black; the grid and points are
    /// lighter or coloured).
    fn dark_pixels(img: &RgbImage, rows: std::ops::Range<u32>) -> usize {
        dark_pixels_in(img, 0..img.width(), rows)
    }

    fn dark_pixels_in(
        img: &RgbImage,
        columns: std::ops::Range<u32>,
        rows: std::ops::Range<u32>,
    ) -> usize {
        img.enumerate_pixels()
            .filter(|(x, y, p)| {
                columns.contains(x) && rows.contains(y) && p.0.iter().all(|c| *c < 100)
            })
            .count()
    }

    /// Pixels near `rgb` as a point draws it: at [`POINT_ALPHA`] over white.
    fn count_rgb(img: &RgbImage, rgb: [u8; 3]) -> usize {
        let near =
            rgb.map(|c| (f64::from(c) * POINT_ALPHA + 255.0 * (1.0 - POINT_ALPHA)).round() as u8);
        img.pixels()
            .filter(|p| {
                p.0.iter()
                    .zip(near)
                    .all(|(a, b)| (i16::from(*a) - i16::from(b)).abs() < 12)
            })
            .count()
    }

    fn unlabelled(mut series: Vec<Series>) -> Vec<Series> {
        for s in &mut series {
            s.label.clear();
        }
        series
    }

    #[test]
    fn png_has_size_content_and_title_text() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plot.png");
        let series = unlabelled(two_series());
        let png =
            scatter_png(&series, &axes("Depth error against sensor depth"), 960, 640).unwrap();
        std::fs::write(&path, &png).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        if let Some(dir) = std::env::var_os("PLOT_TEST_OUT") {
            std::fs::write(std::path::Path::new(&dir).join("test_titled.png"), &png).unwrap();
        }
        assert_eq!(img.dimensions(), (960, 640));
        let non_white = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(
            non_white > 960 * 640 / 50,
            "only {non_white} non-white pixels"
        );
        // Both series' colours are drawn.
        assert!(count_rgb(&img, PALETTE[0]) > 100, "series 0 colour missing");
        assert!(count_rgb(&img, PALETTE[1]) > 100, "series 1 colour missing");
        // The title is set in the top 32 rows, centred (its ~430 px lie within 250..710)...
        let title_dark = dark_pixels_in(&img, 250..710, 0..32);
        assert!(
            title_dark > 300,
            "{title_dark} dark pixels in the title area"
        );
        assert_eq!(
            dark_pixels_in(&img, 0..250, 0..32) + dark_pixels_in(&img, 710..960, 0..32),
            0,
            "the title is centred"
        );
        // ...and without a title (nor legend) those pixels hold no text (the plot moves up:
        // grid lines are light, the top of the frame is open, the points lie lower).
        let untitled = scatter(&series, &axes(""), 960, 640).unwrap();
        assert_eq!(dark_pixels_in(&untitled, 250..710, 0..32), 0);
    }

    #[test]
    fn legend_names_the_labelled_series_below_the_title() {
        let labelled = scatter(&two_series(), &axes("t"), 960, 640).unwrap();
        let unlabelled = scatter(&unlabelled(two_series()), &axes("t"), 960, 640).unwrap();
        // The legend strip (below the small title) holds text and both colours' dots only when
        // the series have labels.
        let strip = 36..70;
        let (with, without) = (
            dark_pixels(&labelled, strip.clone()),
            dark_pixels(&unlabelled, strip.clone()),
        );
        assert!(with > 150, "legend text: {with} dark pixels");
        assert!(with > without + 150, "legend: {with} vs {without}");
        let dots = |img: &RgbImage, rgb: [u8; 3]| {
            img.enumerate_pixels()
                .filter(|(_, y, p)| strip.contains(y) && p.0 == rgb)
                .count()
        };
        assert!(dots(&labelled, PALETTE[0]) > 30, "legend dot 0");
        assert!(dots(&labelled, PALETTE[1]) > 30, "legend dot 1");
        // Many long labels wrap onto more rows, which pushes the plot down, never off the image.
        let many: Vec<Series> = (0..6)
            .map(|k| Series {
                label: format!("a rather long method name number {k}"),
                rgb: PALETTE[k],
                points: vec![[1.0, 1.0]],
            })
            .collect();
        let img = scatter(&many, &axes("t"), 480, 320).unwrap();
        assert_eq!(img.dimensions(), (480, 320));
    }

    #[test]
    fn tick_labels_drop_needless_zeros() {
        assert_eq!(tick_label(10.0), "10");
        assert_eq!(tick_label(0.2), "0.2");
        assert_eq!(tick_label(-2.5), "-2.5");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(0.125), "0.125");
    }

    #[test]
    fn bad_sizes_and_ranges_are_refused_naming_the_field() {
        let e = scatter(&[], &axes("t"), 100, 640).unwrap_err();
        assert!(matches!(e, PlotError::Size { width_px: 100, .. }), "{e}");
        let e = scatter(&[], &axes("t"), 960, 9000).unwrap_err();
        assert!(e.to_string().contains("960×9000"), "{e}");
        let mut a = axes("t");
        a.x_range = [1.0, 0.0];
        let e = scatter(&[], &a, 960, 640).unwrap_err();
        assert!(e.to_string().starts_with("x_range: range [1, 0]"), "{e}");
        let mut a = axes("t");
        a.y_range = [f64::NAN, 1.0];
        let e = scatter(&[], &a, 960, 640).unwrap_err();
        assert!(e.to_string().starts_with("y_range"), "{e}");
    }

    #[test]
    fn empty_range_and_non_finite_points_still_draw() {
        let mut a = axes("no spread");
        a.x_range = [0.0, 0.0];
        let s = Series {
            label: "odd".to_owned(),
            rgb: PALETTE[2],
            points: vec![[f64::NAN, 1.0], [0.0, f64::INFINITY], [0.0, 50.0]],
        };
        let img = scatter(&[s], &a, 480, 320).unwrap();
        if let Some(dir) = std::env::var_os("PLOT_TEST_OUT") {
            img.save(std::path::Path::new(&dir).join("test_no_spread.png"))
                .unwrap();
        }
        assert_eq!(img.dimensions(), (480, 320));
        // The clipped point (y = 50 drawn at the top border) and the legend dot are there.
        assert!(count_rgb(&img, PALETTE[2]) > 4);
    }
}
