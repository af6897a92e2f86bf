//! Individual (block) timesteps in whole runs (`integrate::block`): against the global leapfrog on
//! the same problem, in one bin against the global leapfrog bit for bit up to rounding, restarts
//! from mid-interval dumps, and the combinations the block scheme refuses.
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
mod common;
use spmhd::config::Timestepping;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;
use spmhd::timestep::bins::bin_for;

/// The Sod tube of `examples/scenes/sod.toml` at `nx` particles per unit length (ρ_L/ρ_R = 8 with
/// equal masses: h_R = 2 h_L, so the Courant steps of the two sides differ by ~2 and the shock's
/// particles step shorter still: the bins differ).
fn sod(nx: usize, run: &str) -> Scene {
    Scene::from_toml(&format!(
        r#"
[setup]
type = "shock_tube"
problem = "sod"
nx = {nx}
[physics]
kernel = "cubic"
hfact = 1.5
eos = {{ type = "adiabatic", gamma = 1.4 }}
viscosity = {{ type = "cullen_dehnen" }}
conductivity = 1.0
[run]
{run}
"#
    ))
    .unwrap()
}

fn error(sim: &Simulation, name: &str) -> f64 {
    sim.errors()
        .into_iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no error {name}"))
        .1
}

/// Runs to t_end; returns the simulation and the particle-steps (Σ over steps of the active count).
fn run(scene: Scene) -> (Simulation, usize, Vec<(u8, u8)>) {
    let mut sim = Simulation::new(scene).unwrap();
    let mut work = 0;
    let mut bins = Vec::new();
    while !sim.finished() {
        let rec = sim.advance(None).unwrap();
        work += rec.active;
        bins.push((rec.bin_min, rec.bin_max));
    }
    (sim, work, bins)
}

#[test]
fn block_sod_matches_global_with_fewer_particle_steps() {
    let t_end = 0.2;
    let (g, work_g, _) = run(sod(32, &format!("t_end = {t_end}\ndt_max = 0.025")));
    let (b, work_b, bins) = run(sod(
        32,
        &format!("t_end = {t_end}\ndt_max = 0.025\ntimesteps = \"block\""),
    ));
    assert!(
        (b.time - t_end).abs() < 1e-12,
        "block run ends at {}",
        b.time
    );
    let spread = bins.iter().map(|&(lo, hi)| hi - lo).max().unwrap();
    let deepest = bins.iter().map(|&(_, hi)| hi).max().unwrap();
    println!(
        "particle-steps: global {work_g} ({} steps), block {work_b} ({} substeps), ratio {:.3}; \
         bins up to {deepest}, widest spread {spread}",
        g.step,
        b.step,
        work_b as f64 / work_g as f64
    );
    assert!(
        spread >= 1,
        "the bins must differ for this test to test anything"
    );
    assert!(work_b < work_g, "block steps must do fewer particle-steps");
    for q in ["rho_l1", "vx_l1", "p_l1"] {
        let (eg, eb) = (error(&g, q), error(&b, q));
        println!(
            "{q}: global {eg:.4e}, block {eb:.4e}, block/global {:.4} (tolerance ≤ 1.05)",
            eb / eg
        );
        assert!(eb <= 1.05 * eg, "{q}: block {eb:e} vs global {eg:e}");
    }
}

