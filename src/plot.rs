//! `nimhd plot`: figures drawn in Rust (plotters) from the same scenes as `nimhd table`:
//! * `eta`: η_OR, |η_HE| (solid where η_HE > 0, dashed where η_HE < 0) and η_AD along a one-axis scene
//!   (as Wurster 2016, Fig. 1);
//! * `densities`: n_e, the ions and the grain charge states along a one-axis scene;
//! * `map`: log10 of each η over a two-axis scene (e.g. ρ–T), one panel per η with its colour bar.
//!
//! PNG or SVG by the extension of `-o`. Text needs a TrueType font: `$NIMHD_FONT`, or DejaVu Sans /
//! Liberation Sans from the usual system paths.
use crate::common::input_error;
use crate::figure::{self, draw_err, log_range, sci, Drawing, PALETTE};
use crate::table::{compute, models, Eval, GridArgs, Point, Scene, TempSpec};
use anyhow::anyhow;
use clap::{Args, ValueEnum};
use nicil::constants::ion;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Figure {
    /// η_OR, |η_HE|, η_AD against the scene's one axis.
    Eta,
    /// Number densities (e⁻, ions, grain charge states) against the scene's one axis.
    Densities,
    /// log10 η over the scene's two axes, one panel per η.
    Map,
}

#[derive(Args, Debug)]
#[command(after_long_help = crate::table::presets_help())]
pub struct PlotArgs {
    #[command(flatten)]
    pub grid: GridArgs,
    /// Which figure (default: eta for a one-axis scene, map for a two-axis scene).
    #[arg(long, value_enum)]
    pub figure: Option<Figure>,
    /// NICIL parameters: a flat TOML table of NICIL's names.
    #[arg(short, long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Output image, FILE.png or FILE.svg.
    #[arg(short, long, value_name = "FILE.png|FILE.svg")]
    pub output: PathBuf,
    /// Image width [pixels] (default 900, 1500 for a map).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height [pixels] (default 650, 520 for a map).
    #[arg(long)]
    pub height: Option<u32>,
}

/// One varying axis of a scene: label with unit and the value of each point on it.
struct Axis {
    label: &'static str,
    n: usize,
    /// Value of this axis at point index i.
    value: Box<dyn Fn(&Point) -> f64>,
}

/// The axes of `scene` with more than one value, outermost first.
fn varying_axes(scene: &Scene, zetas: Option<Vec<f64>>) -> Vec<Axis> {
    let mut axes = Vec::new();
    if scene.rho.n > 1 {
        axes.push(Axis {
            label: "ρ [g cm⁻³]",
            n: scene.rho.n,
            value: Box::new(|p| p.rho),
        });
    }
    if let TempSpec::Grid(g) = scene.temp {
        if g.n > 1 {
            axes.push(Axis {
                label: "T [K]",
                n: g.n,
                value: Box::new(|p| p.t),
            });
        }
    }
    if let crate::table::BSpec::Grid(g) = scene.b {
        if g.n > 1 {
            axes.push(Axis {
                label: "B [G]",
                n: g.n,
                value: Box::new(|p| p.b),
            });
        }
    }
    if let Some(z) = zetas.filter(|z| z.len() > 1) {
        axes.push(Axis {
            label: "ζ [s⁻¹]",
            n: z.len(),
            value: Box::new(move |p| z[p.model]),
        });
    }
    axes
}

/// Series for a line plot: name, colour, dashed, points (x, y) of one contiguous run.
type Run = (String, RGBColor, bool, Vec<(f64, f64)>);

