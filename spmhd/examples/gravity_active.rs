//! The gravity walk's cost per *active* particle against the active fraction (issues 11 and 13):
//! the group rules of `spmhd::gravity::groups` side by side, in one invocation.
//!
//!     RAYON_NUM_THREADS=1 cargo run --release -p spmhd --example gravity_active -- [n] [reps] [G]
//!
//! Problems (from `gravity::problems::sphere`, n particles, default 10⁵): a uniform sphere with a
//! random 1 %, 10 %, 100 % active, and a condensed ρ ∝ r⁻² sphere with its densest (smallest-h)
//! 1 %, 10 % active, the way a collapse's short-step bins are. Per rule: the CPU time of the walk
//! per active particle (best of `reps`), the interactions per active particle (nodes M2P,
//! expansion nodes M2L, pairs) — these are deterministic, so their ratios are free of the
//! machine's noise — and the RMS relative error against direct summation on up to 1 000 of the
//! active particles. Rules are alternated within each repeat, so their ratios come from one run.
use spmhd::diagnostics::collapse::process_cpu_seconds;
use spmhd::gravity::problems::{relative_errors, sphere, uniform};
use spmhd::gravity::{Gravity, GravityParams, GroupRule, WalkTuning, DEFAULT_TUNING};
use spmhd::neighbours::tree::Tree;
use spmhd::neighbours::Domain;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().map_or(100_000, |s| s.parse().expect("n"));
    let reps: usize = args.get(1).map_or(3, |s| s.parse().expect("reps"));
    let gs: Vec<usize> = args.get(2).map_or(vec![DEFAULT_TUNING.group_size], |s| {
        s.split(',').map(|v| v.parse().expect("G")).collect()
    });
    let domain = Domain {
        lo: [-1.0; 3],
        hi: [1.0; 3],
        periodic: [false; 3],
    };
    let mut rules = vec![GroupRule::Nodes];
    for span in [1, 4, 16, usize::MAX] {
        for floor in [0.0, 1.0, 2.0, 3.0] {
            rules.push(GroupRule::Active { span, floor });
        }
    }
    println!(
        "n = {n}, θ = 0.5, cubic, threads {}, best of {reps}; load {}",
        rayon::current_num_threads(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    println!(
        "{:<10} {:>6} {:>4} {:<22} {:>9} {:>8} {:>7} {:>8} {:>9} {:>6}",
        "problem", "active", "G", "rule", "µs/act", "ratio", "M2P", "M2L", "pairs", "rms"
    );
    for condensed in [false, true] {
        let (x, m, h) = sphere(n, condensed, 2026);
        let tree = Tree::build(&x, &m, &h, &domain).expect("tree");
        let fracs: &[f64] = if condensed {
            &[0.01, 0.1]
        } else {
            &[0.01, 0.1, 1.0]
        };
        for &f in fracs {
            let k = ((f * n as f64).round() as usize).max(1);
            let mut active: Vec<usize> = if condensed {
                let mut by_h: Vec<usize> = (0..n).collect();
                by_h.sort_by(|&a, &b| h[a].total_cmp(&h[b]));
                by_h.truncate(k);
                by_h
            } else if k == n {
                (0..n).collect()
            } else {
                // A random k of n (partial Fisher–Yates).
                let mut all: Vec<usize> = (0..n).collect();
                let mut s = 7u64;
                for i in 0..k {
                    let j = i + (uniform(&mut s) * (n - i) as f64) as usize;
                    all.swap(i, j.min(n - 1));
                }
                all.truncate(k);
                all
            };
            active.sort_unstable();
            let sample: Vec<usize> = active.iter().step_by(k.div_ceil(1000)).copied().collect();
            let base = Gravity::new(GravityParams::default()).expect("gravity");
            let direct = base
                .direct(&x, &m, &h, &domain, None, &sample)
                .expect("direct");
            for &g in &gs {
                let tuning = WalkTuning {
                    group_size: g,
                    ..DEFAULT_TUNING
                };
                let solvers: Vec<Gravity> = rules
                    .iter()
                    .map(|&r| {
                        base.clone()
                            .with_tuning(tuning)
                            .and_then(|s| s.with_groups(r))
                            .expect("rule")
                    })
                    .collect();
                let mut best = vec![f64::INFINITY; rules.len()];
                for _ in 0..reps {
                    for (b, s) in best.iter_mut().zip(&solvers) {
                        let c0 = process_cpu_seconds().unwrap_or(0.0);
                        let fld = s.accelerations(&tree, None, &active).expect("walk");
                        let c = process_cpu_seconds().unwrap_or(0.0) - c0;
                        std::hint::black_box(&fld);
                        *b = b.min(c);
                    }
                }
                for (i, s) in solvers.iter().enumerate() {
                    let fld = s.accelerations(&tree, None, &active).expect("walk");
                    let at: Vec<usize> = sample
                        .iter()
                        .map(|a| active.binary_search(a).expect("sampled"))
                        .collect();
                    let acc: Vec<_> = at.iter().map(|&j| fld.accel[j]).collect();
                    let (rms, _, _) = relative_errors(&acc, &direct.accel);
                    let per = |v: u64| v as f64 / k as f64;
                    let rule = match rules[i] {
                        GroupRule::Nodes => "nodes (old)".to_string(),
                        GroupRule::Active { span, floor } if span == usize::MAX => {
                            format!("active, span ∞, h×{floor}")
                        }
                        GroupRule::Active { span, floor } => {
                            format!("active, span {span}, h×{floor}")
                        }
                    };
                    println!(
                        "{:<10} {:>5.0}% {:>4} {:<22} {:>9.2} {:>8.3} {:>7.0} {:>8.0} {:>9.0} {:>6.1e}",
                        if condensed { "condensed" } else { "uniform" },
                        f * 100.0,
                        g,
                        rule,
                        best[i] * 1e6 / k as f64,
                        best[i] / best[0],
                        per(fld.node_interactions),
                        per(fld.local_interactions),
                        per(fld.pair_interactions),
                        rms
                    );
                }
            }
        }
    }
}
