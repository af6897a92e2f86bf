//! `nimhd config`: the complete default configuration as commented TOML (`--defaults`), the file a user
//! copies and edits, and a check of a configuration file (`--check FILE`).
use crate::common::{build, load_config};
use anyhow::Context;
use clap::Args;
use nicil::Config;
use std::path::PathBuf;

#[derive(Args, Debug)]
#[command(arg_required_else_help = true)]
pub struct ConfigArgs {
    /// Print every NICIL parameter with its default value and a comment, as TOML.
    #[arg(long, conflicts_with = "check")]
    pub defaults: bool,
    /// Read and validate FILE.toml; print the full configuration it gives (defaults filled in).
    #[arg(long, value_name = "FILE.toml")]
    pub check: Option<PathBuf>,
}

/// One comment per key of [`Config`], in NICIL's names and units.
const COMMENTS: &[(&str, &str)] = &[
    ("na", "grain-size bins: 1 = one size a0_grain; > 1 = MRN between an_grain and ax_grain; 0 = no grains"),
    ("use_ohm", "compute eta_OR (the ionisation is computed regardless; an η switched off is exactly 0)"),
    ("use_hall", "compute eta_HE"),
    ("use_ambi", "compute eta_AD"),
    ("ion_rays", "cosmic-ray ionisation"),
    ("ion_thermal", "thermal (Saha) ionisation"),
    ("zeta_of_rho", "attenuated rate zeta(Sigma) = zeta_cgs exp(-Sigma/SigmaCR) + zeta_cgs_min instead of constant zeta_cgs"),
    ("use_fdg_in", "dust fraction per bin given by the caller (library call update_with_dust); no evaporation"),
    ("eta_constant", "(semi-)constant coefficients instead of the chemistry, law eta_const_type"),
    ("warn_approx", "also run the strong-coupling checks"),
    ("fdg", "dust-to-total mass fraction: rho_gas = (1 - fdg) rho"),
    ("a0_grain", "grain radius for na = 1 [cm]"),
    ("an_grain", "smallest MRN grain radius [cm]"),
    ("ax_grain", "largest MRN grain radius [cm]"),
    ("grain_slope", "MRN slope of dn/da"),
    ("rho_bulk", "grain material density [g cm^-3]"),
    ("fdg_max", "largest total dust fraction accepted with use_fdg_in"),
    ("zeta_cgs", "cosmic-ray ionisation rate [s^-1] (unattenuated value with zeta_of_rho)"),
    ("zeta_cgs_min", "floor added to the attenuated rate [s^-1]"),
    ("SigmaCR", "cosmic-ray attenuation column [g cm^-2]"),
    ("delta_gn", "enhancement of the grain-neutral drag rate"),
    ("pnH2", "H2 polarisability [Angstrom^3]"),
    ("ProbI", "sticking probability of ions on grains"),
    ("ProbE", "sticking probability of electrons on grains"),
    ("eta_const_type", "with eta_constant: 1 physical (n_e_cnst, rho_i_cnst, ...), 2 semi-constant, 3 constant"),
    ("C_OR", "type 2/3 Ohmic coefficient [cm^2 s^-1]"),
    ("C_HE", "type 2/3 Hall coefficient (type 2: times B/sqrt(4 pi)) [cm^2 s^-1]"),
    ("C_AD", "type 2/3 ambipolar coefficient (type 2: times B^2/(4 pi rho)) [cm^2 s^-1]"),
    ("n_e_cnst", "type 1 electron density [cm^-3]"),
    ("rho_i_cnst", "type 1 ion density [g cm^-3]"),
    ("rho_n_cnst", "type 1 neutral density [g cm^-3]"),
    ("alpha_AD", "type 1 exponent"),
    ("gamma_AD", "type 1 ion-neutral drag coefficient [cm^3 s^-1 g^-1]"),
    ("hall_lt_zero", "type 1: eta_HE < 0"),
    ("Texp_thresh0", "exp(-chi/T) is taken as 0 when T <= Texp_thresh0 chi"),
    ("eta_thresh_cgs", "warn when an η exceeds this [cm^2 s^-1]"),
    ("NRctrmax", "Newton iterations per initial guess"),
    ("NRtol", "relative Newton tolerance of the cosmic-ray network"),
    ("MPtol", "negative results smaller than MPtol * max are round-off"),
    ("MPval", "dust fractions below this are zeroed"),
    ("Cdt_diff", "coefficient of the Ohmic and ambipolar timesteps, dt = Cdt_diff h^2/eta"),
    ("Cdt_hall", "coefficient of the Hall timestep, dt = Cdt_hall h^2/|eta_HE|"),
    ("polish", "port extension: polish the network solution to a relative step of 1e-13 after NRtol (false = NICIL's own rule)"),
];

/// `cfg` as TOML with a comment line above every key.
pub fn commented_toml(cfg: &Config) -> anyhow::Result<String> {
    let plain = toml::to_string(cfg).context("cannot write the configuration as TOML")?;
    let mut s = String::from(
        "# NICIL parameters for nimhd (--config FILE.toml): NICIL 2.1.1's names, cgs units.\n\
         # Every key is optional; a key left out keeps the value shown here. Unknown keys are errors.\n",
    );
    for line in plain.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        if let Some((_, c)) = COMMENTS.iter().find(|(k, _)| *k == key) {
            s.push_str(&format!("\n# {c}\n"));
        }
        s.push_str(line);
        s.push('\n');
    }
    if cfg.a_grain.is_none() {
        s.push_str("\n# grain radii given directly [cm] (NICIL's a_grain_in; na of them), each bin holding an equal dust mass\n# a_grain = [1e-5, 3e-5]\n");
    }
    Ok(s)
}

pub fn run(args: ConfigArgs) -> anyhow::Result<()> {
    let cfg = match &args.check {
        Some(path) => {
            let cfg = load_config(Some(path))?;
            build(cfg.clone(), Some(path))?;
            eprintln!("{}: valid", path.display());
            cfg
        }
        None => Config::default(),
    };
    print!("{}", commented_toml(&cfg)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_is_commented_and_the_text_reads_back() {
        let cfg = Config::default();
        let text = commented_toml(&cfg).unwrap();
        assert_eq!(Config::from_toml_str(&text).unwrap(), cfg);
        let plain = toml::to_string(&cfg).unwrap();
        for line in plain.lines().filter(|l| l.contains('=')) {
            let key = line.split('=').next().unwrap().trim();
            assert!(
                COMMENTS.iter().any(|(k, _)| *k == key),
                "no comment for key {key}"
            );
        }
    }
}
