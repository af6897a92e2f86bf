//! `type = "sphere_in_box"`: Phantom's magnetised, rotating cloud in a periodic box (ICs in
//! [`super::sphere_in_box`], spec `collapse.md` §1), every [`SphereInBoxParams`] key settable in
//! the scene with Phantom's defaults.
//!
//! * [`Problem::resolve`] fills `eos = { type = "phantom_barotropic" }` (Phantom's `ieos = 8`) with
//!   the set-up's K = c_s², K₂ = c_s,med², the unit density and ρ_crit0 as Phantom's run reads it
//!   back (9.893e-19 g cm⁻³, §1.6), and the non-ideal code units (nicil's unit conversion) with the
//!   set-up's udist, umass, utime where the scene left them at their default (1, 1, 1).
//! * [`Problem::build`] needs `[physics.gravity]` with G = 1 (the code units are G = 1 units),
//!   `[physics.mhd]` unless the field is zero, and an EOS without an energy equation. As Phantom
//!   does at start-up (`initial.F90:418-455`, §1.5), the density iteration runs once on the
//!   lattice guesses and B/ρ is set from the set-up field over the SPH density, so B(t = 0) is
//!   the set-up field exactly.
//! * The box is periodic on all three axes (minimum-image gravity, no Ewald); the `isolated`
//!   variant (no medium) has open boundaries around the sphere.
use super::collapse::to_particles;
use super::sphere_in_box::{sphere_in_box, CodeUnits, SphereInBoxParams};
use super::{require_mhd, Problem};
use crate::config::nonideal::Units;
use crate::config::Physics;
use crate::error::{invalid, Result};
use crate::neighbours::{CellList, Domain};
use crate::sph::barotropic::BarotropicParams;
use crate::sph::density::density_h;
use crate::sph::eos::{Eos, PhantomBarotropic};
use crate::state::Particles;
use crate::with_kernel;

/// Relative mismatch tolerated between scene values and the set-up's (round-off of the units).
const SAME: f64 = 1e-12;

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= SAME * a.abs().max(b.abs())
}

impl SphereInBoxParams {
    /// The same cloud with one requested particle and no medium: its derived units, sound speeds,
    /// ρ_crit0 and B0 (which do not depend on the lattice) without building the lattice.
    fn light(&self) -> SphereInBoxParams {
        SphereInBoxParams {
            np: 1,
            isolated: true,
            ..self.clone()
        }
    }
}

impl Problem for SphereInBoxParams {
    fn validate(&self) -> Result<()> {
        SphereInBoxParams::validate(self)
    }

    fn resolve(&self, physics: &mut Physics) -> Result<()> {
        let d = sphere_in_box(&self.light())?.derived;
        if let Eos::PhantomBarotropic(b) = &mut physics.eos {
            let fill = |v: &mut Option<f64>, x: f64| {
                v.get_or_insert(x);
            };
            fill(&mut b.cs, d.cs_sphere);
            fill(&mut b.cs_medium, d.cs_medium);
            fill(&mut b.unit_density, d.units.density());
            b.params.get_or_insert(BarotropicParams {
                rho_crit0: d.rho_crit0_cgs_infile,
                ..Default::default()
            });
        }
        if let Some(ni) = physics.mhd.as_mut().and_then(|m| m.nonideal.as_mut()) {
            let ours = Units {
                udist: d.units.udist,
                umass: d.units.umass,
                utime: d.units.utime,
            };
            if ni.units == Units::default() {
                ni.units = ours;
            } else if !(same(ni.units.udist, ours.udist)
                && same(ni.units.umass, ours.umass)
                && same(ni.units.utime, ours.utime))
            {
                return Err(invalid(
                    "physics.mhd.nonideal.units",
                    format!("{:?}", ni.units),
                    &format!("differ from the sphere_in_box code units {ours:?} (leave them out to take the setup's)"),
                ));
            }
        }
        Ok(())
    }

    fn units(&self) -> Option<CodeUnits> {
        CodeUnits::new(self.udist, self.umass).ok()
    }

    fn t_ff(&self) -> Option<f64> {
        let rho0 = self.totmass_sphere
            / (4.0 / 3.0 * super::sphere_in_box::PHANTOM_PI * self.r_sphere.powi(3));
        Some((3.0 * super::sphere_in_box::PHANTOM_PI / (32.0 * rho0)).sqrt())
    }

