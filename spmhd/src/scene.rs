//! Scenes (TOML): setup + physics + run control + outputs.
//!
//! ```toml
//! [setup]
//! type = "circular_alfven"
//! nx = 32
//! [physics]
//! kernel = "cubic"
//! eos = { type = "adiabatic", gamma = 1.6666666666666667 }
//! viscosity = { type = "none" }
//! [physics.mhd]
//! resistivity = { type = "none" }
//! [run]
//! t_end = 1.0
//! [output]
//! dir = "out/alfven"
//! dump_interval = 0.5
//! ```
//! Unknown keys are errors; toml's message names the key, line and column.
use crate::config::{Output, Physics, RunControl, Timestepping};
use crate::error::{invalid, Result, SpmhdError};
use crate::setups::Setup;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    #[serde(default)]
    pub name: Option<String>,
    pub setup: Setup,
    pub physics: Physics,
    pub run: RunControl,
    #[serde(default)]
    pub output: Output,
}

impl Scene {
    /// Parse and validate a scene.
    pub fn from_toml(text: &str) -> Result<Scene> {
        let mut scene: Scene =
            toml::from_str(text).map_err(|e| SpmhdError::Scene(e.to_string()))?;
        scene.setup.resolve(&mut scene.physics)?;
        scene.validate()?;
        Ok(scene)
    }

