//! Table mode ([`nicil::Table`]) against the truth of NICIL 2.1.1's equations (`data/reference/truth/`,
//! quad precision): at the default resolution ([`Table::default_grid`]) every converged (`quad`) row of
//! `v2_baro`, `v2_vsrho` and `v2_vsT` has η_OR, η_HE and η_AD within 1e-3 relative (the goal of issue
//! 12). The bound is the goal itself, not a lock on what was measured; the measured worst is printed.
//! The batch call ([`Table::eta_batch`]) over all rows at once returns the same η bit for bit.
//! Also: the table round-trips through TOML, and B-independence (one table serves every B) holds.
use nicil::{Config, Nicil, Table};

mod common {
    pub mod truth_rows;
}
use common::truth_rows::read;

#[test]
fn default_table_is_within_1e_3_of_the_truth() {
    let nicil = Nicil::new(Config::default()).unwrap();
    let table = Table::build(
        &nicil,
        Table::default_grid((-22.5, 0.5), (0.5, 5.5)).unwrap(),
    )
    .unwrap();
    let mut worst = [(0.0f64, 0.0, 0.0); 3];
    let mut n = 0;
    let (mut points, mut single) = (Vec::new(), Vec::new());
    for name in ["v2_baro", "v2_vsrho", "v2_vsT"] {
        for r in read(name) {
            assert!(
                table.covers(r.rho, r.t),
                "{name}: rho {} T {} outside the table",
                r.rho,
                r.t
            );
            let e = table.eta(r.rho, r.t, r.b).unwrap();
            points.push((r.rho, r.t, r.b));
            single.push(e);
            for (q, (x, y)) in [e.ohm, e.hall, e.ambi].into_iter().zip(r.eta).enumerate() {
                let err = (x - y).abs() / y.abs();
                if err > worst[q].0 {
                    worst[q] = (err, r.rho, r.t);
                }
            }
            n += 1;
        }
    }
    for (q, name) in ["eta_OR", "eta_HE", "eta_AD"].iter().enumerate() {
        eprintln!(
            "table vs truth over {n} rows: max relative error in {name} {:.2e} (at rho {:.2e}, T {:.0} K; bound 1e-3)",
            worst[q].0, worst[q].1, worst[q].2
        );
    }
    assert!(n > 500);
    assert!(worst.iter().all(|w| w.0 <= 1e-3));
    let column = |f: fn(&(f64, f64, f64)) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let mut batch = vec![nicil::Eta::default(); points.len()];
    table
        .eta_batch(
            &column(|p| p.0),
            &column(|p| p.1),
            &column(|p| p.2),
            &mut batch,
        )
        .unwrap();
    let bits = |e: &nicil::Eta| [e.ohm, e.hall, e.ambi].map(f64::to_bits);
    assert!(batch.iter().zip(&single).all(|(a, b)| bits(a) == bits(b)));
}

/// Inside a cell the table is an interpolation, at a node it is the exact solve up to the f32 storage
/// of ln σ and ln(σ/h) (2⁻²⁴ |ln x| ≈ 3e-6 for |ln x| ≈ 50), which η_HE amplifies by κ_H (≲ 10 at
/// these points), and the carriers left out (each < 1e-6 of every sum): bound 1e-4 at any B.
/// One table, B from 1e-8 to 10 G.
#[test]
fn table_at_its_nodes_is_the_exact_solve_at_every_b() {
    let nicil = Nicil::new(Config::default()).unwrap();
    let grid = nicil::Grid::covering((-16.0, -10.0), 0.5, (1.0, 2.5), 0.25).unwrap();
    let table = Table::build(&nicil, grid).unwrap();
    let mut worst: f64 = 0.0;
    for rho in [1e-15, 1e-13, 1e-11] {
        for t in [10f64.powf(1.25), 10f64.powf(1.75), 100.0] {
            for b in [1e-8, 1e-5, 1e-3, 1e-1, 10.0] {
                let x = nicil.update(rho, t, b, &mut nicil.new_state()).unwrap().eta;
                let y = table.eta(rho, t, b).unwrap();
                for (p, q) in [(y.ohm, x.ohm), (y.hall, x.hall), (y.ambi, x.ambi)] {
                    worst = worst.max((p - q).abs() / q.abs());
                }
            }
        }
    }
    eprintln!("table at its nodes vs exact: worst relative error in eta {worst:.2e} (bound 1e-4)");
    assert!(worst < 1e-4);
}

#[test]
fn table_round_trips_through_toml_and_rejects_bad_input() {
    let nicil = Nicil::new(Config::default()).unwrap();
    let grid = nicil::Grid::covering((-14.0, -12.0), 0.5, (1.0, 2.0), 0.5).unwrap();
    let table = Table::build(&nicil, grid).unwrap();
    let back = Table::from_toml(&table.to_toml().unwrap()).unwrap();
    assert!(back.nodes() == table.nodes());
    assert_eq!(
        back.eta(3e-13, 42.0, 1e-3).unwrap(),
        table.eta(3e-13, 42.0, 1e-3).unwrap()
    );
    // Outside the table: the exact solve.
    let exact = nicil
        .update(1e-5, 42.0, 1e-3, &mut nicil.new_state())
        .unwrap()
        .eta;
    assert!(!table.covers(1e-5, 42.0));
    assert_eq!(table.eta(1e-5, 42.0, 1e-3).unwrap(), exact);
    for (rho, t, b) in [
        (-1.0, 10.0, 1e-3),
        (1e-13, f64::NAN, 1e-3),
        (1e-13, 10.0, -1.0),
    ] {
        let e = table.eta(rho, t, b).unwrap_err().to_string();
        assert!(e.contains("invalid input"), "{e}");
    }
}
