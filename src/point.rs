//! `nimhd point`: a readable report of one (ρ, T, B) state — composition, every number density, grain
//! charge states per bin, the conductivities with the carriers that carry them, η, the non-ideal
//! timesteps for a smoothing length, and the solver's record — or the same as JSON (`--json`).
use crate::common::{build, input_error, load_config};
use anyhow::Context;
use clap::Args;
use nicil::conductivity::CollisionModel;
use nicil::constants::{ion, C_LIGHT, Q_E};
use nicil::{Diagnostics, Nicil, Output};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PointArgs {
    /// Total density (gas + dust) [g cm^-3].
    #[arg(long, allow_negative_numbers = true)]
    pub rho: f64,
    /// Temperature [K].
    #[arg(long, allow_negative_numbers = true)]
    pub temp: f64,
    /// Magnetic field strength |B| [G].
    #[arg(long, allow_negative_numbers = true)]
    pub bfield: f64,
    /// Smoothing length [cm] for the non-ideal timesteps dt_OR, dt_HE, dt_AD (omitted without it).
    #[arg(long, value_name = "H")]
    pub h: Option<f64>,
    /// NICIL parameters: a flat TOML table of NICIL's names.
    #[arg(short, long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Print the report as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also evaluate η in table mode (`nicil::Table`) and report its difference from the exact η: a
    /// table of 4 x 4 cells around the point with nodes every D dex in log rho and D/2 in log T (the
    /// T spacing divided by 16 above 400 K); without D the default resolution (0.1 dex).
    #[arg(long, value_name = "D", num_args = 0..=1, default_missing_value = "0.1")]
    pub table: Option<f64>,
    /// Table mode from a table saved by `nimhd table --interp-save` (must cover the point).
    #[arg(long, value_name = "FILE.toml", conflicts_with = "table")]
    pub table_load: Option<PathBuf>,
}

/// η from a `nicil::Table` beside the exact η at the point.
#[derive(Clone, Debug, Serialize)]
pub struct TableReport {
    /// Node spacing in log rho and log T below 400 K (the T spacing above is this over 16).
    pub d_log_rho: f64,
    pub d_log_t: f64,
    /// The point lies inside the table (else the table solves exactly there).
    pub covered: bool,
    pub eta_ohm: f64,
    pub eta_hall: f64,
    pub eta_ambi: f64,
    /// |table − exact|/|exact| of each η.
    pub rel_err_ohm: f64,
    pub rel_err_hall: f64,
    pub rel_err_ambi: f64,
}

/// Builds (or loads) the table of `--table`/`--table-load` and evaluates it at the point.
fn table_report(
    nicil: &Nicil,
    args: &PointArgs,
    exact: [f64; 3],
) -> anyhow::Result<Option<TableReport>> {
    let table = match (&args.table_load, args.table) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read table {}", path.display()))?;
            nicil::Table::from_toml(&text).with_context(|| format!("table {}", path.display()))?
        }
        (None, Some(d)) => {
            if !(d > 0.0 && d.is_finite()) {
                return Err(input_error(format!("--table {d}: the spacing must be > 0")));
            }
            if !(args.rho > 0.0 && args.temp > 0.0) {
                return Err(input_error("--table needs rho > 0 and T > 0".to_string()));
            }
            let (lr, lt) = (args.rho.log10(), args.temp.log10());
            let grid =
                nicil::Grid::covering((lr - 2.0 * d, lr + 2.0 * d), d, (lt - d, lt + d), d / 2.0)?;
            nicil::Table::build(nicil, grid)?
        }
        (None, None) => return Ok(None),
    };
    let e = table.eta(args.rho, args.temp, args.bfield)?;
    let rel = |x: f64, y: f64| {
        if y != 0.0 {
            (x - y).abs() / y.abs()
        } else {
            (x - y).abs()
        }
    };
    let n = table.nodes();
    Ok(Some(TableReport {
        d_log_rho: n.d_log_rho,
        d_log_t: (n.t_breaks[n.t_breaks.len() - 1] / n.t_breaks[0]).log10()
            / n.t_cells.iter().sum::<usize>() as f64,
        covered: table.covers(args.rho, args.temp),
        eta_ohm: e.ohm,
        eta_hall: e.hall,
        eta_ambi: e.ambi,
        rel_err_ohm: rel(e.ohm, exact[0]),
        rel_err_hall: rel(e.hall, exact[1]),
        rel_err_ambi: rel(e.ambi, exact[2]),
    }))
}

