//! `nimhd bench gravity` and `nimhd bench tree-neighbours`: the issue-11 tree benchmarks.
//!
//! gravity: a uniform random sphere (radius 1, mass 1, h from the analytic density, cubic kernel),
//! all particles active. Times the tree build and the walk (far field + softened near field), and
//! measures the RMS relative force error against direct summation on a fixed sample of particles.
//! tree-neighbours: gather-or-scatter lists (R = 2, all particles) from the tree against the cell
//! list, on a uniform box and on a condensed ρ ∝ r⁻² ball, both with h ∝ ρ^{-1/3}.
use anyhow::{bail, Context};
use spmhd::gravity::problems::{relative_errors, sphere, uniform};
use spmhd::gravity::{Gravity, GravityParams};
use spmhd::neighbours::tree::{Search, Tree};
use spmhd::neighbours::{CellList, Domain};
use spmhd::vec3::Vec3;
use std::time::Instant;

/// Options of the tree benchmarks (from `nimhd bench`).
pub struct Options {
    pub n: Option<usize>,
    pub theta: Option<f64>,
    pub threads: Option<usize>,
    pub scaling: bool,
    pub reps: u64,
    /// Condensed ρ ∝ r⁻² sphere instead of the uniform one.
    pub r2: bool,
    pub tune: bool,
}

fn pool(n: usize) -> anyhow::Result<rayon::ThreadPool> {
    Ok(rayon::ThreadPoolBuilder::new().num_threads(n).build()?)
}

fn open_domain() -> Domain {
    Domain {
        lo: [-1.0; 3],
        hi: [1.0; 3],
        periodic: [false; 3],
    }
}

/// CPU time of this process so far (all threads), in seconds, from /proc/self/task/*/schedstat
/// (nanoseconds on the CPU); None where that is not available. On a machine shared with other
/// jobs the wall time counts the waits, the CPU time does not.
fn cpu_seconds() -> Option<f64> {
    let mut total = 0u64;
    for e in std::fs::read_dir("/proc/self/task").ok()? {
        let p = e.ok()?.path().join("schedstat");
        let s = std::fs::read_to_string(p).ok()?;
        total += s.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total as f64 * 1e-9)
}

/// Best-of-`reps` wall time of `f` and the CPU time of that best run, in seconds.
fn best<T>(reps: u64, mut f: impl FnMut() -> anyhow::Result<T>) -> anyhow::Result<((f64, f64), T)> {
    let mut best = (f64::INFINITY, f64::NAN);
    let mut last = None;
    for _ in 0..reps.max(1) {
        let c = cpu_seconds();
        let t = Instant::now();
        let v = f()?;
        let wall = t.elapsed().as_secs_f64();
        let cpu = match (c, cpu_seconds()) {
            (Some(a), Some(b)) => b - a,
            _ => f64::NAN,
        };
        if wall < best.0 {
            best = (wall, cpu);
        }
        last = Some(v);
    }
    Ok((best, last.unwrap()))
}

/// Timings of one problem, µs per particle: (build wall, build CPU, gravity wall, gravity CPU),
/// and the node and particle interactions per particle.
struct Timing {
    build: (f64, f64),
    grav: (f64, f64),
    nodes: f64,
    local: f64,
    pairs: f64,
    softened: f64,
}

fn time_gravity(
    x: &[Vec3],
    m: &[f64],
    h: &[f64],
    g: &Gravity,
    reps: u64,
) -> anyhow::Result<Timing> {
    let d = open_domain();
    let n = x.len() as f64;
    let (tb, tree) = best(reps, || Ok(Tree::build(x, m, h, &d)?))?;
    let all: Vec<usize> = (0..x.len()).collect();
    let (tg, f) = best(reps, || Ok(g.accelerations(&tree, None, &all)?))?;
    Ok(Timing {
        build: (tb.0 * 1e6 / n, tb.1 * 1e6 / n),
        grav: (tg.0 * 1e6 / n, tg.1 * 1e6 / n),
        nodes: f.node_interactions as f64 / n,
        local: f.local_interactions as f64 / n,
        pairs: f.pair_interactions as f64 / n,
        softened: f.softened_pairs as f64 / n,
    })
}

