//! The vector path of every hot loop: the density loop's sums (h–ρ Newton sums, the ζ filter, the
//! gradient pair sums, ψ), the candidate scan of the cell list, the force pair sums and the
//! gravity walk's kernels. `SPMHD_SIMD` = `scalar`, `avx2` or `avx512` names one (if the CPU has
//! it; read once, here), else the widest the CPU has. A loop without code for the named width
//! takes the next narrower one it has (the gravity walk's narrowest is AVX2). Every path of the
//! SPH loops gives the same bits as their scalar code (tests in `density`, `cell_list`, `force`);
//! the walk's AVX2 and AVX-512 kernels agree to f32 rounding (tests in `gravity`).

/// AVX-512 helpers shared by the eight-lane loops.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;

/// A vector path of the hot loops.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum SimdPath {
    /// Scalar code (the reference).
    Scalar,
    /// AVX2, four f64 lanes.
    Avx2,
    /// AVX-512 F/VL/DQ, eight f64 lanes (where written; AVX2 elsewhere).
    Avx512,
}

impl SimdPath {
    /// True if the CPU can run this path.
    pub fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = is_x86_feature_detected!("avx2");
            match self {
                SimdPath::Scalar => true,
                SimdPath::Avx2 => avx2,
                SimdPath::Avx512 => {
                    avx2 && is_x86_feature_detected!("avx512f")
                        && is_x86_feature_detected!("avx512vl")
                        && is_x86_feature_detected!("avx512dq")
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == SimdPath::Scalar
        }
    }

    /// `scalar`, `avx2` or `avx512`.
    pub fn named(name: &str) -> Option<SimdPath> {
        match name {
            "scalar" => Some(SimdPath::Scalar),
            "avx2" => Some(SimdPath::Avx2),
            "avx512" => Some(SimdPath::Avx512),
            _ => None,
        }
    }

    /// The path `SPMHD_SIMD` names if the CPU has it, else the widest available (read once).
    pub fn chosen() -> SimdPath {
        static CHOSEN: std::sync::OnceLock<SimdPath> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let named = std::env::var("SPMHD_SIMD")
                .ok()
                .and_then(|s| SimdPath::named(&s));
            named
                .into_iter()
                .chain([SimdPath::Avx512, SimdPath::Avx2, SimdPath::Scalar])
                .find(|p| p.available())
                .unwrap_or(SimdPath::Scalar)
        })
    }

    /// At least AVX2 (the AVX2 code also serves the AVX-512 path where no 8-lane code exists).
    #[inline]
    pub fn avx2(self) -> bool {
        self >= SimdPath::Avx2
    }
}
