//! Smoothing kernels W(r, h) = (C_norm / h³) w(q), q = r/h, in 3D (spec §1).
//!
//! All kernels implement [`Kernel`]; the loops are generic over it, so each kernel is a monomorphised
//! copy of the loop with its polynomial inlined. [`KernelKind`] is the run-time choice in a scene.
use serde::{Deserialize, Serialize};

/// A 3D SPH kernel in the dimensionless form w(q), with w'(q) = dw/dq.
pub trait Kernel: Copy + Send + Sync + 'static {
    /// Support radius R in units of h (W = 0 for q ≥ R).
    const RADIUS: f64;
    /// Normalisation C_norm such that ∫ W dV = 1.
    const CNORM: f64;
    /// Default h_fact for this kernel (h = h_fact (m/ρ)^{1/3}).
    const HFACT: f64;
    /// Name used in scenes and logs.
    const NAME: &'static str;
    /// w(q) and w'(q) for 0 ≤ q < R (caller guarantees the range).
    fn w_dw(q: f64) -> (f64, f64);
    /// w(q), zero outside the support.
    fn w(q: f64) -> f64 {
        if q < Self::RADIUS {
            Self::w_dw(q).0
        } else {
            0.0
        }
    }
    /// w'(q), zero outside the support.
    fn dw(q: f64) -> f64 {
        if q < Self::RADIUS {
            Self::w_dw(q).1
        } else {
            0.0
        }
    }
}

/// Cubic M4 B-spline (Monaghan & Lattanzio 1985; Phantom `kernel_cubic.f90`):
/// w = 1 − 3/2 q² + 3/4 q³ (q < 1), ¼(2 − q)³ (1 ≤ q < 2); C_norm = 1/π, R = 2, h_fact = 1.2.
#[derive(Clone, Copy, Debug, Default)]
pub struct CubicM4;

impl Kernel for CubicM4 {
    const RADIUS: f64 = 2.0;
    const CNORM: f64 = 1.0 / std::f64::consts::PI;
    const HFACT: f64 = 1.2;
    const NAME: &'static str = "cubic";
    #[inline(always)]
    fn w_dw(q: f64) -> (f64, f64) {
        if q < 1.0 {
            (1.0 - 1.5 * q * q + 0.75 * q * q * q, q * (2.25 * q - 3.0))
        } else {
            let t = 2.0 - q;
            (0.25 * t * t * t, -0.75 * t * t)
        }
    }
}

/// Wendland C4 (Wendland 1995; Dehnen & Aly 2012 Table 1):
/// w = (1 − q/2)⁶ (35/12 q² + 3q + 1) for q < 2, w' = −(14/3) q (1 + 5q/2)(1 − q/2)⁵;
/// C_norm = 495/(256π), R = 2, h_fact = 1.5.
#[derive(Clone, Copy, Debug, Default)]
pub struct WendlandC4;

impl Kernel for WendlandC4 {
    const RADIUS: f64 = 2.0;
    const CNORM: f64 = 495.0 / (256.0 * std::f64::consts::PI);
    const HFACT: f64 = 1.5;
    const NAME: &'static str = "wendland_c4";
    #[inline(always)]
    fn w_dw(q: f64) -> (f64, f64) {
        let t = 1.0 - 0.5 * q;
        let t2 = t * t;
        let t5 = t2 * t2 * t;
        let w = t5 * t * (35.0 / 12.0 * q * q + 3.0 * q + 1.0);
        let dw = -(14.0 / 3.0) * q * (1.0 + 2.5 * q) * t5;
        (w, dw)
    }
}

/// Quintic M6 B-spline (Schoenberg 1946; Phantom `kernel_quintic.f90`):
/// w = (3−q)⁵ − 6(2−q)⁵ + 15(1−q)⁵ (q < 1), (3−q)⁵ − 6(2−q)⁵ (1 ≤ q < 2), (3−q)⁵ (2 ≤ q < 3);
/// C_norm = 1/(120π), R = 3, h_fact = 1.0.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quintic;

impl Kernel for Quintic {
    const RADIUS: f64 = 3.0;
    const CNORM: f64 = 1.0 / (120.0 * std::f64::consts::PI);
    const HFACT: f64 = 1.0;
    const NAME: &'static str = "quintic";
    #[inline(always)]
    fn w_dw(q: f64) -> (f64, f64) {
        let t3 = 3.0 - q;
        let t3_4 = t3 * t3 * t3 * t3;
        let mut w = t3_4 * t3;
        let mut dw = -5.0 * t3_4;
        if q < 2.0 {
            let t2 = 2.0 - q;
            let t2_4 = t2 * t2 * t2 * t2;
            w -= 6.0 * t2_4 * t2;
            dw += 30.0 * t2_4;
            if q < 1.0 {
                let t1 = 1.0 - q;
                let t1_4 = t1 * t1 * t1 * t1;
                w += 15.0 * t1_4 * t1;
                dw -= 75.0 * t1_4;
            }
        }
        (w, dw)
    }
}