/// Share of one carrier class (electrons, ions, grains) in each conductivity.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ClassShare {
    /// Contribution to σ_O [s⁻¹].
    pub sigma_o: f64,
    /// Contribution to σ_H [s⁻¹] (signed: positive carriers add, negative subtract).
    pub sigma_h: f64,
    /// Contribution to σ_P [s⁻¹].
    pub sigma_p: f64,
}

/// The conductivities split by carrier, with the class and the single carrier that dominate each.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Carriers {
    pub electrons: ClassShare,
    pub ions: ClassShare,
    pub grains: ClassShare,
    /// What dominates σ_O, σ_H and σ_P.
    pub dominant_o: Dominant,
    pub dominant_h: Dominant,
    pub dominant_p: Dominant,
    /// How σ_H is split: `a` = parts (ec/B) s_j n_j/(1+β_j²) (weakly magnetised carriers), `b` = parts
    /// −(ec/B) s_j n_j β_j²/(1+β_j²) (well-magnetised carriers); the one whose parts cancel least.
    pub hall_form: &'static str,
}

/// The carrier class (`electrons`, `ions`, `grains`) and the single carrier (e.g. `e-`, `HCO+`,
/// `G-(bin 1)`) with the largest |contribution| to one conductivity.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Dominant {
    pub class: &'static str,
    pub carrier: String,
}

/// One grain bin: radius [cm] and number densities by charge [cm⁻³].
#[derive(Clone, Debug, Serialize)]
pub struct GrainBin {
    pub radius_cm: f64,
    pub n_total: f64,
    pub n_pos: f64,
    pub n_neu: f64,
    pub n_neg: f64,
}

/// Everything the report shows (cgs).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub rho_cgs: f64,
    pub t_k: f64,
    pub b_g: f64,
    pub config: String,
    pub eta_ohm: f64,
    pub eta_hall: f64,
    pub eta_ambi: f64,
    pub sigma_o: f64,
    pub sigma_h: f64,
    pub sigma_p: f64,
    /// Condition number of σ_H (null if σ_H = 0).
    pub kappa_hall: f64,
    pub rho_n: f64,
    pub n_gas: f64,
    pub n_h2: f64,
    pub n_h: f64,
    pub mu_n: f64,
    pub n_e: f64,
    pub n_e_thermal: f64,
    pub n_e_cr: f64,
    /// Ion densities by column stem (`H3p`, …) [cm⁻³].
    pub ions: BTreeMap<&'static str, f64>,
    pub grains: Vec<GrainBin>,
    pub zbar_grain: f64,
    pub zeta: f64,
    /// Per-carrier split of the conductivities (absent where σ = 0: T = 0, fully ionised, constant η).
    pub carriers: Option<Carriers>,
    /// Smoothing length [cm] and dt_OR, dt_HE, dt_AD [s] (`null` for a term that is off).
    pub h_cm: Option<f64>,
    pub dt_ohm: Option<f64>,
    pub dt_hall: Option<f64>,
    pub dt_ambi: Option<f64>,
    pub itry: i32,
    pub converged: bool,
    pub fully_ionised: bool,
    pub diagnostics: Diagnostics,
}