pub fn gravity(o: Options) -> anyhow::Result<()> {
    let n = o.n.unwrap_or(100_000);
    let theta = o.theta.unwrap_or(spmhd::gravity::DEFAULT_THETA);
    if n < 100 {
        bail!("--n {n}: need at least 100 particles");
    }
    let threads: Vec<usize> = match o.threads {
        Some(0) => bail!("--threads 0: need at least one thread"),
        Some(k) => vec![k],
        None => vec![1, 2],
    };
    let g = Gravity::new(GravityParams {
        theta,
        ..Default::default()
    })
    .context("gravity parameters")?;
    let (x, m, h) = sphere(n, o.r2, 2026);
    let name = if o.r2 {
        "condensed ρ ∝ r⁻² sphere (central contrast 1e6: r floored at 1e-3 for h)"
    } else {
        "uniform sphere"
    };
    println!(
        "gravity: {name}, {n} particles, θ = {theta}, cubic softening, walk {:?}, best of {} runs; load {}",
        g.tuning(),
        o.reps,
        load()
    );
    // All pools live for the whole run: a dropped pool's exiting thread would take its CPU time
    // out of the /proc/self/task sum in the middle of a later measurement.
    let pools: Vec<rayon::ThreadPool> = threads
        .iter()
        .map(|&k| pool(k))
        .collect::<anyhow::Result<_>>()?;
    let mut base = None;
    for (&k, p) in threads.iter().zip(&pools) {
        let t = p.install(|| time_gravity(&x, &m, &h, &g, o.reps))?;
        let speedup = base.map(|b: f64| {
            format!(
                " (wall speed-up {:.2}x over {} thread)",
                b / t.grav.0,
                threads[0]
            )
        });
        base.get_or_insert(t.grav.0);
        println!("threads = {k}{}", speedup.unwrap_or_default());
        println!("bench tree_build_us_per_particle = {:.4}", t.build.0);
        println!("bench gravity_us_per_particle = {:.4}", t.grav.0);
        println!(
            "cpu time per particle (all threads): build {:.4} µs, gravity {:.4} µs; interactions per particle: {:.0} nodes (M2P) + {:.0} in the group expansion, {:.0} particles ({:.0} softened)",
            t.build.1, t.grav.1, t.nodes, t.local, t.pairs, t.softened
        );
    }
    // Error on a fixed sample (every n/2000-th particle) against direct summation.
    let step = (n / 2000).max(1);
    let sample: Vec<usize> = (0..n).step_by(step).collect();
    let d = open_domain();
    let tree = Tree::build(&x, &m, &h, &d)?;
    let f = g.accelerations(&tree, None, &sample)?;
    let dir = g.direct(&x, &m, &h, &d, None, &sample)?;
    let (rms, p99, max) = relative_errors(&f.accel, &dir.accel);
    println!("bench rms_rel_force_error = {rms:.3e}");
    println!(
        "relative force error on {} particles: 99th percentile {p99:.3e}, max {max:.3e}",
        sample.len()
    );
    if o.tune {
        tune(&x, &m, &h, &g, &sample, &dir.accel, &pools[0], o.reps)?;
    }
    if o.r2 {
        refit_vs_rebuild(&x, &m, &h, &g, &sample, &pools[0], o.reps)?;
    }
    if o.scaling {
        let k = threads[0];
        let ns = [10_000usize, 31_623, 100_000, 316_228, 1_000_000];
        let mut pts = Vec::new();
        for &ni in &ns {
            let (x, m, h) = sphere(ni, false, 2026);
            let t = pools[0].install(|| time_gravity(&x, &m, &h, &g, o.reps))?;
            println!(
                "scaling: N = {ni}: build {:.3} µs/particle, gravity {:.3} µs/particle wall ({:.3} cpu; {:.0} M2P + {:.0} expansion nodes + {:.0} particles per particle), {k} thread(s)",
                t.build.0, t.grav.0, t.grav.1, t.nodes, t.local, t.pairs
            );
            // CPU time: on a shared machine the wall time of the larger runs collects more waits.
            pts.push(((ni as f64).ln(), (t.grav.1 * ni as f64).ln()));
        }
        let e = slope(&pts);
        println!("bench gravity_cost_exponent = {e:.3}  (least-squares slope of ln T_gravity (cpu) vs ln N, N = 1e4…1e6)");
    }
    Ok(())
}

