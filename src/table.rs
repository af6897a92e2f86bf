//! `nimhd table`: the non-ideal MHD coefficients, conductivities and ionisation over a list of points
//! (`--points IN.csv`), a log-spaced grid (`--rho`, `--temp`, `--bfield`, `--zeta`), T and B as laws of ρ,
//! or a preset named after NICIL's example driver. The default (no options) is the `baro` preset.
//!
//! Rows are independent (cold start, state zeroed) and computed in parallel, unless `--warm` carries the
//! ionisation state from row to row in order, sequentially. A row the library rejects (ρ ≤ 0, T < 0, NaN, …)
//! is written with its inputs and its message in `error`, every other column empty; the run goes on.
use crate::common::{build, fmt_f64, input_error, load_config};
use crate::laws::{BLaw, LogGrid, TempLaw};
use anyhow::Context;
use clap::{Args, ValueEnum};
use nicil::constants::ion;
use nicil::{Diagnostics, Nicil, Output};
use rayon::prelude::*;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

/// Column catalogue: name, unit, meaning. Grain columns stand for one column per bin j = 1..na.
pub const COLUMN_DOC: &[(&str, &str, &str)] = &[
    ("rho_cgs", "g cm^-3", "total density (gas + dust), input"),
    ("T_K", "K", "temperature, input"),
    ("B_G", "G", "magnetic field strength |B|, input"),
    ("eta_ohm", "cm^2 s^-1", "Ohmic resistivity eta_OR"),
    ("eta_hall", "cm^2 s^-1", "Hall coefficient eta_HE (signed, sign of sigma_H)"),
    ("eta_ambi", "cm^2 s^-1", "ambipolar diffusion coefficient eta_AD"),
    ("sigma_O", "s^-1", "Ohmic conductivity"),
    ("sigma_H", "s^-1", "Hall conductivity (signed)"),
    ("sigma_P", "s^-1", "Pedersen conductivity"),
    ("rho_n", "g cm^-3", "neutral mass density rho_gas - sum(ion + electron mass densities); 0 when fully ionised"),
    ("n_gas", "cm^-3", "rho_gas/(mu_cold m_p), rho_gas = (1 - fdg) rho"),
    ("n_H2", "cm^-3", "neutral H2 after dissociation and thermal ionisation"),
    ("n_H", "cm^-3", "neutral atomic H after dissociation and thermal ionisation"),
    ("n_e", "cm^-3", "electron density, total (cosmic-ray network + thermal)"),
    ("n_e_thermal", "cm^-3", "electrons from thermal (Saha) ionisation"),
    ("n_e_CR", "cm^-3", "electrons of the cosmic-ray network"),
    ("n_H3p", "cm^-3", "H3+ (cosmic-ray network + thermal, as the next nine)"),
    ("n_HCOp", "cm^-3", "HCO+"),
    ("n_O2p", "cm^-3", "O2+"),
    ("n_Hp", "cm^-3", "H+"),
    ("n_Hep", "cm^-3", "He+"),
    ("n_Cp", "cm^-3", "C+"),
    ("n_Op", "cm^-3", "O+"),
    ("n_Sip", "cm^-3", "Si+"),
    ("n_Sp", "cm^-3", "S+"),
    ("n_Mgp", "cm^-3", "Mg+"),
    ("n_H2p", "cm^-3", "H2+ (thermal only, as the next two)"),
    ("n_Kp", "cm^-3", "K+"),
    ("n_Nap", "cm^-3", "Na+"),
    ("n_gpos_j", "cm^-3", "grains of bin j = 1..na with charge +1"),
    ("n_gneu_j", "cm^-3", "neutral grains of bin j (bin total after evaporation - n_gpos_j - n_gneg_j)"),
    ("n_gneg_j", "cm^-3", "grains of bin j with charge -1"),
    ("Zbar_grain", "e", "mean grain charge (sum n_G+ - sum n_G-)/sum n_G; 0 without grains"),
    ("zeta", "s^-1", "cosmic-ray ionisation rate used"),
    ("itry", "-", "initial guess the network converged from: -1 incoming state, k >= 0 k-th fallback, 262 none"),
    ("converged", "0/1", "1 unless the cosmic-ray network found no solution (then thermal ionisation only)"),
    ("error", "text", "why the row was rejected; empty when fine"),
    ("mu_n", "m_p", "neutral mean molecular mass (only with --columns)"),
    ("kappa_hall", "-", "condition number of sigma_H; eta_hall is good to ~2.2e-16 kappa_hall (only with --columns)"),
    ("fully_ionised", "0/1", "1 if rho_n <= 0 (eta = sigma = 0) (only with --columns)"),
    ("iterations", "-", "Newton iterations spent in the cosmic-ray network (only with --columns)"),
    ("warnings", "text", "NICIL warnings raised in the call, ';'-separated (only with --columns)"),
];

