//! Figures drawn with plotters, shared by the subcommands that draw (`plot`, `converge`): the font,
//! log-axis ranges and labels, a palette, and one `save` that writes PNG or SVG by the file's extension.
use crate::common::input_error;
use anyhow::{anyhow, Context};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};

/// A figure that can draw itself on any plotters backend.
pub trait Drawing {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>;
}

/// Is `path` an SVG (true) or PNG (false) file name? Any other extension is an input error naming it.
pub fn is_svg(path: &Path) -> anyhow::Result<bool> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(false),
        Some("svg") => Ok(true),
        _ => Err(input_error(format!(
            "-o {}: the file name must end in .png or .svg",
            path.display()
        ))),
    }
}

/// Draws `fig` on a white `size` canvas and writes it to `path` (PNG or SVG by extension; an SVG path
/// of `-` goes to standard output). A PNG is written beside `path` and renamed, so a failed draw
/// leaves no partial file.
pub fn save(path: &Path, size: (u32, u32), fig: &impl Drawing) -> anyhow::Result<()> {
    let svg = is_svg(path)?;
    register_font()?;
    let fill = |e| draw_err(e);
    if svg {
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
            root.fill(&WHITE).map_err(fill)?;
            fig.draw(&root)?;
            root.present().map_err(draw_err)?;
        }
        let out = path.to_string_lossy().into_owned();
        crate::table::write_output(&out, |wr| Ok(wr.write_all(text.as_bytes())?))?;
    } else {
        let tmp = temp_path(path);
        let r = (|| {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            root.fill(&WHITE).map_err(draw_err)?;
            fig.draw(&root)?;
            root.present().map_err(draw_err)?;
            drop(root);
            std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
        })();
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r?;
    }
    Ok(())
}

/// A temporary name beside `path`, keeping its extension (the PNG encoder goes by it).
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or("plot".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".tmp{}.{name}", std::process::id()))
}

const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Registers a TrueType font as "sans-serif" for plotters' text.
pub fn register_font() -> anyhow::Result<()> {
    let env = std::env::var_os("NIMHD_FONT").map(PathBuf::from);
    let candidates: Vec<PathBuf> = env
        .iter()
        .cloned()
        .chain(FONT_PATHS.iter().map(PathBuf::from))
        .collect();
    for path in &candidates {
        if let Ok(bytes) = std::fs::read(path) {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(());
            }
            if env.as_deref() == Some(path.as_path()) {
                return Err(input_error(format!(
                    "NIMHD_FONT={}: not a TrueType/OpenType font",
                    path.display()
                )));
            }
        }
    }
    Err(anyhow!(
        "no TrueType font for the figure's text: set NIMHD_FONT=/path/to/font.ttf (looked in {})",
        FONT_PATHS.join(", ")
    ))
}

pub fn draw_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e:?}")
}

/// A log-axis range covering `values` (positive, finite), widened a little; `floor_decades` caps the span.
pub fn log_range(values: impl Iterator<Item = f64>, floor_decades: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values.filter(|v| v.is_finite() && *v > 0.0) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if hi <= 0.0 {
        return None;
    }
    lo = lo.max(hi * 10f64.powf(-floor_decades));
    if lo == hi {
        lo /= 10.0;
        hi *= 10.0;
    }
    Some((lo / 10f64.powf(0.1), hi * 10f64.powf(0.1)))
}

/// One point of an error-against-cost chart ([`error_cost_chart`]).
pub struct CostPoint<'a> {
    /// Its line and legend entry.
    pub series: &'a str,
    pub cost: f64,
    pub error: f64,
    /// Drawn beside the point (the setting that produced it).
    pub label: String,
}

/// The texts and axis spans of an error-against-cost chart.
pub struct CostAxes<'a> {
    pub caption: &'a str,
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    /// Decades below the largest cost and error shown at most ([`log_range`]).
    pub x_decades: f64,
    pub y_decades: f64,
    /// The error when no point has a positive, finite cost and error.
    pub empty: &'a str,
}

/// Error against cost, log–log: one line per series through its points in the given order, each
/// point circled and labelled, a legend of the series (`nimhd converge`, `nimhd converge --nicil`).
pub fn error_cost_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: &CostAxes,
    points: &[CostPoint],
) -> anyhow::Result<()> {
    let ok = |v: f64| v > 0.0 && v.is_finite();
    let shown: Vec<&CostPoint> = points
        .iter()
        .filter(|p| ok(p.cost) && ok(p.error))
        .collect();
    let (Some(x), Some(y)) = (
        log_range(shown.iter().map(|p| p.cost), axes.x_decades),
        log_range(shown.iter().map(|p| p.error), axes.y_decades),
    ) else {
        return Err(anyhow!("{}", axes.empty));
    };
    let mut chart = ChartBuilder::on(root)
        .caption(axes.caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0.log10()..x.1.log10(), y.0.log10()..y.1.log10())
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(axes.x_desc)
        .y_desc(axes.y_desc)
        .x_label_formatter(&sci)
        .y_label_formatter(&sci)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(draw_err)?;
    let mut names: Vec<&str> = Vec::new();
    for p in &shown {
        if !names.contains(&p.series) {
            names.push(p.series);
        }
    }
    for (i, name) in names.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64, &str)> = shown
            .iter()
            .filter(|p| p.series == *name)
            .map(|p| (p.cost.log10(), p.error.log10(), p.label.as_str()))
            .collect();
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                color.stroke_width(2),
            ))
            .map_err(draw_err)?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|p| {
                EmptyElement::at((p.0, p.1))
                    + Circle::new((0, 0), 3, color.filled())
                    + Text::new(
                        p.2.to_string(),
                        (4, -12),
                        ("sans-serif", 11).into_font().color(&color),
                    )
            }))
            .map_err(draw_err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// Tick label for a log10 coordinate: `1e-12`, or `3.2e-12` between decades.
pub fn sci(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("1e{}", v.round())
    } else {
        format!("{:.1e}", 10f64.powf(*v))
    }
}

pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Fills a colour bar whose y axis spans [lo, hi] with `steps` viridis bands (x runs over 0..1).
pub fn viridis_bar<DB: DrawingBackend>(
    bar: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    lo: f64,
    hi: f64,
    steps: usize,
) -> anyhow::Result<()> {
    bar.draw_series((0..steps).map(|k| {
        let a = lo + (hi - lo) * k as f64 / steps as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        let c = ViridisRGB::get_color_normalized((a + b) / 2.0, lo, hi);
        Rectangle::new([(0.0, a), (1.0, b)], c.filled())
    }))
    .map_err(draw_err)?;
    Ok(())
}