/// Walk time (CPU, one pool of `k` threads) and error of each group size × expansion ratio λ ×
/// per-particle leaf ratio μ.
#[allow(clippy::too_many_arguments)]
fn tune(
    x: &[Vec3],
    m: &[f64],
    h: &[f64],
    g: &Gravity,
    sample: &[usize],
    aref: &[Vec3],
    pool: &rayon::ThreadPool,
    reps: u64,
) -> anyhow::Result<()> {
    let tree = Tree::build(x, m, h, &open_domain())?;
    let all: Vec<usize> = (0..x.len()).collect();
    let n = x.len() as f64;
    for group_size in [16, 32, 64] {
        for (taylor_ratio, leaf_ratio) in [
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 0.5),
            (1.0, 0.7),
            (1.0, 1.0),
            (2.0, 0.7),
        ] {
            let gt = g.clone().with_tuning(spmhd::gravity::WalkTuning {
                group_size,
                taylor_ratio,
                leaf_ratio,
            })?;
            let (t, f) =
                pool.install(|| best(reps, || Ok(gt.accelerations(&tree, None, &all)?)))?;
            let fs = gt.accelerations(&tree, None, sample)?;
            let (rms, p99, _) = relative_errors(&fs.accel, aref);
            println!(
                "tune: group ≤ {group_size:2}, λ = {taylor_ratio:.1}, μ = {leaf_ratio:.1}: gravity {:.3} µs/particle cpu ({:.3} wall), rms {rms:.3e}, p99 {p99:.3e}; {:.0} M2P + {:.0} expansion nodes, {:.0} particles per particle",
                t.1 * 1e6 / n,
                t.0 * 1e6 / n,
                f.node_interactions as f64 / n,
                f.local_interactions as f64 / n,
                f.pair_interactions as f64 / n
            );
        }
    }
    Ok(())
}

