//! The split Ohmic + ambipolar step: the non-ideal operator ([`SplitDiffusion`]) advanced over dt
//! by AAG96 STS or RKL2 ([`super::sts`]) in equal super-steps under the cap in effect. The global
//! leapfrog calls it once a step (`leapfrog`), the block leapfrog once a dt_max interval, at its
//! start (`block`, [`diffuse_cached`]).
use super::sts::{self, Diffusion};
use crate::config::nonideal::{Integrator, NonIdeal};
use crate::config::Physics;
use crate::error::{invalid, Result};
use crate::kernel::Kernel;
use crate::neighbours::{Domain, NeighbourList};
use crate::nonideal::SplitDiffusion;
use crate::state::Particles;

impl<K: Kernel> Diffusion for SplitDiffusion<'_, K> {
    fn rate(&mut self, y: &[f64], dydt: &mut [f64]) {
        SplitDiffusion::rate(self, y, dydt)
    }
}

/// Number of equal super-steps dt is cut into: ⌈dt/(max_ratio dt_diff)⌉ (1 without a cap).
pub fn super_steps(dt: f64, dt_diff: f64, max_ratio: Option<f64>) -> usize {
    match max_ratio {
        Some(r) if dt > r * dt_diff => (dt / (r * dt_diff)).ceil().min(1e6) as usize,
        _ => 1,
    }
}

/// Advance the Ohmic + ambipolar part by dt with STS or RKL2 (operator split, between the first
/// kick and the drift, `integrate`), in [`super_steps`] equal super-steps under the cap in effect;
/// `dt_diff` = min(dt_O, dt_A) of the last evaluation. Returns the number of evaluations of L.
pub fn diffuse<K: Kernel>(
    p: &mut Particles,
    list: &NeighbourList,
    domain: &Domain,
    ni: &NonIdeal,
    dt: f64,
    dt_diff: f64,
) -> Result<usize> {
    if !dt_diff.is_finite() {
        return Ok(0); // η = 0 everywhere: nothing to diffuse
    }
    let mut y;
    let evals;
    {
        let mut op = SplitDiffusion::<K>::new(p, list, domain, ni);
        y = op.pack();
        let mut scr = sts::Scratch::default();
        let map = |e: sts::StsError| {
            invalid(
                "physics.mhd.nonideal.integrator",
                ni.integrator.name(),
                &e.to_string(),
            )
        };
        let pieces = super_steps(dt, dt_diff, ni.super_step_cap());
        let dt_s = dt / pieces as f64;
        for _ in 0..pieces {
            match ni.integrator {
                Integrator::Explicit => return Ok(0),
                Integrator::Sts => {
                    sts::sts_step(&mut op, &mut y, dt_s, dt_diff, &mut scr).map_err(map)?;
                }
                Integrator::Rkl2 => {
                    let s = sts::rkl2_stages(dt_s, dt_diff).map_err(map)?;
                    sts::rkl2_step(&mut op, &mut y, dt_s, s, &mut scr);
                }
            }
        }
        evals = op.evaluations;
    }
    let n = p.len();
    if let Some(m) = p.mhd.as_mut() {
        for i in 0..n {
            m.b_rho[i] = [y[3 * i], y[3 * i + 1], y[3 * i + 2]];
        }
    }
    if let Some(t) = p.thermal.as_mut() {
        t.u.copy_from_slice(&y[3 * n..]);
    }
    Ok(evals)
}

/// [`diffuse`] over dt for a scene whose non-ideal integrator is split (0 evaluations otherwise),
/// with the neighbour list and dt_diff the last evaluation left in [`crate::state::SplitCache`];
/// B is recovered from the new B/ρ. The global leapfrog calls it between its first kick and the
/// drift, the block leapfrog at each interval end, where that evaluation was of every particle.
pub fn diffuse_cached(
    p: &mut Particles,
    domain: &Domain,
    physics: &Physics,
    dt: f64,
) -> Result<usize> {
    let Some(ni) = physics
        .mhd
        .as_ref()
        .and_then(|m| m.nonideal.as_ref())
        .filter(|ni| ni.split())
    else {
        return Ok(0);
    };
    let Some(cache) = p.mhd.as_ref().and_then(|m| m.split.clone()) else {
        return Err(invalid(
            "physics.mhd.nonideal.integrator",
            ni.integrator.name(),
            "split diffusion without a prior evaluation of the particles (no neighbour list)",
        ));
    };
    let n = crate::with_kernel!(
        physics.kernel,
        K,
        diffuse::<K>(p, &cache.list, domain, ni, dt, cache.dt_diff)?
    );
    crate::sph::density::recover_b(p);
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nonideal::RKL2_MAX_RATIO;

    #[test]
    fn super_step_cap_splits_the_step() {
        assert_eq!(super_steps(10.0, 1.0, None), 1);
        assert_eq!(super_steps(10.0, 1.0, Some(25.0)), 1);
        assert_eq!(super_steps(100.0, 1.0, Some(25.0)), 4);
        assert_eq!(super_steps(100.1, 1.0, Some(25.0)), 5);
        let scene = |extra: &str| {
            crate::scene::Scene::from_toml(&format!(
                r#"
[setup]
type = "sine_decay"
nx = 8
slab = 6
[physics]
eos = {{ type = "isothermal", cs = 1.0 }}
[physics.mhd.nonideal]
eta = {{ type = "semi_constant", C_OR = 0.1 }}
{extra}
[run]
t_end = 1.0
"#
            ))
        };
        let cap = |extra: &str| {
            scene(extra)
                .unwrap()
                .physics
                .mhd
                .unwrap()
                .nonideal
                .unwrap()
                .super_step_cap()
        };
        assert_eq!(cap("integrator = \"sts\""), None);
        assert_eq!(cap("integrator = \"rkl2\""), Some(RKL2_MAX_RATIO));
        assert_eq!(cap("integrator = \"sts\"\nmax_ratio = 5"), Some(5.0));
        assert_eq!(
            super_steps(1e9, 1.0, cap("integrator = \"rkl2\"\nmax_ratio = inf")),
            1
        );
        let e = scene("integrator = \"rkl2\"\nmax_ratio = 0.5")
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_ratio") && e.contains("0.5"), "{e}");
        // diffuse_cached: nothing to do for an explicit scene; an error naming the integrator
        // for a split one whose particles were never evaluated (no neighbour list cached).
        for (integ, want_err) in [("explicit", false), ("rkl2", true)] {
            let mut sc = scene(&format!("integrator = \"{integ}\"")).unwrap();
            sc.setup.resolve(&mut sc.physics).unwrap();
            let (mut p, dom) = sc.setup.build(&sc.physics).unwrap();
            let r = diffuse_cached(&mut p, &dom, &sc.physics, 0.1);
            match (r, want_err) {
                (Ok(n), false) => assert_eq!(n, 0),
                (Err(e), true) => {
                    let e = e.to_string();
                    assert!(e.contains("integrator") && e.contains("rkl2"), "{e}");
                }
                (r, _) => panic!("{integ}: {r:?}"),
            }
        }
    }
}