/// Splits the conductivities by carrier: each carrier alone through the library's own conductivity
/// model, so the parts of σ_O and σ_P add up to the library's totals (σ_H: signed parts).
pub fn carriers(
    nicil: &Nicil,
    out: &Output,
    state: &nicil::Ionisation,
    t: f64,
    b: f64,
) -> Carriers {
    let cfg = nicil.config();
    let bins: Vec<(f64, f64)> = nicil
        .grains()
        .map(|g| {
            g.radius
                .iter()
                .copied()
                .zip(g.mass.iter().copied())
                .collect()
        })
        .unwrap_or_default();
    let model = CollisionModel::new(cfg.pn_h2, cfg.delta_gn, &bins);
    let one = |n_e: f64, ions: &[f64; ion::COUNT], grains: &[(f64, f64)]| {
        let c = model.conductivities(
            n_e,
            ions,
            grains.iter().copied(),
            out.rho_n,
            out.mu_n,
            t,
            b,
            true,
            false,
        );
        [c.sigma_o, c.sigma_h, c.sigma_p]
    };
    let none = [0.0; ion::COUNT];
    let mut list: Vec<(String, usize, [f64; 3])> = vec![("e-".into(), 0, one(out.n_e, &none, &[]))];
    for k in 0..ion::COUNT {
        let mut ions = none;
        ions[k] = out.ions[k];
        list.push((ion::NAMES[k].into(), 1, one(0.0, &ions, &[])));
    }
    let nb = bins.len();
    let mut hall_form = "a";
    for j in 0..nb {
        for (sign, pick) in [("+", 0), ("-", 1)] {
            let mut g = vec![(0.0, 0.0); nb];
            let n = state.network[2 * j + pick];
            g[j] = if pick == 0 { (n, 0.0) } else { (0.0, n) };
            list.push((format!("G{sign}(bin {})", j + 1), 2, one(0.0, &none, &g)));
        }
    }
    // σ_H = (ec/B) Σ s_j n_j/(1+β_j²) (form a) equals −(ec/B) Σ s_j n_j β_j²/(1+β_j²) (form b) under charge
    // neutrality. The split is shown in the form whose parts cancel least, as the library evaluates σ_H.
    if b > 0.0 {
        let ecb = Q_E * C_LIGHT / b;
        let mut signed: Vec<f64> = vec![-out.n_e];
        signed.extend(out.ions.iter().copied());
        for j in 0..nb {
            signed.push(state.network[2 * j]);
            signed.push(-state.network[2 * j + 1]);
        }
        // β_j = B σ_j/(e c n_j) from the carrier's own σ_O, so form b has no cancellation of its own.
        let form_b: Vec<f64> = list
            .iter()
            .zip(&signed)
            .map(|((_, _, s), &sn)| {
                if sn == 0.0 {
                    return 0.0;
                }
                let beta = b * s[0] / (Q_E * C_LIGHT * sn.abs());
                let b2 = beta * beta;
                -ecb * sn * (b2 / (1.0 + b2))
            })
            .collect();
        let kappa = |parts: &mut dyn Iterator<Item = f64>| {
            let (abs, net) = parts.fold((0.0, 0.0), |(a, n), p| (a + p.abs(), n + p));
            abs / net.abs()
        };
        let ka = kappa(&mut list.iter().map(|l| l.2[1]));
        let kb = kappa(&mut form_b.iter().copied());
        hall_form = if kb < ka { "b" } else { "a" };
        if kb < ka {
            for (l, p) in list.iter_mut().zip(form_b) {
                l.2[1] = p;
            }
        }
    }
    let mut classes = [[0.0f64; 3]; 3];
    for (_, class, s) in &list {
        for q in 0..3 {
            classes[*class][q] += s[q];
        }
    }
    const CLASS: [&str; 3] = ["electrons", "ions", "grains"];
    let dominant = |q: usize| {
        let c = (0..3)
            .max_by(|&a, &b| classes[a][q].abs().total_cmp(&classes[b][q].abs()))
            .unwrap_or(0);
        let carrier = list
            .iter()
            .max_by(|a, b| a.2[q].abs().total_cmp(&b.2[q].abs()))
            .map(|(name, _, _)| name.clone())
            .unwrap_or_default();
        Dominant {
            class: CLASS[c],
            carrier,
        }
    };
    let share = |c: [f64; 3]| ClassShare {
        sigma_o: c[0],
        sigma_h: c[1],
        sigma_p: c[2],
    };
    Carriers {
        electrons: share(classes[0]),
        ions: share(classes[1]),
        grains: share(classes[2]),
        dominant_o: dominant(0),
        dominant_h: dominant(1),
        dominant_p: dominant(2),
        hall_form,
    }
}