/// With dt_max below every particle's own step, every particle stays in bin 0 and the block
/// leapfrog is the global KDK leapfrog with dt = dt_max and no velocity iteration: the same
/// state up to the rounding of the two ways of writing the kicks.
#[test]
fn one_bin_reproduces_the_global_leapfrog() {
    let dt = 2e-4;
    let steps = 40;
    let t_end = dt * steps as f64;
    let (g, _, _) = run(sod(
        32,
        &format!("t_end = {t_end:e}\ndt_max = {dt:e}\ndt_fixed = {dt:e}"),
    ));
    let (b, work, bins) = run(sod(
        32,
        &format!("t_end = {t_end:e}\ndt_max = {dt:e}\ntimesteps = \"block\""),
    ));
    assert!(bins.iter().all(|&b| b == (0, 0)), "all in bin 0: {bins:?}");
    assert_eq!((g.step, b.step), (steps as u64, steps as u64));
    assert_eq!(work, steps * b.particles.len());
    let (pg, pb) = (&g.particles, &b.particles);
    let rel = |a: f64, c: f64, s: f64| (a - c).abs() / s;
    let vs =
        pg.v.iter()
            .map(|v| v[0].abs())
            .fold(0.0, f64::max)
            .max(1e-300);
    let (mut ex, mut ev, mut eu) = (0.0f64, 0.0f64, 0.0f64);
    let ug = &pg.thermal.as_ref().unwrap().u;
    let ub = &pb.thermal.as_ref().unwrap().u;
    for i in 0..pg.len() {
        for d in 0..3 {
            ex = ex.max(rel(pg.x[i][d], pb.x[i][d], 1.0));
            ev = ev.max(rel(pg.v[i][d], pb.v[i][d], vs));
        }
        eu = eu.max(rel(ug[i], ub[i], ug[i]));
    }
    println!(
        "one bin vs global after {steps} steps: max |Δx| {ex:.2e} (box 1), max |Δv|/max|v| {ev:.2e}, \
         max |Δu|/u {eu:.2e} (tolerance 1e-11 each)"
    );
    assert!(ex < 1e-11 && ev < 1e-11 && eu < 1e-11);
}

#[test]
fn refused_combinations_name_both_keys() {
    let bad = |run: &str, physics_extra: &str| {
        let text = format!(
            r#"
[setup]
type = "sine_decay"
nx = 16
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
{physics_extra}
[run]
{run}
"#
        );
        Scene::from_toml(&text).unwrap_err().to_string()
    };
    let ni = "[physics.mhd.nonideal]\neta = { type = \"semi_constant\", C_OR = 0.05 }";
    // STS and RKL2 are accepted with block steps (issue 11; tests/block_sts.rs runs them).
    let e = bad("t_end = 1.0\ntimesteps = \"block\"", "");
    assert!(e.contains("dt_max"), "{e}");
    let e = bad(
        "t_end = 1.0\ndt_max = 0.1\ntol_v = 1e-2\ntimesteps = \"block\"",
        "",
    );
    assert!(e.contains("tol_v"), "{e}");
    let e = bad("t_end = 1.05\ndt_max = 0.1\ntimesteps = \"block\"", "");
    assert!(e.contains("t_end"), "{e}");
    let e = bad("t_end = 1.0\ndtmax_dratio = 1.258", "");
    assert!(e.contains("dtmax_dratio"), "{e}");
    // The explicit non-ideal integrator is accepted: dt_O, dt_H, dt_A set each particle's bin.
    let ok = format!(
        "[setup]\ntype = \"sine_decay\"\nnx = 16\nslab = 6\namplitude = 0.001\n[physics]\nkernel = \"cubic\"\n\
         eos = {{ type = \"isothermal\", cs = 1.0 }}\nviscosity = {{ type = \"none\" }}\n[physics.mhd]\n\
         resistivity = {{ type = \"none\" }}\n{ni}\n[run]\nt_end = 1.0\ndt_max = 0.1\ntimesteps = \"block\"\n"
    );
    Scene::from_toml(&ok).unwrap();
}