/// The presets of NICIL's example driver (ranges in `nimhd table --help`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// rho = 1e-22..1 g/cm^3 (221 points, 0.1 dex), T = 30 K, B = B_P(rho)
    Vsrho,
    /// rho = 1e-13 g/cm^3, T = 10..10^5.3 K (87 points, 0.05 dex), B = B_P(1e-13)
    #[value(name = "vsT")]
    VsT,
    /// rho = 1e-22..1 g/cm^3 (221 points, 0.1 dex), T = T_M(rho), B = B_U(rho)
    Baro,
    /// rho = 1e-22..1 (89 points, 0.25 dex) x T = 10..1e5 K (33 points, 0.125 dex), B = B_P(rho)
    Phase,
    /// rho = 1e-22..1 (89 points) x B = 1e-7..10 G (33 points, 0.25 dex), T = T_M(rho)
    #[value(name = "phaseB")]
    PhaseB,
    /// T = 10..1e5 K (33 points) x B = 1e-7..10 G (33 points) at rho = 1e-13 g/cm^3
    #[value(name = "phaseT")]
    PhaseT,
    /// zeta_cgs = 1e-20..1e-12 s^-1 (33 points, 0.25 dex) at rho = 1e-13, T = 30 K, B = B_P(1e-13)
    Zeta,
}

const PRESET_HELP: &str = "\
Points (every axis log-spaced, both ends included; a product is rho outermost, then T, B, zeta):
  (none)      the `baro` preset
  vsrho       rho = 1e-22..1 g cm^-3 (221 points, 0.1 dex), T = 30 K, B = B_P(rho)
  vsT         rho = 1e-13 g cm^-3, T = 10..10^5.3 K (87 points, 0.05 dex), B = B_P(1e-13) = 1.2588e-2 G
  baro        rho = 1e-22..1 g cm^-3 (221 points, 0.1 dex), T = T_M(rho), B = B_U(rho)
  phase       rho = 1e-22..1 (89 points, 0.25 dex) x T = 10..1e5 K (33 points, 0.125 dex), B = B_P(rho)
  phaseB      rho = 1e-22..1 (89 points) x B = 1e-7..10 G (33 points, 0.25 dex), T = T_M(rho)
  phaseT      T = 10..1e5 K (33 points) x B = 1e-7..10 G (33 points) at rho = 1e-13 g cm^-3
  zeta        zeta_cgs = 1e-20..1e-12 s^-1 (33 points, 0.25 dex) at rho = 1e-13, T = 30 K, B = B_P(1e-13)
Options --rho, --temp/--temp-law, --bfield/--bfield-law and --zeta replace that axis of the preset.

