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
    let (mut fail_t, mut ok_t, mut nf, mut nok, mut it_ok) = (0.0, 0.0, 0, 0, 0u64);
    let mut hist = std::collections::BTreeMap::new();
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
            let reps = 20;
            let t0 = Instant::now();
            let mut o = None;
            for _ in 0..reps {
                s.reset();
                o = Some(nicil.update(rho, t, b, &mut s).unwrap());
            }
            let dt = t0.elapsed().as_secs_f64() / reps as f64;
            let o = o.unwrap();
            if o.itry == 262 {
                fail_t += dt;
                nf += 1;
            } else {
                ok_t += dt;
                nok += 1;
                it_ok += o.diag.network_iterations;
                let e = hist.entry(o.itry).or_insert((0, 0u64, 0.0));
                e.0 += 1;
                e.1 += o.diag.network_iterations;
                e.2 += dt * 1e6;
            }
        }
    }
    let n = (nf + nok) as f64;
    println!("cold: failing {nf} points {:.0} µs each; converged {nok} points {:.1} µs each, {:.1} iterations each; grid mean {:.1} µs", fail_t / nf as f64 * 1e6, ok_t / nok as f64 * 1e6, it_ok as f64 / nok as f64, (fail_t + ok_t) / n * 1e6);
    println!("itry histogram {hist:?}");
}
