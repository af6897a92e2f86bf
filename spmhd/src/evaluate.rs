//! One evaluation of all time derivatives: density loop → B recovery → gradients → equation of
//! state → non-ideal η (only if the scene names it) → Cullen–Dehnen target → force loop (DESIGN.md
//! "a step is"), over an [`ActiveSet`]. With `[physics.gravity]`: ζ right after the h–ρ
//! iteration and the tree gravity before the force loop, which adds it (`gravity::stage`).
use crate::config::{NeighbourSearchKind, Physics, TimestepParams, Viscosity};
use crate::error::Result;
use crate::force::force;
use crate::neighbours::tree::TreeSearch;
use crate::neighbours::{CellList, Domain, NeighbourList};
use crate::sph::density::{density_h_zeta, gradients, recover_b, DensityStats};
use crate::sph::eos::equation_of_state;
use crate::sph::viscosity::update_alpha_loc;
use crate::state::{ActiveSet, Particles, SplitCache};
use crate::timestep::Timesteps;
use crate::with_kernel;
use std::sync::Arc;

/// Wall time spent in each stage of [`evaluate`] and in the block integrator's per-substep work,
/// summed over the process (one `Instant` pair per stage per evaluation: tens of ns against
/// milliseconds). Read by `examples/partial_cost.rs scene …` for the per-stage split.
pub mod stage_times {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Instant;

    /// The stages, in the order they run ("gravity_tree": the tree build or refit, a part of
    /// "gravity"; "diagnostics": the step record after a substep, `Simulation::record`).
    pub const NAMES: [&str; 12] = [
        "density_h",
        "zeta",
        "recover_b_gradients",
        "eos",
        "eta",
        "alpha_loc",
        "gravity",
        "force",
        "block_substep",
        "block_bins",
        "gravity_tree",
        "diagnostics",
    ];
    const STAGES: usize = NAMES.len();
    static NS: [AtomicU64; STAGES] = [const { AtomicU64::new(0) }; STAGES];
    /// The stages' time since the last [`count_substep`] (moved into its bucket there).
    static NS_STEP: [AtomicU64; STAGES] = [const { AtomicU64::new(0) }; STAGES];

    /// Add the time since `t0` to stage `k` (an index into [`NAMES`]) and return now.
    #[inline]
    pub fn lap(k: usize, t0: Instant) -> Instant {
        let now = Instant::now();
        let ns = (now - t0).as_nanos() as u64;
        NS[k].fetch_add(ns, Ordering::Relaxed);
        NS_STEP[k].fetch_add(ns, Ordering::Relaxed);
        now
    }

    static ITERATIONS: AtomicU64 = AtomicU64::new(0);
    static ITERATED: AtomicU64 = AtomicU64::new(0);

    /// Add one density evaluation's h–ρ Newton iterations and the number of particles iterated.
    pub fn count_iterations(iterations: usize, iterated: usize) {
        ITERATIONS.fetch_add(iterations as u64, Ordering::Relaxed);
        ITERATED.fetch_add(iterated as u64, Ordering::Relaxed);
    }

    /// (Newton iterations, particles iterated) so far.
    pub fn iterations() -> (u64, u64) {
        (
            ITERATIONS.load(Ordering::Relaxed),
            ITERATED.load(Ordering::Relaxed),
        )
    }

    /// Block substeps by active count: bucket k holds those with 2^k ≤ active < 2^(k+1).
    const BUCKETS: usize = 33;
    static SUB_N: [AtomicU64; BUCKETS] = [const { AtomicU64::new(0) }; BUCKETS];
    static SUB_ACTIVE: [AtomicU64; BUCKETS] = [const { AtomicU64::new(0) }; BUCKETS];
    static SUB_NS: [AtomicU64; BUCKETS] = [const { AtomicU64::new(0) }; BUCKETS];
    static SUB_STAGE: [[AtomicU64; STAGES]; BUCKETS] =
        [const { [const { AtomicU64::new(0) }; STAGES] }; BUCKETS];

    /// Bucket k of an active count: 2^k ≤ active < 2^(k+1).
    fn bucket(active: usize) -> usize {
        (usize::BITS - active.max(1).leading_zeros() - 1) as usize
    }