Laws (n = rho/(mu0 m_p), mu0 = 2.38095236, m_p = 1.67262158e-24 g, as NICIL's example driver):
  wardle-ng   B_P = 1e-3 (n/1e6)^0.5 G for n < 1e6 cm^-3, else 1e-3 (n/1e6)^0.25 G
  sqrt-n      B_U = 1.43e-7 sqrt(n) G
  barotropic  T_M = 10 K sqrt(1 + (n/1e11)^0.8) (1 + n/1e16)^-0.3 (1 + n/1e21)^0.56667

Rows: without --warm every row starts cold (state zeroed) and rows run in parallel; with --warm the
ionisation state carries from row to row in output order, sequentially. A rejected row (rho <= 0, T < 0,
B < 0, NaN or infinite input) keeps its inputs, has its message in `error` and every other column empty.
Exit status: 0 on success (even with rejected rows), 2 for unusable arguments, configuration or points
files, 1 if the output cannot be written. A file output is written to a temporary file and renamed.

Column groups for --columns: default (the columns below up to `error`), all (default + extras), inputs,
eta, sigma, electrons, ions, grains (n_gpos_j, n_gneu_j, n_gneg_j for every bin), or any column name.";

/// The presets and laws part of the help (shared with `nimhd plot`).
pub fn presets_help() -> String {
    PRESET_HELP[..PRESET_HELP.find("\n\nRows:").unwrap_or(PRESET_HELP.len())].to_string()
}

fn long_help() -> String {
    let mut s = String::from(PRESET_HELP);
    s.push_str("\n\nColumns (default order; floats in shortest round-trip form):\n");
    for (name, unit, what) in COLUMN_DOC {
        s.push_str(&format!("  {name:<20} [{unit}]  {what}\n"));
    }
    s
}

/// The grid options shared by `table` and `plot`: a preset and the axes or laws that replace its axes.
#[derive(Args, Debug, Clone, Default)]
pub struct GridArgs {
    /// Named set of points (see below); the grid and law options override its axes.
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Density axis [g cm^-3], log-spaced MIN:MAX:N (both ends included) or one VALUE.
    #[arg(long, value_name = "MIN:MAX:N")]
    pub rho: Option<LogGrid>,
    /// Temperature axis [K], MIN:MAX:N or VALUE.
    #[arg(long, value_name = "MIN:MAX:N", conflicts_with = "temp_law")]
    pub temp: Option<LogGrid>,
    /// Temperature as a law of rho: barotropic (T_M) or const:VALUE [K]. Default: barotropic.
    #[arg(long, value_name = "LAW")]
    pub temp_law: Option<TempLaw>,
    /// Field-strength axis [G], MIN:MAX:N or VALUE.
    #[arg(long, value_name = "MIN:MAX:N", conflicts_with = "bfield_law")]
    pub bfield: Option<LogGrid>,
    /// Field as a law of rho: wardle-ng (B_P), sqrt-n (B_U) or const:VALUE [G]. Default: wardle-ng.
    #[arg(long, value_name = "LAW")]
    pub bfield_law: Option<BLaw>,
    /// Cosmic-ray ionisation rate axis [s^-1] (replaces the configuration's zeta_cgs per row).
    #[arg(long, value_name = "MIN:MAX:N")]
    pub zeta: Option<LogGrid>,
}

impl GridArgs {
    /// The scene these options describe (the `baro` preset if none is given).
    pub fn scene(&self) -> anyhow::Result<Scene> {
        Scene::from_options(
            self.preset,
            self.rho,
            self.temp,
            self.temp_law,
            self.bfield,
            self.bfield_law,
            self.zeta,
        )
    }
}

#[derive(Args, Debug)]
#[command(after_long_help = long_help())]
pub struct TableArgs {
    /// CSV of points with header columns rho_cgs, T_K, B_G (other columns ignored).
    #[arg(long, value_name = "IN.csv", conflicts_with_all = ["preset", "rho", "temp", "temp_law", "bfield", "bfield_law", "zeta"])]
    pub points: Option<PathBuf>,
    /// Output CSV file; `-` (the default) is standard output.
    #[arg(short = 'o', long, value_name = "OUT.csv", default_value = "-")]
    pub output: String,
    /// NICIL parameters: a flat TOML table of NICIL's names (e.g. `na = 10`, `zeta_cgs = 1e-16`).
    #[arg(short, long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Carry the ionisation state from row to row (sequential); default: every row cold, in parallel.
    #[arg(long)]
    pub warm: bool,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Comma-separated columns or groups to write, in this order (default: `default`).
    #[arg(long, value_delimiter = ',', value_name = "A,B,...")]
    pub columns: Option<Vec<String>>,
    /// Worker threads for cold rows (default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Table mode (`--table`): η from a `nicil::Table` over the rows' range, with nodes every DEX in
    /// log ρ and DEX/2 in log T (DEX/32 above 400 K); without DEX the default resolution, 0.1 dex
    /// (within 1e-3 of the truth tables; error and cost in BENCHMARKS.md). Rows are then independent
    /// of `--warm`; in rows from the table (itry = -3) the columns it does not hold (ρ_n, n_H2, n_H,
    /// n_e_thermal, n_e_CR, ζ, μ_n, fully_ionised, iterations, warnings) are empty; rows outside it are solved.
    #[arg(long, visible_alias = "table", value_name = "DEX", num_args = 0..=1,
          default_missing_value = "0.1", conflicts_with = "warm")]
    pub interp: Option<f64>,
    /// With `--table`: also write the table (TOML) to this file.
    #[arg(
        long,
        visible_alias = "table-save",
        value_name = "FILE.toml",
        requires = "interp"
    )]
    pub interp_save: Option<PathBuf>,
    /// Table mode from a table saved with `--table-save` (its own configuration is used).
    #[arg(long, visible_alias = "table-load", value_name = "FILE.toml", conflicts_with_all = ["interp", "warm", "config", "zeta"])]
    pub interp_load: Option<PathBuf>,
    /// No summary line on standard error.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Temperature of a scene: an axis of its own or a law of ρ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TempSpec {
    Grid(LogGrid),
    Law(TempLaw),
}

/// Field strength of a scene: an axis of its own or a law of ρ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BSpec {
    Grid(LogGrid),
    Law(BLaw),
}

/// The points of a table: the product of the ρ axis, the T axis (or law), the B axis (or law) and the
/// optional ζ axis, ρ outermost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    pub rho: LogGrid,
    pub temp: TempSpec,
    pub b: BSpec,
    pub zeta: Option<LogGrid>,
}

const RHO_SWEEP: LogGrid = LogGrid::new(1e-22, 1.0, 221);
const T_AXIS: LogGrid = LogGrid::new(10.0, 1e5, 33);
const B_AXIS: LogGrid = LogGrid::new(1e-7, 10.0, 33);

