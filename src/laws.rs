//! Input laws and grids for `nimhd table` and `nimhd plot`: the field and temperature laws of NICIL's
//! example driver (`data/reference/README.md`, "Input laws") and log-spaced axes `MIN:MAX:N`.
use std::fmt;
use std::str::FromStr;

/// Mean molecular mass used by NICIL's example driver to turn ρ into n (not the library's μ_cold).
pub const MU0: f64 = 2.38095236;
/// Proton mass used by NICIL's example driver [g].
pub const M_P: f64 = 1.67262158e-24;

/// n = ρ/(μ0 m_p) [cm⁻³] for ρ [g cm⁻³], as in NICIL's example driver.
pub fn number_density(rho: f64) -> f64 {
    rho / (MU0 * M_P)
}

/// B_P(ρ) [G], the Wardle & Ng (1999) step law: 1e-3 (n/1e6)^0.5 G below n = 1e6 cm⁻³, 1e-3 (n/1e6)^0.25 above.
pub fn b_wardle_ng(rho: f64) -> f64 {
    let n = number_density(rho);
    if n < 1e6 {
        1e-3 * (n / 1e6).sqrt()
    } else {
        1e-3 * (n / 1e6).powf(0.25)
    }
}

/// B_U(ρ) = 1.43e-7 √n G.
pub fn b_sqrt_n(rho: f64) -> f64 {
    1.43e-7 * number_density(rho).sqrt()
}

/// T_M(ρ) [K], the barotropic law of Machida et al. (2006) / Marchand et al. (2016):
/// 10 K · √(1 + (n/1e11)^0.8) · (1 + n/1e16)^(−0.3) · (1 + n/1e21)^0.56667.
pub fn t_barotropic(rho: f64) -> f64 {
    let n = number_density(rho);
    10.0 * (1.0 + (n / 1e11).powf(0.8)).sqrt()
        * (1.0 + n / 1e16).powf(-0.3)
        * (1.0 + n / 1e21).powf(0.56667)
}

/// Parses a number, naming `what` in the message.
fn number(text: &str, what: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| format!("{what}: `{text}` is not a number"))
}

/// A log-spaced axis of N values from `min` to `max`, both ends included exactly (`MIN:MAX:N`), or a single
/// value (`VALUE`, the same as `VALUE:VALUE:1`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogGrid {
    pub min: f64,
    pub max: f64,
    pub n: usize,
}

impl LogGrid {
    pub const fn new(min: f64, max: f64, n: usize) -> LogGrid {
        LogGrid { min, max, n }
    }

    /// One value.
    pub const fn single(v: f64) -> LogGrid {
        LogGrid::new(v, v, 1)
    }

    /// The values, log-spaced: v_i = 10^(log10 min + i (log10 max − log10 min)/(N − 1)), with v_0 = min and
    /// v_{N−1} = max exactly.
    pub fn values(&self) -> Vec<f64> {
        if self.n == 1 {
            return vec![self.min];
        }
        let (a, b) = (self.min.log10(), self.max.log10());
        let last = self.n - 1;
        (0..self.n)
            .map(|i| match i {
                0 => self.min,
                i if i == last => self.max,
                i => 10f64.powf(a + (b - a) * i as f64 / last as f64),
            })
            .collect()
    }
}

impl FromStr for LogGrid {
    type Err = String;
    fn from_str(s: &str) -> Result<LogGrid, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let grid = match parts.as_slice() {
            [v] => LogGrid::single(number(v, "value")?),
            [min, max, n] => {
                let n: usize = n
                    .trim()
                    .parse()
                    .map_err(|_| format!("N: `{n}` is not a whole number"))?;
                LogGrid::new(number(min, "MIN")?, number(max, "MAX")?, n)
            }
            _ => return Err(format!("`{s}`: expected MIN:MAX:N or a single VALUE")),
        };
        if !(grid.min.is_finite() && grid.min > 0.0 && grid.max.is_finite() && grid.max > 0.0) {
            return Err(format!(
                "`{s}`: MIN and MAX must be finite and > 0 (the axis is log-spaced)"
            ));
        }
        if grid.n == 0 {
            return Err(format!("`{s}`: N must be at least 1"));
        }
        if grid.n == 1 && grid.min != grid.max {
            return Err(format!("`{s}`: N = 1 needs MIN = MAX"));
        }
        Ok(grid)
    }
}