    pub fn validate(&self) -> Result<()> {
        self.physics.validate()?;
        let r = &self.run;
        if !(r.t_end > 0.0 && r.t_end.is_finite()) {
            return Err(invalid("run.t_end", r.t_end, "must be > 0"));
        }
        for (k, v) in [
            ("run.dt_max", r.dt_max),
            ("run.dt_fixed", r.dt_fixed),
            ("run.tol_v", r.tol_v),
            ("run.rho_max", r.rho_max),
        ] {
            if let Some(v) = v {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(invalid(k, v, "must be > 0"));
                }
            }
        }
        if let Some(d) = self.output.dump_interval {
            if !(d > 0.0 && d.is_finite()) {
                return Err(invalid("output.dump_interval", d, "must be > 0"));
            }
        }
        if self.output.log_every == 0 {
            return Err(invalid("output.log_every", 0, "must be ≥ 1"));
        }
        let ts = &r.timestep;
        if !(ts.c_cour > 0.0 && ts.c_cour <= 1.0) {
            return Err(invalid(
                "run.timestep.c_cour",
                ts.c_cour,
                "must be in (0, 1]",
            ));
        }
        if !(ts.c_force > 0.0 && ts.c_force <= 1.0) {
            return Err(invalid(
                "run.timestep.c_force",
                ts.c_force,
                "must be in (0, 1]",
            ));
        }
        self.validate_block()?;
        self.setup.validate()?;
        if self.setup.units().is_none() {
            if let Some(rho) = r.rho_max {
                return Err(invalid(
                    "run.rho_max",
                    rho,
                    "is in g/cm^3 and needs a setup with code units (sphere_in_box)",
                ));
            }
            if self.output.phantom {
                return Err(invalid(
                    "output.phantom",
                    true,
                    "Phantom dumps carry cgs units: needs a setup with code units (sphere_in_box)",
                ));
            }
        }
        Ok(())
    }

    /// `[run] timesteps = "block"` needs dt_max (the bins lie below it), with t_end and the dump
    /// interval whole multiples of it (both fall on interval ends), and refuses what the block
    /// leapfrog does not do: dt_fixed and the velocity iteration (tol_v; Phantom has none with
    /// individual steps). Split diffusion (`integrator` = "sts" | "rkl2") is advanced at each
    /// interval start over dt_max (`integrate::block`).
    fn validate_block(&self) -> Result<()> {
        let r = &self.run;
        if r.timesteps != Timestepping::Block {
            if let Some(d) = r.dtmax_dratio {
                return Err(invalid(
                    "run.dtmax_dratio",
                    d,
                    "only with run.timesteps = \"block\"",
                ));
            }
            return Ok(());
        }
        let Some(dt_max) = r.dt_max else {
            return Err(invalid(
                "run.timesteps",
                "block",
                "needs run.dt_max (the longest step; the bins are dt_max/2^n)",
            ));
        };
        let whole =
            |x: f64| ((x / dt_max) - (x / dt_max).round()).abs() < 1e-9 * (x / dt_max).max(1.0);
        if !whole(r.t_end) {
            return Err(invalid(
                "run.t_end",
                r.t_end,
                &format!("with run.timesteps = \"block\" must be a whole multiple of run.dt_max = {dt_max:e}"),
            ));
        }
        if let Some(d) = self.output.dump_interval.filter(|&d| !whole(d)) {
            return Err(invalid(
                "output.dump_interval",
                d,
                &format!("with run.timesteps = \"block\" must be a whole multiple of run.dt_max = {dt_max:e} (dumps at interval ends)"),
            ));
        }
        if let Some(f) = r.dt_fixed {
            return Err(invalid(
                "run.dt_fixed",
                f,
                "not with run.timesteps = \"block\"",
            ));
        }
        if let Some(tol) = r.tol_v {
            return Err(invalid(
                "run.tol_v",
                tol,
                "not with run.timesteps = \"block\" (no velocity iteration with individual steps, as in Phantom)",
            ));
        }
        if let Some(d) = r.dtmax_dratio.filter(|&d| !(d > 1.0 && d.is_finite())) {
            return Err(invalid("run.dtmax_dratio", d, "must be > 1"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[setup]
type = "circular_alfven"
nx = 16
[physics]
eos = { type = "adiabatic", gamma = 1.6666666666666667 }
viscosity = { type = "none" }
[physics.mhd]
resistivity = { type = "tricco_price2013_averaged" }
[run]
t_end = 1.0
"#;

    #[test]
    fn parses_and_defaults() {
        let s = Scene::from_toml(GOOD).unwrap();
        let m = s.physics.mhd.as_ref().unwrap();
        assert_eq!(
            m.resistivity,
            crate::config::Resistivity::TriccoPrice2013Averaged { alpha_max: 1.0 }
        );
        assert!(
            m.cleaning.is_none(),
            "cleaning is off unless the scene names it"
        );
        assert_eq!(s.physics.kernel, crate::kernel::KernelKind::Cubic);
    }

    /// `GOOD` with `from` replaced, which must occur (else the test would parse GOOD itself).
    fn patched(from: &str, to: &str) -> String {
        assert!(GOOD.contains(from), "`{from}` not in the test scene");
        GOOD.replace(from, to)
    }

    /// `GOOD` parsed as a TOML table, edited by `edit`, and parsed as a scene.
    fn edited(edit: impl FnOnce(&mut toml::Table)) -> Result<Scene> {
        let mut t: toml::Table = toml::from_str(GOOD).unwrap();
        edit(&mut t);
        Scene::from_toml(&toml::to_string(&t).unwrap())
    }

    fn table<'a>(t: &'a mut toml::Table, key: &str) -> &'a mut toml::Table {
        t.get_mut(key).and_then(|v| v.as_table_mut()).unwrap()
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        // Inside a tagged table (`[setup]`) toml points at the table's line ...
        let e = Scene::from_toml(&patched("nx = 16", "nx = 16\nnz = 3"))
            .unwrap_err()
            .to_string();
        eprintln!("{e}");
        assert!(
            e.contains("unknown field `nz`") && e.contains("line 2"),
            "{e}"
        );
        // ... and for a plain table too (toml 0.8 reports the table header line).
        let e = Scene::from_toml(&patched("t_end = 1.0", "t_end = 1.0\nt_stop = 2.0"))
            .unwrap_err()
            .to_string();
        eprintln!("{e}");
        assert!(
            e.contains("unknown field `t_stop`") && e.contains("line 12"),
            "{e}"
        );
    }

    #[test]
    fn invalid_value_is_named() {
        let e = Scene::from_toml(&patched("t_end = 1.0", "t_end = -1.0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("run.t_end") && e.contains("-1"), "{e}");
        let e = Scene::from_toml(&patched("gamma = 1.6666666666666667", "gamma = 0.5"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("eos.gamma") && e.contains("0.5"), "{e}");
    }

    #[test]
    fn conductivity_needs_an_energy_equation() {
        // With the adiabatic EOS of GOOD the conductivity is accepted ...
        let s = edited(|t| {
            table(t, "physics").insert("conductivity".into(), 1.0.into());
        })
        .unwrap();
        assert_eq!(s.physics.conductivity, Some(1.0));
        // ... with an isothermal one (no u) it is refused by the rule, which names the key.
        let e = edited(|t| {
            let ph = table(t, "physics");
            ph.insert("conductivity".into(), 1.0.into());
            let mut eos = toml::Table::new();
            eos.insert("type".into(), "isothermal".into());
            eos.insert("cs".into(), 1.0.into());
            ph.insert("eos".into(), eos.into());
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("physics.conductivity") && e.contains("energy equation"),
            "{e}"
        );
        // A negative α_u with an energy equation is refused by the range check.
        let e = edited(|t| {
            table(t, "physics").insert("conductivity".into(), (-1.0).into());
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("physics.conductivity") && e.contains("-1"),
            "{e}"
        );
    }
}