/// Computes the report for one point (cold start).
pub fn report(nicil: &Nicil, args: &PointArgs, config: String) -> anyhow::Result<Report> {
    let mut state = nicil.new_state();
    let (rho, t, b) = (args.rho, args.temp, args.bfield);
    let out = nicil
        .update(rho, t, b, &mut state)
        .map_err(|e| input_error(format!("point rejected: {e}")))?;
    let radii: Vec<f64> = nicil.grains().map(|g| g.radius.clone()).unwrap_or_default();
    let grains = nicil
        .grain_number_densities(rho, t)
        .enumerate()
        .map(|(j, total)| {
            let (pos, neg) = (state.network[2 * j], state.network[2 * j + 1]);
            GrainBin {
                radius_cm: radii.get(j).copied().unwrap_or(f64::NAN),
                n_total: total,
                n_pos: pos,
                n_neu: total - pos - neg,
                n_neg: neg,
            }
        })
        .collect();
    let carriers = (out.sigma_o > 0.0 && nicil.config().constant_eta().is_none())
        .then(|| carriers(nicil, &out, &state, t, b));
    let dt = args.h.map(|h| nicil.timesteps(&out.eta, h));
    let on = |v: f64| (v < f64::MAX).then_some(v);
    Ok(Report {
        rho_cgs: rho,
        t_k: t,
        b_g: b,
        config,
        eta_ohm: out.eta.ohm,
        eta_hall: out.eta.hall,
        eta_ambi: out.eta.ambi,
        sigma_o: out.sigma_o,
        sigma_h: out.sigma_h,
        sigma_p: out.sigma_p,
        kappa_hall: out.kappa_hall,
        rho_n: out.rho_n,
        n_gas: out.n_gas,
        n_h2: out.n_h2,
        n_h: out.n_h,
        mu_n: out.mu_n,
        n_e: out.n_e,
        n_e_thermal: out.n_e_thermal,
        n_e_cr: out.n_e_cr,
        ions: (0..ion::COUNT)
            .map(|k| (ion::COLUMN[k], out.ions[k]))
            .collect(),
        grains,
        zbar_grain: out.zbar,
        zeta: out.zeta,
        carriers,
        h_cm: args.h,
        dt_ohm: dt.and_then(|d| on(d.ohm)),
        dt_hall: dt.and_then(|d| on(d.hall)),
        dt_ambi: dt.and_then(|d| on(d.ambi)),
        itry: out.itry,
        converged: out.converged,
        fully_ionised: out.fully_ionised,
        diagnostics: out.diag,
    })
}

