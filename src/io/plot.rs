//! Drawing figures: panels of theory curves and measured points with error bars, written as PNG
//! and SVG with plotters.
//!
//! Owns the look of every figure and the font: DejaVu Sans is compiled in (crate `dejavu`) and
//! registered with plotters' `ab_glyph` text renderer, so a machine without system fonts draws
//! the same figure. Which figures exist, and from what data, is [`crate::app::figures`]'s business.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::element::ErrorBar;
use plotters::prelude::*;

use crate::io::output::write_atomic;

/// A line: a theory curve.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend text; empty for no legend entry (a further branch of the curve before it).
    pub label: String,
    /// Points in x order.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Dashed instead of solid.
    pub dashed: bool,
}

/// Measured points with one-standard-error bars.
#[derive(Debug, Clone)]
pub struct Marks {
    /// Legend text; empty for no legend entry.
    pub label: String,
    /// `(x, y, stderr of y)`.
    pub points: Vec<(f64, f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Filled circles, or hollow ones (points outside the curve's regime).
    pub filled: bool,
}

/// One set of axes.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Caption above the axes.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// x range.
    pub x: (f64, f64),
    /// y range.
    pub y: (f64, f64),
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis (all y must be positive).
    pub log_y: bool,
    /// Lines.
    pub curves: Vec<Curve>,
    /// Points.
    pub marks: Vec<Marks>,
    /// Where the legend goes (the corner the data leave free).
    pub legend: SeriesLabelPosition,
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing failed (a plotters error, as text).
    #[error("cannot draw {path}: {reason}")]
    Draw {
        /// Figure file.
        path: String,
        /// plotters' message.
        reason: String,
    },
    /// The file cannot be written.
    #[error("cannot write figure {path}: {reason}; choose another output folder")]
    Write {
        /// Figure file.
        path: String,
        /// OS reason.
        reason: std::io::Error,
    },
}

/// Pixel size of one panel.
const PANEL: (u32, u32) = (720, 540);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped by the `dejavu` crate.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Draw `panels` side by side into `<stem>.png` and `<stem>.svg` (each written atomically).
pub fn render(panels: &[Panel], stem: &Path) -> Result<Vec<PathBuf>, PlotError> {
    register_font();
    let size = (PANEL.0 * panels.len() as u32, PANEL.1);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let draw_err = |path: &Path| {
        let path = path.display().to_string();
        move |e: String| PlotError::Draw {
            path: path.clone(),
            reason: e,
        }
    };
    // The bitmap backend names its format by the file extension, so the temporary keeps `.png`.
    let png_tmp = stem.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&png_tmp, size).into_drawing_area();
        draw_all(&root, panels).map_err(draw_err(&png))?;
        root.present().map_err(|e| draw_err(&png)(e.to_string()))?;
    }
    std::fs::rename(&png_tmp, &png).map_err(|reason| PlotError::Write {
        path: png.display().to_string(),
        reason,
    })?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw_all(&root, panels).map_err(draw_err(&svg))?;
        root.present().map_err(|e| draw_err(&svg)(e.to_string()))?;
    }
    write_atomic(&svg, text.as_bytes()).map_err(|reason| PlotError::Write {
        path: svg.display().to_string(),
        reason,
    })?;
    Ok(vec![png, svg])
}

fn draw_all<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((1, panels.len()));
    for (area, panel) in areas.iter().zip(panels) {
        let panel = &Panel {
            x: drawable(panel.x, panel.log_x),
            y: drawable(panel.y, panel.log_y),
            ..panel.clone()
        };
        match (panel.log_x, panel.log_y) {
            (true, true) => draw_panel(
                area,
                panel,
                (panel.x.0..panel.x.1).log_scale(),
                (panel.y.0..panel.y.1).log_scale(),
            ),
            (true, false) => draw_panel(
                area,
                panel,
                (panel.x.0..panel.x.1).log_scale(),
                panel.y.0..panel.y.1,
            ),
            (false, true) => draw_panel(
                area,
                panel,
                panel.x.0..panel.x.1,
                (panel.y.0..panel.y.1).log_scale(),
            ),
            (false, false) => draw_panel(area, panel, panel.x.0..panel.x.1, panel.y.0..panel.y.1),
        }
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Most decades a log axis spans: plotters makes key points for every decade, and an axis
/// over the whole range of `f64` (or down to zero) exhausts memory.
const MAX_DECADES: f64 = 30.0;

/// An axis range plotters can draw: finite, increasing, positive on a log axis and at most
/// [`MAX_DECADES`] wide there (the low end is raised). Data outside the range is clipped.
fn drawable((lo, hi): (f64, f64), log: bool) -> (f64, f64) {
    if log {
        let hi = if hi.is_finite() && hi > 0.0 { hi } else { 10.0 };
        let floor = hi / 10f64.powf(MAX_DECADES);
        let lo = if lo.is_finite() && lo > floor {
            lo
        } else {
            floor
        };
        if lo < hi {
            (lo, hi)
        } else {
            (hi / 10.0, hi * 10.0)
        }
    } else {
        let (lo, hi) = (
            if lo.is_finite() { lo } else { 0.0 },
            if hi.is_finite() { hi } else { 1.0 },
        );
        if lo < hi {
            (lo, hi)
        } else {
            let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
            (lo - pad, lo + pad)
        }
    }
}

/// An axis label: at most three significant digits, in exponent form for very small or large
/// values (log axes span decades, and plotters' default prints every digit of `2e-5`).
fn tick(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        let text = format!("{v:.2e}");
        let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        return format!("{mantissa}e{exponent}");
    }
    let digits = (2 - a.log10().floor() as i32).max(0) as usize;
    let text = format!("{v:.digits$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        text
    }
}

