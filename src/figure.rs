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