impl Preset {
    pub fn scene(self) -> Scene {
        let rho13 = LogGrid::single(1e-13);
        match self {
            Preset::Vsrho => Scene {
                rho: RHO_SWEEP,
                temp: TempSpec::Law(TempLaw::Const(30.0)),
                b: BSpec::Law(BLaw::WardleNg),
                zeta: None,
            },
            Preset::VsT => Scene {
                rho: rho13,
                temp: TempSpec::Grid(LogGrid::new(10.0, 10f64.powf(5.3), 87)),
                b: BSpec::Law(BLaw::WardleNg),
                zeta: None,
            },
            Preset::Baro => Scene {
                rho: RHO_SWEEP,
                temp: TempSpec::Law(TempLaw::Barotropic),
                b: BSpec::Law(BLaw::SqrtN),
                zeta: None,
            },
            Preset::Phase => Scene {
                rho: LogGrid::new(1e-22, 1.0, 89),
                temp: TempSpec::Grid(T_AXIS),
                b: BSpec::Law(BLaw::WardleNg),
                zeta: None,
            },
            Preset::PhaseB => Scene {
                rho: LogGrid::new(1e-22, 1.0, 89),
                temp: TempSpec::Law(TempLaw::Barotropic),
                b: BSpec::Grid(B_AXIS),
                zeta: None,
            },
            Preset::PhaseT => Scene {
                rho: rho13,
                temp: TempSpec::Grid(T_AXIS),
                b: BSpec::Grid(B_AXIS),
                zeta: None,
            },
            Preset::Zeta => Scene {
                rho: rho13,
                temp: TempSpec::Law(TempLaw::Const(30.0)),
                b: BSpec::Law(BLaw::WardleNg),
                zeta: Some(LogGrid::new(1e-20, 1e-12, 33)),
            },
        }
    }
}

impl Scene {
    /// The scene of the grid options: `preset` (or `baro` if nothing is given), with every axis the options
    /// name replaced. Without a preset, unset T and B default to the barotropic and Wardle–Ng laws.
    pub fn from_options(
        preset: Option<Preset>,
        rho: Option<LogGrid>,
        temp: Option<LogGrid>,
        temp_law: Option<TempLaw>,
        bfield: Option<LogGrid>,
        bfield_law: Option<BLaw>,
        zeta: Option<LogGrid>,
    ) -> anyhow::Result<Scene> {
        let any_axis = rho.is_some()
            || temp.is_some()
            || temp_law.is_some()
            || bfield.is_some()
            || bfield_law.is_some()
            || zeta.is_some();
        let mut scene = match (preset, any_axis) {
            (Some(p), _) => p.scene(),
            (None, false) => Preset::Baro.scene(),
            (None, true) => Scene {
                rho: rho.ok_or_else(|| {
                    input_error(
                        "--rho is needed (MIN:MAX:N or VALUE) unless --preset or --points is given",
                    )
                })?,
                temp: TempSpec::Law(TempLaw::Barotropic),
                b: BSpec::Law(BLaw::WardleNg),
                zeta: None,
            },
        };
        if let Some(r) = rho {
            scene.rho = r;
        }
        if let Some(t) = temp {
            scene.temp = TempSpec::Grid(t);
        }
        if let Some(l) = temp_law {
            scene.temp = TempSpec::Law(l);
        }
        if let Some(b) = bfield {
            scene.b = BSpec::Grid(b);
        }
        if let Some(l) = bfield_law {
            scene.b = BSpec::Law(l);
        }
        if zeta.is_some() {
            scene.zeta = zeta;
        }
        Ok(scene)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        let t = match self.temp {
            TempSpec::Grid(g) => g.n,
            TempSpec::Law(_) => 1,
        };
        let b = match self.b {
            BSpec::Grid(g) => g.n,
            BSpec::Law(_) => 1,
        };
        self.rho.n * t * b * self.zeta.map_or(1, |z| z.n)
    }

    /// The ζ values of the scene, if it has a ζ axis.
    pub fn zeta_values(&self) -> Option<Vec<f64>> {
        self.zeta.map(|z| z.values())
    }

    /// The points, ρ outermost, then T, B and the index into [`Scene::zeta_values`] (0 without a ζ axis).
    pub fn points(&self) -> Vec<Point> {
        let nz = self.zeta.map_or(1, |z| z.n);
        let mut out = Vec::with_capacity(self.len());
        for rho in self.rho.values() {
            let ts = match self.temp {
                TempSpec::Grid(g) => g.values(),
                TempSpec::Law(l) => vec![l.eval(rho)],
            };
            let bs = match self.b {
                BSpec::Grid(g) => g.values(),
                BSpec::Law(l) => vec![l.eval(rho)],
            };
            for &t in &ts {
                for &b in &bs {
                    for model in 0..nz {
                        out.push(Point { rho, t, b, model });
                    }
                }
            }
        }
        out
    }
}

/// One input point; `model` picks the library object (one per ζ value).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub rho: f64,
    pub t: f64,
    pub b: f64,
    pub model: usize,
}