impl fmt::Display for LogGrid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.n == 1 {
            write!(f, "{:e}", self.min)
        } else {
            write!(f, "{:e}:{:e}:{}", self.min, self.max, self.n)
        }
    }
}

/// Temperature as a function of ρ (`--temp-law`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TempLaw {
    /// T_M(ρ), [`t_barotropic`].
    Barotropic,
    /// A constant T [K].
    Const(f64),
}

impl TempLaw {
    pub fn eval(&self, rho: f64) -> f64 {
        match *self {
            TempLaw::Barotropic => t_barotropic(rho),
            TempLaw::Const(t) => t,
        }
    }
}

impl FromStr for TempLaw {
    type Err = String;
    fn from_str(s: &str) -> Result<TempLaw, String> {
        match s.trim() {
            "barotropic" | "baro" => Ok(TempLaw::Barotropic),
            other => match other.strip_prefix("const:") {
                Some(v) => Ok(TempLaw::Const(number(v, "const:VALUE")?)),
                None => Err(format!(
                    "`{s}`: expected barotropic or const:VALUE (VALUE in K)"
                )),
            },
        }
    }
}

impl fmt::Display for TempLaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TempLaw::Barotropic => write!(f, "barotropic T_M(rho)"),
            TempLaw::Const(t) => write!(f, "const {t:e} K"),
        }
    }
}

/// Field strength as a function of ρ (`--bfield-law`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BLaw {
    /// B_P(ρ), [`b_wardle_ng`].
    WardleNg,
    /// B_U(ρ), [`b_sqrt_n`].
    SqrtN,
    /// A constant B [G].
    Const(f64),
}

impl BLaw {
    pub fn eval(&self, rho: f64) -> f64 {
        match *self {
            BLaw::WardleNg => b_wardle_ng(rho),
            BLaw::SqrtN => b_sqrt_n(rho),
            BLaw::Const(b) => b,
        }
    }
}

impl FromStr for BLaw {
    type Err = String;
    fn from_str(s: &str) -> Result<BLaw, String> {
        match s.trim() {
            "wardle-ng" | "wardle_ng" | "B_P" => Ok(BLaw::WardleNg),
            "sqrt-n" | "sqrt_n" | "B_U" => Ok(BLaw::SqrtN),
            other => match other.strip_prefix("const:") {
                Some(v) => Ok(BLaw::Const(number(v, "const:VALUE")?)),
                None => Err(format!(
                    "`{s}`: expected wardle-ng, sqrt-n or const:VALUE (VALUE in G)"
                )),
            },
        }
    }
}

impl fmt::Display for BLaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BLaw::WardleNg => write!(f, "wardle-ng B_P(rho)"),
            BLaw::SqrtN => write!(f, "sqrt-n B_U(rho)"),
            BLaw::Const(b) => write!(f, "const {b:e} G"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_has_n_points_and_exact_ends() {
        let g: LogGrid = "1e-22:1:221".parse().unwrap();
        let v = g.values();
        assert_eq!(v.len(), 221);
        assert_eq!(v[0], 1e-22);
        assert_eq!(v[220], 1.0);
        assert!((v[10] / 1e-21 - 1.0).abs() < 1e-13);
        assert!(v.windows(2).all(|w| w[1] > w[0]));
        assert_eq!("30".parse::<LogGrid>().unwrap().values(), vec![30.0]);
        assert!("1:0:3".parse::<LogGrid>().is_err());
        assert!("1:10:0".parse::<LogGrid>().is_err());
        assert!("1:10".parse::<LogGrid>().is_err());
        assert!("1:10:1".parse::<LogGrid>().is_err());
    }

    #[test]
    fn laws_follow_their_formulas() {
        // Below and above the break of B_P at n = 1e6 cm⁻³.
        let rho6 = 1e6 * MU0 * M_P;
        assert!((b_wardle_ng(rho6 / 100.0) - 1e-4).abs() < 1e-16);
        assert!((b_wardle_ng(rho6 * 1e4) - 1e-2).abs() < 1e-15);
        assert!((b_sqrt_n(rho6) - 1.43e-4).abs() < 1e-16);
        assert!((t_barotropic(1e-22) - 10.0).abs() < 1e-6);
        assert_eq!("const:30".parse::<TempLaw>().unwrap().eval(1.0), 30.0);
        assert_eq!("sqrt-n".parse::<BLaw>().unwrap(), BLaw::SqrtN);
        assert!("linear".parse::<BLaw>().is_err());
    }
}
