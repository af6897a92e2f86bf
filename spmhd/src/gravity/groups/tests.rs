//! The active-particle groups against direct summation, the old node groups and the exactness of
//! the softened near field (module docs of `groups`).
use super::*;
use crate::gravity::problems::{relative_errors, sphere, uniform};
use crate::gravity::{Gravity, GravityParams, DEFAULT_THETA, DEFAULT_TUNING};
use crate::neighbours::Domain;

fn open() -> Domain {
    Domain {
        lo: [-1.0; 3],
        hi: [1.0; 3],
        periodic: [false; 3],
    }
}

/// A random `frac` of `n` (sorted), or the densest (smallest h) `frac` when `densest`.
fn pick(h: &[f64], frac: f64, densest: bool, seed: u64) -> Vec<usize> {
    let n = h.len();
    let k = ((frac * n as f64).round() as usize).clamp(1, n);
    let mut all: Vec<usize> = (0..n).collect();
    if densest {
        all.sort_by(|&a, &b| h[a].total_cmp(&h[b]));
    } else {
        let mut s = seed;
        for i in 0..k {
            let j = (i + (uniform(&mut s) * (n - i) as f64) as usize).min(n - 1);
            all.swap(i, j);
        }
    }
    all.truncate(k);
    all.sort_unstable();
    all
}

/// The three sparse cases of a collapse's bins and of a random subset.
const CASES: [(bool, f64, bool); 4] = [
    (false, 0.01, false),
    (false, 0.1, false),
    (true, 0.01, true),
    (true, 0.1, true),
];

/// Sparse active sets against direct summation at θ = 0.5 with the bounds of the full walk
/// (`gravity/tests.rs`): rms ≤ 1e-3 (issue 11's goal) and p99 < θ³ (the truncation order of an
/// accepted node). The full walk's own rms on the same particles is printed beside.
#[test]
fn sparse_active_fields_match_direct() {
    let n = 20_000;
    for (condensed, frac, densest) in CASES {
        let (x, m, h) = sphere(n, condensed, 11);
        let tree = Tree::build(&x, &m, &h, &open()).unwrap();
        let active = pick(&h, frac, densest, 5);
        let g = Gravity::new(GravityParams::default())
            .unwrap()
            .with_groups(PARTIAL_RULE)
            .unwrap();
        let direct = g.direct(&x, &m, &h, &open(), None, &active).unwrap();
        let sparse = g.accelerations(&tree, None, &active).unwrap();
        let all: Vec<usize> = (0..n).collect();
        let full = g.accelerations(&tree, None, &all).unwrap();
        let full_a: Vec<_> = active.iter().map(|&a| full.accel[a]).collect();
        let (rms, p99, max) = relative_errors(&sparse.accel, &direct.accel);
        let (rms_full, _, _) = relative_errors(&full_a, &direct.accel);
        let theta = DEFAULT_THETA;
        eprintln!(
            "condensed {condensed}, {:.0} % active ({}): rms {rms:.2e} (tol 1e-3), p99 {p99:.2e} \
             (tol θ³ = {:.3e}), max {max:.2e}; full walk on the same particles rms {rms_full:.2e}",
            frac * 100.0,
            if densest { "densest" } else { "random" },
            theta.powi(3)
        );
        assert!(rms <= 1e-3 && p99 < theta.powi(3));
        // φ too: E_pot of the active particles within θ³/10 as in the full-walk test.
        let ep = |f: &crate::gravity::GravityField| {
            f.phi
                .iter()
                .zip(&active)
                .map(|(p, &a)| p * m[a])
                .sum::<f64>()
        };
        let de = (ep(&sparse) / ep(&direct) - 1.0).abs();
        assert!(
            de < theta.powi(3) / 10.0,
            "E_pot of the active rel {de:.2e}"
        );
    }
}

/// The active fields against the full walk's at the same particles: both are within rms 1e-3 of
/// direct summation, so by the triangle inequality of the rms they differ by ≤ 2e-3 (asserted);
/// the measured difference is printed. With the default rule (`Nodes`) a partial evaluation gives the
/// full walk's field bit for bit (the same groups and geometry; only inactive targets skipped).
#[test]
fn active_fields_agree_with_the_full_walk() {
    let n = 20_000;
    for (condensed, frac, densest) in CASES {
        let (x, m, h) = sphere(n, condensed, 12);
        let tree = Tree::build(&x, &m, &h, &open()).unwrap();
        let active = pick(&h, frac, densest, 6);
        let all: Vec<usize> = (0..n).collect();
        let g = Gravity::new(GravityParams::default()).unwrap();
        assert_eq!(g.groups(), GroupRule::Nodes);
        let full = g.accelerations(&tree, None, &all).unwrap();
        let full_a: Vec<_> = active.iter().map(|&a| full.accel[a]).collect();
        let sparse = g
            .clone()
            .with_groups(PARTIAL_RULE)
            .unwrap()
            .accelerations(&tree, None, &active)
            .unwrap();
        let (rms, _, max) = relative_errors(&sparse.accel, &full_a);
        eprintln!(
            "condensed {condensed}, {:.0} %: active vs full walk rms {rms:.2e} (tol 2e-3), max {max:.2e}",
            frac * 100.0
        );
        assert!(rms <= 2e-3);
        let old_part = g.accelerations(&tree, None, &active).unwrap();
        for (k, &a) in active.iter().enumerate() {
            assert_eq!(old_part.accel[k], full.accel[a]);
            assert_eq!(old_part.phi[k], full.phi[a]);
        }
    }
}

