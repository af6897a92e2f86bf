//! η at the two states of Phantom's `nimhdeta` test (spec spmhd §9.1c), at the ρ, B, T that Phantom
//! prints after its density pass (5 significant digits), against Phantom's NICIL values.
//!
//!     cargo run --release -p nicil --example phantom_states
//!
//! State 2 is thermally ionised (T ≈ 7.6e3 K): σ_H there is a 1e-10 difference of the positive and
//! negative carriers (κ_H ≈ 2e10), below the 1e-8 charge-neutrality residual that NICIL's default
//! Newton tolerance leaves in the thermal n_e, so Phantom's η_HE there measures that residual; the
//! port's σ_H uses the neutral form and is well conditioned.
use nicil::{Config, Nicil};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let nicil = Nicil::new(Config::default())?;
    for (rho, b, t, want) in [
        (
            7.4345e-18,
            8.1459e-5,
            13.7198,
            [9.5262674506e10, -1.17385344587e17, 3.24221785540e18],
        ),
        (
            4.6615e-3,
            194.57,
            7638.88,
            [2.051448843995e9, 1.369211024952e6, 1.2374308216e-2],
        ),
    ] {
        let o = nicil.update(rho, t, b, &mut nicil.new_state())?;
        println!(
            "rho = {rho:e} g/cm^3, B = {b} G, T = {t} K (kappa_H of NICIL's form {:.1e})",
            o.kappa_hall_nicil
        );
        for (name, got, phantom) in [
            ("eta_OR", o.eta.ohm, want[0]),
            ("eta_HE", o.eta.hall, want[1]),
            ("eta_AD", o.eta.ambi, want[2]),
        ] {
            println!(
                "  {name}: port {got:.6e}  Phantom {phantom:.6e}  rel {:.1e}",
                (got - phantom).abs() / phantom.abs()
            );
        }
    }
    Ok(())
}
