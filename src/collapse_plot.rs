//! `nimhd collapse-plot`: the collapse figures of the 2018 talk from the step logs of finished runs —
//! ρ_max against t/t_ff, |B| of the densest particle against ρ_max, and the process CPU time against
//! t/t_ff — one line per scene, in cgs, to PNG or SVG.
use crate::common::input_error;
use crate::figure::{draw_err, save, sci, Drawing, PALETTE};
use anyhow::Context;
use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use spmhd::io::log::{LogRow, StepLog};
use spmhd::scene::Scene;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct CollapsePlotArgs {
    /// Scenes (TOML) of collapse runs that have finished: each one's `[output] dir`/log.csv is read,
    /// its units and t_ff come from its setup.
    #[arg(required = true)]
    pub scenes: Vec<PathBuf>,
    /// Output image, FILE.png or FILE.svg.
    #[arg(short, long, value_name = "FILE.png|FILE.svg")]
    pub output: PathBuf,
    /// Legend labels, one per scene, comma-separated (default: each scene's `name`).
    #[arg(long, value_delimiter = ',')]
    pub labels: Option<Vec<String>>,
}

/// One run's curves in cgs: (t/t_ff, ρ_max [g cm⁻³], |B| at ρ_max [G], CPU [s]).
struct Run {
    name: String,
    rows: Vec<(f64, f64, f64, f64)>,
}

fn load(path: &Path) -> anyhow::Result<Run> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scene {}", path.display()))?;
    let scene =
        Scene::from_toml(&text).map_err(|e| input_error(format!("{}: {e}", path.display())))?;
    let (Some(units), Some(t_ff)) = (scene.setup.units(), scene.setup.t_ff()) else {
        return Err(input_error(format!(
            "{}: the setup has no code units and free-fall time (not a collapse)",
            path.display()
        )));
    };
    let log = Path::new(&scene.output.dir).join("log.csv");
    let rows: Vec<LogRow> = StepLog::read(&log)
        .map_err(|e| input_error(format!("{} (run the scene first): {e}", log.display())))?;
    let rows: Vec<_> = rows
        .iter()
        .filter(|r| r.rho_max > 0.0)
        .map(|r| {
            (
                r.t / t_ff,
                r.rho_max * units.density(),
                r.b_at_rho_max * units.umagfd,
                r.cpu_s,
            )
        })
        .collect();
    if rows.is_empty() {
        return Err(input_error(format!(
            "{}: no rows with rho_max (not a collapse log)",
            log.display()
        )));
    }
    let name = scene.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    Ok(Run { name, rows })
}

struct Figure {
    runs: Vec<Run>,
}

/// Which panel: the x and y of a row, whether each axis is logarithmic, and the labels.
struct Panel {
    x: fn(&(f64, f64, f64, f64)) -> f64,
    y: fn(&(f64, f64, f64, f64)) -> f64,
    log_x: bool,
    log_y: bool,
    title: &'static str,
    x_desc: &'static str,
    y_desc: &'static str,
}

/// The extent of `v` with a 2 % margin at the top; None if empty or flat.
fn range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    (lo.is_finite() && hi > lo).then_some((lo, hi + 0.02 * (hi - lo)))
}

impl Figure {
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
    ) -> anyhow::Result<()> {
        let pts = |r: &Run| -> Vec<(f64, f64)> {
            r.rows
                .iter()
                .map(|q| ((p.x)(q), (p.y)(q)))
                .filter(|&(x, y)| (!p.log_x || x > 0.0) && (!p.log_y || y > 0.0))
                .map(|(x, y)| {
                    (
                        if p.log_x { x.log10() } else { x },
                        if p.log_y { y.log10() } else { y },
                    )
                })
                .collect()
        };
        let all: Vec<(f64, f64)> = self.runs.iter().flat_map(pts).collect();
        let (Some(xr), Some(yr)) = (
            range(all.iter().map(|a| a.0)),
            range(all.iter().map(|a| a.1)),
        ) else {
            // A log without this column (older logs have no CPU time): say so in the panel.
            area.titled(
                &format!("{}: no data in the logs", p.title),
                ("sans-serif", 18),
            )
            .map_err(draw_err)?;
            return Ok(());
        };
        let mut chart = ChartBuilder::on(area)
            .caption(p.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(draw_err)?;
        let fmt_x = |v: &f64| {
            if p.log_x {
                sci(v)
            } else {
                format!("{v:.2}")
            }
        };
        let fmt_y = |v: &f64| {
            if p.log_y {
                sci(v)
            } else {
                format!("{v:.0}")
            }
        };
        chart
            .configure_mesh()
            .x_desc(p.x_desc)
            .y_desc(p.y_desc)
            .x_label_formatter(&fmt_x)
            .y_label_formatter(&fmt_y)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .draw()
            .map_err(draw_err)?;
        for (i, run) in self.runs.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(pts(run), color.stroke_width(2)))
                .map_err(draw_err)?
                .label(run.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(draw_err)?;
        Ok(())
    }
}

impl Drawing for Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let areas = root.split_evenly((1, 3));
        let panels = [
            Panel {
                x: |r| r.0,
                y: |r| r.1,
                log_x: false,
                log_y: true,
                title: "maximum density",
                x_desc: "t / t_ff",
                y_desc: "ρ_max [g cm⁻³]",
            },
            Panel {
                x: |r| r.1,
                y: |r| r.2,
                log_x: true,
                log_y: true,
                title: "|B| of the densest particle",
                x_desc: "ρ_max [g cm⁻³]",
                y_desc: "|B| [G]",
            },
            Panel {
                x: |r| r.0,
                y: |r| r.3,
                log_x: false,
                log_y: false,
                title: "CPU time (process, all threads)",
                x_desc: "t / t_ff",
                y_desc: "CPU [s]",
            },
        ];
        for (area, p) in areas.iter().zip(&panels) {
            self.panel(area, p)?;
        }
        Ok(())
    }
}

pub fn run(args: CollapsePlotArgs) -> anyhow::Result<()> {
    crate::figure::is_svg(&args.output)?;
    let mut runs = args
        .scenes
        .iter()
        .map(|p| load(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    if let Some(labels) = args.labels {
        if labels.len() != runs.len() {
            return Err(input_error(format!(
                "--labels: {} labels for {} scenes",
                labels.len(),
                runs.len()
            )));
        }
        for (r, l) in runs.iter_mut().zip(labels) {
            r.name = l;
        }
    }
    save(&args.output, (1500, 470), &Figure { runs })?;
    eprintln!("wrote {}", args.output.display());
    Ok(())
}