/// Reads `rho_cgs, T_K, B_G` from a CSV by header name (other columns ignored, `#` lines skipped).
pub fn read_points(path: &Path) -> anyhow::Result<Vec<Point>> {
    let file = std::fs::File::open(path)
        .map_err(|e| input_error(format!("cannot read points file {}: {e}", path.display())))?;
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(std::io::BufReader::new(file));
    let headers = rdr
        .headers()
        .map_err(|e| input_error(format!("points file {}: {e}", path.display())))?
        .clone();
    let mut idx = [0usize; 3];
    let names = ["rho_cgs", "T_K", "B_G"];
    let missing: Vec<&str> = names
        .iter()
        .zip(idx.iter_mut())
        .filter_map(|(name, i)| match headers.iter().position(|h| h == *name) {
            Some(p) => {
                *i = p;
                None
            }
            None => Some(*name),
        })
        .collect();
    if !missing.is_empty() {
        return Err(input_error(format!(
            "points file {}: missing column{} {} (header: {})",
            path.display(),
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            headers.iter().collect::<Vec<_>>().join(",")
        )));
    }
    let mut points = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| input_error(format!("points file {}: {e}", path.display())))?;
        let line = rec.position().map_or(0, |p| p.line());
        let mut v = [0.0; 3];
        for k in 0..3 {
            let cell = rec.get(idx[k]).unwrap_or("");
            v[k] = cell.parse::<f64>().map_err(|_| {
                input_error(format!(
                    "points file {}: line {line}, column {}: `{cell}` is not a number",
                    path.display(),
                    names[k]
                ))
            })?;
        }
        points.push(Point {
            rho: v[0],
            t: v[1],
            b: v[2],
            model: 0,
        });
    }
    Ok(points)
}

/// What one row computed: the library's output and (n_G+, n_G0, n_G−) per grain bin.
#[derive(Clone, Debug)]
pub struct Eval {
    pub out: Output,
    pub grains: Vec<[f64; 3]>,
}

/// Evaluates one point with `state` as the warm start (updated in place).
pub fn evaluate(
    nicil: &Nicil,
    p: &Point,
    state: &mut nicil::Ionisation,
) -> Result<Eval, nicil::NicilError> {
    let out = nicil.update(p.rho, p.t, p.b, state)?;
    let grains = nicil
        .grain_number_densities(p.rho, p.t)
        .enumerate()
        .map(|(j, total)| {
            let (pos, neg) = (state.network[2 * j], state.network[2 * j + 1]);
            [pos, total - pos - neg, neg]
        })
        .collect();
    Ok(Eval { out, grains })
}

/// One output column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Col {
    Rho,
    T,
    B,
    EtaOhm,
    EtaHall,
    EtaAmbi,
    SigmaO,
    SigmaH,
    SigmaP,
    RhoN,
    NGas,
    NH2,
    NH,
    NE,
    NEThermal,
    NECr,
    Ion(usize),
    GrainPos(usize),
    GrainNeu(usize),
    GrainNeg(usize),
    Zbar,
    Zeta,
    Itry,
    Converged,
    Error,
    MuN,
    KappaHall,
    FullyIonised,
    Iterations,
    Warnings,
}

impl Col {
    pub fn name(self) -> String {
        match self {
            Col::Ion(k) => format!("n_{}", ion::COLUMN[k]),
            Col::GrainPos(j) => format!("n_gpos_{}", j + 1),
            Col::GrainNeu(j) => format!("n_gneu_{}", j + 1),
            Col::GrainNeg(j) => format!("n_gneg_{}", j + 1),
            c => match c {
                Col::Rho => "rho_cgs",
                Col::T => "T_K",
                Col::B => "B_G",
                Col::EtaOhm => "eta_ohm",
                Col::EtaHall => "eta_hall",
                Col::EtaAmbi => "eta_ambi",
                Col::SigmaO => "sigma_O",
                Col::SigmaH => "sigma_H",
                Col::SigmaP => "sigma_P",
                Col::RhoN => "rho_n",
                Col::NGas => "n_gas",
                Col::NH2 => "n_H2",
                Col::NH => "n_H",
                Col::NE => "n_e",
                Col::NEThermal => "n_e_thermal",
                Col::NECr => "n_e_CR",
                Col::Zbar => "Zbar_grain",
                Col::Zeta => "zeta",
                Col::Itry => "itry",
                Col::Converged => "converged",
                Col::Error => "error",
                Col::MuN => "mu_n",
                Col::KappaHall => "kappa_hall",
                Col::FullyIonised => "fully_ionised",
                Col::Iterations => "iterations",
                Col::Warnings => "warnings",
                _ => unreachable!(),
            }
            .to_string(),
        }
    }

    fn inputs() -> Vec<Col> {
        vec![Col::Rho, Col::T, Col::B]
    }

    fn grains(na: usize) -> Vec<Col> {
        (0..na)
            .flat_map(|j| [Col::GrainPos(j), Col::GrainNeu(j), Col::GrainNeg(j)])
            .collect()
    }