    /// Add one block substep of `active` particles that took the wall time since `t0`; the
    /// stage times since the previous call go to its bucket ([`substep_stages`]).
    pub fn count_substep(active: usize, t0: Instant) {
        let k = bucket(active);
        SUB_N[k].fetch_add(1, Ordering::Relaxed);
        SUB_ACTIVE[k].fetch_add(active as u64, Ordering::Relaxed);
        SUB_NS[k].fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        for (s, t) in SUB_STAGE[k].iter().zip(NS_STEP.iter()) {
            s.fetch_add(t.swap(0, Ordering::Relaxed), Ordering::Relaxed);
        }
    }

    /// The step record's time (stage "diagnostics") of the substep of `active` particles
    /// counted last, moved to its bucket.
    pub fn count_diagnostics(active: usize, t0: Instant) {
        let ns = t0.elapsed().as_nanos() as u64;
        NS[STAGES - 1].fetch_add(ns, Ordering::Relaxed);
        SUB_STAGE[bucket(active)][STAGES - 1].fetch_add(ns, Ordering::Relaxed);
    }

    /// Seconds per stage of the substeps of each occupied bucket of [`count_substep`]:
    /// (smallest active count 2^k, seconds per stage in [`NAMES`]' order).
    pub fn substep_stages() -> Vec<(u64, Vec<f64>)> {
        (0..BUCKETS)
            .filter(|&k| SUB_N[k].load(Ordering::Relaxed) > 0)
            .map(|k| {
                let s = SUB_STAGE[k]
                    .iter()
                    .map(|t| t.load(Ordering::Relaxed) as f64 * 1e-9)
                    .collect();
                (1u64 << k, s)
            })
            .collect()
    }

    /// The occupied buckets of [`count_substep`]: (smallest active count 2^k, substeps,
    /// particle-steps, wall seconds).
    pub fn substeps() -> Vec<(u64, u64, u64, f64)> {
        (0..BUCKETS)
            .filter(|&k| SUB_N[k].load(Ordering::Relaxed) > 0)
            .map(|k| {
                (
                    1u64 << k,
                    SUB_N[k].load(Ordering::Relaxed),
                    SUB_ACTIVE[k].load(Ordering::Relaxed),
                    SUB_NS[k].load(Ordering::Relaxed) as f64 * 1e-9,
                )
            })
            .collect()
    }

    /// Seconds per stage so far.
    pub fn seconds() -> Vec<(&'static str, f64)> {
        NAMES
            .iter()
            .zip(NS.iter())
            .map(|(n, t)| (*n, t.load(Ordering::Relaxed) as f64 * 1e-9))
            .collect()
    }
}

/// What one `derivs` call leaves besides the rates stored in the particles.
#[derive(Clone, Debug)]
pub struct DerivInfo {
    /// The force neighbour list (shared with the split-diffusion cache, not copied).
    pub list: Arc<NeighbourList>,
    pub density: DensityStats,
    pub dt: Timesteps,
}

/// Full derivative evaluation of every particle ([`evaluate`] over [`ActiveSet::all`]).
pub fn derivs(
    p: &mut Particles,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
) -> Result<DerivInfo> {
    evaluate(p, &ActiveSet::all(p.len()), domain, physics, ts)
}

/// One evaluation of the rates of the particles in `active`, as ordered stages. With a partial set
/// (block timesteps) the inactive particles enter every sum with the values they hold (predicted
/// by the integrator) and keep their h, ρ, Ω, gradients and rates: the h–ρ iteration, the
/// gradient sums and the force pair loop run over the active set only; η is renewed for the
/// active particles and those their force lists read; the neighbour gather and the per-particle
/// EOS and B recovery still run over all (`integrate::block`).
pub fn evaluate(
    p: &mut Particles,
    active: &ActiveSet,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
) -> Result<DerivInfo> {
    if active.total() != p.len() {
        return Err(crate::error::invalid(
            "active set",
            format!("{} of {}", active.total(), p.len()),
            "the set must refer to this particle set",
        ));
    }
    if active.is_all() {
        p.inactive.clear();
    } else {
        // Refilled in place: the buffer keeps its capacity between substeps.
        p.inactive.clear();
        p.inactive.resize(p.len(), true);
        for a in active.iter() {
            p.inactive[a] = false;
        }
    }
    let r = stages(p, domain, physics, ts, false);
    p.inactive.clear();
    r
}