/// The kernel a scene chooses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// Cubic M4, h_fact 1.2 (Phantom's default).
    #[default]
    Cubic,
    /// Wendland C4, h_fact 1.5 (Phantom's non-ideal MHD builds).
    WendlandC4,
    /// Quintic M6, h_fact 1.0 (Phantom's ideal-MHD shock builds).
    Quintic,
}

impl KernelKind {
    pub fn default_hfact(self) -> f64 {
        match self {
            KernelKind::Cubic => CubicM4::HFACT,
            KernelKind::WendlandC4 => WendlandC4::HFACT,
            KernelKind::Quintic => Quintic::HFACT,
        }
    }
    pub fn radius(self) -> f64 {
        match self {
            KernelKind::Cubic => CubicM4::RADIUS,
            KernelKind::WendlandC4 => WendlandC4::RADIUS,
            KernelKind::Quintic => Quintic::RADIUS,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            KernelKind::Cubic => CubicM4::NAME,
            KernelKind::WendlandC4 => WendlandC4::NAME,
            KernelKind::Quintic => Quintic::NAME,
        }
    }
}

/// Implied neighbour number N = (4π/3)(R h_fact)³ (Phantom `writeheader.f90`, spec §1).
pub fn neighbour_number(radius: f64, hfact: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * (radius * hfact).powi(3)
}

/// Run `$body` with the type alias `$K` bound to the kernel selected by `$kind`.
#[macro_export]
macro_rules! with_kernel {
    ($kind:expr, $K:ident, $body:expr) => {
        match $kind {
            $crate::kernel::KernelKind::Cubic => {
                type $K = $crate::kernel::CubicM4;
                $body
            }
            $crate::kernel::KernelKind::WendlandC4 => {
                type $K = $crate::kernel::WendlandC4;
                $body
            }
            $crate::kernel::KernelKind::Quintic => {
                type $K = $crate::kernel::Quintic;
                $body
            }
        }
    };
}

/// ⟨q⟩ = ∫ q w(q) C_norm 4π q² dq, the kernel's mean radius in units of h. Used for the effective
/// artificial-resistivity coefficient η = (2/3)⟨q⟩ α v_sig h (derivation in `resistivity.rs`).
pub fn mean_q<K: Kernel>() -> f64 {
    simpson(
        |q| q * K::w(q) * K::CNORM * 4.0 * std::f64::consts::PI * q * q,
        K::RADIUS,
        20_000,
    )
}

/// Composite Simpson rule on [0, b] with n (even) intervals.
pub fn simpson(f: impl Fn(f64) -> f64, b: f64, n: usize) -> f64 {
    let h = b / n as f64;
    let mut s = f(0.0) + f(b);
    for i in 1..n {
        let c = if i % 2 == 1 { 4.0 } else { 2.0 };
        s += c * f(i as f64 * h);
    }
    s * h / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn check<K: Kernel>(n_expected: f64) {
        // ∫ W dV = 1, tolerance 1e-10 (Simpson with 20 000 intervals on a piecewise polynomial).
        let norm = simpson(|q| K::w(q) * K::CNORM * 4.0 * PI * q * q, K::RADIUS, 20_000);
        eprintln!("{}: ∫W dV = {norm:.15} (tol 1e-10)", K::NAME);
        assert!(
            (norm - 1.0).abs() < 1e-10,
            "{} normalisation {norm}",
            K::NAME
        );
        // w' against a centred difference, tolerance 1e-7 absolute (step 1e-5, w''' bounded).
        let mut worst: f64 = 0.0;
        for i in 1..300 {
            let q = i as f64 * K::RADIUS / 300.0;
            let e = 1e-5;
            let fd = (K::w(q + e) - K::w(q - e)) / (2.0 * e);
            worst = worst.max((fd - K::dw(q)).abs());
        }
        eprintln!(
            "{}: max |w' - finite difference| = {worst:.3e} (tol 1e-7)",
            K::NAME
        );
        assert!(worst < 1e-7);
        // Continuity at the support edge: w(R) = w'(R) = 0.
        let (w, dw) = K::w_dw(K::RADIUS);
        assert!(
            w.abs() < 1e-14 && dw.abs() < 1e-13,
            "{} edge {w} {dw}",
            K::NAME
        );
        // Implied neighbour number (spec §1), to the 0.1 quoted there.
        let n = neighbour_number(K::RADIUS, K::HFACT);
        eprintln!("{}: N_neigh = {n:.2} (spec {n_expected})", K::NAME);
        assert!((n - n_expected).abs() < 0.1);
    }

    #[test]
    fn cubic_normalised_and_consistent() {
        check::<CubicM4>(57.9);
    }
    #[test]
    fn wendland_c4_normalised_and_consistent() {
        check::<WendlandC4>(113.1);
    }
    #[test]
    fn quintic_normalised_and_consistent() {
        check::<Quintic>(113.1);
    }
}
