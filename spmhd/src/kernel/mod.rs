//! Smoothing kernels W(r, h) = (C_norm / h³) w(q), q = r/h, in 3D (spec §1).
//!
//! All kernels implement [`Kernel`], one file each (a new kernel: one file, a [`KernelKind`]
//! variant and its arm in [`with_kernel!`](crate::with_kernel)); the loops are generic over it, so each kernel is a monomorphised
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
    /// The per-particle factor of the kernel gradient, C_norm/(h⁴ Ω) from 1/h and 1/Ω, so that
    /// ∇_a W_ab(h_a) / Ω_a = r̂_ab F_a with F_a = w'(q_a) · grad_norm (spec §1–2; Price 2012,
    /// JCP 231 759, eq. 33 with the grad-h term, eq. 103). Ω = 1 gives the bare ∇W.
    #[inline(always)]
    fn grad_norm(hinv: f64, omega_inv: f64) -> f64 {
        hinv.powi(4) * Self::CNORM * omega_inv
    }
    /// F = w'(q) · `norm` at q = r/h (`norm` from [`Kernel::grad_norm`]), zero outside the
    /// support: the one kernel-gradient formula of the density, force and diffusion loops.
    #[inline(always)]
    fn grad(r: f64, hinv: f64, norm: f64) -> f64 {
        Self::dw(r * hinv) * norm
    }
}

mod cubic;
mod quintic;
mod wendland_c4;

pub use cubic::CubicM4;
pub use quintic::Quintic;
pub use wendland_c4::WendlandC4;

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