/// A block run dumped inside a dt_max interval (bins differ, counter ≠ 0) and continued from the
/// dump ends in the identical state: every particle array, bins, counter, t_mid, time and step.
#[test]
fn restart_inside_an_interval_is_bitwise() {
    let scene = sod(16, "t_end = 0.2\ndt_max = 0.05\ntimesteps = \"block\"");
    let mut a = Simulation::new(scene.clone()).unwrap();
    // Past the initial climb, stop where the bins differ and the interval is not complete.
    let k = common::advance_to_mid_interval(&mut a, 12, 500);
    let mut b = common::restart_via_dump(&a, scene, "block-restart").unwrap();
    // What the scheduler carries between substeps (bin_old, the wake marks and the active list are
    // rebuilt within each substep).
    let same = |a: &Simulation, b: &Simulation| {
        let (x, y) = (a.block.as_ref().unwrap(), b.block.as_ref().unwrap());
        x.steps.parts() == y.steps.parts() && x.t_mid == y.t_mid && x.dynamic == y.dynamic
    };
    assert!(same(&a, &b), "the dump restores the scheduler and t_mid");
    let more = 15;
    for _ in 0..more {
        a.advance(None).unwrap();
        b.advance(None).unwrap();
    }
    assert_eq!((a.time, a.step), (b.time, b.step));
    assert!(same(&a, &b), "scheduler or t_mid differ after the restart");
    assert!(a.particles == b.particles, "restarted block run differs");
    let bins = a.block.as_ref().unwrap().steps.bins();
    println!(
        "dumped after {k} substeps (mid-interval), {more} more: {} particles identical, bins {}..{}",
        a.particles.len(),
        bins.iter().min().unwrap(),
        bins.iter().max().unwrap()
    );
}

/// An evaluation over part of the particles does only their work and uses the others as they are:
/// the inactive particles' rates and gradients are left untouched (a sentinel survives), and each
/// active particle's rates equal, bit for bit, those of an evaluation of all particles of the same
/// state (its neighbours' stored ρ, Ω, ∇·v, ∇·B, J are what a full evaluation recomputes here).
#[test]
fn partial_evaluation_restricts_the_work() {
    use spmhd::evaluate::evaluate;
    use spmhd::state::ActiveSet;
    let sim = Simulation::new(sod(16, "t_end = 0.2\ndt_max = 0.025")).unwrap();
    let (ph, ts) = (&sim.scene.physics, &sim.scene.run.timestep);
    let n = sim.particles.len();
    let mut full = sim.particles.clone();
    evaluate(&mut full, &ActiveSet::all(n), &sim.domain, ph, ts).unwrap();
    let mut part = sim.particles.clone();
    let active: Vec<u32> = (0..n as u32).filter(|i| i % 3 == 0).collect();
    const SENTINEL: f64 = 12345.0;
    for i in (0..n).filter(|i| i % 3 != 0) {
        part.thermal.as_mut().unwrap().dudt[i] = SENTINEL;
        part.ddivvdt[i] = SENTINEL;
    }
    evaluate(
        &mut part,
        &ActiveSet::some(n, active).unwrap(),
        &sim.domain,
        ph,
        ts,
    )
    .unwrap();
    let (du_p, du_f) = (
        &part.thermal.as_ref().unwrap().dudt,
        &full.thermal.as_ref().unwrap().dudt,
    );
    let mut same = 0;
    for i in 0..n {
        if i % 3 == 0 {
            assert_eq!(part.a[i], full.a[i], "active {i}: a");
            assert_eq!(du_p[i], du_f[i], "active {i}: du/dt");
            assert_eq!(part.h[i], full.h[i], "active {i}: h");
            same += 1;
        } else {
            assert_eq!(du_p[i], SENTINEL, "inactive {i}: du/dt was recomputed");
            assert_eq!(
                part.ddivvdt[i], SENTINEL,
                "inactive {i}: gradients were recomputed"
            );
        }
    }
    println!(
        "partial evaluation: {same} active particles bitwise equal to the full evaluation, \
         {} inactive untouched",
        n - same
    );
}