    /// The contract's columns, in order, for `na` grain bins.
    pub fn default_set(na: usize) -> Vec<Col> {
        let mut v = Col::inputs();
        v.extend([
            Col::EtaOhm,
            Col::EtaHall,
            Col::EtaAmbi,
            Col::SigmaO,
            Col::SigmaH,
            Col::SigmaP,
            Col::RhoN,
            Col::NGas,
            Col::NH2,
            Col::NH,
            Col::NE,
            Col::NEThermal,
            Col::NECr,
        ]);
        v.extend((0..ion::COUNT).map(Col::Ion));
        v.extend(Col::grains(na));
        v.extend([Col::Zbar, Col::Zeta, Col::Itry, Col::Converged, Col::Error]);
        v
    }

    fn extras() -> [Col; 5] {
        [
            Col::MuN,
            Col::KappaHall,
            Col::FullyIonised,
            Col::Iterations,
            Col::Warnings,
        ]
    }

    /// Resolves `--columns` (names and groups) for `na` bins.
    pub fn parse_list(list: &[String], na: usize) -> anyhow::Result<Vec<Col>> {
        let mut all = Col::default_set(na);
        all.extend(Col::extras());
        let mut out = Vec::new();
        for item in list.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
            let group: Vec<Col> = match item {
                "default" => Col::default_set(na),
                "all" => all.clone(),
                "inputs" => Col::inputs(),
                "eta" => vec![Col::EtaOhm, Col::EtaHall, Col::EtaAmbi],
                "sigma" => vec![Col::SigmaO, Col::SigmaH, Col::SigmaP],
                "electrons" => vec![Col::NE, Col::NEThermal, Col::NECr],
                "ions" => (0..ion::COUNT).map(Col::Ion).collect(),
                "grains" => Col::grains(na),
                name => match all.iter().find(|c| c.name() == name) {
                    Some(&c) => vec![c],
                    None => {
                        return Err(input_error(format!(
                            "--columns: unknown column `{name}` (with na = {na}); known: {}, and the groups \
                             default, all, inputs, eta, sigma, electrons, ions, grains",
                            all.iter().map(|c| c.name()).collect::<Vec<_>>().join(",")
                        )))
                    }
                },
            };
            out.extend(group);
        }
        if out.is_empty() {
            return Err(input_error("--columns: no column named"));
        }
        Ok(out)
    }

    /// Appends this column's cell for `row` to `s`.
    fn write(self, s: &mut String, p: &Point, row: &Result<Eval, String>) {
        let f = |s: &mut String, v: f64| fmt_f64(s, v);
        match self {
            Col::Rho => return f(s, p.rho),
            Col::T => return f(s, p.t),
            Col::B => return f(s, p.b),
            Col::Error => {
                if let Err(e) = row {
                    s.push_str(e);
                }
                return;
            }
            _ => {}
        }
        let Ok(e) = row else { return };
        let o = &e.out;
        // A row from a nicil::Table holds η, σ, n_gas, n_e, the ions and the grains only: the
        // quantities it does not hold are left empty, not written as 0.
        let from_table = o.itry == nicil::table::ITRY_TABLE;
        if from_table
            && matches!(
                self,
                Col::RhoN
                    | Col::NH2
                    | Col::NH
                    | Col::NEThermal
                    | Col::NECr
                    | Col::Zeta
                    | Col::MuN
                    | Col::Iterations
                    | Col::Warnings
                    | Col::FullyIonised
            )
        {
            return;
        }
        match self {
            Col::EtaOhm => f(s, o.eta.ohm),
            Col::EtaHall => f(s, o.eta.hall),
            Col::EtaAmbi => f(s, o.eta.ambi),
            Col::SigmaO => f(s, o.sigma_o),
            Col::SigmaH => f(s, o.sigma_h),
            Col::SigmaP => f(s, o.sigma_p),
            Col::RhoN => f(s, o.rho_n),
            Col::NGas => f(s, o.n_gas),
            Col::NH2 => f(s, o.n_h2),
            Col::NH => f(s, o.n_h),
            Col::NE => f(s, o.n_e),
            Col::NEThermal => f(s, o.n_e_thermal),
            Col::NECr => f(s, o.n_e_cr),
            Col::Ion(k) => f(s, o.ions[k]),
            Col::GrainPos(j) => f(s, e.grains.get(j).map_or(0.0, |g| g[0])),
            Col::GrainNeu(j) => f(s, e.grains.get(j).map_or(0.0, |g| g[1])),
            Col::GrainNeg(j) => f(s, e.grains.get(j).map_or(0.0, |g| g[2])),
            Col::Zbar => f(s, o.zbar),
            Col::Zeta => f(s, o.zeta),
            Col::Itry => s.push_str(&o.itry.to_string()),
            Col::Converged => s.push(if o.converged { '1' } else { '0' }),
            Col::MuN => f(s, o.mu_n),
            Col::KappaHall => f(s, o.kappa_hall),
            Col::FullyIonised => s.push(if o.fully_ionised { '1' } else { '0' }),
            Col::Iterations => s.push_str(&o.diag.network_iterations.to_string()),
            Col::Warnings => {
                let w: Vec<&str> = o
                    .diag
                    .warnings()
                    .filter(|&(_, n)| n > 0)
                    .map(|(name, _)| name)
                    .collect();
                s.push_str(&w.join(";"));
            }
            Col::Rho | Col::T | Col::B | Col::Error => unreachable!(),
        }
    }
}

