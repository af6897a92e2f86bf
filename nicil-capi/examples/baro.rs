//! The `baro` sweep with the Rust library, written as CSV (rho,T,B,eta_ohm,eta_hall,eta_ambi; full
//! precision, shortest round-trip form). Every row starts cold, as in the reference tables.
//!
//!     cargo run --release -p nicil-capi --example baro -- [OUT.csv]     (default: standard output)
mod common;
use nicil::{Config, Nicil};
use std::io::Write;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let nicil = Nicil::new(Config::default())?;
    let mut out: Box<dyn Write> = match std::env::args().nth(1) {
        Some(p) if p != "-" => Box::new(std::io::BufWriter::new(std::fs::File::create(p)?)),
        _ => Box::new(std::io::stdout().lock()),
    };
    writeln!(out, "rho,T,B,eta_ohm,eta_hall,eta_ambi")?;
    for i in 0..common::ROWS {
        let (rho, t, b) = common::baro(i);
        let mut state = nicil.new_state();
        let o = nicil.update(rho, t, b, &mut state)?;
        writeln!(
            out,
            "{rho:e},{t:e},{b:e},{:e},{:e},{:e}",
            o.eta.ohm, o.eta.hall, o.eta.ambi
        )?;
    }
    out.flush()?;
    Ok(())
}
