//! Target groups of the tree walk and their geometry (issues 11 and 13: the cost per *active*
//! particle in block timesteps).
//!
//! A walk is paid once per group and shared by the group's active particles, and its cost grows
//! with the group's extent s_A: condition 1 of the opening test, θ² r² > (s_A + s_S)², opens more
//! nodes the larger s_A, and condition 2 (the softening reach between A's box and S's box) makes
//! more leaves direct the larger A's box and h_max. Only the active particles are evaluated, so
//! only they need to satisfy the bounds the walk relies on (module docs of [`super::walk`]):
//!
//! * |x_a − c| ≤ s_A for every *active* a (then |x_a − x_c,S| ≥ r − s_A and the Barnes–Hut angle
//!   bound holds for each of them, and the Taylor expansion about c is truncated at O((s_A/r)³));
//! * every active a lies in A's box and h_a ≤ h_max,A, so a box distance ≥ R max(h_max,A, h_max,S)
//!   gives r_ab ≥ R max(h_a, h_b) for each active a and each b of S: no softened pair of an active
//!   particle is ever approximated (the exactness the near field needs).
//!
//! [`GroupRule::Active`] therefore gives A the geometry of its active particles only — c their
//! centre of mass, s_A = max |x_a − c|, the box their bounding box, h_max their largest h — and
//! chooses the groups by the active count: the largest nodes with ≤ G active particles (G =
//! [`super::WalkTuning::group_size`]) and at most `span`·G particles in all. With every particle
//! active both rules give the same groups and the same geometry up to the node's own bounds
//! (the tree's size is an upper bound from the children, here the exact maximum).
//!
//! **The size floor.** Each active particle sees an accepted node S under an angle
//! < θ s_S/(s_S + (1 − θ) s_A) (walk module docs): the group criterion is stricter than the
//! Barnes–Hut angle by the group's own size, and the full walk's accuracy rests on that. A tight
//! s_A (0 for a lone active particle) loosens it to θ itself: rms 1.8e-3 at θ = 0.5 on a uniform
//! sphere with 1 % active, against 7.6e-4 for the full walk (`gravity_active`, BENCHMARKS.md).
//! So s_A is floored at `floor`·h_max,A — any s_A ≥ max |x_a − c| is valid, a larger one only
//! opens more — and floor 2 (a 32-particle node's radius is ≈ 1.6 h at h = 1.2 (m/ρ)^{1/3})
//! gives ≤ 8.1e-4 on every sparse case measured.
//!
//! [`GroupRule::Nodes`] is the rule before issue 13: the largest nodes with ≤ G particles that
//! hold an active one, with the whole node's geometry, so a group with 1 active particle of 32
//! paid the walk of all 32.
use crate::neighbours::tree::{Node, Tree};
use crate::vec3::{self, Vec3};

/// How the walk chooses its target groups and their geometry (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroupRule {
    /// The largest nodes with ≤ G particles holding an active one; the node's own geometry.
    Nodes,
    /// The largest nodes with ≤ G active particles and ≤ `span`·G particles; the geometry of the
    /// active particles only. `span` = 1 keeps the groups of `Nodes` and only tightens them.
    /// `floor`: s_A is at least `floor`·h_max,A (module docs).
    Active { span: usize, floor: f64 },
}

/// The rule of the block-timestep gravity stage's partial evaluations ([`super::stage`]): span 4
/// and floor 2 are the cheapest of the `gravity_active` sweep that keep the full walk's rms (≤ 8.1e-4
/// against 7.6e-4 at θ = 0.5 on every sparse case, spmhd/BENCHMARKS.md). [`super::Gravity`]
/// defaults to [`GroupRule::Nodes`], whose partial evaluations give the full walk's field bit for
/// bit.
pub const PARTIAL_RULE: GroupRule = GroupRule::Active {
    span: 4,
    floor: 2.0,
};

/// One target group: its tree node (the particle range `start..end` whose active particles it
/// evaluates) and the shape the walk tests against — a copy of the node with the centre, size,
/// box and h_max replaced by those of its active particles under [`GroupRule::Active`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct GroupGeom {
    pub node: u32,
    pub shape: Node,
}