fn draw_panel<DB, X, Y>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: X,
    y: Y,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: plotters::coord::ranged1d::AsRangedCoord<Value = f64>,
    Y: plotters::coord::ranged1d::AsRangedCoord<Value = f64>,
    X::CoordDescType: plotters::coord::ranged1d::ValueFormatter<f64>,
    Y::CoordDescType: plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .x_labels(12)
        .y_labels(12)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for c in &panel.curves {
        let style = c.color.stroke_width(2);
        let legend = c.color;
        let series = if c.dashed {
            chart.draw_series(DashedLineSeries::new(c.points.iter().copied(), 8, 5, style))?
        } else {
            chart.draw_series(LineSeries::new(c.points.iter().copied(), style))?
        };
        // An unlabelled curve continues the previous one's legend entry.
        if !c.label.is_empty() {
            series.label(c.label.as_str()).legend(move |(px, py)| {
                PathElement::new(vec![(px, py), (px + 24, py)], legend.stroke_width(2))
            });
        }
    }
    for m in &panel.marks {
        let (color, filled) = (m.color, m.filled);
        let shape = move |xy: (f64, f64)| {
            let style = if filled {
                color.filled()
            } else {
                color.stroke_width(2)
            };
            Circle::new(xy, 5, style)
        };
        chart.draw_series(m.points.iter().map(|&(px, py, e)| {
            ErrorBar::new_vertical(px, py - e, py, py + e, color.stroke_width(2), 10)
        }))?;
        let series = chart.draw_series(m.points.iter().map(|&(px, py, _)| shape((px, py))))?;
        // Unlabelled marks, like unlabelled curves, get no legend entry.
        if !m.label.is_empty() {
            series.label(m.label.as_str()).legend(move |(px, py)| {
                let style = if filled {
                    color.filled()
                } else {
                    color.stroke_width(2)
                };
                Circle::new((px + 12, py), 5, style)
            });
        }
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .position(panel.legend.clone())
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short() {
        // 0.1 * 2e-4 is 2.0000000000000002e-5 in floating point.
        assert_eq!(tick(&(0.1 * 2e-4)), "2e-5");
        assert_eq!(tick(&1.5e-4), "1.5e-4");
        assert_eq!(tick(&100000000.0), "1e8");
        assert_eq!(tick(&0.25), "0.25");
        assert_eq!(tick(&12.0), "12");
        assert_eq!(tick(&0.001), "0.001");
        assert_eq!(tick(&-0.02), "-0.02");
    }

    #[test]
    fn degenerate_ranges_are_drawn() {
        let dir = std::env::temp_dir().join(format!("shearbox-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ranges = [
            ((0.0, 1e300), (f64::MIN_POSITIVE, 1.0)),
            ((f64::NAN, f64::INFINITY), (2.0, 2.0)),
            ((1e-5, 1e-5), (-1.0, -2.0)),
            // The time axis of a critical-point search that found nothing.
            ((f64::INFINITY, 0.0), (0.2, 10.0)),
        ];
        for (k, (x, y)) in ranges.into_iter().enumerate() {
            for (log_x, log_y) in [(true, true), (false, false)] {
                let panel = Panel {
                    title: "t".into(),
                    x_label: "x".into(),
                    y_label: "y".into(),
                    x,
                    y,
                    log_x,
                    log_y,
                    curves: Vec::new(),
                    marks: Vec::new(),
                    legend: SeriesLabelPosition::UpperRight,
                };
                let files = render(&[panel], &dir.join(format!("p{k}"))).unwrap();
                assert!(files.iter().all(|f| f.exists()));
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