/// Splits (x, y) into runs of positive y; negative y (as |y|) go into dashed runs when `signed`.
fn runs(name: &str, color: RGBColor, xy: &[(f64, Option<f64>)], signed: bool) -> Vec<Run> {
    let mut out: Vec<Run> = Vec::new();
    let mut current: Option<(bool, Vec<(f64, f64)>)> = None;
    for &(x, y) in xy {
        let piece = y.filter(|y| y.is_finite() && *y != 0.0 && (signed || *y > 0.0));
        match piece {
            Some(y) => {
                let neg = y < 0.0;
                match &mut current {
                    Some((n, pts)) if *n == neg => pts.push((x, y.abs())),
                    _ => {
                        if let Some((n, pts)) = current.take() {
                            // Join the runs at the sign change so the curve stays continuous.
                            let last = *pts.last().unwrap();
                            out.push((name.to_string(), color, n, pts));
                            current = Some((neg, vec![last, (x, y.abs())]));
                        } else {
                            current = Some((neg, vec![(x, y.abs())]));
                        }
                    }
                }
            }
            None => {
                if let Some((n, pts)) = current.take() {
                    out.push((name.to_string(), color, n, pts));
                }
            }
        }
    }
    if let Some((n, pts)) = current {
        out.push((name.to_string(), color, n, pts));
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn line_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    series: &[Run],
    legend: &[(String, RGBColor, bool)],
    y_decades: f64,
    legend_at: SeriesLabelPosition,
) -> anyhow::Result<()> {
    let y_range = log_range(
        series.iter().flat_map(|s| s.3.iter().map(|p| p.1)),
        y_decades,
    )
    .ok_or_else(|| anyhow!("nothing to plot: every value is 0 or missing"))?;
    // Log axes drawn as linear axes in log10 space: plotters' own log scale labels wide ranges unevenly.
    let (y0, y1) = (y_range.0.log10(), y_range.1.log10());
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(x_range.0.log10()..x_range.1.log10(), y0..y1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_labels(12)
        .y_labels(12)
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&sci)
        .y_label_formatter(&sci)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(draw_err)?;
    for (_, color, dashed, pts) in series {
        let style = color.stroke_width(2);
        // Points below the axis floor are left out (not clamped onto the axis).
        let visible: Vec<Vec<(f64, f64)>> = pts
            .split(|p| p.1 < y_range.0)
            .filter(|r| r.len() > 1)
            .map(|r| r.iter().map(|&(x, y)| (x.log10(), y.log10())).collect())
            .collect();
        for pts in &visible {
            if *dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts.iter().copied(), 8, 5, style))
                    .map_err(draw_err)?;
            } else {
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), style))
                    .map_err(draw_err)?;
            }
        }
    }
    // Legend entries: an invisible series per entry carries the label.
    for (name, color, dashed) in legend {
        let (c, d) = (*color, *dashed);
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(draw_err)?
            .label(name.as_str())
            .legend(move |(x, y)| {
                let style = c.stroke_width(2);
                if d {
                    PathElement::new(vec![(x, y), (x + 8, y)], style)
                } else {
                    PathElement::new(vec![(x, y), (x + 20, y)], style)
                }
            });
    }
    chart
        .configure_series_labels()
        .position(legend_at)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// A number taken from one row's result.
type Quantity = Box<dyn Fn(&Eval) -> f64>;
type Field = fn(&Eval) -> f64;

/// Colours for the 13 ions (tab20-like, distinct in print).
const ION_COLORS: [RGBColor; ion::COUNT] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
];

fn eta_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axis: &Axis,
    points: &[Point],
    rows: &[Result<Eval, String>],
    title: &str,
) -> anyhow::Result<()> {
    let xs: Vec<f64> = points.iter().map(|p| (axis.value)(p)).collect();
    let get = |f: fn(&Eval) -> f64| -> Vec<(f64, Option<f64>)> {
        xs.iter()
            .zip(rows)
            .map(|(&x, r)| (x, r.as_ref().ok().map(f)))
            .collect()
    };
    let (c_or, c_he, c_ad) = (PALETTE[0], PALETTE[1], PALETTE[2]);
    let mut series = runs("η_OR", c_or, &get(|e| e.out.eta.ohm), false);
    series.extend(runs("|η_HE|", c_he, &get(|e| e.out.eta.hall), true));
    series.extend(runs("η_AD", c_ad, &get(|e| e.out.eta.ambi), false));
    let legend = vec![
        ("η_OR".to_string(), c_or, false),
        ("η_HE > 0".to_string(), c_he, false),
        ("−η_HE (η_HE < 0)".to_string(), c_he, true),
        ("η_AD".to_string(), c_ad, false),
    ];
    let x = log_range(xs.iter().copied(), 400.0).ok_or_else(|| anyhow!("empty axis"))?;
    line_chart(
        root,
        title,
        axis.label,
        "η [cm² s⁻¹]",
        (x.0 * 10f64.powf(0.1), x.1 / 10f64.powf(0.1)),
        &series,
        &legend,
        30.0,
        SeriesLabelPosition::LowerLeft,
    )
}

