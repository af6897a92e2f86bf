//! Self-gravity: a kd-tree walk for the far field, kernel-softened pairs for the near field.
//!
//! The acceleration of particle a (G = 1 in code units unless [`GravityParams::g`] says otherwise) is
//!
//! * **near field** — every pair within the softening reach R max(h_a, h_b) (R the kernel's support
//!   radius) with the Price & Monaghan (2007, MNRAS 374, 1347, "PM07") softened force including the
//!   gradient-of-h term (PM07 eq. 29):
//!   a_a −= Σ_b m_b [½(φ′(r, h_a) + φ′(r, h_b)) + ½(ζ_a F_a + ζ_b F_b)] r̂_ab,
//!   with F_a = (C_norm/h_a⁴) w′(q_a)/Ω_a (spec spmhd.md notation), ζ_a from [`softening::zeta`];
//!   each side uses its softened φ′ only where its own q < R, else 1/r² and no ζ term (Phantom
//!   `force.F90`, spec collapse.md §3.4). The pair is written with m_b on both sides (PM07's
//!   symmetric form), so Σ m a of the near field vanishes to rounding for any masses; Phantom pairs
//!   m_a with the b-side term, which is the same for equal masses;
//! * **other pairs in opened leaves** — Newtonian, −m_b r_ab/|r_ab|³;
//! * **far field** — monopole + traceless quadrupole of every node accepted by the opening
//!   criterion (module [`walk`]): nodes much larger than the target group through one Taylor
//!   expansion per group, the others evaluated at each particle.
//!
//! The potential per unit mass φ_a = Σ_{b near} m_b φ(r, h_a) + m_a φ̃(0)/h_a + far + Newtonian
//! pairs uses h_a only (PM07: no need to symmetrise), and E_pot = ½ Σ_a m_a φ_a (collapse.md §3.6).
//!
//! **Periodic boxes** use the minimum image only, Phantom's treatment (collapse.md §3.5): each node is
//! seen through the nearest image of its centre of mass, each pair through the per-axis nearest
//! image. There is **no Ewald sum**: the result is not the periodic Poisson solution (no mean-density
//! subtraction, no other images), and it is discontinuous where a separation crosses L/2.
//!
//! **Timestep**: Phantom has no separate gravitational limit; gravity enters dt_f = C_force
//! √(h/|a|) through the total acceleration ([`force_timestep`], collapse.md §3.7).
//!
//! Entry points: [`Gravity::accelerations`] (a tree already built over x, m, h — the same tree
//! serves the neighbour search) and [`Gravity::solve`] (builds it), both for an active set.
pub mod groups;
/// The mixed-precision (f32) AVX2 kernels of the walk.
#[cfg(target_arch = "x86_64")]
mod pairs;
pub mod problems;
pub mod softening;
pub mod stage;
pub mod walk;

use crate::error::{invalid, Result, SpmhdError};
use crate::kernel::{Kernel, KernelKind};
use crate::neighbours::tree::Tree;
use crate::neighbours::Domain;
use crate::vec3::Vec3;
pub use groups::{GroupRule, PARTIAL_RULE};
use rayon::prelude::*;
pub use softening::{zeta, Softening, SofteningKernel};
pub use walk::{WalkTuning, DEFAULT_TUNING};

/// Phantom's default opening angle (`tree_accuracy`, `kdtree.F90:46`).
pub const DEFAULT_THETA: f64 = 0.5;

/// Phantom's force timestep coefficient C_force (`timestep.f90:52-53`).
pub const C_FORCE: f64 = 0.25;

/// Tree-gravity settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GravityParams {
    /// Opening angle θ (Phantom's `tree_accuracy`): a node S is used whole for the particles of
    /// leaf A when θ |x_c,A − x_c,S| > s_A + s_S (sizes = radii about the centres of mass).
    pub theta: f64,
    /// The SPH kernel, whose softening (PM07) is used for the near field.
    pub kernel: KernelKind,
    /// Gravitational constant in code units (1 in Phantom's units).
    pub g: f64,
}