/// A number for a reader: plain between 1e-3 and 1e5, scientific outside, always the shortest exact form.
fn g(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `v` as a percentage of `total` (blank if the total is 0).
fn pct(v: f64, total: f64) -> String {
    if total != 0.0 {
        format!("{:6.2} %", 100.0 * v / total)
    } else {
        "     -  ".into()
    }
}

/// The text form of the report.
pub fn render(r: &Report) -> String {
    let mut s = String::new();
    let w = &mut s;
    let _ = writeln!(
        w,
        "nimhd point: rho = {} g cm^-3, T = {} K, B = {} G  ({})",
        g(r.rho_cgs),
        g(r.t_k),
        g(r.b_g),
        r.config
    );
    let _ = writeln!(w, "\nComposition");
    let _ = writeln!(
        w,
        "  n_gas        {:<14.6e} cm^-3   rho_gas/(mu_cold m_p)",
        r.n_gas
    );
    let _ = writeln!(w, "  n_H2         {:<14.6e} cm^-3", r.n_h2);
    let _ = writeln!(w, "  n_H          {:<14.6e} cm^-3", r.n_h);
    let _ = writeln!(
        w,
        "  rho_n        {:<14.6e} g cm^-3 neutral mass density",
        r.rho_n
    );
    let _ = writeln!(
        w,
        "  mu_n         {:<14.6e} m_p     neutral mean mass",
        r.mu_n
    );
    let _ = writeln!(
        w,
        "  zeta         {:<14.6e} s^-1    cosmic-ray ionisation rate",
        r.zeta
    );
    let frac = |n: f64| if r.n_gas > 0.0 { n / r.n_gas } else { 0.0 };
    let _ = writeln!(w, "\nCharged species [cm^-3]                       n/n_gas");
    for (name, v) in [
        ("e- (total)", r.n_e),
        ("e- thermal", r.n_e_thermal),
        ("e- CR", r.n_e_cr),
    ] {
        let _ = writeln!(w, "  {name:<12} {v:<14.6e} {:.3e}", frac(v));
    }
    for k in 0..ion::COUNT {
        let v = &r.ions[ion::COLUMN[k]];
        let tag = if k < ion::N_CR { "" } else { " (thermal only)" };
        let _ = writeln!(
            w,
            "  {:<12} {v:<14.6e} {:.3e}{tag}",
            ion::NAMES[k],
            frac(*v)
        );
    }
    if r.grains.is_empty() {
        let _ = writeln!(w, "\nGrains: none");
    } else {
        let _ = writeln!(w, "\nGrains (Zbar = {:.6e})", r.zbar_grain);
        let _ = writeln!(
            w,
            "  bin  a [cm]      n_total [cm^-3] n(+1)          n(0)           n(-1)"
        );
        for (j, g) in r.grains.iter().enumerate() {
            let _ = writeln!(
                w,
                "  {:<4} {:<11.4e} {:<14.6e} {:<14.6e} {:<14.6e} {:<14.6e}",
                j + 1,
                g.radius_cm,
                g.n_total,
                g.n_pos,
                g.n_neu,
                g.n_neg
            );
        }
    }
    let _ = writeln!(w, "\nConductivities [s^-1]");
    let sig = [
        ("sigma_O", r.sigma_o),
        ("sigma_H", r.sigma_h),
        ("sigma_P", r.sigma_p),
    ];
    match &r.carriers {
        Some(c) => {
            let _ = writeln!(
                w,
                "  {:<8} {:<14} {:>9} {:>9} {:>9}  dominated by",
                "", "value", "e-", "ions", "grains"
            );
            let d = [&c.dominant_o, &c.dominant_h, &c.dominant_p];
            for (q, (name, v)) in sig.iter().enumerate() {
                let part = |cs: &ClassShare| [cs.sigma_o, cs.sigma_h, cs.sigma_p][q];
                let total = if q == 1 {
                    part(&c.electrons).abs() + part(&c.ions).abs() + part(&c.grains).abs()
                } else {
                    *v
                };
                let _ = writeln!(
                    w,
                    "  {name:<8} {:<14.6e} {} {} {}  {} ({})",
                    v,
                    pct(part(&c.electrons), total),
                    pct(part(&c.ions), total),
                    pct(part(&c.grains), total),
                    d[q].class,
                    d[q].carrier
                );
            }
            let _ = writeln!(
                w,
                "  (sigma_H: signed shares of the sum of |parts|, {}; kappa_H = {:.3e}, eta_HE good to ~{:.1e} relative)",
                if c.hall_form == "a" {
                    "parts n/(1+beta^2)"
                } else {
                    "parts -n beta^2/(1+beta^2)"
                },
                r.kappa_hall,
                2.2e-16 * r.kappa_hall
            );
        }
        None => {
            for (name, v) in sig {
                let _ = writeln!(w, "  {name:<8} {v:.6e}");
            }
        }
    }
    let _ = writeln!(w, "\nNon-ideal MHD coefficients [cm^2 s^-1]");
    let _ = writeln!(w, "  eta_OR   {:.6e}", r.eta_ohm);
    let _ = writeln!(w, "  eta_HE   {:.6e}", r.eta_hall);
    let _ = writeln!(w, "  eta_AD   {:.6e}", r.eta_ambi);
    match r.h_cm {
        Some(h) => {
            let _ = writeln!(w, "\nTimesteps for h = {} cm [s]", g(h));
            let show =
                |v: Option<f64>| v.map_or("- (term off)".to_string(), |v| format!("{v:.6e}"));
            let _ = writeln!(w, "  dt_OR    {}", show(r.dt_ohm));
            let _ = writeln!(w, "  dt_HE    {}", show(r.dt_hall));
            let _ = writeln!(w, "  dt_AD    {}", show(r.dt_ambi));
        }
        None => {
            let _ = writeln!(w, "\nTimesteps: give --h H [cm]");
        }
    }
    let _ = writeln!(w, "\nSolver");
    let start = match r.itry {
        -1 => "from the incoming (zero) state".to_string(),
        262 => "no solution from any guess: thermal ionisation only".to_string(),
        k => format!("from fallback guess {k}"),
    };
    let _ = writeln!(w, "  itry       {} ({start})", r.itry);
    let _ = writeln!(w, "  converged  {}", r.converged);
    if r.fully_ionised {
        let _ = writeln!(w, "  fully ionised: rho_n <= 0, eta = sigma = 0");
    }
    let _ = writeln!(w, "  record     {}", r.diagnostics);
    s
}

pub fn run(args: PointArgs) -> anyhow::Result<()> {
    let cfg = load_config(args.config.as_deref())?;
    let nicil = build(cfg, args.config.as_deref())?;
    if let Some(h) = args.h {
        if !(h.is_finite() && h > 0.0) {
            return Err(input_error(format!("--h {h}: must be finite and > 0 [cm]")));
        }
    }
    let origin = args
        .config
        .as_ref()
        .map_or("default configuration".to_string(), |p| {
            format!("configuration {}", p.display())
        });
    let r = report(&nicil, &args, origin)?;
    let tab = table_report(&nicil, &args, [r.eta_ohm, r.eta_hall, r.eta_ambi])?;
    let text = if args.json {
        let mut v = serde_json::to_value(&r)?;
        if let (Some(t), Some(obj)) = (&tab, v.as_object_mut()) {
            obj.insert("table".into(), serde_json::to_value(t)?);
        }
        serde_json::to_string_pretty(&v)? + "\n"
    } else {
        let mut text = render(&r);
        if let Some(t) = &tab {
            let _ = writeln!(
                text,
                "\nTable mode (nicil::Table, d log rho = {}, mean d log T = {:.4}{})",
                t.d_log_rho,
                t.d_log_t,
                if t.covered {
                    ""
                } else {
                    "; point outside: solved exactly"
                }
            );
            for (name, v, e) in [
                ("eta_OR", t.eta_ohm, t.rel_err_ohm),
                ("eta_HE", t.eta_hall, t.rel_err_hall),
                ("eta_AD", t.eta_ambi, t.rel_err_ambi),
            ] {
                let _ = writeln!(text, "  {name}   {v:.6e}   relative to exact {e:.2e}");
            }
        }
        text
    };
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        // A reader that stopped early (`| head`) is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("cannot write to standard output"),
    }
}
