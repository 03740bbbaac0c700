//! PNG charts for the reports of `train` and `eval`: lines, bars and a 2 × 2 confusion matrix, drawn with
//! plotters into an RGB buffer and written with `image`.
//!
//! Text needs a TrueType font, read from the system at run time (nothing is bundled): `BODYSCAN_FONT` if
//! set, else the first of [`FONT_PATHS`] that exists.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::Context;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Where a sans-serif TrueType font is looked for (Debian's fonts-dejavu-core first).
pub const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
];

const SIZE: (u32, u32) = (900, 560);

/// Registers the font once; the error says how to get one. Commands that plot call it before their work.
pub fn check_font() -> anyhow::Result<()> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let candidates: Vec<String> = match std::env::var("BODYSCAN_FONT") {
            Ok(p) => vec![p],
            Err(_) => FONT_PATHS.iter().map(|p| p.to_string()).collect(),
        };
        for path in &candidates {
            if let Ok(bytes) = std::fs::read(path) {
                // plotters keeps the font for the whole process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                return plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                    .map_err(|_| format!("{path} is not a TrueType font"));
            }
        }
        Err(format!(
            "no TrueType font for the plots' text (looked for {}): install one (Debian: apt install \
             fonts-dejavu-core) or set BODYSCAN_FONT=/path/to/font.ttf",
            candidates.join(", ")
        ))
    })
    .clone()
    .map_err(anyhow::Error::msg)
}

/// One line of a [`line_chart`].
pub struct Line {
    /// Legend text.
    pub name: String,
    /// (x, y) points in order.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Drawn with a marker at each point (for sparse, binned values).
    pub markers: bool,
}

/// One bar of a [`bar_chart`]: `[lo, hi)` on the x axis, its height.
#[derive(Clone, Copy, Debug)]
pub struct Bar {
    /// Left edge.
    pub lo: f64,
    /// Right edge.
    pub hi: f64,
    /// Height.
    pub value: f64,
}

/// Colours of lines, in order.
pub const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

fn range_of(values: impl Iterator<Item = f64>, floor_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if floor_zero {
        lo = lo.min(0.0);
    }
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    let pad = 0.05 * (hi - lo);
    (
        if floor_zero && lo >= 0.0 {
            lo
        } else {
            lo - pad
        },
        hi + pad,
    )
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws one picture on a white page and writes it as a PNG.
fn draw_png(path: &Path, draw: impl FnOnce(&Area) -> anyhow::Result<()>) -> anyhow::Result<()> {
    check_font()?;
    let mut buffer = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    let image = image::RgbImage::from_raw(SIZE.0, SIZE.1, buffer).context("a plot's buffer")?;
    image
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Axes with a title, labels and a grid over `xs` × `ys`.
fn axes<'a, 'b>(
    root: &'a Area<'b>,
    title: &str,
    (x_label, y_label): (&str, &str),
    xs: (f64, f64),
    ys: (f64, f64),
) -> anyhow::Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()?;
    Ok(chart)
}

/// A chart of lines; `y_range` fixes the y axis (else it fits the data).
pub fn line_chart(
    path: &Path,
    title: &str,
    labels: (&str, &str),
    lines: &[Line],
    y_range: Option<(f64, f64)>,
) -> anyhow::Result<()> {
    draw_png(path, |root| {
        let xs = range_of(
            lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)),
            false,
        );
        let ys = y_range.unwrap_or_else(|| {
            range_of(
                lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)),
                true,
            )
        });
        let mut chart = axes(root, title, labels, xs, ys)?;
        for line in lines {
            let color = line.color;
            chart
                .draw_series(LineSeries::new(
                    line.points.iter().copied(),
                    color.stroke_width(2),
                ))?
                .label(line.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                });
            if line.markers {
                chart.draw_series(
                    line.points
                        .iter()
                        .map(|&p| Circle::new(p, 4, color.filled())),
                )?;
            }
        }
        chart
            .configure_series_labels()
            .position(legend_corner(lines, xs, ys))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()?;
        Ok(())
    })
}