impl Default for GravityParams {
    fn default() -> Self {
        GravityParams {
            theta: DEFAULT_THETA,
            kernel: KernelKind::Cubic,
            g: 1.0,
        }
    }
}

/// The density loop's ζ_a and Ω_a (original particle order), for the gradient-of-h terms.
#[derive(Clone, Copy, Debug)]
pub struct GradH<'a> {
    pub zeta: &'a [f64],
    pub omega: &'a [f64],
}

/// Accelerations and potentials of the active particles, in the order of the active list.
#[derive(Clone, Debug, Default)]
pub struct GravityField {
    pub accel: Vec<Vec3>,
    /// Potential per unit mass φ_a (see the module docs).
    pub phi: Vec<f64>,
    /// Node (multipole) interactions evaluated at each particle, summed over the active particles.
    pub node_interactions: u64,
    /// Nodes that entered a group's Taylor expansion, summed over the active particles of the
    /// group (each is one M2L per group, not per particle).
    pub local_interactions: u64,
    /// Particle-particle interactions (Newtonian and softened) summed over the active particles.
    pub pair_interactions: u64,
    /// Of those, the pairs within the softening reach (the PM07 softened pairs).
    pub softened_pairs: u64,
}

impl GravityField {
    /// E_pot = ½ Σ_a m_a φ_a over the active particles (all of them for the total), `m` in the
    /// active order.
    pub fn potential_energy(&self, m_active: &[f64]) -> f64 {
        0.5 * self
            .phi
            .iter()
            .zip(m_active)
            .map(|(p, m)| p * m)
            .sum::<f64>()
    }
}

/// Tree gravity with the softening of one kernel.
#[derive(Clone, Debug)]
pub struct Gravity {
    pub params: GravityParams,
    softening: Softening,
    tuning: WalkTuning,
    groups: GroupRule,
}

impl Gravity {
    pub fn new(params: GravityParams) -> Result<Self> {
        if !(params.theta.is_finite() && params.theta > 0.0 && params.theta < 1.0) {
            return Err(invalid(
                "gravity theta",
                params.theta,
                "the opening angle must be in (0, 1)",
            ));
        }
        if !(params.g.is_finite() && params.g > 0.0) {
            return Err(invalid("gravity g", params.g, "must be > 0"));
        }
        Ok(Gravity {
            params,
            softening: Softening::for_kind(params.kernel),
            tuning: DEFAULT_TUNING,
            groups: GroupRule::Nodes,
        })
    }

    /// The same solver with another walk tuning (group size, expansion ratio λ, per-particle leaf
    /// ratio μ): for the
    /// benchmark's tuning table and the tests that compare the choices.
    pub fn with_tuning(mut self, tuning: WalkTuning) -> Result<Self> {
        tuning.validate()?;
        self.tuning = tuning;
        Ok(self)
    }

    pub fn tuning(&self) -> WalkTuning {
        self.tuning
    }

    /// The same solver with another rule for the walk's target groups ([`groups`]; default
    /// [`GroupRule::Nodes`]): [`PARTIAL_RULE`] for the partial evaluations of block timesteps.
    pub fn with_groups(mut self, rule: GroupRule) -> Result<Self> {
        if let GroupRule::Active { span, floor } = rule {
            if span == 0 {
                return Err(invalid("walk group span", 0, "must be ≥ 1"));
            }
            if !(floor.is_finite() && floor >= 0.0) {
                return Err(invalid("walk group floor", floor, "must be finite and ≥ 0"));
            }
        }
        self.groups = rule;
        Ok(self)
    }

    pub fn groups(&self) -> GroupRule {
        self.groups
    }

    pub fn softening(&self) -> &Softening {
        &self.softening
    }

    /// Build a tree over (x, m, h) and return the field at the active particles.
    pub fn solve(
        &self,
        x: &[Vec3],
        m: &[f64],
        h: &[f64],
        domain: &Domain,
        gradh: Option<GradH>,
        active: &[usize],
    ) -> Result<GravityField> {
        let tree = Tree::build(x, m, h, domain)?;
        self.accelerations(&tree, gradh, active)
    }

