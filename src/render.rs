//! `nimhd render DUMP -o FILE.png|svg`: pictures of a Phantom-format dump (ours or Phantom's).
//!
//! * Column density Σ(u, v) = ∫ρ dw along the axis w, through the SPH kernel (Price 2007, PASA 24
//!   159, eq. 3 with the column-integrated kernel):
//!   Σ = Σ_b m_b / h_b² F(|r − r_b|/h_b),  F(q) = C_norm ∫ w(√(q² + s²)) ds,
//!   so that ∫ F(q) 2πq dq = 1 (each particle carries its mass into the projection).
//! * `--slice ARRAY`: the cross-section at w = `--at` of any array A of the dump, or `rho`:
//!   A(r) = Σ_b (m_b/ρ_b) A_b W(r − r_b, h_b) / Σ_b (m_b/ρ_b) W(r − r_b, h_b) (normalised, as
//!   sarracen's `interpolate_3d_cross` by default), ρ_b = m_b (h_fact/h_b)³.
//! * The field direction on top: arrows of the projected mean field, mass weighted along the line of
//!   sight, ⟨B⟩ = ∫ρB dw / ∫ρ dw (for a slice: the slice's own B).
//! * A log colour bar in cgs (g cm⁻² from udist, umass; g cm⁻³, G, cm s⁻¹, cm² s⁻¹ for slices of
//!   ρ, B, v, η), linear for arrays that change sign.
//!
//! The kernel is `--kernel` (cubic by default, as sarracen and splash assume). Pixels are sampled at
//! their centres (sarracen's `exact=False`). `--data FILE.csv` also writes the pixel values in code
//! units (rows from the bottom), for checks against other tools (`tests/sarracen/check.py`).
//! SVG output draws one rectangle per pixel (size grows as npix²).
use crate::common::input_error;
use crate::figure::{self, draw_err, Drawing};
use anyhow::{anyhow, Context};
use clap::{Args, ValueEnum};
use plotters::coord::Shift;
use plotters::prelude::*;
use rayon::prelude::*;
use spmhd::io::phantom::{PhantomDump, Values};
use spmhd::kernel::{CubicM4, Kernel, Quintic, WendlandC4};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// (horizontal, vertical, line of sight) coordinate indices: along z → (x, y); along y → (x, z);
    /// along x → (y, z).
    fn frame(self) -> (usize, usize, usize) {
        match self {
            Axis::X => (1, 2, 0),
            Axis::Y => (0, 2, 1),
            Axis::Z => (0, 1, 2),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum KernelArg {
    Cubic,
    WendlandC4,
    Quintic,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Phantom-format dump (full or small).
    pub dump: PathBuf,
    /// Output image, FILE.png or FILE.svg.
    #[arg(short, long, value_name = "FILE.png|FILE.svg")]
    pub output: PathBuf,
    /// Line of sight (projection) or slice normal.
    #[arg(long, value_enum, default_value = "z")]
    pub axis: Axis,
    /// Draw a cross-section of this array (a dump column, or `rho`) instead of the column density.
    #[arg(long, value_name = "ARRAY")]
    pub slice: Option<String>,
    /// Position of the slice along the axis [code units] (default: the middle of the particles).
    #[arg(long, allow_hyphen_values = true)]
    pub at: Option<f64>,
    /// Pixels across the horizontal axis (the vertical follows the extent's aspect).
    #[arg(long, default_value_t = 400)]
    pub npix: usize,
    /// Region shown: umin umax vmin vmax [code units] (default: a square around all particles'
    /// kernel supports).
    #[arg(long, num_args = 4, value_names = ["UMIN", "UMAX", "VMIN", "VMAX"], allow_hyphen_values = true)]
    pub extent: Option<Vec<f64>>,
    /// SPH kernel of the interpolation.
    #[arg(long, value_enum, default_value = "cubic")]
    pub kernel: KernelArg,
    /// Decades of the log colour scale below the maximum, at most (the scale starts at the
    /// smallest positive pixel if that is nearer).
    #[arg(long, default_value_t = 4.0)]
    pub decades: f64,
    /// Field-direction arrows across the image (0: none).
    #[arg(long, default_value_t = 20)]
    pub arrows: usize,
    /// Also write the pixel values (code units) as CSV, rows from the bottom.
    #[arg(long, value_name = "FILE.csv")]
    pub data: Option<PathBuf>,
    /// Image width [pixels]; the height follows.
    #[arg(long, default_value_t = 900)]
    pub width: u32,
}

/// A kernel and its column integral F(q), tabulated on [0, R] and interpolated linearly.
pub struct ColumnKernel {
    radius: f64,
    cnorm: f64,
    w: fn(f64) -> f64,
    table: Vec<f64>,
    dq: f64,
}

/// Table points of F: linear interpolation error ≤ |F''| Δq²/8 ≈ 1e-7 F(0) at 4000 points.
const TABLE: usize = 4000;

impl ColumnKernel {
    pub fn new(kind: KernelArg) -> ColumnKernel {
        match kind {
            KernelArg::Cubic => Self::of::<CubicM4>(),
            KernelArg::WendlandC4 => Self::of::<WendlandC4>(),
            KernelArg::Quintic => Self::of::<Quintic>(),
        }
    }
    fn of<K: Kernel>() -> ColumnKernel {
        let (r, c) = (K::RADIUS, K::CNORM);
        let dq = r / TABLE as f64;
        let table = (0..=TABLE)
            .map(|i| {
                let q = i as f64 * dq;
                // F(q) = 2 C ∫_0^{√(R²−q²)} w(√(q² + s²)) ds, composite Simpson in s.
                let smax = (r * r - q * q).max(0.0).sqrt();
                2.0 * c * simpson(|s| K::w((q * q + s * s).sqrt()), 0.0, smax, 400)
            })
            .collect();
        ColumnKernel {
            radius: r,
            cnorm: c,
            w: K::w,
            table,
            dq,
        }
    }
    pub fn radius(&self) -> f64 {
        self.radius
    }
    /// F(q), zero for q ≥ R.
    pub fn column(&self, q: f64) -> f64 {
        let x = q / self.dq;
        let i = x as usize;
        if i >= TABLE {
            return 0.0;
        }
        let t = x - i as f64;
        self.table[i] * (1.0 - t) + self.table[i + 1] * t
    }
    /// The normalised 3D kernel C w(q) (W = that / h³).
    pub fn w3(&self, q: f64) -> f64 {
        self.cnorm * (self.w)(q)
    }
}

fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    let n = n + n % 2;
    let h = (b - a) / n as f64;
    let mut s = f(a) + f(b);
    for k in 1..n {
        s += f(a + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

/// The gas particles of a dump, as an interpolation needs them (code units).
pub struct Gas {
    pub pos: Vec<[f64; 3]>,
    pub h: Vec<f64>,
    pub m: Vec<f64>,
    pub rho: Vec<f64>,
    /// Indices into the dump's arrays of the particles kept (h > 0).
    pub keep: Vec<usize>,
}

/// Reads positions, h, masses (massoftype per itype) and ρ = m (h_fact/h)³; particles with h ≤ 0
/// (accreted/inactive in Phantom) are left out, as sarracen does.
pub fn gas(dump: &PhantomDump) -> anyhow::Result<Gas> {
    let col = |tag: &str| -> anyhow::Result<Vec<f64>> {
        dump.array(tag)
            .map(Values::to_f64)
            .ok_or_else(|| anyhow!("the dump has no array `{tag}`"))
    };
    let (x, y, z, h) = (col("x")?, col("y")?, col("z")?, col("h")?);
    let hfact = dump
        .header
        .first("hfact")
        .ok_or_else(|| anyhow!("the dump's header has no `hfact`"))?;
    let massoftype = dump
        .header
        .get(spmhd::io::phantom::Kind::Real, "massoftype");
    if massoftype.is_empty() {
        return Err(anyhow!("the dump's header has no `massoftype`"));
    }
    let itype = dump.array("itype").map(Values::to_f64);
    let mut g = Gas {
        pos: vec![],
        h: vec![],
        m: vec![],
        rho: vec![],
        keep: vec![],
    };
    for i in 0..x.len() {
        if !h[i].is_finite() {
            return Err(anyhow!("particle {i}: h = {} in the dump", h[i]));
        }
        if h[i] <= 0.0 {
            continue;
        }
        let t = itype.as_ref().map_or(1, |t| t[i] as usize);
        let m = *massoftype.get(t.wrapping_sub(1)).ok_or_else(|| {
            anyhow!(
                "particle {i}: itype {t} has no massoftype entry (the header holds {})",
                massoftype.len()
            )
        })?;
        g.pos.push([x[i], y[i], z[i]]);
        g.h.push(h[i]);
        g.m.push(m);
        g.rho.push(m * (hfact / h[i]).powi(3));
        g.keep.push(i);
    }
    if g.pos.is_empty() {
        return Err(anyhow!("the dump has no particle with h > 0"));
    }
    Ok(g)
}

/// A pixel grid over [u0, u1] × [v0, v1]; values row-major from the bottom, `data[j * nx + i]`.
#[derive(Clone, Debug)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    pub lim: [f64; 4],
}

impl Grid {
    fn du(&self) -> f64 {
        (self.lim[1] - self.lim[0]) / self.nx as f64
    }
    fn dv(&self) -> f64 {
        (self.lim[3] - self.lim[2]) / self.ny as f64
    }
    /// Adds `f(r²)` (one value per output grid) to the pixels of rows `rows` whose centres lie
    /// within `reach` of (u, v). `band` holds those rows, pixel-major with `nk` values per pixel.
    #[allow(clippy::too_many_arguments)]
    fn splat(
        &self,
        rows: std::ops::Range<usize>,
        band: &mut [f64],
        nk: usize,
        u: f64,
        v: f64,
        reach: f64,
        f: impl Fn(f64) -> [f64; 4],
    ) {
        let (du, dv) = (self.du(), self.dv());
        let i0 = ((u - reach - self.lim[0]) / du - 0.5).ceil().max(0.0) as usize;
        let i1 = ((u + reach - self.lim[0]) / du - 0.5).floor();
        let j0 = ((v - reach - self.lim[2]) / dv - 0.5)
            .ceil()
            .max(rows.start as f64) as usize;
        let j1 = ((v + reach - self.lim[2]) / dv - 0.5).floor();
        if i1 < 0.0 || j1 < rows.start as f64 {
            return;
        }
        let (i1, j1) = (
            (i1 as usize).min(self.nx - 1),
            (j1 as usize).min(rows.end - 1),
        );
        let reach2 = reach * reach;
        for j in j0..=j1 {
            let dvv = self.lim[2] + (j as f64 + 0.5) * dv - v;
            let row =
                &mut band[(j - rows.start) * self.nx * nk..(j - rows.start + 1) * self.nx * nk];
            for i in i0..=i1 {
                let duu = self.lim[0] + (i as f64 + 0.5) * du - u;
                let r2 = duu * duu + dvv * dvv;
                if r2 >= reach2 {
                    continue;
                }
                let vals = f(r2);
                for (o, val) in row[i * nk..(i + 1) * nk].iter_mut().zip(vals) {
                    *o += val;
                }
            }
        }
    }
}

/// Σ_b weights_k[b] / h_b² F(|r − r_b|/h_b) on the grid, for up to 4 weight arrays (the column
/// density for weights = m).
pub fn project(
    g: &Gas,
    ker: &ColumnKernel,
    axis: Axis,
    grid: &Grid,
    weights: &[&[f64]],
) -> Vec<Vec<f64>> {
    let (a, b, _) = axis.frame();
    let nk = weights.len();
    let reach = |p: usize| Some((g.pos[p][b], ker.radius() * g.h[p]));
    splat_all(grid, g.pos.len(), nk, reach, |rows, band, p| {
        let h = g.h[p];
        let inv_h2 = 1.0 / (h * h);
        let (u, v) = (g.pos[p][a], g.pos[p][b]);
        grid.splat(rows, band, nk, u, v, ker.radius() * h, |r2| {
            let f = ker.column((r2 * inv_h2).sqrt()) * inv_h2;
            let mut v = [0.0; 4];
            for k in 0..nk {
                v[k] = weights[k][p] * f;
            }
            v
        });
    })
}

/// Σ_b weights_k[b] W(r − r_b, h_b) in the plane w = at, for up to 4 weight arrays.
pub fn cross_section(
    g: &Gas,
    ker: &ColumnKernel,
    axis: Axis,
    at: f64,
    grid: &Grid,
    weights: &[&[f64]],
) -> Vec<Vec<f64>> {
    let (a, b, c) = axis.frame();
    let nk = weights.len();
    let r = ker.radius;
    // In-plane reach of particle p: √((R h)² − Δw²), none if the plane misses its support.
    let reach = |p: usize| {
        let dw = g.pos[p][c] - at;
        let reach2 = (r * g.h[p]).powi(2) - dw * dw;
        (reach2 > 0.0).then(|| (g.pos[p][b], reach2.sqrt()))
    };
    splat_all(grid, g.pos.len(), nk, reach, |rows, band, p| {
        let Some((v, reach_p)) = reach(p) else {
            return;
        };
        let h = g.h[p];
        let dw = g.pos[p][c] - at;
        let inv_h = 1.0 / h;
        let inv_h3 = inv_h * inv_h * inv_h;
        grid.splat(rows, band, nk, g.pos[p][a], v, reach_p, |r2| {
            let q = ((r2 + dw * dw).sqrt() * inv_h).min(r);
            let wq = ker.w3(q) * inv_h3;
            let mut v = [0.0; 4];
            for k in 0..nk {
                v[k] = weights[k][p] * wq;
            }
            v
        });
    })
}

/// Sums `add` over all particles into `nk` grids. The image is cut into bands of rows computed
/// in parallel; each band takes the particles that reach it in index order, so every pixel's sum
/// has the same order as a serial loop, and the picture is the same bit for bit whatever the
/// number of threads. `reach(p)` is particle p's (v, reach) for the band test.
fn splat_all(
    grid: &Grid,
    np: usize,
    nk: usize,
    reach: impl Fn(usize) -> Option<(f64, f64)> + Sync,
    add: impl Fn(std::ops::Range<usize>, &mut [f64], usize) + Sync,
) -> Vec<Vec<f64>> {
    let rows_per_band = grid.ny.div_ceil(32).max(1);
    let dv = grid.dv();
    let bands: Vec<Vec<f64>> = (0..grid.ny.div_ceil(rows_per_band))
        .into_par_iter()
        .map(|k| {
            let rows = k * rows_per_band..((k + 1) * rows_per_band).min(grid.ny);
            // The band's pixel centres span [vlo, vhi].
            let vlo = grid.lim[2] + (rows.start as f64 + 0.5) * dv;
            let vhi = grid.lim[2] + (rows.end as f64 - 0.5) * dv;
            let mut band = vec![0.0; rows.len() * grid.nx * nk];
            for p in 0..np {
                if let Some((v, r)) = reach(p) {
                    if v + r >= vlo && v - r <= vhi {
                        add(rows.clone(), &mut band, p);
                    }
                }
            }
            band
        })
        .collect();
    let n = grid.nx * grid.ny;
    let mut out = vec![vec![0.0; n]; nk];
    let mut pix = 0;
    for band in bands {
        for px in band.chunks_exact(nk) {
            for k in 0..nk {
                out[k][pix] = px[k];
            }
            pix += 1;
        }
    }
    out
}

/// What the picture shows.
struct Picture {
    grid: Grid,
    /// Values in code units.
    values: Vec<f64>,
    /// Factor to cgs and the label with its unit.
    to_cgs: f64,
    label: String,
    log: bool,
    /// In-plane field direction per pixel (for the arrows), if the dump has B.
    field: Option<(Vec<f64>, Vec<f64>)>,
    /// Pixels no particle reaches (a slice's kernel-weight sum is zero there), drawn grey.
    empty: Vec<bool>,
    title: String,
}

/// Unit of a Phantom array in cgs and its name (code units for arrays we do not know).
fn unit_of(tag: &str, udist: f64, umass: f64, utime: f64, umagfd: f64) -> (f64, &'static str) {
    match tag {
        "rho" => (umass / udist.powi(3), "g cm⁻³"),
        "x" | "y" | "z" | "h" => (udist, "cm"),
        "vx" | "vy" | "vz" => (udist / utime, "cm s⁻¹"),
        "Bx" | "By" | "Bz" => (umagfd, "G"),
        "eta_{OR}" | "eta_{HE}" | "eta_{AD}" => (udist * udist / utime, "cm² s⁻¹"),
        "pressure" => (umass / (udist * utime * utime), "erg cm⁻³"),
        "ne/n" => (1.0, ""),
        _ => (1.0, "code units"),
    }
}

fn picture(args: &RenderArgs, dump: &PhantomDump) -> anyhow::Result<Picture> {
    let g = gas(dump)?;
    let ker = ColumnKernel::new(args.kernel);
    let (a, b, c) = args.axis.frame();
    let names = ["x", "y", "z"];
    let lim = match &args.extent {
        Some(e) => {
            if !(e[1] > e[0] && e[3] > e[2]) || e.iter().any(|v| !v.is_finite()) {
                return Err(input_error(format!(
                    "--extent {e:?}: needs umin < umax and vmin < vmax, finite"
                )));
            }
            [e[0], e[1], e[2], e[3]]
        }
        None => {
            // Every particle's kernel support.
            let range = |d: usize| {
                g.pos.iter().zip(&g.h).fold(
                    (f64::INFINITY, f64::NEG_INFINITY),
                    |(lo, hi), (p, h)| {
                        let r = ker.radius() * h;
                        (lo.min(p[d] - r), hi.max(p[d] + r))
                    },
                )
            };
            let ((u0, u1), (v0, v1)) = (range(a), range(b));
            let half = 0.5 * (u1 - u0).max(v1 - v0);
            let half = if half > 0.0 { half } else { 1.0 };
            let (uc, vc) = (0.5 * (u0 + u1), 0.5 * (v0 + v1));
            [uc - half, uc + half, vc - half, vc + half]
        }
    };
    if !(2..=8192).contains(&args.npix) {
        return Err(input_error(format!("--npix {}: 2 to 8192", args.npix)));
    }
    let nx = args.npix;
    let ny = ((nx as f64 * (lim[3] - lim[2]) / (lim[1] - lim[0])).round() as usize).max(2);
    let grid = Grid { nx, ny, lim };
    let hd = &dump.header;
    let unit = |t: &str| hd.first(t).unwrap_or(1.0);
    let (udist, umass, utime, umagfd) =
        (unit("udist"), unit("umass"), unit("utime"), unit("umagfd"));
    let bfield: Option<Vec<Vec<f64>>> = ["Bx", "By", "Bz"]
        .iter()
        .map(|t| {
            dump.array(t).map(|v| {
                g.keep
                    .iter()
                    .map(|&i| v.get_f64(i).unwrap_or(0.0))
                    .collect()
            })
        })
        .collect();
    let time = hd.first("time").unwrap_or(0.0);
    let year = 3.15576e7;
    let file = args
        .dump
        .file_name()
        .map_or("dump".into(), |f| f.to_string_lossy().into_owned());
    let tstr = format!("t = {time:.4} (code) = {:.4e} yr", time * utime / year);
    match &args.slice {
        None => {
            let mut w: Vec<&[f64]> = vec![&g.m];
            let mb: Vec<Vec<f64>> = match &bfield {
                Some(bf) => [a, b]
                    .iter()
                    .map(|&d| g.m.iter().zip(&bf[d]).map(|(m, x)| m * x).collect())
                    .collect(),
                None => vec![],
            };
            w.extend(mb.iter().map(|v| v.as_slice()));
            let mut out = project(&g, &ker, args.axis, &grid, &w);
            let values = out.remove(0);
            let field = (out.len() == 2).then(|| (out.remove(0), out.remove(0)));
            let empty = vec![false; values.len()];
            Ok(Picture {
                grid,
                values,
                empty,
                to_cgs: umass / (udist * udist),
                label: "log10 Σ [g cm⁻²]".into(),
                log: true,
                field,
                title: format!("{file}: column density along {}, {tstr}", names[c]),
            })
        }
        Some(tag) => {
            let target: Vec<f64> = if tag == "rho" {
                g.rho.clone()
            } else {
                let v = dump.array(tag).ok_or_else(|| {
                    input_error(format!(
                        "--slice {tag}: the dump has no such array (it has: {})",
                        array_names(dump).join(", ")
                    ))
                })?;
                g.keep
                    .iter()
                    .map(|&i| v.get_f64(i).unwrap_or(f64::NAN))
                    .collect()
            };
            let at = args.at.unwrap_or_else(|| {
                let (lo, hi) = g
                    .pos
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                        (lo.min(p[c]), hi.max(p[c]))
                    });
                0.5 * (lo + hi)
            });
            let vol: Vec<f64> = g.m.iter().zip(&g.rho).map(|(m, r)| m / r).collect();
            let va: Vec<f64> = vol.iter().zip(&target).map(|(v, t)| v * t).collect();
            let mut w: Vec<&[f64]> = vec![&va, &vol];
            let vb: Vec<Vec<f64>> = match &bfield {
                Some(bf) => [a, b]
                    .iter()
                    .map(|&d| vol.iter().zip(&bf[d]).map(|(v, x)| v * x).collect())
                    .collect(),
                None => vec![],
            };
            w.extend(vb.iter().map(|v| v.as_slice()));
            let mut out = cross_section(&g, &ker, args.axis, at, &grid, &w);
            let norm = out.remove(1);
            let divide = |v: Vec<f64>| -> Vec<f64> {
                v.iter()
                    .zip(&norm)
                    .map(|(x, n)| if *n > 0.0 { x / n } else { 0.0 })
                    .collect()
            };
            let values = divide(out.remove(0));
            let empty = norm.iter().map(|n| *n <= 0.0).collect();
            let field = (out.len() == 2).then(|| (divide(out.remove(0)), divide(out.remove(0))));
            let (to_cgs, u) = unit_of(tag, udist, umass, utime, umagfd);
            let log = target.iter().all(|v| *v > 0.0);
            let label = match (log, u.is_empty()) {
                (true, true) => format!("log10 {tag}"),
                (true, false) => format!("log10 {tag} [{u}]"),
                (false, true) => tag.to_string(),
                (false, false) => format!("{tag} [{u}]"),
            };
            Ok(Picture {
                grid,
                values,
                empty,
                to_cgs,
                label,
                log,
                field,
                title: format!("{file}: {tag} at {} = {at:.4}, {tstr}", names[c]),
            })
        }
    }
}

fn array_names(dump: &PhantomDump) -> Vec<String> {
    let mut v: Vec<String> = vec!["rho".into()];
    for (k, b) in dump.blocks.iter().enumerate() {
        if k % 4 != 1 {
            v.extend(b.arrays().iter().map(|a| a.tag.clone()));
        }
    }
    v
}

fn write_csv(path: &Path, pic: &Picture, what: &str) -> anyhow::Result<()> {
    let mut s = String::new();
    let [u0, u1, v0, v1] = pic.grid.lim;
    s.push_str(&format!(
        "# {what} in code units; {} columns over u = [{u0}, {u1}], {} rows over v = [{v0}, {v1}], first row at the bottom, pixel centres\n",
        pic.grid.nx, pic.grid.ny
    ));
    for j in 0..pic.grid.ny {
        let row: Vec<String> = (0..pic.grid.nx)
            .map(|i| format!("{:e}", pic.values[j * pic.grid.nx + i]))
            .collect();
        s.push_str(&row.join(","));
        s.push('\n');
    }
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(s.as_bytes()))
        .with_context(|| format!("cannot write {}", path.display()))
}