/// After a drift of 0.2 h per particle (random directions): refit the old tree or rebuild, time
/// both and the walks on them, and the force error of each against direct summation.
#[allow(clippy::too_many_arguments)]
fn refit_vs_rebuild(
    x: &[Vec3],
    m: &[f64],
    h: &[f64],
    g: &Gravity,
    sample: &[usize],
    p: &rayon::ThreadPool,
    reps: u64,
) -> anyhow::Result<()> {
    let d = open_domain();
    let k = p.current_num_threads();
    let n = x.len() as f64;
    let mut s = 99;
    let x2: Vec<Vec3> = x
        .iter()
        .zip(h)
        .map(|(p, &hi)| {
            let ct = 2.0 * uniform(&mut s) - 1.0;
            let st = (1.0 - ct * ct).sqrt();
            let ph = 2.0 * std::f64::consts::PI * uniform(&mut s);
            let e = 0.2 * hi;
            [
                p[0] + e * st * ph.cos(),
                p[1] + e * st * ph.sin(),
                p[2] + e * ct,
            ]
        })
        .collect();
    let all: Vec<usize> = (0..x.len()).collect();
    let (t_build, rebuilt) = p.install(|| best(reps, || Ok(Tree::build(&x2, m, h, &d)?)))?;
    let old = Tree::build(x, m, h, &d)?;
    let (t_refit, refitted) = p.install(|| {
        best(reps, || {
            let mut t = old.clone();
            t.refit(&x2, m, h)?;
            Ok(t)
        })
    })?;
    let (w_build, f_build) =
        p.install(|| best(reps, || Ok(g.accelerations(&rebuilt, None, &all)?)))?;
    let (w_refit, f_refit) =
        p.install(|| best(reps, || Ok(g.accelerations(&refitted, None, &all)?)))?;
    let dir = g.direct(&x2, m, h, &d, None, sample)?;
    let pick = |f: &spmhd::gravity::GravityField| -> Vec<Vec3> {
        sample.iter().map(|&i| f.accel[i]).collect()
    };
    let (rms_b, p99_b, _) = relative_errors(&pick(&f_build), &dir.accel);
    let (rms_r, p99_r, _) = relative_errors(&pick(&f_refit), &dir.accel);
    println!("after a drift of 0.2 h per particle, {k} thread(s) (refit time includes the clone of the tree it refits):");
    println!(
        "  rebuild: build {:.4} µs/particle cpu ({:.4} wall), walk {:.3} µs/particle cpu, rms {rms_b:.3e}, p99 {p99_b:.3e}, {:.0} M2P + {:.0} expansion nodes, {:.0} particles",
        t_build.1 * 1e6 / n,
        t_build.0 * 1e6 / n,
        w_build.1 * 1e6 / n,
        f_build.node_interactions as f64 / n,
        f_build.local_interactions as f64 / n,
        f_build.pair_interactions as f64 / n
    );
    println!(
        "  refit:   refit {:.4} µs/particle cpu ({:.4} wall), walk {:.3} µs/particle cpu, rms {rms_r:.3e}, p99 {p99_r:.3e}, {:.0} M2P + {:.0} expansion nodes, {:.0} particles",
        t_refit.1 * 1e6 / n,
        t_refit.0 * 1e6 / n,
        w_refit.1 * 1e6 / n,
        f_refit.node_interactions as f64 / n,
        f_refit.local_interactions as f64 / n,
        f_refit.pair_interactions as f64 / n
    );
    println!(
        "bench refit_over_build_time = {:.3}  (refit alone over build alone, cpu; refit + walk over build + walk: {:.3})",
        t_refit.1 / t_build.1,
        (t_refit.1 + w_refit.1) / (t_build.1 + w_build.1)
    );
    Ok(())
}