fn densities_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axis: &Axis,
    points: &[Point],
    rows: &[Result<Eval, String>],
    title: &str,
) -> anyhow::Result<()> {
    let xs: Vec<f64> = points.iter().map(|p| (axis.value)(p)).collect();
    let mut curves: Vec<(String, Quantity)> = vec![("e⁻".into(), Box::new(|e: &Eval| e.out.n_e))];
    for k in 0..ion::COUNT {
        curves.push((
            ion::NAMES[k].into(),
            Box::new(move |e: &Eval| e.out.ions[k]),
        ));
    }
    curves.push((
        "G⁺".into(),
        Box::new(|e: &Eval| e.grains.iter().map(|g| g[0]).sum()),
    ));
    curves.push((
        "G⁰".into(),
        Box::new(|e: &Eval| e.grains.iter().map(|g| g[1]).sum()),
    ));
    curves.push((
        "G⁻".into(),
        Box::new(|e: &Eval| e.grains.iter().map(|g| g[2]).sum()),
    ));
    // Keep the curves that reach within 24 decades of the largest density somewhere.
    let peak = |f: &dyn Fn(&Eval) -> f64| {
        rows.iter()
            .filter_map(|r| r.as_ref().ok().map(f))
            .fold(0.0f64, f64::max)
    };
    let top = curves
        .iter()
        .map(|(_, f)| peak(f.as_ref()))
        .fold(0.0, f64::max);
    let mut series = Vec::new();
    let mut legend = Vec::new();
    for (k, (name, f)) in curves.iter().enumerate() {
        if peak(f.as_ref()) < top * 1e-24 || peak(f.as_ref()) == 0.0 {
            continue;
        }
        // e⁻ black, ions in 13 distinct colours, grains dashed.
        let (c, dashed) = match k {
            0 => (BLACK, false),
            k if k <= ion::COUNT => (ION_COLORS[k - 1], false),
            k => (PALETTE[k - ion::COUNT - 1], true),
        };
        let xy: Vec<(f64, Option<f64>)> = xs
            .iter()
            .zip(rows)
            .map(|(&x, r)| (x, r.as_ref().ok().map(f.as_ref())))
            .collect();
        for mut run in runs(name, c, &xy, false) {
            run.2 = dashed;
            series.push(run);
        }
        legend.push((name.clone(), c, dashed));
    }
    let x = log_range(xs.iter().copied(), 400.0).ok_or_else(|| anyhow!("empty axis"))?;
    line_chart(
        root,
        title,
        axis.label,
        "n [cm⁻³]",
        (x.0 * 10f64.powf(0.1), x.1 / 10f64.powf(0.1)),
        &series,
        &legend,
        24.0,
        SeriesLabelPosition::UpperLeft,
    )
}

/// Geometric cell edges around log-spaced centres.
fn edges(c: &[f64]) -> Vec<f64> {
    let n = c.len();
    let mut e = Vec::with_capacity(n + 1);
    e.push(c[0] * (c[0] / c[1]).sqrt());
    for i in 0..n - 1 {
        e.push((c[i] * c[i + 1]).sqrt());
    }
    e.push(c[n - 1] * (c[n - 1] / c[n - 2]).sqrt());
    e
}

fn map_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: (&Axis, &Axis),
    points: &[Point],
    rows: &[Result<Eval, String>],
    title: &str,
) -> anyhow::Result<()> {
    let (ax, ay) = axes;
    let xs: Vec<f64> = (0..ax.n).map(|i| (ax.value)(&points[i * ay.n])).collect();
    let ys: Vec<f64> = (0..ay.n).map(|j| (ay.value)(&points[j])).collect();
    // Cells in log10 coordinates.
    let (xe, ye) = (edges(&xs), edges(&ys));
    let (xe, ye): (Vec<f64>, Vec<f64>) = (
        xe.iter().map(|v| v.log10()).collect(),
        ye.iter().map(|v| v.log10()).collect(),
    );
    let (title_area, body) = root.split_vertically(40);
    title_area
        .titled(title, ("sans-serif", 22))
        .map_err(draw_err)?;
    let panels = body.split_evenly((1, 3));
    let quantities: [(&str, Field); 3] = [
        ("log10 η_OR [cm² s⁻¹]", |e| e.out.eta.ohm),
        ("log10 |η_HE| [cm² s⁻¹] (× η_HE < 0)", |e| {
            e.out.eta.hall
        }),
        ("log10 η_AD [cm² s⁻¹]", |e| e.out.eta.ambi),
    ];
    for (panel, (label, f)) in panels.iter().zip(quantities) {
        let logs: Vec<Option<f64>> = rows
            .iter()
            .map(|r| {
                r.as_ref()
                    .ok()
                    .map(f)
                    .filter(|v| v.is_finite() && *v != 0.0)
                    .map(|v| v.abs().log10())
            })
            .collect();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in logs.iter().flatten() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo < 1e-9 {
            hi = lo + 1.0;
        }
        let (plot_area, bar_area) = panel.split_horizontally(panel.dim_in_pixel().0 - 85);
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(label, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(xe[0]..xe[ax.n], ye[0]..ye[ay.n])
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(6)
            .y_labels(8)
            .x_desc(ax.label)
            .y_desc(ay.label)
            .x_label_formatter(&sci)
            .y_label_formatter(&sci)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .draw()
            .map_err(draw_err)?;
        let grey = RGBColor(200, 200, 200);
        chart
            .draw_series((0..ax.n).flat_map(|i| {
                let logs = &logs;
                let (xe, ye) = (&xe, &ye);
                (0..ay.n).map(move |j| {
                    let color = match logs[i * ay.n + j] {
                        Some(v) => ViridisRGB::get_color_normalized(v, lo, hi),
                        None => grey,
                    };
                    Rectangle::new([(xe[i], ye[j]), (xe[i + 1], ye[j + 1])], color.filled())
                })
            }))
            .map_err(draw_err)?;
        if label.contains("η_HE") {
            let (xs, ys) = (&xs, &ys);
            let neg = (0..ax.n).flat_map(|i| {
                (0..ay.n).filter_map(move |j| {
                    let k = i * ay.n + j;
                    match &rows[k] {
                        Ok(e) if e.out.eta.hall < 0.0 => Some((xs[i].log10(), ys[j].log10())),
                        _ => None,
                    }
                })
            });
            chart
                .draw_series(neg.map(|p| Cross::new(p, 2, WHITE.mix(0.45))))
                .map_err(draw_err)?;
        }
        // Colour bar.
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(40)
            .margin_bottom(53)
            .margin_right(5)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(draw_err)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(draw_err)?;
        figure::viridis_bar(&mut bar, lo, hi, 100)?;
    }
    Ok(())
}

struct Plot<'a> {
    figure: Figure,
    axes: &'a [Axis],
    points: &'a [Point],
    rows: &'a [Result<Eval, String>],
    title: &'a str,
}