/// The explicit non-ideal limits enter the bins directly (Phantom): a resistive sine decay whose
/// Ohmic step dt_O = C_diff h²/η_O is shorter than its Courant step sits in bin_for(dt_O, dt_max),
/// and its decay matches the global run's (which steps by the same limit).
#[test]
fn ohmic_limit_sets_the_bins() {
    let decay = |block: bool| {
        let mut scene = common::decay_scene(
            16,
            "{ type = \"semi_constant\", C_OR = 0.05 }",
            "explicit",
            0.2,
            "{ type = \"isothermal\", cs = 1.0 }",
        );
        scene.run.dt_max = Some(0.05);
        if block {
            scene.run.timesteps = Timestepping::Block;
        }
        scene.validate().unwrap();
        let (sim, work, _) = run(scene);
        (sim, work)
    };
    let (g, work_g) = decay(false);
    let (b, work_b) = decay(true);
    let dt_o = g.dt_next.ohmic;
    assert!(dt_o < g.dt_next.courant, "the Ohmic limit must bind here");
    let want = bin_for(dt_o, 0.05).unwrap();
    let bins = b.block.as_ref().unwrap().steps.bins();
    println!(
        "dt_O {dt_o:.4e} (Courant {:.4e}): bin {want} expected, bins {}..{}; particle-steps \
         global {work_g}, block {work_b}",
        g.dt_next.courant,
        bins.iter().min().unwrap(),
        bins.iter().max().unwrap()
    );
    assert!(bins.iter().all(|&n| n == want));
    let (eg, eb) = (
        error(&g, "bz_amplitude_rel_err"),
        error(&b, "bz_amplitude_rel_err"),
    );
    println!("decay amplitude rel. error: global {eg:.4e}, block {eb:.4e} (tolerance: block ≤ 1.1 × global + 1e-4)");
    assert!(eb <= 1.1 * eg + 1e-4, "block {eb:e} vs global {eg:e}");
}

/// The step log of a block run names each substep's active count and bin range, and the run
/// ends (and dumps) at an interval end.
#[test]
fn step_log_has_active_count_and_bins() {
    let dir = std::env::temp_dir().join(format!("spmhd-block-log-{}", std::process::id()));
    let mut scene = sod(16, "t_end = 0.1\ndt_max = 0.05\ntimesteps = \"block\"");
    scene.output.dir = dir.display().to_string();
    scene.output.dump_interval = Some(0.05);
    let mut sim = Simulation::new(scene).unwrap();
    let n = sim.particles.len();
    let summary = sim.run(|_, _| {}).unwrap();
    let text = std::fs::read_to_string(&summary.log).unwrap();
    let header = text.lines().find(|l| !l.starts_with('#')).unwrap();
    assert!(header.ends_with("active,bin_min,bin_max"), "{header}");
    let cols: Vec<&str> = header.split(',').collect();
    let ia = cols.iter().position(|&c| c == "active").unwrap();
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    let partial = rows
        .iter()
        .filter(|r| r[ia].parse::<usize>().unwrap() < n)
        .count();
    let dumps = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "bin")
        })
        .count();
    std::fs::remove_dir_all(&dir).ok();
    println!(
        "log: {} substeps, {partial} with part of the {n} particles active; {dumps} dumps; t = {}",
        rows.len(),
        sim.time
    );
    assert!(partial > 0);
    // dt_limit names the limit of the smallest own step: with a particle below bin 0 that is not
    // dt_max (the log used to name dt_max for every substep).
    let (il, ib) = (
        cols.iter().position(|&c| c == "dt_limit").unwrap(),
        cols.iter().position(|&c| c == "bin_max").unwrap(),
    );
    let deep: Vec<&str> = rows
        .iter()
        .filter(|r| r[ib].parse::<u8>().unwrap() > 0)
        .map(|r| r[il].as_str())
        .collect();
    println!(
        "dt_limit of the {} substeps with bin_max > 0: {deep:?}",
        deep.len()
    );
    assert!(!deep.is_empty() && deep.iter().all(|&l| l != "dt_max"));
    assert!((sim.time - 0.1).abs() < 1e-12 && sim.synchronised());
    assert_eq!(dumps, 2, "dumps at t = 0.05 and the final one at 0.1");
}