/// [`derivs`] for particles that have not moved since the last evaluation of all of them, with
/// only B changed (the split diffusion that opens a dt_max interval of block steps,
/// `integrate::block`): the self-gravity field and φ stored by that evaluation are kept instead of
/// walking the tree again. The walk would rebuild the same tree from the same positions and h and
/// return the same field, so the result is that of [`derivs`] at about half the cost on a
/// self-gravitating cloud (the walk is ~55 % of a collapse's evaluation).
pub fn derivs_same_positions(
    p: &mut Particles,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
) -> Result<DerivInfo> {
    p.inactive.clear();
    stages(p, domain, physics, ts, true)
}

fn stages(
    p: &mut Particles,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
    keep_gravity: bool,
) -> Result<DerivInfo> {
    let hfact = physics.hfact();
    let cd = match physics.viscosity {
        Viscosity::CullenDehnen {
            alpha_min,
            alpha_max,
            ..
        } => Some((alpha_min, alpha_max)),
        _ => None,
    };
    use stage_times::lap;
    with_kernel!(physics.kernel, K, {
        let t = std::time::Instant::now();
        // ζ of the gravity stage is summed inside the h–ρ loop (same neighbours, h and ρ as Ω).
        let soft = physics
            .gravity
            .is_some()
            .then(|| crate::gravity::Softening::for_kind(physics.kernel));
        let (gather, density) = match physics.neighbours {
            NeighbourSearchKind::CellList => {
                density_h_zeta::<K, CellList>(p, domain, hfact, physics.tol_h, soft.as_ref())?
            }
            NeighbourSearchKind::Tree => {
                density_h_zeta::<K, TreeSearch>(p, domain, hfact, physics.tol_h, soft.as_ref())?
            }
        };
        let t = lap(0, t);
        stage_times::count_iterations(density.iterations, density.iterated);
        let t = lap(1, t);
        recover_b(p);
        let list = Arc::new(gradients::<K>(p, &gather, domain, cd.is_some()));
        let t = lap(2, t);
        // Boundary particles were active in this (the first) density call only (spec §9.1(b)).
        p.boundary_frozen = true;
        equation_of_state(p, &physics.eos)?;
        let t = lap(3, t);
        if let Some(ni) = physics.mhd.as_ref().and_then(|m| m.nonideal.as_ref()) {
            let needed = (!p.inactive.is_empty()).then(|| read_by_force(p, &list));
            crate::nonideal::update_eta(p, ni, needed.as_deref())?;
        }
        let t = lap(4, t);
        if let Some((amin, amax)) = cd {
            update_alpha_loc(p, amin, amax);
        }
        let t = lap(5, t);
        if let Some(g) = physics.gravity.as_ref().filter(|_| !keep_gravity) {
            crate::gravity::stage::update_gravity(p, g.params(physics.kernel), domain)?;
        }
        let t = lap(6, t);
        let dt = force::<K>(p, &list, domain, physics, ts);
        lap(7, t);
        if physics
            .mhd
            .as_ref()
            .and_then(|m| m.nonideal.as_ref())
            .is_some_and(|ni| ni.split())
        {
            if let Some(m) = p.mhd.as_mut() {
                m.split = Some(SplitCache {
                    list: Arc::clone(&list),
                    dt_diff: dt.diffusion,
                });
            }
        }
        Ok(DerivInfo { list, density, dt })
    })
}

/// The particles the force loop of a partial evaluation reads: the active ones and every
/// particle in an active one's force list.
fn read_by_force(p: &Particles, list: &NeighbourList) -> Vec<bool> {
    let mut needed = vec![false; p.len()];
    for a in p.active_indices() {
        needed[a] = true;
        for &j in list.of(a) {
            needed[j as usize] = true;
        }
    }
    needed
}

/// Force loop only, with the density-loop results kept (the velocity iteration, spec §8).
pub fn force_again(
    p: &mut Particles,
    list: &NeighbourList,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
) -> Result<Timesteps> {
    recover_b(p);
    equation_of_state(p, &physics.eos)?;
    Ok(with_kernel!(
        physics.kernel,
        K,
        force::<K>(p, list, domain, physics, ts)
    ))
}