/// The library objects of a run: one, or one per ζ value of the scene.
pub fn models(config: Option<&Path>, zetas: Option<&[f64]>) -> anyhow::Result<Vec<Nicil>> {
    let cfg = load_config(config)?;
    match zetas {
        None => Ok(vec![build(cfg, config)?]),
        Some(z) => z
            .iter()
            .map(|&zeta| {
                let mut c = cfg.clone();
                c.zeta_cgs = zeta;
                build(c, config)
            })
            .collect(),
    }
}

/// Evaluates every point from the interpolated species of `tables` (one per model), in parallel.
pub fn compute_table(
    tables: &[nicil::Table],
    points: &[Point],
    tick: &(dyn Fn() + Sync),
) -> Vec<Result<Eval, String>> {
    points
        .par_iter()
        .map_init(
            || tables[0].nicil().new_state(),
            |state, p| {
                let table = &tables[p.model];
                let r = table
                    .update(p.rho, p.t, p.b, state)
                    .map(|out| {
                        // Grain charge states: the table's carriers inside it, the solved state outside.
                        let mut n = vec![0.0; table.nodes().n_carriers];
                        let charged = if table.densities(p.rho, p.t, &mut n) {
                            n.split_off(1 + nicil::constants::ion::COUNT)
                        } else {
                            state.network[..2 * table.nicil().bins()].to_vec()
                        };
                        let grains = table
                            .nicil()
                            .grain_number_densities(p.rho, p.t)
                            .enumerate()
                            .map(|(j, total)| {
                                let (pos, neg) = (charged[2 * j], charged[2 * j + 1]);
                                [pos, total - pos - neg, neg]
                            })
                            .collect();
                        Eval { out, grains }
                    })
                    .map_err(|e| e.to_string());
                tick();
                r
            },
        )
        .collect()
}

/// A table over the range of `points` (padded by one step) at spacing `dex`, one per model.
fn build_tables(models: &[Nicil], points: &[Point], dex: f64) -> anyhow::Result<Vec<nicil::Table>> {
    anyhow::ensure!(
        dex > 0.0 && dex.is_finite(),
        "--interp {dex}: the spacing must be > 0"
    );
    let (mut lr, mut lt) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for p in points.iter().filter(|p| p.rho > 0.0 && p.t > 0.0) {
        let (r, t) = (p.rho.log10(), p.t.log10());
        lr = (lr.0.min(r), lr.1.max(r));
        lt = (lt.0.min(t), lt.1.max(t));
    }
    anyhow::ensure!(lr.0.is_finite(), "--interp: no row with rho > 0 and T > 0");
    let grid = nicil::Grid::covering(
        (lr.0 - dex, lr.1 + dex),
        dex,
        (lt.0 - dex, lt.1 + dex),
        dex / 2.0,
    )?;
    Ok(models
        .iter()
        .map(|m| nicil::Table::build(m, grid))
        .collect::<Result<_, _>>()?)
}

/// Evaluates every point: cold and parallel, or warm and sequential in order. `tick` is called per row.
pub fn compute(
    models: &[Nicil],
    points: &[Point],
    warm: bool,
    tick: &(dyn Fn() + Sync),
) -> Vec<Result<Eval, String>> {
    let run = |state: &mut nicil::Ionisation, p: &Point| {
        let r = evaluate(&models[p.model], p, state).map_err(|e| e.to_string());
        tick();
        r
    };
    if warm {
        let mut state = models[0].new_state();
        points.iter().map(|p| run(&mut state, p)).collect()
    } else {
        points
            .par_iter()
            .map_init(
                || models[0].new_state(),
                |state, p| {
                    state.reset();
                    run(state, p)
                },
            )
            .collect()
    }
}

