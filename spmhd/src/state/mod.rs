//! Particles as a structure of arrays. Optional physics has optional storage: the thermal arrays
//! exist only with an energy equation, the MHD arrays only with magnetic fields, ψ only with
//! cleaning, α only with the Cullen–Dehnen switch.
//!
//! [`ActiveSet`] names the particles an evaluation updates (`evaluate`); the non-ideal per-particle
//! state (nicil warm starts, the split-diffusion cache) is in [`nonideal`].
use crate::vec3::Vec3;

mod active;
pub mod nonideal;

pub use active::ActiveSet;
pub use nonideal::{NetworkState, SplitCache};

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thermal {
    /// Specific internal energy u.
    pub u: Vec<f64>,
    /// du/dt from the last force evaluation.
    pub dudt: Vec<f64>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cleaning {
    /// ψ̃ = ψ/c_h, the evolved cleaning field (Tricco, Price & Bate 2016).
    pub psi: Vec<f64>,
    /// dψ̃/dt from the last force evaluation.
    pub dpsidt: Vec<f64>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Magnetic {
    /// Evolved variable B/ρ.
    pub b_rho: Vec<Vec3>,
    /// d(B/ρ)/dt from the last force evaluation.
    pub db_rho_dt: Vec<Vec3>,
    /// B = ρ (B/ρ) with the current density (derived).
    pub b: Vec<Vec3>,
    /// Difference-form ∇·B (spec §2).
    pub divb: Vec<f64>,
    /// J = ∇×B (spec §2).
    pub curlb: Vec<Vec3>,
    /// |∇B| = (Σ_ij (∂_j B_i)²)^{1/2}, only for the Tricco & Price (2013) switch (else empty).
    pub gradb: Vec<f64>,
    pub cleaning: Option<Cleaning>,
    /// Non-ideal coefficients (η_O, η_H, η_A) in code units from the last evaluation (empty for
    /// ideal MHD; `nonideal::eta`).
    pub eta: Vec<[f64; 3]>,
    /// nicil warm-start ionisation per particle (only when the scene asks for the network).
    pub network: Option<NetworkState>,
    /// Neighbour list and dt_diff of the last evaluation, kept only for STS/RKL2 (`nonideal::split`).
    pub split: Option<SplitCache>,
}

/// Self-gravity's per-particle state (only when the scene has `[physics.gravity]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SelfGravity {
    /// The gravitational part of `Particles::a` from the last evaluation (kept so the velocity
    /// iteration, which redoes only the hydrodynamic force at fixed positions, can add it back).
    pub accel: Vec<Vec3>,
    /// Potential per unit mass φ_a (`gravity` module docs).
    pub phi: Vec<f64>,
    /// ζ_a of PM07 (gradient-of-h term of the softened force), from the density stage.
    pub zeta: Vec<f64>,
    /// E_pot = ½ Σ m_a φ_a of the last evaluation.
    pub e_pot: f64,
    /// Block timesteps only: the positions the gravity tree was last built from (at the last
    /// evaluation of all particles; empty: none). Substeps in between refit that tree, whose
    /// structure depends on these positions alone, so a restart rebuilds the same tree from them.
    pub built_at: Vec<Vec3>,
    /// The tree of `built_at`, refitted at each partial evaluation (derived: not compared, not
    /// dumped; rebuilt from `built_at` when absent).
    pub tree: TreeCache,
}

/// A cache derived from other stored data: equal whatever it holds.
#[derive(Clone, Debug, Default)]
pub struct TreeCache(pub Option<Box<crate::neighbours::tree::Tree>>);

impl PartialEq for TreeCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// [`Particles::skips_density`] from the three fields it reads, so that a loop can ask it while
/// it writes other arrays of the same particles.
#[derive(Clone, Copy, Debug)]
pub struct DensitySkips<'a> {
    fixed: &'a [bool],
    frozen: bool,
    inactive: &'a [bool],
}

impl<'a> DensitySkips<'a> {
    /// From `Particles::fixed`, `Particles::boundary_frozen` and `Particles::inactive`.
    pub fn of(fixed: &'a [bool], frozen: bool, inactive: &'a [bool]) -> Self {
        DensitySkips {
            fixed,
            frozen,
            inactive,
        }
    }