fn slope(p: &[(f64, f64)]) -> f64 {
    let n = p.len() as f64;
    let mx = p.iter().map(|v| v.0).sum::<f64>() / n;
    let my = p.iter().map(|v| v.1).sum::<f64>() / n;
    let sxy: f64 = p.iter().map(|v| (v.0 - mx) * (v.1 - my)).sum();
    let sxx: f64 = p.iter().map(|v| (v.0 - mx) * (v.0 - mx)).sum();
    sxy / sxx
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .map(|v| format!("{v} (1-min avg)"))
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Uniform box [0,1]³ or a ρ ∝ r⁻² ball of radius 0.5 in it; h = 1.2 (m/ρ)^{1/3}, m = 1/N.
fn neighbour_problem(n: usize, condensed: bool) -> (Vec<Vec3>, Vec<f64>) {
    let mut s = 77;
    let m = 1.0 / n as f64;
    let mut x = Vec::with_capacity(n);
    let mut h = Vec::with_capacity(n);
    for _ in 0..n {
        if condensed {
            let r = 0.5 * uniform(&mut s);
            let ct = 2.0 * uniform(&mut s) - 1.0;
            let st = (1.0 - ct * ct).sqrt();
            let ph = 2.0 * std::f64::consts::PI * uniform(&mut s);
            x.push([
                0.5 + r * st * ph.cos(),
                0.5 + r * st * ph.sin(),
                0.5 + r * ct,
            ]);
            let rr = r.max(1e-4);
            let rho = 1.0 / (4.0 * std::f64::consts::PI * 0.5 * rr * rr);
            h.push(1.2 * (m / rho).cbrt());
        } else {
            x.push([uniform(&mut s), uniform(&mut s), uniform(&mut s)]);
            h.push(1.2 * m.cbrt());
        }
    }
    (x, h)
}

pub fn tree_neighbours(o: Options) -> anyhow::Result<()> {
    let n = o.n.unwrap_or(100_000);
    let k = o.threads.unwrap_or(1);
    if k == 0 {
        bail!("--threads 0: need at least one thread");
    }
    println!(
        "tree-neighbours: gather-or-scatter lists (R = 2) for all {n} particles, {k} thread(s), best of {} runs; load {}",
        o.reps,
        load()
    );
    let mut d = Domain::periodic_box([0.0; 3], [1.0; 3]);
    d.periodic = [false; 3];
    for condensed in [false, true] {
        let (x, h) = neighbour_problem(n, condensed);
        let m = vec![1.0 / n as f64; n];
        let all: Vec<usize> = (0..n).collect();
        let hmax = h.iter().cloned().fold(0.0, f64::max);
        let ((t_tree, _), pairs) = pool(k)?.install(|| {
            best(o.reps, || {
                let tree = Tree::build(&x, &m, &h, &d)?;
                Ok(tree
                    .neighbours(&all, 2.0, Search::GatherScatter)?
                    .indices
                    .len())
            })
        })?;
        // The cell list answers one reach: R h_max, cells of half that (the harness's choice).
        let ((t_cell, _), pairs_cell) = pool(k)?.install(|| {
            best(o.reps, || {
                use rayon::prelude::*;
                let cl = CellList::build(&x, &d, 2.0 * hmax, hmax)?;
                let total: usize = all
                    .par_chunks(512)
                    .map(|c| {
                        let mut idx: Vec<u32> = Vec::new();
                        for &a in c {
                            cl.for_each_within(x[a], 2.0 * hmax, |j, _, r2| {
                                let r = 2.0 * h[a].max(h[j]);
                                if r2 < r * r {
                                    idx.push(j as u32);
                                }
                            });
                        }
                        idx.len()
                    })
                    .sum();
                Ok(total)
            })
        })?;
        if pairs != pairs_cell {
            bail!("tree found {pairs} pairs, cell list {pairs_cell}");
        }
        let name = if condensed {
            "condensed r^-2"
        } else {
            "uniform box"
        };
        println!(
            "{name}: h_max/h_min = {:.1}, {:.1} neighbours per particle: tree (build + lists) {:.3} µs/particle, cell list {:.3} µs/particle, cell/tree = {:.2}",
            hmax / h.iter().cloned().fold(f64::INFINITY, f64::min),
            pairs as f64 / n as f64,
            t_tree * 1e6 / n as f64,
            t_cell * 1e6 / n as f64,
            t_cell / t_tree
        );
    }
    Ok(())
}

/// The tree benchmarks of `nimhd bench`, or None for another problem.
pub fn dispatch(args: &crate::run::BenchArgs) -> Option<anyhow::Result<()>> {
    let o = Options {
        n: args.n,
        theta: args.theta,
        threads: args.threads,
        scaling: args.scaling,
        reps: args.steps.clamp(1, 3),
        r2: match args.profile.as_deref() {
            None | Some("uniform") => false,
            Some("r2") => true,
            Some(p) => {
                return Some(Err(anyhow::anyhow!(
                    "--profile {p}: known profiles are uniform and r2"
                )))
            }
        },
        tune: args.tune,
    };
    match args.problem.as_str() {
        "gravity" => Some(gravity(o)),
        "tree-neighbours" => Some(tree_neighbours(o)),
        _ => None,
    }
}