/// Writes the CSV: header then one record per row.
pub fn write_csv(
    mut w: impl Write,
    cols: &[Col],
    points: &[Point],
    rows: &[Result<Eval, String>],
) -> anyhow::Result<()> {
    let mut head = csv::Writer::from_writer(Vec::new());
    head.write_record(cols.iter().map(|c| c.name()))?;
    w.write_all(&head.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?)?;
    // Rows are formatted in parallel blocks (formatting is ~8 % of a cold run), then written in order.
    const BLOCK: usize = 2048;
    let blocks: Vec<anyhow::Result<Vec<u8>>> = points
        .par_chunks(BLOCK)
        .zip(rows.par_chunks(BLOCK))
        .map(|(ps, rs)| {
            let mut wtr = csv::Writer::from_writer(Vec::with_capacity(BLOCK * 64 * cols.len()));
            let mut cell = String::new();
            for (p, row) in ps.iter().zip(rs) {
                for c in cols {
                    cell.clear();
                    c.write(&mut cell, p, row);
                    wtr.write_field(&cell)?;
                }
                wtr.write_record(None::<&[u8]>)?;
            }
            wtr.into_inner().map_err(|e| anyhow::anyhow!("{e}"))
        })
        .collect();
    for block in blocks {
        w.write_all(&block?)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes to `output` (`-` = standard output); a file goes through a temporary file in the same
/// directory that is renamed at the end, so a failed run leaves no partial file.
pub fn write_output(
    output: &str,
    body: impl FnOnce(&mut dyn Write) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    if output == "-" {
        let stdout = std::io::stdout();
        let mut lock = std::io::BufWriter::new(stdout.lock());
        let r = body(&mut lock).and_then(|_| Ok(lock.flush()?));
        // A reader that stopped early (`| head`) is not an error.
        return match r {
            Err(e)
                if e.chain().any(|c| {
                    c.downcast_ref::<std::io::Error>()
                        .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
                        || c.downcast_ref::<csv::Error>().is_some_and(|ce| {
                            matches!(ce.kind(), csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::BrokenPipe)
                        })
                }) =>
            {
                Ok(())
            }
            r => r,
        };
    }
    let path = Path::new(output);
    let name = path
        .file_name()
        .ok_or_else(|| input_error(format!("--output {output}: not a file name")))?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> anyhow::Result<()> {
        let file = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create output file {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(file);
        body(&mut w)?;
        w.flush()
            .with_context(|| format!("cannot write output file {}", tmp.display()))?;
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), output))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn progress(n: usize, quiet: bool) -> Option<indicatif::ProgressBar> {
    const LARGE: usize = 20_000;
    if quiet || n < LARGE || !std::io::stderr().is_terminal() {
        return None;
    }
    let pb = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} rows, {eta} left")
    {
        pb.set_style(style);
    }
    Some(pb)
}

pub fn run(args: TableArgs) -> anyhow::Result<()> {
    let (points, zetas) = match &args.points {
        Some(path) => (read_points(path)?, None),
        None => {
            let scene = args.grid.scene()?;
            (scene.points(), scene.zeta_values())
        }
    };
    let tables = match (&args.interp_load, args.interp) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read table {}", path.display()))?;
            Some(vec![nicil::Table::from_toml(&text)
                .with_context(|| format!("table {}", path.display()))?])
        }
        _ => None,
    };
    let models = match &tables {
        Some(t) => vec![t[0].nicil().clone()],
        None => models(args.config.as_deref(), zetas.as_deref())?,
    };
    let points: Vec<Point> = if tables.is_some() {
        points
            .into_iter()
            .map(|p| Point { model: 0, ..p })
            .collect()
    } else {
        points
    };
    let tables = match (tables, args.interp) {
        (Some(t), _) => Some(t),
        (None, Some(dex)) => {
            let t = build_tables(&models, &points, dex)?;
            if let Some(path) = &args.interp_save {
                anyhow::ensure!(
                    t.len() == 1,
                    "--interp-save: one table per file (no --zeta axis)"
                );
                std::fs::write(path, t[0].to_toml()?)
                    .with_context(|| format!("cannot write table {}", path.display()))?;
            }
            Some(t)
        }
        (None, None) => None,
    };
    let na = models[0].bins();
    let cols = match &args.columns {
        Some(list) => Col::parse_list(list, na)?,
        None => Col::default_set(na),
    };
    let pb = progress(points.len(), args.quiet);
    let tick = || {
        if let Some(pb) = &pb {
            pb.inc(1);
        }
    };
    // `--threads N` bounds all the parallel work: the solves and the formatting of the rows.
    let pool = match args.threads {
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .context("cannot start worker threads")?,
        ),
        None => None,
    };
    let in_pool = |job: &(dyn Fn() -> anyhow::Result<Vec<Result<Eval, String>>> + Sync)| match &pool
    {
        Some(p) => p.install(job),
        None => job(),
    };
    let rows = in_pool(&|| {
        let rows = match &tables {
            Some(t) => compute_table(t, &points, &tick),
            None => compute(&models, &points, args.warm, &tick),
        };
        if let Some(pb) = &pb {
            pb.finish_and_clear();
        }
        write_output(&args.output, |w| write_csv(w, &cols, &points, &rows))?;
        Ok(rows)
    })?;
    if !args.quiet {
        let mut diag = Diagnostics::default();
        let mut rejected = 0;
        let mut unconverged = 0;
        for r in &rows {
            match r {
                Ok(e) => {
                    diag += e.out.diag;
                    unconverged += usize::from(!e.out.converged);
                }
                Err(_) => rejected += 1,
            }
        }
        eprintln!(
            "nimhd table: {} rows ({} rejected, {} not converged) to {}; {diag}",
            rows.len(),
            rejected,
            unconverged,
            if args.output == "-" {
                "standard output"
            } else {
                &args.output
            }
        );
    }
    Ok(())
}