impl Drawing for Plot<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let (axes, points, rows, title) = (self.axes, self.points, self.rows, self.title);
        match self.figure {
            Figure::Eta => eta_figure(root, &axes[0], points, rows, title),
            Figure::Densities => densities_figure(root, &axes[0], points, rows, title),
            Figure::Map => map_figure(root, (&axes[0], &axes[1]), points, rows, title),
        }
    }
}

/// The scene's name for the figure title.
fn title(args: &PlotArgs, scene: &Scene) -> String {
    let what = match args.grid.preset {
        Some(p) => format!(
            "preset {}",
            p.to_possible_value()
                .map_or("?".into(), |v| v.get_name().to_string())
        ),
        None if args.grid.rho.is_none()
            && args.grid.temp.is_none()
            && args.grid.bfield.is_none()
            && args.grid.zeta.is_none() =>
        {
            "preset baro".into()
        }
        None => "grid".into(),
    };
    let law = |t: &TempSpec| match t {
        TempSpec::Law(l) => format!(", T: {l}"),
        TempSpec::Grid(_) => String::new(),
    };
    let blaw = match scene.b {
        crate::table::BSpec::Law(l) => format!(", B: {l}"),
        crate::table::BSpec::Grid(_) => String::new(),
    };
    let cfg = args
        .config
        .as_ref()
        .map_or(String::new(), |p| format!(", config {}", p.display()));
    format!("NICIL η, {what}{}{blaw}{cfg}", law(&scene.temp))
}

pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    figure::is_svg(&args.output)?;
    let scene = args.grid.scene()?;
    let zetas = scene.zeta_values();
    let axes = varying_axes(&scene, zetas.clone());
    let figure = match (args.figure, axes.len()) {
        (Some(Figure::Map), 2) | (None, 2) => Figure::Map,
        (Some(f @ (Figure::Eta | Figure::Densities)), 1) => f,
        (None, 1) => Figure::Eta,
        (f, n) => {
            return Err(input_error(format!(
                "--figure {}: needs a scene with {} varying axes; this one has {n}",
                f.map_or("eta/map", |f| match f {
                    Figure::Map => "map",
                    Figure::Eta => "eta",
                    Figure::Densities => "densities",
                }),
                if f == Some(Figure::Map) {
                    "two"
                } else {
                    "one (or two for map)"
                }
            )))
        }
    };
    let (w, h) = match figure {
        Figure::Map => (args.width.unwrap_or(1500), args.height.unwrap_or(520)),
        _ => (args.width.unwrap_or(900), args.height.unwrap_or(650)),
    };
    if w < 200 || h < 150 {
        return Err(input_error(format!(
            "--width/--height {w}x{h}: at least 200x150"
        )));
    }
    let models = models(args.config.as_deref(), zetas.as_deref())?;
    let points = scene.points();
    let rows = compute(&models, &points, false, &|| {});
    let title = title(&args, &scene);
    figure::save(
        &args.output,
        (w, h),
        &Plot {
            figure,
            axes: &axes,
            points: &points,
            rows: &rows,
            title: &title,
        },
    )
}