struct Render<'a> {
    pic: &'a Picture,
    axis_names: (&'a str, &'a str),
    udist: f64,
    arrows: usize,
    decades: f64,
}

impl Drawing for Render<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        draw(
            root,
            self.pic,
            self.axis_names,
            self.udist,
            self.arrows,
            self.decades,
        )
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    pic: &Picture,
    axis_names: (&str, &str),
    udist: f64,
    arrows: usize,
    decades: f64,
) -> anyhow::Result<()> {
    let g = &pic.grid;
    // Displayed values: log10 of cgs (floored `decades` below the maximum) or linear cgs.
    let shown: Vec<f64> = pic.values.iter().map(|v| v * pic.to_cgs).collect();
    let (lo, hi, shown) = if pic.log {
        let max = shown.iter().copied().fold(0.0f64, f64::max);
        if max <= 0.0 {
            return Err(anyhow!(
                "nothing to show: every pixel is zero in this extent"
            ));
        }
        // From the smallest positive pixel shown, at most `decades` below the maximum, and at
        // least 0.1 dex wide.
        let min = shown
            .iter()
            .zip(&pic.empty)
            .filter(|(v, e)| **v > 0.0 && !**e)
            .map(|(v, _)| *v)
            .fold(max, f64::min);
        let hi = max.log10();
        let lo = min.log10().max(hi - decades).min(hi - 0.1);
        let s: Vec<f64> = shown
            .iter()
            .map(|&v| if v > 0.0 { v.log10().max(lo) } else { lo })
            .collect();
        (lo, hi, s)
    } else {
        let (mut lo, mut hi) = shown
            .iter()
            .zip(&pic.empty)
            .filter(|(v, e)| v.is_finite() && !**e)
            .map(|(v, _)| v)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo <= 0.0 {
            (lo, hi) = (
                lo - 0.5 * lo.abs().max(1e-300),
                hi + 0.5 * hi.abs().max(1e-300),
            );
        }
        (lo, hi, shown)
    };
    let (w, _) = root.dim_in_pixel();
    let (title_area, body) = root.split_vertically(36);
    title_area
        .titled(&pic.title, ("sans-serif", 16))
        .map_err(draw_err)?;
    let (plot_area, bar_area) = body.split_horizontally(w - 130);
    let [u0, u1, v0, v1] = g.lim;
    let mut chart = ChartBuilder::on(&plot_area)
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(u0..u1, v0..v1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("{} [{udist:.3e} cm]", axis_names.0))
        .y_desc(format!("{} [{udist:.3e} cm]", axis_names.1))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(draw_err)?;
    let (du, dv) = (g.du(), g.dv());
    chart
        .draw_series((0..g.ny).flat_map(|j| {
            let shown = &shown;
            (0..g.nx).map(move |i| {
                let k = j * g.nx + i;
                let c = if pic.empty[k] {
                    RGBColor(200, 200, 200)
                } else {
                    ViridisRGB::get_color_normalized(shown[k], lo, hi)
                };
                let (x, y) = (u0 + i as f64 * du, v0 + j as f64 * dv);
                Rectangle::new([(x, y), (x + du, y + dv)], c.filled())
            })
        }))
        .map_err(draw_err)?;
    if let (Some((bu, bv)), true) = (&pic.field, arrows > 0) {
        // Arrows of fixed length along the in-plane field, where the picture has signal.
        let step = (g.nx / arrows).max(1);
        let len = 0.4 * step as f64 * du;
        let mut paths = Vec::new();
        for j in (step / 2..g.ny).step_by(step) {
            for i in (step / 2..g.nx).step_by(step) {
                let k = j * g.nx + i;
                let (x, y) = (bu[k], bv[k]);
                let norm = x.hypot(y);
                let signal = if pic.log {
                    shown[k] > lo
                } else {
                    pic.values[k] != 0.0
                };
                if !(norm > 0.0 && norm.is_finite() && signal) {
                    continue;
                }
                let (ex, ey) = (x / norm * len, y / norm * len);
                let (cx, cy) = (u0 + (i as f64 + 0.5) * du, v0 + (j as f64 + 0.5) * dv);
                let tip = (cx + ex, cy + ey);
                let tail = (cx - ex, cy - ey);
                // Head: two strokes at ±30° back from the tip, 40 % of the half-length.
                let head = |s: f64| {
                    let (c30, s30) = (0.866, 0.5 * s);
                    let (hx, hy) = (-ex * 0.4, -ey * 0.4);
                    (tip.0 + c30 * hx - s30 * hy, tip.1 + s30 * hx + c30 * hy)
                };
                paths.push(vec![tail, tip]);
                paths.push(vec![head(1.0), tip, head(-1.0)]);
            }
        }
        chart
            .draw_series(
                paths
                    .into_iter()
                    .map(|p| PathElement::new(p, WHITE.mix(0.85).stroke_width(1))),
            )
            .map_err(draw_err)?;
    }
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(10)
        .margin_bottom(55)
        .margin_right(8)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(draw_err)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(pic.label.as_str())
        .y_label_formatter(&|v| {
            if pic.log {
                format!("{v:.1}")
            } else {
                format!("{v:.1e}")
            }
        })
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .draw()
        .map_err(draw_err)?;
    figure::viridis_bar(&mut bar, lo, hi, 120)?;
    Ok(())
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    figure::is_svg(&args.output)?;
    if !(args.decades > 0.0 && args.decades.is_finite()) {
        return Err(input_error(format!(
            "--decades {}: must be positive",
            args.decades
        )));
    }
    if args.width < 300 {
        return Err(input_error(format!("--width {}: at least 300", args.width)));
    }
    let dump = PhantomDump::read(&args.dump)
        .map_err(|e| input_error(format!("{}: {e}", args.dump.display())))?;
    let pic = picture(&args, &dump)?;
    if let Some(path) = &args.data {
        let what = args
            .slice
            .as_deref()
            .map_or("column density".to_string(), |s| format!("slice of {s}"));
        write_csv(path, &pic, &what)?;
    }
    let (a, b, _) = args.axis.frame();
    let names = ["x", "y", "z"];
    let udist = dump.header.first("udist").unwrap_or(1.0);
    // Plot area square-ish to the grid's aspect: width − colour bar, plus title and axis labels.
    let w = args.width;
    let img_w = (w - 130 - 90) as f64;
    let h = (img_w * pic.grid.ny as f64 / pic.grid.nx as f64) as u32 + 36 + 65;
    let fig = Render {
        pic: &pic,
        axis_names: (names[a], names[b]),
        udist,
        arrows: args.arrows,
        decades: args.decades,
    };
    figure::save(&args.output, (w, h), &fig)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫_0^R F(q) 2πq dq = 1 for each kernel (the projection keeps each particle's mass), and the
    /// cubic's F(0) = 2/π ∫_0^2 w = 2/π × 3/4 = 3/(2π) analytically.
    #[test]
    fn column_kernel_is_normalised() {
        for kind in [KernelArg::Cubic, KernelArg::WendlandC4, KernelArg::Quintic] {
            let k = ColumnKernel::new(kind);
            let total = simpson(
                |q| k.column(q) * 2.0 * std::f64::consts::PI * q,
                0.0,
                k.radius(),
                20000,
            );
            println!("{kind:?}: ∫F 2πq dq = {total:.10}");
            // Simpson in s (400 intervals) per table point and in q (20 000) over a piecewise
            // polynomial with kinks: errors ~1e-7; 1e-6 leaves room and would catch a wrong C_norm.
            assert!((total - 1.0).abs() < 1e-6, "{kind:?}: {total}");
        }
        let k = ColumnKernel::new(KernelArg::Cubic);
        let f0 = 1.5 / std::f64::consts::PI;
        println!("cubic F(0) = {:.10}, analytic {f0:.10}", k.column(0.0));
        assert!((k.column(0.0) / f0 - 1.0).abs() < 1e-8);
        assert_eq!(k.column(2.0), 0.0);
    }

    /// Masses per Phantom type (itype, massoftype) and ρ = m (h_fact/h)³ with the dump's real*4 h;
    /// an h ≤ 0 particle (inactive in Phantom) is left out.
    #[test]
    fn gas_takes_masses_by_type() {
        use spmhd::io::phantom::{GasDump, GasSlices, RunValues};
        let x = [[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        let h = [0.5, 0.25, 0.5];
        let m = [1.0, 2.0, 1.0];
        let itype = [1i8, 3, 1];
        let slices = GasSlices {
            x: &x,
            v: &x,
            h: &h,
            mass: &m,
            itype: Some(&itype),
            pressure: None,
            alpha: None,
            divv: None,
            mhd: None,
            sinks: None,
            extra: &[],
        };
        let run = RunValues {
            hfact: 1.2,
            ..RunValues::default()
        };
        let mut dump = GasDump::build(&run, &slices).unwrap();
        let g = gas(&dump).unwrap();
        assert_eq!(g.m, vec![1.0, 2.0, 1.0]);
        assert!((g.rho[1] / (2.0 * (1.2f64 / 0.25).powi(3)) - 1.0).abs() < 1e-15);
        // Deactivate particle 0 as Phantom does (h < 0).
        let mut b = spmhd::io::phantom::Block::new(3);
        for a in dump.blocks[0].arrays() {
            let v = match (&a.tag[..], &a.values) {
                ("h", Values::Real4(v)) => Values::Real4(vec![-v[0], v[1], v[2]]),
                (_, v) => v.clone(),
            };
            b.push(&a.tag, v).unwrap();
        }
        dump.blocks[0] = b;
        let g = gas(&dump).unwrap();
        assert_eq!(g.keep, vec![1, 2]);
        assert_eq!(g.m, vec![2.0, 1.0]);
    }

    /// A uniform sphere (ρ0 = 1, R = 1) of particles on a cubic lattice (spacing dx, h = h_fact dx)
    /// projected along z: Σ(r) against 2ρ0 √(R² − r²) away from the surface. Each particle carries
    /// ρ0 × the volume of its lattice cell inside the sphere (sub-sampled 8³ per cell), so that the
    /// set has the sphere's mass distribution to O(dx²) rather than a staircase surface.
    #[test]
    fn projected_uniform_sphere_matches_the_analytic_column() {
        let n_across = 30; // lattice cells across the diameter
        let dx = 2.0 / n_across as f64;
        let hfact = 1.2;
        let mut g = Gas {
            pos: vec![],
            h: vec![],
            m: vec![],
            rho: vec![],
            keep: vec![],
        };
        let half = n_across / 2;
        let sub = 8;
        for i in -half..half {
            for j in -half..half {
                for k in -half..half {
                    let c = [i, j, k].map(|l| (l as f64 + 0.5) * dx);
                    let mut inside = 0;
                    for s in 0..sub * sub * sub {
                        let o = [s % sub, (s / sub) % sub, s / (sub * sub)]
                            .map(|l| ((l as f64 + 0.5) / sub as f64 - 0.5) * dx);
                        let r2: f64 = (0..3).map(|d| (c[d] + o[d]).powi(2)).sum();
                        inside += (r2 < 1.0) as usize;
                    }
                    if inside > 0 {
                        g.pos.push(c);
                        g.h.push(hfact * dx);
                        g.m.push(dx * dx * dx * inside as f64 / (sub * sub * sub) as f64);
                        g.rho.push(1.0);
                    }
                }
            }
        }
        let n = g.pos.len();
        let grid = Grid {
            nx: 101,
            ny: 101,
            lim: [-1.2, 1.2, -1.2, 1.2],
        };
        let ker = ColumnKernel::new(KernelArg::Cubic);
        let sigma = project(&g, &ker, Axis::Z, &grid, &[&g.m]).remove(0);
        // Mass in the image against the particles' (all lie well inside the extent).
        let pix = grid.du() * grid.dv();
        let mass_img: f64 = sigma.iter().sum::<f64>() * pix;
        let mass: f64 = g.m.iter().sum();
        let rel_mass = (mass_img / mass - 1.0).abs();
        // Radial comparison for r < R − 2h, pixel by pixel and in annuli of width 0.04. SPH smooths
        // the column with the projected kernel, whose second moment is ⟨r⊥²⟩ = ∫F q² 2πq dq h²
        // (0.6 h² for the cubic); to second order Σ_SPH = Σ + ⟨r⊥²⟩/4 ∇²Σ, with
        // ∇²Σ/Σ = −(2R² − r²)/(R² − r²)² for Σ = 2√(R² − r²): −0.2 % at the centre, −1.4 % at
        // r = R − 2h. Both the plain and the smoothing-corrected profiles are checked.
        let m2 = simpson(
            |q| ker.column(q) * q * q * 2.0 * std::f64::consts::PI * q,
            0.0,
            ker.radius(),
            20000,
        ) * (hfact * dx).powi(2);
        let rmax = 1.0 - 2.0 * hfact * dx;
        let nbin = (rmax / 0.04) as usize;
        // (Σ, analytic, smoothed analytic) summed per annulus.
        let mut bins = vec![(0.0, 0.0, 0.0); nbin];
        let (mut worst, mut worst_c) = (0.0f64, 0.0f64);
        for j in 0..grid.ny {
            for i in 0..grid.nx {
                let u = grid.lim[0] + (i as f64 + 0.5) * grid.du();
                let v = grid.lim[2] + (j as f64 + 0.5) * grid.dv();
                let r2 = u * u + v * v;
                if r2 < rmax * rmax {
                    let exact = 2.0 * (1.0 - r2).sqrt();
                    let smoothed = exact * (1.0 - m2 / 4.0 * (2.0 - r2) / (1.0 - r2).powi(2));
                    let s = sigma[j * grid.nx + i];
                    worst = worst.max((s / exact - 1.0).abs());
                    worst_c = worst_c.max((s / smoothed - 1.0).abs());
                    let b = ((r2.sqrt() / 0.04) as usize).min(nbin - 1);
                    bins[b].0 += s;
                    bins[b].1 += exact;
                    bins[b].2 += smoothed;
                }
            }
        }
        let worst_of =
            |f: fn(&(f64, f64, f64)) -> f64| bins.iter().map(|b| f(b).abs()).fold(0.0f64, f64::max);
        let worst_annulus = worst_of(|b| b.0 / b.1 - 1.0);
        let worst_annulus_c = worst_of(|b| b.0 / b.2 - 1.0);
        println!(
            "{n} particles, ⟨r⊥²⟩ = {:.4} h²: image mass / particle mass − 1 = {rel_mass:.2e}; for \
             r < {rmax:.3}, Σ against 2√(R²−r²): max rel. error per pixel {worst:.3e}, per annulus \
             {worst_annulus:.3e}; against the smoothed profile: per pixel {worst_c:.3e}, per annulus \
             {worst_annulus_c:.3e}",
            m2 / (hfact * dx).powi(2)
        );
        // The image sums pixel-centre samples of a profile smooth on the 2h = 0.16 scale with
        // 0.024-wide pixels: the mass integral is exact to ≪ 1e-3.
        assert!(rel_mass < 1e-3, "{rel_mass}");
        // Against the bare analytic column: within the second-order smoothing term (1.4 % at the
        // edge of the compared region) plus 0.5 % for the lattice and higher orders.
        assert!(worst_annulus < 0.019, "{worst_annulus}");
        // Against the smoothed profile: what is left is the cubic lattice's own interpolation error
        // and the O(h⁴) term; 0.5 % per annulus, 1 % per pixel (a pixel sees the lattice's
        // pattern, an annulus averages it).
        assert!(worst_annulus_c < 0.005, "{worst_annulus_c}");
        assert!(worst_c < 0.01, "{worst_c}");
        assert!(worst < 0.025, "{worst}");
    }
}
