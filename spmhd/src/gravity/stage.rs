//! Self-gravity as a stage of one evaluation (`evaluate`), only for a scene with
//! `[physics.gravity]`:
//!
//! 1. in the h–ρ iteration (`sph::density::density_h_zeta`, which `evaluate` calls with the
//!    scene's softening): ζ_a = −(h_a/3ρ_a)(1/h_a²) Σ_b m_b ψ(q_ab) (PM07 eq. 26, [`super::zeta`])
//!    over the density loop's own gather neighbours (r < R h_a at the converged h) plus a itself —
//!    the same neighbours, h and ρ as Ω, so ζ and Ω belong to one iteration. [`update_zeta`] is
//!    the same sum as a separate pass over the finished gather list, bit for bit (the reference
//!    of the density loop's test);
//! 2. before the hydrodynamic force loop, [`update_gravity`]: a tree over (x, m, h) is built anew
//!    at every evaluation of all particles (positions move every step and h with them; a rebuild
//!    costs a small fraction of the walk, `nimhd bench gravity`) and refitted at the partial ones
//!    of block timesteps, and the field of [`super::Gravity::accelerations`] is stored for the
//!    active particles. The force loop adds the stored field to each active particle's
//!    acceleration before it takes dt_f = C_force √(h/|a|) of the total (Phantom has no separate
//!    gravity limit, collapse.md §3.7), so the bins of block timesteps see the total too.
//!
//! With block timesteps (a partial active set) only the active particles get a new ζ, field and φ;
//! the inactive ones keep those of their last active step (collapse.md §3.3, as Phantom's stored ζ).
//! E_pot = ½ Σ m φ is summed over every particle's stored φ, so it is the total potential energy
//! whenever all particles were active (at every dt_max interval end, where dumps and diagnostics
//! fall). The velocity iteration (`force_again`) redoes the force loop at fixed positions and h,
//! which adds the same stored field again.
use super::{GradH, Gravity, GravityParams, GroupRule, Softening, PARTIAL_RULE};
use crate::error::Result;
use crate::neighbours::tree::Tree;
use crate::neighbours::{Domain, NeighbourList};
use crate::state::{Particles, TreeCache};
use crate::vec3::{norm2, sub};
use rayon::prelude::*;

/// ζ of every active particle from the density loop's gather list (row a = particle a): the sum
/// `density_h_zeta` forms inside the h–ρ loop, as a separate pass.
pub fn update_zeta(p: &mut Particles, gather: &NeighbourList, domain: &Domain, soft: &Softening) {
    let (x, m, h, rho) = (&p.x, &p.m, &p.h, &p.rho);
    let inactive = &p.inactive;
    let Some(g) = p.gravity.as_mut() else {
        return;
    };
    let psi0 = soft.psi(0.0);
    g.zeta.par_iter_mut().enumerate().for_each(|(a, z)| {
        if !inactive.is_empty() && inactive[a] {
            return;
        }
        let hi = 1.0 / h[a];
        let mut s = m[a] * psi0;
        for &j in gather.of(a) {
            let j = j as usize;
            let r = norm2(domain.nearest(sub(x[a], x[j]))).sqrt();
            s += m[j] * soft.psi(r * hi);
        }
        *z = super::zeta(h[a], rho[a], s);
    });
}

/// Solve the self-gravity of all particles at the active ones and store their field and φ
/// (module docs); E_pot from every particle's stored φ.
///
/// The tree: an evaluation of all particles builds it anew (global steps always; block steps at
/// every dt_max interval end and at the start); with block timesteps (`Particles::dt_own`
/// allocated) it is kept, with the positions it was built from, and each partial evaluation
/// refits it — the same node structure with every node's box, mass, centre of mass, quadrupole
/// and h_max recomputed from the current particles, O(N) instead of the build's O(N log N)
/// (`spmhd/BENCHMARKS.md`, block-timestep section). The opening criterion uses the refitted
/// sizes, so the accuracy holds; nodes only grow looser as the particles drift within one
/// interval (test `refitted_tree_is_as_accurate_as_a_rebuilt_one`).
pub fn update_gravity(p: &mut Particles, params: GravityParams, domain: &Domain) -> Result<()> {
    let n = p.len();
    let all = p.inactive.is_empty();
    // A partial evaluation walks from groups of active particles with their own geometry
    // (`groups::PARTIAL_RULE`, issue 13); a full one from the tree's nodes, as global steps do.
    let grav =
        Gravity::new(params)?.with_groups(if all { GroupRule::Nodes } else { PARTIAL_RULE })?;
    let keep = p.dt_own.len() == n;
    let active: Vec<usize> = if all {
        (0..n).collect()
    } else {
        let inactive = &p.inactive;
        (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&a| !inactive[a])
            .collect()
    };
    let Some(g) = p.gravity.as_mut() else {
        return Err(crate::error::invalid(
            "particles.gravity",
            "absent",
            "the scene has [physics.gravity] but the particles hold no gravity storage",
        ));
    };
    let gradh = Some(GradH {
        zeta: &g.zeta,
        omega: &p.omega,
    });
    let clock = std::time::Instant::now();
    let field = if all || !keep {
        let tree = Tree::build(&p.x, &p.m, &p.h, domain)?;
        crate::evaluate::stage_times::lap(10, clock);
        let f = grav.accelerations(&tree, gradh, &active)?;
        if keep {
            g.built_at.clone_from(&p.x);
            g.tree = TreeCache(Some(Box::new(tree)));
        } else {
            g.built_at.clear();
            g.tree = TreeCache(None);
        }
        f
    } else {
        let mut tree = match g.tree.0.take() {
            Some(t) => t,
            // After a restart: the structure of the last build, from its positions.
            None if g.built_at.len() == n => {
                Box::new(Tree::build(&g.built_at, &p.m, &p.h, domain)?)
            }
            None => Box::new(Tree::build(&p.x, &p.m, &p.h, domain)?),
        };
        tree.refit(&p.x, &p.m, &p.h)?;
        crate::evaluate::stage_times::lap(10, clock);
        let f = grav.accelerations(&tree, gradh, &active)?;
        g.tree = TreeCache(Some(tree));
        f
    };
    if all {
        g.accel = field.accel;
        g.phi = field.phi;
    } else {
        for (k, &a) in active.iter().enumerate() {
            g.accel[a] = field.accel[k];
            g.phi[a] = field.phi[k];
        }
    }
    g.e_pot = 0.5 * g.phi.iter().zip(&p.m).map(|(f, m)| f * m).sum::<f64>();
    Ok(())
}