    /// Field at the active particles (original indices) from a tree over all particles.
    pub fn accelerations(
        &self,
        tree: &Tree,
        gradh: Option<GradH>,
        active: &[usize],
    ) -> Result<GravityField> {
        check_gradh(tree.len(), gradh)?;
        check_box(tree, self.softening.radius())?;
        let mut f = crate::with_kernel!(self.params.kernel, K, {
            walk::walk::<K>(
                tree,
                &self.softening,
                self.params.theta,
                self.tuning,
                self.groups,
                gradh,
                active,
            )?
        });
        if self.params.g != 1.0 {
            let g = self.params.g;
            f.accel
                .par_iter_mut()
                .for_each(|a| *a = crate::vec3::scale(*a, g));
            f.phi.par_iter_mut().for_each(|p| *p *= g);
        }
        Ok(f)
    }

    /// Direct summation over all pairs with the same pair rule (O(N·targets)); the reference for
    /// tests and the benchmark's error figure. Targets are original indices.
    pub fn direct(
        &self,
        x: &[Vec3],
        m: &[f64],
        h: &[f64],
        domain: &Domain,
        gradh: Option<GradH>,
        targets: &[usize],
    ) -> Result<GravityField> {
        check_gradh(x.len(), gradh)?;
        let tree = Tree::build(x, m, h, domain)?; // validates the inputs and wraps positions
        check_box(&tree, self.softening.radius())?;
        let xw: Vec<Vec3> = x.iter().map(|&p| domain.wrap(p)).collect();
        let s = &self.softening;
        let g = self.params.g;
        let out: Vec<(Vec3, f64)> = crate::with_kernel!(self.params.kernel, K, {
            targets
                .par_iter()
                .map(|&a| {
                    let mut acc = [0.0; 3];
                    let mut phi = 0.0;
                    let ga = gradh.map(|gh| (gh.zeta[a], gh.omega[a]));
                    for b in 0..x.len() {
                        let dx = domain.nearest(crate::vec3::sub(xw[a], xw[b]));
                        let r2 = crate::vec3::norm2(dx);
                        let gb = gradh.map(|gh| (gh.zeta[b], gh.omega[b]));
                        let (f, p) = pair::<K>(s, r2, h[a], h[b], m[b], ga, gb, a == b);
                        crate::vec3::axpy(&mut acc, f, dx);
                        phi += p;
                    }
                    (crate::vec3::scale(acc, g), g * phi)
                })
                .collect()
        });
        Ok(GravityField {
            accel: out.iter().map(|o| o.0).collect(),
            phi: out.iter().map(|o| o.1).collect(),
            node_interactions: 0,
            local_interactions: 0,
            pair_interactions: (targets.len() * x.len()) as u64,
            softened_pairs: 0,
        })
    }
}

fn check_gradh(n: usize, gradh: Option<GradH>) -> Result<()> {
    if let Some(g) = gradh {
        if g.zeta.len() != n || g.omega.len() != n {
            return Err(invalid(
                "gradh lengths",
                format!("zeta {}, omega {}", g.zeta.len(), g.omega.len()),
                &format!("need one entry per particle ({n})"),
            ));
        }
        for (i, (&z, &o)) in g.zeta.iter().zip(g.omega).enumerate() {
            if !z.is_finite() {
                return Err(SpmhdError::BadParticle {
                    index: i,
                    what: "zeta",
                    value: z,
                });
            }
            if !(o.is_finite() && o > 0.0) {
                return Err(SpmhdError::BadParticle {
                    index: i,
                    what: "omega",
                    value: o,
                });
            }
        }
    }
    Ok(())
}

/// Softened pairs must see one image only: R h_max ≤ L/2 on periodic axes.
fn check_box(tree: &Tree, radius: f64) -> Result<()> {
    let reach = radius * tree.nodes[0].hmax;
    for d in 0..3 {
        if tree.domain.periodic[d] && reach > 0.5 * tree.domain.side(d) {
            return Err(SpmhdError::BoxTooSmall {
                axis: d,
                side: tree.domain.side(d),
                reach,
            });
        }
    }
    Ok(())
}