    /// Particle `i` keeps its h, ρ, Ω and gradients.
    pub fn skips(&self, i: usize) -> bool {
        (self.frozen && !self.fixed.is_empty() && self.fixed[i])
            || (!self.inactive.is_empty() && self.inactive[i])
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    pub x: Vec<Vec3>,
    pub v: Vec<Vec3>,
    pub m: Vec<f64>,
    pub h: Vec<f64>,
    /// Acceleration from the last force evaluation.
    pub a: Vec<Vec3>,
    // Derived by the density loop:
    pub rho: Vec<f64>,
    /// Ω_a (grad-h term, spec §2).
    pub omega: Vec<f64>,
    pub divv: Vec<f64>,
    pub curlv: Vec<Vec3>,
    // Derived by the equation of state:
    pub pressure: Vec<f64>,
    pub cs: Vec<f64>,
    /// Cullen–Dehnen: evolved α, d(∇·v)/dt and the target α_loc (empty otherwise).
    pub alpha: Vec<f64>,
    pub ddivvdt: Vec<f64>,
    pub alpha_loc: Vec<f64>,
    pub thermal: Option<Thermal>,
    pub mhd: Option<Magnetic>,
    /// Self-gravity (None: the scene has no `[physics.gravity]`; nothing of it is computed).
    pub gravity: Option<SelfGravity>,
    /// Boundary particles: never kicked (v, u, B/ρ, ψ̃ stay at their set values), they drift and
    /// take part in every sum as neighbours (Phantom's shock-tube boundaries). Empty: none.
    pub fixed: Vec<bool>,
    /// Set by the first [`crate::evaluate::derivs`] call: from then on the density loop leaves the
    /// boundary particles' own h, ρ, Ω and gradients (∇·v, ∇×v, d(∇·v)/dt, ∇·B, ∇×B, |∇B|) as
    /// they were — Phantom treats boundary particles as active in the first density call only
    /// (`set_boundaries_to_active`, spec §9.1(b)), so their ρ = m (h_fact/h)³ stays at its first
    /// value. A dump is written after that call, so [`crate::io::dump::read`] sets it.
    pub boundary_frozen: bool,
    /// Block timesteps: particles outside the current evaluation's active set (set by
    /// [`crate::evaluate::evaluate`] for the evaluation only; empty: all active). An inactive
    /// particle keeps its h, ρ, Ω, gradients and rates; it only gathers neighbours.
    pub inactive: Vec<bool>,
    /// Block timesteps: each particle's own step min(dt_C, dt_f, dt_ψ, dt_O, dt_H, dt_A) from its
    /// last force evaluation (empty with global steps: the force loop then only reduces).
    pub dt_own: Vec<f64>,
}

/// Which optional arrays a particle set holds (from the scene's physics: `config::Physics`
/// converts into this, so the state does not depend on the configuration types).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Storage {
    /// Thermal block (an energy equation).
    pub energy: bool,
    /// Cullen–Dehnen arrays with this initial α (None: constant or no viscosity).
    pub alpha0: Option<f64>,
    pub mhd: Option<MhdStorage>,
    /// Self-gravity arrays (a scene with `[physics.gravity]`).
    pub gravity: bool,
}

/// The optional parts of the MHD block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MhdStorage {
    /// |∇B| (Tricco & Price switch).
    pub gradb: bool,
    pub cleaning: bool,
    /// η per particle (non-ideal MHD).
    pub eta: bool,
    /// nicil warm starts (network mode).
    pub network: bool,
}