/// Active particles per tree position prefix: `count[k]` = active positions below k, so a node's
/// active count is `count[end] − count[start]`. `slot[k] != u32::MAX` marks an active position.
pub(crate) fn active_prefix(slot: &[u32]) -> Vec<u32> {
    let mut count = Vec::with_capacity(slot.len() + 1);
    let mut c = 0u32;
    count.push(0);
    for &s in slot {
        c += (s != u32::MAX) as u32;
        count.push(c);
    }
    count
}

/// The groups of `rule` in tree order (disjoint, increasing particle ranges), each holding at
/// least one active particle. `count` from [`active_prefix`]. A node that fits the rule but is
/// larger than `max_size` (s_S > `max_size`) is split further, down to leaves: in a periodic box
/// the walk passes `max_size` = L/4, the largest group its f32 kernels take (module docs of
/// [`super::pairs`]), and a group that large accepts almost no node (θ r > s_A + s_S with
/// r ≤ √3 L/2), so it paid nearly all N particles as f64 pairs.
pub(crate) fn select(
    tree: &Tree,
    count: &[u32],
    group_size: usize,
    rule: GroupRule,
    max_size: f64,
) -> Vec<u32> {
    let mut groups = Vec::new();
    let mut stack = vec![0u32];
    while let Some(k) = stack.pop() {
        let nd = &tree.nodes[k as usize];
        let na = (count[nd.end as usize] - count[nd.start as usize]) as usize;
        if na == 0 {
            continue;
        }
        let fits = match rule {
            GroupRule::Nodes => nd.len() <= group_size,
            GroupRule::Active { span, .. } => {
                na <= group_size && nd.len() <= span.saturating_mul(group_size)
            }
        };
        if nd.is_leaf() || (fits && nd.size <= max_size) {
            groups.push(k);
        } else {
            stack.push(nd.right);
            stack.push(nd.left);
        }
    }
    groups
}

/// The geometry of group `node` under `rule` (module docs). `slot` marks the active positions.
/// Positions are the tree's (wrapped into the domain), as are the node's own bounds.
pub(crate) fn geometry(tree: &Tree, slot: &[u32], node: u32, rule: GroupRule) -> GroupGeom {
    let nd = tree.nodes[node as usize];
    let floor = match rule {
        GroupRule::Nodes => return GroupGeom { node, shape: nd },
        GroupRule::Active { floor, .. } => floor,
    };
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut hmax = 0.0f64;
    let mut msum = 0.0;
    let mut mx = [0.0; 3];
    let mut first: Option<Vec3> = None;
    for k in nd.start as usize..nd.end as usize {
        if slot[k] == u32::MAX {
            continue;
        }
        let x = tree.x[k];
        for d in 0..3 {
            lo[d] = lo[d].min(x[d]);
            hi[d] = hi[d].max(x[d]);
        }
        hmax = hmax.max(tree.h[k]);
        msum += tree.m[k];
        vec3::axpy(&mut mx, tree.m[k], x);
        first.get_or_insert(x);
    }
    // Centre of mass of the active particles (the box centre if they are massless).
    let com = if msum > 0.0 {
        let c = vec3::scale(mx, 1.0 / msum);
        // Rounding may put c a hair outside the box; keep it inside (s_A bounds from c below).
        [
            c[0].clamp(lo[0], hi[0]),
            c[1].clamp(lo[1], hi[1]),
            c[2].clamp(lo[2], hi[2]),
        ]
    } else {
        first.map_or(nd.com, |_| {
            [
                0.5 * (lo[0] + hi[0]),
                0.5 * (lo[1] + hi[1]),
                0.5 * (lo[2] + hi[2]),
            ]
        })
    };
    let mut s2 = 0.0f64;
    for k in nd.start as usize..nd.end as usize {
        if slot[k] != u32::MAX {
            s2 = s2.max(vec3::norm2(vec3::sub(tree.x[k], com)));
        }
    }
    let shape = Node {
        com,
        size: s2.sqrt().max(floor * hmax),
        hmax,
        lo,
        hi,
        ..nd
    };
    GroupGeom { node, shape }
}

#[cfg(test)]
mod tests;