/// One pair's contribution to particle a: (s, φ) with a_a += s·(x_a − x_b) and φ_a += φ.
/// `ga`, `gb` are (ζ, Ω) of a and b when the gradient-of-h terms are wanted. `same` marks b = a
/// (self potential m_a φ̃(0)/h_a, no force). Pairs at r = 0 that are not the same particle feel no
/// force (by symmetry) and add m_b φ̃(0)/h_a.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn pair<K: Kernel>(
    s: &Softening,
    r2: f64,
    ha: f64,
    hb: f64,
    mb: f64,
    ga: Option<(f64, f64)>,
    gb: Option<(f64, f64)>,
    same: bool,
) -> (f64, f64) {
    pair_inv::<K>(s, r2, [ha, 1.0 / ha], [hb, 1.0 / hb], mb, ga, gb, same)
}

// Structure-of-arrays pushes with one capacity check, shared by the walk's lists (`walk`,
// `pairs`) and the softened-pair staging (`softening`).

/// Write x at index n = v.len() and grow the length by one.
///
/// # Safety
/// `v.len() == n < v.capacity()`.
#[inline(always)]
unsafe fn put<T>(v: &mut Vec<T>, n: usize, x: T) {
    debug_assert!(v.len() == n && n < v.capacity());
    v.as_mut_ptr().add(n).write(x);
    v.set_len(n + 1);
}

/// Room for at least `want` entries in every vector, returning the smallest capacity.
fn reserve_all<'a, T: 'a>(vs: impl Iterator<Item = &'a mut Vec<T>>, want: usize) -> usize {
    let mut cap = usize::MAX;
    for v in vs {
        v.reserve(want - v.len());
        cap = cap.min(v.capacity());
    }
    cap
}

/// [`pair`] with each smoothing length given as [h, 1/h]: one division (1/r) per pair instead of
/// seven (the tree walk keeps 1/h per particle).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn pair_inv<K: Kernel>(
    s: &Softening,
    r2: f64,
    [ha, hai]: [f64; 2],
    [hb, hbi]: [f64; 2],
    mb: f64,
    ga: Option<(f64, f64)>,
    gb: Option<(f64, f64)>,
    same: bool,
) -> (f64, f64) {
    let rk = s.radius();
    if same || r2 == 0.0 {
        return (0.0, mb * s.phi0() * hai);
    }
    let ri = 1.0 / r2.sqrt();
    let r = r2 * ri;
    let (qa, qb) = (r * hai, r * hbi);
    if qa >= rk && qb >= rk {
        return (-mb * ri * ri * ri, -mb * ri);
    }
    // ζ F term of one side (PM07 eq. 29), zero without the gradient-of-h terms.
    let gradh_term = |q: f64, hi: f64, g: Option<(f64, f64)>| -> f64 {
        match g {
            Some((z, om)) => {
                let hi2 = hi * hi;
                z * K::CNORM * (hi2 * hi2) * K::dw(q) / om
            }
            None => 0.0,
        }
    };
    // Side a needs φ′ and φ; side b only φ′ (1/q = h/r).
    let (fa, pa) = if qa < rk {
        let (p, dp) = s.phi_dphi_qi(qa, ha * ri);
        (dp * (hai * hai) + gradh_term(qa, hai, ga), p * hai)
    } else {
        (ri * ri, -ri)
    };
    let fb = if qb < rk {
        s.dphi_qi(qb, hb * ri) * (hbi * hbi) + gradh_term(qb, hbi, gb)
    } else {
        ri * ri
    };
    (-mb * 0.5 * (fa + fb) * ri, mb * pa)
}

/// dt_f = C_force √(h/|a|) (Phantom `force.F90:2967`, collapse.md §3.7), with a the *total*
/// acceleration (gravity included); infinite for a = 0.
pub fn force_timestep(h: f64, accel: Vec3, c_force: f64) -> f64 {
    let a = crate::vec3::norm2(accel).sqrt();
    if a > 0.0 {
        c_force * (h / a).sqrt()
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests;