impl Particles {
    /// Allocate for `n` particles with the given storage (`&Physics` converts). Positions,
    /// velocities, masses, h (and u, B/ρ where present) are then filled by a setup.
    pub fn new(n: usize, storage: impl Into<Storage>) -> Self {
        let st: Storage = storage.into();
        let z3 = vec![[0.0; 3]; n];
        let z = vec![0.0; n];
        let cd = st.alpha0.is_some();
        let alpha0 = st.alpha0.unwrap_or(0.0);
        Particles {
            x: z3.clone(),
            v: z3.clone(),
            m: z.clone(),
            h: z.clone(),
            a: z3.clone(),
            rho: z.clone(),
            omega: vec![1.0; n],
            divv: z.clone(),
            curlv: z3.clone(),
            pressure: z.clone(),
            cs: z.clone(),
            alpha: if cd { vec![alpha0; n] } else { Vec::new() },
            ddivvdt: if cd { z.clone() } else { Vec::new() },
            alpha_loc: if cd { z.clone() } else { Vec::new() },
            thermal: st.energy.then(|| Thermal {
                u: z.clone(),
                dudt: z.clone(),
            }),
            mhd: st.mhd.map(|m| Magnetic {
                b_rho: z3.clone(),
                db_rho_dt: z3.clone(),
                b: z3.clone(),
                divb: z.clone(),
                curlb: z3.clone(),
                gradb: if m.gradb { z.clone() } else { Vec::new() },
                cleaning: m.cleaning.then(|| Cleaning {
                    psi: z.clone(),
                    dpsidt: z.clone(),
                }),
                eta: if m.eta { vec![[0.0; 3]; n] } else { Vec::new() },
                network: m.network.then(NetworkState::default),
                split: None,
            }),
            gravity: st.gravity.then(|| SelfGravity {
                accel: z3.clone(),
                phi: z.clone(),
                zeta: z.clone(),
                e_pot: 0.0,
                built_at: Vec::new(),
                tree: TreeCache::default(),
            }),
            fixed: Vec::new(),
            boundary_frozen: false,
            inactive: Vec::new(),
            dt_own: Vec::new(),
        }
    }

    /// Allocate the non-ideal storage that is missing (a particle set read from a version-2
    /// dump, which holds neither η nor the ionisation warm start: that restarts cold).
    pub fn ensure_nonideal(&mut self, storage: impl Into<Storage>) {
        let n = self.len();
        if let (Some(m), Some(want)) = (self.mhd.as_mut(), storage.into().mhd) {
            if want.eta && m.eta.len() != n {
                m.eta = vec![[0.0; 3]; n];
            }
            if want.network && m.network.is_none() {
                m.network = Some(NetworkState::default());
            }
        }
    }

    /// Allocate the self-gravity storage a scene needs and a dump does not hold (it is derived:
    /// the next evaluation fills it).
    pub fn ensure_gravity(&mut self, storage: impl Into<Storage>) {
        let n = self.len();
        if storage.into().gravity && self.gravity.is_none() {
            self.gravity = Some(SelfGravity {
                accel: vec![[0.0; 3]; n],
                phi: vec![0.0; n],
                zeta: vec![0.0; n],
                e_pot: 0.0,
                built_at: Vec::new(),
                tree: TreeCache::default(),
            });
        }
    }

    /// Particle `i` is a boundary particle ([`Particles::fixed`]).
    pub fn is_boundary(&self, i: usize) -> bool {
        !self.fixed.is_empty() && self.fixed[i]
    }

    /// Particle `i` is a boundary particle whose h, ρ, Ω and gradients are frozen
    /// ([`Particles::boundary_frozen`]).
    pub fn is_frozen(&self, i: usize) -> bool {
        self.boundary_frozen && self.is_boundary(i)
    }

    /// Particle `i` is outside the current evaluation's active set ([`Particles::inactive`]).
    pub fn is_inactive(&self, i: usize) -> bool {
        !self.inactive.is_empty() && self.inactive[i]
    }

    /// The particles of the current evaluation's active set (all outside a partial evaluation).
    pub fn active_indices(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).filter(|&a| !self.is_inactive(a))
    }

    /// The density loop leaves particle `i`'s h, ρ, Ω and gradients as they are: a frozen
    /// boundary particle or an inactive one.
    pub fn skips_density(&self, i: usize) -> bool {
        DensitySkips::of(&self.fixed, self.boundary_frozen, &self.inactive).skips(i)
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Set B (with ρ from h via ρ = m (h_fact/h)³) as the evolved B/ρ.
    pub fn set_b(&mut self, hfact: f64, b: impl Fn(Vec3) -> Vec3) {
        if let Some(mhd) = self.mhd.as_mut() {
            for i in 0..self.x.len() {
                let rho = self.m[i] * (hfact / self.h[i]).powi(3);
                let bi = b(self.x[i]);
                mhd.b_rho[i] = [bi[0] / rho, bi[1] / rho, bi[2] / rho];
            }
        }
    }
}