/// The left corner the lines keep clear of: upper left unless the points in the left 40 % of the chart lie
/// mostly in its upper half (accuracies near 1, say), then lower left.
fn legend_corner(lines: &[Line], xs: (f64, f64), ys: (f64, f64)) -> SeriesLabelPosition {
    let left_edge = xs.0 + 0.4 * (xs.1 - xs.0);
    let middle = 0.5 * (ys.0 + ys.1);
    let (high, all) = lines
        .iter()
        .flat_map(|l| &l.points)
        .filter(|p| p.0 <= left_edge)
        .fold((0usize, 0usize), |(high, all), p| {
            (high + usize::from(p.1 > middle), all + 1)
        });
    if 2 * high > all {
        SeriesLabelPosition::LowerLeft
    } else {
        SeriesLabelPosition::UpperLeft
    }
}

/// A chart of bars over x intervals; `y_range` fixes the y axis (else it fits the data from 0).
pub fn bar_chart(
    path: &Path,
    title: &str,
    labels: (&str, &str),
    bars: &[Bar],
    y_range: Option<(f64, f64)>,
) -> anyhow::Result<()> {
    draw_png(path, |root| {
        let xs = range_of(bars.iter().flat_map(|b| [b.lo, b.hi]), false);
        let ys = y_range.unwrap_or_else(|| range_of(bars.iter().map(|b| b.value), true));
        let mut chart = axes(root, title, labels, xs, ys)?;
        chart.draw_series(bars.iter().filter(|b| b.value.is_finite()).map(|b| {
            Rectangle::new([(b.lo, 0.0), (b.hi, b.value)], PALETTE[0].mix(0.8).filled())
        }))?;
        Ok(())
    })
}

/// A confusion matrix: `counts[truth][estimate]`, rows and columns named by `classes`.
pub fn confusion_matrix(
    path: &Path,
    title: &str,
    classes: [&str; 2],
    counts: [[u64; 2]; 2],
) -> anyhow::Result<()> {
    draw_png(path, |root| {
        let root = root.titled(title, ("sans-serif", 24))?;
        let (cell_w, cell_h) = (220i32, 180i32);
        let (x0, y0) = (260i32, 60i32);
        let style = ("sans-serif", 20).into_font();
        for (row, truth) in classes.iter().enumerate() {
            let total: u64 = counts[row].iter().sum();
            root.draw(&Text::new(
                format!("true {truth}"),
                (x0 - 190, y0 + row as i32 * cell_h + cell_h / 2 - 10),
                style.clone(),
            ))?;
            for (col, estimate) in classes.iter().enumerate() {
                let n = counts[row][col];
                let share = n as f64 / total.max(1) as f64;
                let shade = (255.0 - 180.0 * share) as u8;
                let (x, y) = (x0 + col as i32 * cell_w, y0 + row as i32 * cell_h);
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell_w, y + cell_h)],
                    RGBColor(shade, shade, 255).filled(),
                ))?;
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell_w, y + cell_h)],
                    BLACK.stroke_width(1),
                ))?;
                root.draw(&Text::new(
                    format!("{n} ({:.1} %)", 100.0 * share),
                    (x + 40, y + cell_h / 2 - 10),
                    style.clone(),
                ))?;
                if row == 0 {
                    root.draw(&Text::new(
                        format!("estimated {estimate}"),
                        (x + 30, y0 + 2 * cell_h + 16),
                        style.clone(),
                    ))?;
                }
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(points: &[(f64, f64)]) -> Line {
        Line {
            name: "l".into(),
            points: points.to_vec(),
            color: PALETTE[0],
            markers: true,
        }
    }

    #[test]
    fn the_legend_takes_the_left_corner_the_lines_leave_free() {
        // Accuracy falling from 0.9 at close range: the upper left is taken.
        let accuracy = line(&[
            (0.5, 0.85),
            (1.5, 0.9),
            (2.5, 0.88),
            (7.5, 0.8),
            (14.5, 0.7),
        ]);
        assert!(matches!(
            legend_corner(&[accuracy], (0.0, 15.0), (0.0, 1.0)),
            SeriesLabelPosition::LowerLeft
        ));
        // An error rising from near 0: the lower left is taken.
        let error = line(&[
            (0.5, 20.0),
            (1.5, 8.0),
            (2.5, 8.0),
            (7.5, 30.0),
            (14.5, 60.0),
        ]);
        assert!(matches!(
            legend_corner(&[error], (0.0, 15.0), (0.0, 100.0)),
            SeriesLabelPosition::UpperLeft
        ));
    }
}