/// Exactness of the near field with the tight geometry: the walk's softened pairs (pairs within
/// R max(h_a, h_b), a itself included) summed over the active particles equal the brute-force
/// count, so no softened pair of an active particle is approximated or lost — for every rule,
/// including the tightest (no floor, unbounded span).
#[test]
fn every_softened_pair_of_an_active_particle_is_direct() {
    let n = 8_000;
    for (condensed, frac, densest) in CASES {
        let (x, m, h) = sphere(n, condensed, 13);
        let tree = Tree::build(&x, &m, &h, &open()).unwrap();
        let active = pick(&h, frac, densest, 7);
        let g = Gravity::new(GravityParams::default()).unwrap();
        let rk = g.softening().radius();
        let mut brute = 0u64;
        for &a in &active {
            for b in 0..n {
                let r2 = crate::vec3::norm2(crate::vec3::sub(x[a], x[b]));
                let hm = h[a].max(h[b]);
                brute += (r2 < rk * rk * hm * hm) as u64;
            }
        }
        for rule in [
            PARTIAL_RULE,
            GroupRule::Active {
                span: 1,
                floor: 0.0,
            },
            GroupRule::Active {
                span: usize::MAX,
                floor: 0.0,
            },
            GroupRule::Nodes,
        ] {
            let f = g
                .clone()
                .with_groups(rule)
                .unwrap()
                .accelerations(&tree, None, &active)
                .unwrap();
            assert_eq!(f.softened_pairs, brute, "{rule:?}, condensed {condensed}");
        }
    }
}

/// The geometry bounds the walk relies on hold for every group: each active particle inside A's
/// box, within s_A of A's centre and with h ≤ h_max,A; s_A ≥ floor·h_max,A. With every particle
/// active the active rule picks the old groups (span ≥ 1) and a size no larger than the node's.
#[test]
fn group_geometry_bounds_its_active_particles() {
    let n = 20_000;
    let (x, m, h) = sphere(n, true, 14);
    let tree = Tree::build(&x, &m, &h, &open()).unwrap();
    for frac in [0.01, 0.3, 1.0] {
        let active = pick(&h, frac, false, 8);
        let mut slot = vec![u32::MAX; n];
        let mut rank = vec![0usize; n];
        for (k, &i) in tree.order.iter().enumerate() {
            rank[i as usize] = k;
        }
        for (s, &a) in active.iter().enumerate() {
            slot[rank[a]] = s as u32;
        }
        let count = active_prefix(&slot);
        let g = DEFAULT_TUNING.group_size;
        let groups = select(&tree, &count, g, PARTIAL_RULE, f64::INFINITY);
        let mut covered = 0;
        for &k in &groups {
            let a = geometry(&tree, &slot, k, PARTIAL_RULE);
            let nd = &tree.nodes[k as usize];
            let sh = &a.shape;
            assert_eq!((sh.start, sh.end), (nd.start, nd.end));
            let na = (count[nd.end as usize] - count[nd.start as usize]) as usize;
            assert!(na >= 1 && (nd.is_leaf() || (na <= g && nd.len() <= 4 * g)));
            covered += na;
            let GroupRule::Active { floor, .. } = PARTIAL_RULE else {
                unreachable!()
            };
            assert!(sh.size >= floor * sh.hmax);
            for j in nd.start as usize..nd.end as usize {
                if slot[j] == u32::MAX {
                    continue;
                }
                let p = tree.x[j];
                assert!((0..3).all(|d| sh.lo[d] <= p[d] && p[d] <= sh.hi[d]));
                let d = crate::vec3::norm2(crate::vec3::sub(p, sh.com)).sqrt();
                assert!(d <= sh.size * (1.0 + 1e-12), "{d} > {}", sh.size);
                assert!(tree.h[j] <= sh.hmax);
            }
            if frac == 1.0 {
                assert!(sh.size <= nd.size.max(floor * sh.hmax) * (1.0 + 1e-12));
            }
        }
        assert_eq!(covered, active.len(), "every active particle in one group");
        if frac == 1.0 {
            assert_eq!(
                groups,
                select(&tree, &count, g, GroupRule::Nodes, f64::INFINITY)
            );
        }
    }
}

#[test]
fn bad_rules_are_named() {
    let g = Gravity::new(GravityParams::default()).unwrap();
    let e = g
        .clone()
        .with_groups(GroupRule::Active {
            span: 0,
            floor: 1.0,
        })
        .unwrap_err();
    assert!(e.to_string().contains("span"), "{e}");
    let e = g
        .with_groups(GroupRule::Active {
            span: 4,
            floor: f64::NAN,
        })
        .unwrap_err();
    assert!(e.to_string().contains("floor"), "{e}");
}
