use nicil::{Config, Nicil};
use std::time::Instant;
fn main() {
    let na: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(1);
    let nicil = Nicil::new(Config {
        na,
        ..Config::default()
    })
    .unwrap();
    let mut rows = vec![];
    let (mut tw, mut tc) = (0.0, 0.0);
    for i in 0..=20 {
        let rho = 10f64.powi(-20 + i);
        let n = rho / (2.38095236 * 1.67262158e-24);
        let b = if n < 1e6 {
            1e-3 * (n / 1e6).sqrt()
        } else {
            1e-3 * (n / 1e6).powf(0.25)
        };
        for k in 0..=16 {
            let t = 10f64.powf(1.0 + 0.25 * k as f64);
            let mut s = nicil.new_state();
            let t0 = Instant::now();
            let o = nicil.update(rho, t, b, &mut s).unwrap();
            let cold = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let mut it = 0;
            for _ in 0..10 {
                it = nicil
                    .update(rho, t, b, &mut s)
                    .unwrap()
                    .diag
                    .network_iterations;
            }
            if it > 1 && o.itry != 262 {
                println!("warm iterations {it} at rho {rho:e} T {t:e}");
            }
            let warm = t1.elapsed().as_secs_f64() / 10.0;
            tw += warm;
            tc += cold;
            rows.push((cold, warm, rho, t, o.itry, o.diag.network_iterations));
        }
    }
    let n = rows.len() as f64;
    println!(
        "mean cold {:.0} ns, mean warm {:.0} ns",
        tc / n * 1e9,
        tw / n * 1e9
    );
    rows.sort_by(|a, b| b.1.partial_cmp(&a.1).unwrap());
    for r in rows.iter().take(12) {
        println!(
            "warm {:.0} ns cold {:.0} ns rho {:e} T {:.3e} itry {} iters {}",
            r.1 * 1e9,
            r.0 * 1e9,
            r.2,
            r.3,
            r.4,
            r.5
        );
    }
    let ok: Vec<_> = rows.iter().filter(|r| r.4 != 262).collect();
    println!(
        "converged points {}: mean warm {:.0} ns, mean cold {:.0} ns",
        ok.len(),
        ok.iter().map(|r| r.1).sum::<f64>() / ok.len() as f64 * 1e9,
        ok.iter().map(|r| r.0).sum::<f64>() / ok.len() as f64 * 1e9
    );
}