    /// Phantom writes `Bextz` = +B0 (`setup_sphereinbox.f90:337-339`, spec §1.2).
    fn bext(&self) -> [f64; 3] {
        sphere_in_box(&self.light()).map_or([0.0; 3], |s| [0.0, 0.0, s.derived.bextz])
    }

    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        match &physics.gravity {
            Some(g) if g.g == 1.0 => {}
            Some(g) => {
                return Err(invalid(
                    "physics.gravity.G",
                    g.g,
                    "sphere_in_box works in G = 1 code units (udist, umass set utime)",
                ))
            }
            None => {
                return Err(invalid(
                    "physics.gravity",
                    "absent",
                    "the sphere_in_box cloud is self-gravitating",
                ))
            }
        }
        if physics.eos.has_energy() {
            return Err(invalid(
                "physics.eos",
                format!("{:?}", physics.eos),
                "sphere_in_box sets no internal energy: use a barotropic or isothermal EOS (Phantom: type = \"phantom_barotropic\")",
            ));
        }
        if !same(physics.hfact(), self.hfact) {
            return Err(invalid(
                "setup.hfact",
                self.hfact,
                &format!(
                    "differs from the physics' h_fact {} (the lattice h guesses use the setup's)",
                    physics.hfact()
                ),
            ));
        }
        let ic = sphere_in_box(self)?;
        let b0 = ic.derived.b_field;
        if b0 != [0.0; 3] {
            require_mhd(physics, "sphere_in_box has a field (masstoflux > 0)")?;
        }
        let d = &ic.derived;
        let domain = if self.isolated {
            let r = 1.5 * self.r_sphere;
            Domain {
                lo: [-r; 3],
                hi: [r; 3],
                periodic: [false; 3],
            }
        } else {
            Domain {
                lo: d.box_lo,
                hi: d.box_hi,
                periodic: [true; 3],
            }
        };
        let mut p = to_particles(&ic.particles, physics);
        // Phantom's start-up: converge h–ρ, then B/ρ := B_setup/ρ_SPH (spec §1.5).
        with_kernel!(physics.kernel, K, {
            density_h::<K, CellList>(&mut p, &domain, physics.hfact(), physics.tol_h)?;
        });
        if let Some(m) = p.mhd.as_mut() {
            for (br, rho) in m.b_rho.iter_mut().zip(&p.rho) {
                *br = [b0[0] / rho, b0[1] / rho, b0[2] / rho];
            }
        }
        Ok((p, domain))
    }
}

/// `eos = { type = "phantom_barotropic" }` with nothing filled in (the setup's values follow).
pub fn phantom_eos() -> Eos {
    Eos::PhantomBarotropic(PhantomBarotropic::default())
}

#[cfg(test)]
mod tests {
    use crate::scene::Scene;

    fn scene(np: usize) -> Scene {
        Scene::from_toml(&format!(
            r#"
[setup]
type = "sphere_in_box"
np = {np}
[physics]
eos = {{ type = "phantom_barotropic" }}
[physics.mhd]
cleaning = {{}}
[physics.gravity]
[run]
t_end = 1.0
"#
        ))
        .unwrap()
    }

    /// The scene's EOS is filled with the set-up's K, K₂ (spec §1.2: polyk = 0.0360991384,
    /// polyk2 = 1.08297415) and ρ_crit0 as the `.in` file reads it back (9.893e-19 g cm⁻³).
    #[test]
    fn resolve_fills_the_barotropic_eos() {
        let s = scene(5000);
        let crate::sph::eos::Eos::PhantomBarotropic(b) = &s.physics.eos else {
            panic!("eos changed type")
        };
        let e = b.build().unwrap();
        eprintln!(
            "polyk = {:.10}, polyk2 = {:.9}, rho_crit0 = {:e} g/cm^3",
            e.polyk(),
            e.polyk2(),
            b.params.as_ref().unwrap().rho_crit0
        );
        assert!((e.polyk() / 0.0360991384 - 1.0).abs() < 1e-8);
        assert!((e.polyk2() / 1.08297415 - 1.0).abs() < 1e-8);
        assert_eq!(b.params.as_ref().unwrap().rho_crit0, 9.893e-19);
    }

    /// Phantom's start-up (spec §1.5): h–ρ converged on the lattice guesses (h within a factor
    /// 1.5 of h_fact (m/ρ_nominal)^{1/3} of its region: no runaway at the sphere's edge), and
    /// B/ρ · ρ_SPH = the set-up field to round-off (2 ulp).
    #[test]
    fn build_converges_h_and_sets_the_field_exactly() {
        let s = scene(5000);
        let (p, _) = s.setup.build(&s.physics).unwrap();
        let (hmin, hmax) =
            p.h.iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &h| (a.min(h), b.max(h)));
        let m = p.m[0];
        let rho0 = 3.73019398e-3;
        let (h_in, h_out) = (1.2 * (m / rho0).cbrt(), 1.2 * (m * 30.0 / rho0).cbrt());
        eprintln!(
            "N = {}, h in [{hmin:.4}, {hmax:.4}]; nominal sphere {h_in:.4}, medium {h_out:.4}",
            p.len()
        );
        assert_eq!(p.len(), 8387);
        assert!(hmin > h_in / 1.5 && hmax < 1.5 * h_out);
        let b0 = 8.92617638e-3;
        let mhd = p.mhd.as_ref().unwrap();
        let worst = mhd
            .b_rho
            .iter()
            .zip(&p.rho)
            .map(|(br, r)| ((br[2] * r) / -b0 - 1.0).abs())
            .fold(0.0, f64::max);
        eprintln!("max |B_z rho / (-B0) - 1| = {worst:.2e} (B0 to 9 digits: bound 1e-8)");
        assert!(worst < 1e-8);
        let spread = mhd
            .b_rho
            .iter()
            .zip(&p.rho)
            .map(|(br, r)| br[2] * r)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
        let ulps = (spread.1 - spread.0) / (f64::EPSILON * b0);
        eprintln!("B_z spread over particles = {ulps:.1} ulp (bound 2)");
        assert!(ulps <= 2.0);
    }
}
