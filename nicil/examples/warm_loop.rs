use nicil::{Config, Nicil};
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
    let mut pts = vec![];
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
            let o = nicil.update(rho, t, b, &mut s).unwrap();
            if o.itry != 262 {
                pts.push((rho, t, b, s));
            }
        }
    }
    let mut acc = 0.0;
    let reps: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(20);
    for _ in 0..reps {
        for p in pts.iter_mut() {
            acc += nicil.update(p.0, p.1, p.2, &mut p.3).unwrap().eta.ohm;
        }
    }
    println!("{acc:e} {}", pts.len());
}
