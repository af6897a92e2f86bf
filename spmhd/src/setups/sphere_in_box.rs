//! Phantom's sphere-in-box (`setup_sphereinbox.f90`, spec `collapse.md` §1): a cold uniform
//! sphere of mass M_s and radius R in a periodic cube of side L = lbox·R filled with a warm medium
//! ρ_med = ρ0/contrast in pressure equilibrium, rotating as a solid body about +z, threaded by a
//! uniform field set from the mass-to-flux ratio.
//!
//! Standalone: pure functions returning plain structs ([`IcParticles`], [`SphereInBoxDerived`],
//! [`CodeUnits`]); nothing here touches `Particles` or the scene types.
//!
//! Why a requested 30 000 sphere particles gives 32 799 + 15 085 = 47 884 (§1.3): the sphere is cut
//! from a close-packed lattice of spacing δ_n = V^{1/3} 2^{1/6}/n (≈ n³ points in the sphere), and
//! Phantom takes the **smallest n whose count reaches the request** ("never fewer"): n = 31 gives
//! 29 796 < 30 000, n = 32 gives 32 799. The box spacing is not δ_n but δ_b = δ_s contrast^{1/3} with
//! δ_s = 2R/round(2R/δ_n) = 8/35 (the rounded spacing the sphere routine returns), and the periodic
//! box lattice then counts n_a = ⌊(1−ε)L/Δa⌋ + 1 rows per axis, rounds n_y down to even and n_z to a
//! multiple of 3 (23 × 26 × 27) and stretches Δa = L/n_a; the 15 085 of those points with |r| ≥ R
//! form the medium.
use crate::error::{invalid, Result};
use crate::vec3::Vec3;
use serde::{Deserialize, Serialize};

/// Phantom's π (`physcon.f90:23`), used in every set-up formula to reproduce Phantom's digits.
// Deliberately not f64::consts::PI: the 1e-11 difference is what makes B_x = −9.11e-14 (§1.4).
#[allow(clippy::approx_constant)]
pub const PHANTOM_PI: f64 = 3.1415926536;
/// Gravitational constant [cm³ g⁻¹ s⁻²] (`physcon.f90:35`).
pub const G_CGS: f64 = 6.672041e-8;
/// Solar mass \[g\] (`physcon.f90:62`).
pub const SOLAR_MASS_G: f64 = 1.9891e33;
/// Year \[s\] (`physcon.f90:97`).
pub const YEAR_S: f64 = 3.1556926e7;

/// Code units with G = 1 and μ0 = 1 (`units.f90:104-153`): utime = √(udist³/(G umass)),
/// umagfd = umass/(utime √(umass udist/(4π))) \[G\] so that B_code = B_G/umagfd.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CodeUnits {
    /// \[cm\]
    pub udist: f64,
    /// \[g\]
    pub umass: f64,
    /// \[s\]
    pub utime: f64,
    /// \[G\]
    pub umagfd: f64,
}

impl CodeUnits {
    /// Phantom's `set_units(dist, mass, G = 1)`.
    pub fn new(udist: f64, umass: f64) -> Result<Self> {
        if !(udist > 0.0 && udist.is_finite()) {
            return Err(invalid("udist", udist, "must be > 0 cm"));
        }
        if !(umass > 0.0 && umass.is_finite()) {
            return Err(invalid("umass", umass, "must be > 0 g"));
        }
        let utime = (udist.powi(3) / (G_CGS * umass)).sqrt();
        let umagfd = umass / (utime * (umass * udist / (4.0 * PHANTOM_PI)).sqrt());
        Ok(Self {
            udist,
            umass,
            utime,
            umagfd,
        })
    }
    /// [g cm⁻³]
    pub fn density(&self) -> f64 {
        self.umass / self.udist.powi(3)
    }
    /// [cm s⁻¹]
    pub fn velocity(&self) -> f64 {
        self.udist / self.utime
    }
    /// \[erg\]
    pub fn energy(&self) -> f64 {
        self.umass * self.velocity().powi(2)
    }
}

/// A particle set, one entry per particle in every vector, code units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IcParticles {
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub mass: Vec<f64>,
    /// Initial smoothing-length guesses (Phantom's h_fact·Δx of the lattice); the density
    /// iteration converges them.
    pub h: Vec<f64>,
    /// B (not B/ρ); None for unmagnetised sets.
    pub b: Option<Vec<Vec3>>,
    /// Specific internal energy; None where the set-up gives none (isothermal/barotropic).
    pub u: Option<Vec<f64>>,
}

impl IcParticles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }
    /// Σ m v.
    pub fn momentum(&self) -> Vec3 {
        let mut p = [0.0; 3];
        for (v, m) in self.vel.iter().zip(&self.mass) {
            crate::vec3::axpy(&mut p, *m, *v);
        }
        p
    }
    /// Σ m r × v about the origin.
    pub fn angular_momentum(&self) -> Vec3 {
        let mut l = [0.0; 3];
        for ((x, v), m) in self.pos.iter().zip(&self.vel).zip(&self.mass) {
            crate::vec3::axpy(&mut l, *m, crate::vec3::cross(*x, *v));
        }
        l
    }
    /// Mass-weighted centre of mass over all particles.
    pub fn centre_of_mass(&self) -> Vec3 {
        let mut c = [0.0; 3];
        for (x, m) in self.pos.iter().zip(&self.mass) {
            crate::vec3::axpy(&mut c, *m, *x);
        }
        crate::vec3::scale(c, 1.0 / self.total_mass())
    }
    /// Phantom's `reset_centreofmass` (`centreofmass.f90:34-66`): subtract the mass-weighted mean
    /// position and velocity from every particle; returns the position shift.
    pub fn reset_centre_of_mass(&mut self) -> Vec3 {
        let xc = self.centre_of_mass();
        let mut vc = self.momentum();
        vc = crate::vec3::scale(vc, 1.0 / self.total_mass());
        for x in &mut self.pos {
            *x = crate::vec3::sub(*x, xc);
        }
        for v in &mut self.vel {
            *v = crate::vec3::sub(*v, vc);
        }
        xc
    }
}

/// Phantom's close-packed lattice generator (`set_unifdis.f90:354-518`, spec §1.3) over the box
/// [lo, hi], input spacing δ, keeping points with r_min² ≤ |r|² ≤ r_max² (inclusive, about the
/// origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosePacked {
    pub lo: Vec3,
    pub hi: Vec3,
    pub delta: f64,
    pub periodic: bool,
    pub r_min: f64,
    /// f64::INFINITY for no outer cut.
    pub r_max: f64,
}

/// Points of a [`ClosePacked`] lattice, with the row counts and spacings actually used.
#[derive(Clone, Debug, PartialEq)]
pub struct LatticePoints {
    pub points: Vec<Vec3>,
    /// n_x × n_y × n_z rows of the full lattice before the radial cut.
    pub n: [usize; 3],
    /// Δx, Δy, Δz (stretched to fill the box when periodic).
    pub spacing: [f64; 3],
}

impl ClosePacked {
    /// Rows: Δx = δ, Δy = δ√3/2, Δz = δ√6/3, n_a = ⌊(1−ε)L_a/Δa⌋ + 1; periodic: n_y → 2⌊n_y/2⌋,
    /// n_z → 3⌊n_z/3⌋, Δa = L_a/n_a. Row l of layer m (1-based) starts at x_a + δ/4 (δ the input
    /// spacing), y_a + Δy/6, z_a + Δz/2, shifted by the ABC stacking: m mod 3 = 0 → +2Δy/3 and +δ/2
    /// on even rows; m mod 3 = 2 → +Δy/3 and +δ/2 on odd rows; m mod 3 = 1 → +δ/2 on even rows.
    pub fn generate(&self) -> Result<LatticePoints> {
        if !(self.delta > 0.0 && self.delta.is_finite()) {
            return Err(invalid("lattice spacing", self.delta, "must be > 0"));
        }
        let side = [
            self.hi[0] - self.lo[0],
            self.hi[1] - self.lo[1],
            self.hi[2] - self.lo[2],
        ];
        if side.iter().any(|s| s.is_nan() || *s <= 0.0) {
            return Err(invalid(
                "lattice box",
                format!("{:?}..{:?}", self.lo, self.hi),
                "sides must be > 0",
            ));
        }
        let delta = self.delta;
        let mut dx = delta;
        let mut dy = delta * 0.75f64.sqrt();
        let mut dz = delta * 6f64.sqrt() / 3.0;
        let rows = |l: f64, d: f64| ((1.0 - f64::EPSILON) * l / d) as usize + 1;
        let (nx, mut ny, mut nz) = (rows(side[0], dx), rows(side[1], dy), rows(side[2], dz));
        if self.periodic {
            ny = 2 * (ny / 2);
            nz = 3 * (nz / 3);
            if ny == 0 || nz == 0 {
                return Err(invalid(
                    "lattice spacing",
                    delta,
                    "too coarse for a periodic close-packed box (needs ≥ 2 rows and 3 layers)",
                ));
            }
            dx = side[0] / nx as f64;
            dy = side[1] / ny as f64;
            dz = side[2] / nz as f64;
        }
        let half_dx = 0.5 * delta;
        let third_dy = dy / 3.0;
        let (r2min, r2max) = (self.r_min * self.r_min, self.r_max * self.r_max);
        let mut points = Vec::new();
        for m in 1..=nz {
            let jz = m % 3;
            for l in 1..=ny {
                let even_row = l % 2 == 0;
                let mut x0 = self.lo[0] + 0.5 * half_dx;
                let mut y0 = self.lo[1] + 0.5 * third_dy;
                let z0 = self.lo[2] + 0.5 * dz;
                match jz {
                    0 => {
                        y0 += 2.0 * third_dy;
                        if even_row {
                            x0 += half_dx;
                        }
                    }
                    2 => {
                        y0 += third_dy;
                        if !even_row {
                            x0 += half_dx;
                        }
                    }
                    _ => {
                        if even_row {
                            x0 += half_dx;
                        }
                    }
                }
                let y = y0 + (l - 1) as f64 * dy;
                let z = z0 + (m - 1) as f64 * dz;
                for k in 1..=nx {
                    let x = x0 + (k - 1) as f64 * dx;
                    let r2 = x * x + y * y + z * z;
                    if r2min <= r2 && r2 <= r2max {
                        points.push([x, y, z]);
                    }
                }
            }
        }
        Ok(LatticePoints {
            points,
            n: [nx, ny, nz],
            spacing: [dx, dy, dz],
        })
    }
}

/// A close-packed lattice sphere with at least the requested number of points
/// (`set_unifdis_sphereN`, `set_sphere.f90:235-406`, spec §1.3).
#[derive(Clone, Debug, PartialEq)]
pub struct LatticeSphere {
    pub points: Vec<Vec3>,
    /// The n of δ_n = V^{1/3} 2^{1/6}/n (the count is ≈ n³).
    pub n: usize,
    /// δ_n, the spacing of the lattice the points sit on (h guess = h_fact δ_n).
    pub delta_lattice: f64,
    /// δ_s = 2R/round(2R/δ_n), the spacing Phantom returns and builds the box from.
    pub delta_returned: f64,
}

/// The sphere of radius R cut from CP([−R, R]³, δ_n, non-periodic, 0, R) with the **smallest n
/// whose count reaches `np`** (Phantom's bracketing ends there: "never fewer than requested").
/// The count is ≈ n³ (a close-packed lattice holds √2/δ³ points per volume); the scan starts
/// below ⌊np^{1/3}⌋, steps down until the count is below np, then up to the first n reaching it.
/// V uses Phantom's π.
pub fn lattice_sphere(np: usize, radius: f64) -> Result<LatticeSphere> {
    if np == 0 {
        return Err(invalid("np", np, "must be ≥ 1"));
    }
    if !(radius > 0.0 && radius.is_finite()) {
        return Err(invalid("r_sphere", radius, "must be > 0"));
    }
    let vol = 4.0 / 3.0 * PHANTOM_PI * radius.powi(3);
    let build = |n: usize| -> Result<(Vec<Vec3>, f64)> {
        let delta = vol.powf(1.0 / 3.0) / n as f64 * 2f64.sqrt().powf(1.0 / 3.0);
        let cp = ClosePacked {
            lo: [-radius; 3],
            hi: [radius; 3],
            delta,
            periodic: false,
            r_min: 0.0,
            r_max: radius,
        };
        Ok((cp.generate()?.points, delta))
    };
    let mut n = ((np as f64).powf(1.0 / 3.0) as usize)
        .saturating_sub(1)
        .max(1);
    while n > 1 && build(n)?.0.len() >= np {
        n -= 1;
    }
    loop {
        let (points, delta) = build(n)?;
        if points.len() >= np {
            let two_r = 2.0 * radius;
            return Ok(LatticeSphere {
                points,
                n,
                delta_lattice: delta,
                delta_returned: two_r / (two_r / delta).round(),
            });
        }
        n += 1;
    }
}

fn default_np() -> usize {
    30_000
}
fn default_udist() -> f64 {
    1e16
}
fn default_umass() -> f64 {
    SOLAR_MASS_G
}
fn default_r_sphere() -> f64 {
    4.0
}
fn default_lbox() -> f64 {
    4.0
}
fn default_contrast() -> f64 {
    30.0
}
fn default_totmass() -> f64 {
    1.0
}
fn default_cs() -> f64 {
    21_888.0
}
fn default_angvel() -> f64 {
    1.77e-13
}
fn default_masstoflux() -> f64 {
    5.0
}
fn default_ang_bomega() -> f64 {
    180.0
}
fn default_hfact() -> f64 {
    1.2
}

/// Parameters of the sphere-in-box with Phantom's `jetnimhd` defaults (spec §1.2): the anchor's
/// 30 000 requested sphere particles, udist = 1e16 cm, umass = 1 M☉, R = 4, L = 4R, contrast 30,
/// M_s = 1, c_s = 21 888 cm s⁻¹, Ω = 1.77e-13 rad s⁻¹, μ = 5 critical, B antiparallel to Ω.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereInBoxParams {
    /// Requested sphere particles (`np`); the sphere gets the smallest lattice count ≥ np.
    #[serde(default = "default_np")]
    pub np: usize,
    /// Distance unit \[cm\] (`dist_unit`).
    #[serde(default = "default_udist")]
    pub udist: f64,
    /// Mass unit \[g\] (`mass_unit`).
    #[serde(default = "default_umass")]
    pub umass: f64,
    /// Sphere radius, code units (`r_sphere`).
    #[serde(default = "default_r_sphere")]
    pub r_sphere: f64,
    /// Box side in sphere radii (`lbox`); the box is [−lbox R/2, lbox R/2]³.
    #[serde(default = "default_lbox")]
    pub lbox: f64,
    /// ρ_sphere/ρ_medium (`density_contrast`).
    #[serde(default = "default_contrast")]
    pub density_contrast: f64,
    /// Sphere mass, code units (`totmass_sphere`).
    #[serde(default = "default_totmass")]
    pub totmass_sphere: f64,
    /// Isothermal sound speed in the sphere [cm s⁻¹] (`cs_sphere_cgs`).
    #[serde(default = "default_cs")]
    pub cs_sphere_cgs: f64,
    /// Solid-body angular velocity about +z [rad s⁻¹] (`angvel`).
    #[serde(default = "default_angvel")]
    pub angvel: f64,
    /// Mass-to-flux ratio in units of the critical value (`masstoflux`); 0 gives B = 0.
    #[serde(default = "default_masstoflux")]
    pub masstoflux: f64,
    /// If set, the field strength \[G\] instead of the mass-to-flux ratio (Phantom's `mu_not_B = F`).
    #[serde(default)]
    pub bzero_gauss: Option<f64>,
    /// Angle between B and the rotation axis \[degrees\] (`ang_Bomega`).
    #[serde(default = "default_ang_bomega")]
    pub ang_bomega: f64,
    /// h = h_fact (m/ρ)^{1/3} of the kernel (cubic: 1.2).
    #[serde(default = "default_hfact")]
    pub hfact: f64,
    /// Ours, not Phantom's: the same cloud without the medium (isolated boundaries), every
    /// particle rotating, for the angular-momentum check of issue 13. Default false.
    #[serde(default)]
    pub isolated: bool,
}

impl Default for SphereInBoxParams {
    fn default() -> Self {
        toml::from_str("").expect("all fields have defaults")
    }
}

impl SphereInBoxParams {
    pub(crate) fn validate(&self) -> Result<()> {
        let pos = |k: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(invalid(k, v, "must be > 0 and finite"))
            }
        };
        pos("r_sphere", self.r_sphere)?;
        pos("totmass_sphere", self.totmass_sphere)?;
        pos("cs_sphere_cgs", self.cs_sphere_cgs)?;
        pos("hfact", self.hfact)?;
        if !(self.lbox > 2.0 && self.lbox.is_finite()) {
            return Err(invalid(
                "lbox",
                self.lbox,
                "must be > 2 (the box side in sphere radii must contain the sphere)",
            ));
        }
        if !(self.density_contrast >= 1.0 && self.density_contrast.is_finite()) {
            return Err(invalid(
                "density_contrast",
                self.density_contrast,
                "must be ≥ 1",
            ));
        }
        if !self.angvel.is_finite() {
            return Err(invalid("angvel", self.angvel, "must be finite"));
        }
        if !(self.masstoflux >= 0.0 && self.masstoflux.is_finite()) {
            return Err(invalid(
                "masstoflux",
                self.masstoflux,
                "must be ≥ 0 and finite",
            ));
        }
        if let Some(b) = self.bzero_gauss {
            if !(b >= 0.0 && b.is_finite()) {
                return Err(invalid("bzero_gauss", b, "must be ≥ 0 and finite"));
            }
        }
        if !self.ang_bomega.is_finite() {
            return Err(invalid("ang_bomega", self.ang_bomega, "must be finite"));
        }
        Ok(())
    }
}

/// Derived parameters of the set-up (spec §1.2 table), code units unless the name says cgs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SphereInBoxDerived {
    pub units: CodeUnits,
    pub n_sphere: usize,
    pub n_box: usize,
    /// n of the sphere lattice (≈ N_s^{1/3}).
    pub n_lattice: usize,
    /// n_x, n_y, n_z of the periodic box lattice.
    pub box_rows: [usize; 3],
    /// δ_s = 2R/round(2R/δ_n).
    pub psep_sphere: f64,
    /// δ_b = δ_s contrast^{1/3}.
    pub psep_box: f64,
    /// Box [lo, hi] per axis.
    pub box_lo: Vec3,
    pub box_hi: Vec3,
    pub vol_sphere: f64,
    pub vol_box: f64,
    /// ρ0 = M_s/V.
    pub rho_sphere: f64,
    /// ρ_med = ρ0/contrast.
    pub rho_medium: f64,
    /// One particle mass for all, m = M_s/N_s (`setup_sphereinbox.f90:402`).
    pub particle_mass: f64,
    /// (L³ − V) ρ_med: the medium's nominal mass; the particles carry N_b m instead.
    pub totmass_box_nominal: f64,
    /// N_s m (= M_s up to round-off).
    pub mass_sphere: f64,
    /// N_b m.
    pub mass_box: f64,
    /// N m = N/N_s (for M_s = 1).
    pub mass_total: f64,
    /// c_s and c_s,med = c_s √contrast (pressure equilibrium).
    pub cs_sphere: f64,
    pub cs_medium: f64,
    /// polyk = c_s², polyk2 = c_s,med² (barotropic K and K₂).
    pub polyk: f64,
    pub polyk2: f64,
    /// P = c_s² ρ0 = c_s,med² ρ_med.
    pub pressure: f64,
    /// Ω = angvel·utime.
    pub omega: f64,
    /// (M/Φ)_crit = (2/3)(0.53)√(5/π) in code units (Mouschovias & Spitzer 1976, c₁ = 0.53).
    pub masstoflux_crit: f64,
    /// μ in units of the critical value (input, or derived from `bzero_gauss`).
    pub masstoflux: f64,
    /// |B0| in code units and in gauss.
    pub bzero: f64,
    pub bzero_gauss: f64,
    /// B of every particle: B0 (sin θ, 0, cos θ).
    pub b_field: Vec3,
    /// Phantom's header `Bextz` = +B0 (written to dumps only).
    pub bextz: f64,
    /// β = 2 c_s² ρ0/B0² (∞ without field).
    pub plasma_beta: f64,
    /// v_A = B0/√ρ0.
    pub v_alfven: f64,
    /// t_ff = √(3π/(32 ρ0)) (G = 1).
    pub t_ff: f64,
    /// tmax = 1.21 t_ff and dtmax = t_ff/100 (`:622-625`).
    pub tmax: f64,
    pub dtmax: f64,
    /// Barotropic ρ_crit0 = 4ρ_med [g cm⁻³] as the set-up computes it (`:294`) …
    pub rho_crit0_cgs: f64,
    /// … and as the run reads it back from the `.in` file (es10.3, 4 significant digits, §1.6).
    pub rho_crit0_cgs_infile: f64,
    /// Position shift of the centre-of-mass reset.
    pub com_shift: Vec3,
}

impl SphereInBoxDerived {
    /// The run's `ieos = 8` in code units: K = c_s², K₂ = c_s,med², ρ_crit0 as read back from the
    /// `.in` file (spec §1.6), other options at Phantom's defaults.
    pub fn barotropic_eos(&self) -> Result<crate::sph::barotropic::BarotropicEos> {
        crate::sph::barotropic::BarotropicEos::new(
            &crate::sph::barotropic::BarotropicParams {
                rho_crit0: self.rho_crit0_cgs_infile,
                ..Default::default()
            },
            self.polyk,
            self.polyk2,
            self.units.density(),
        )
    }
}

/// The sphere-in-box particles (sphere first, then the medium) and its derived parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereInBox {
    pub particles: IcParticles,
    pub derived: SphereInBoxDerived,
}

/// Build Phantom's sphere-in-box in Phantom's order (spec §1.4): sphere lattice, box lattice
/// outside R, equal masses m = M_s/N_s, centre-of-mass reset over all particles, then
/// v = Ω ẑ × r for |r|² < R² measured after the shift, and B = B0 (sin θ_B, 0, cos θ_B) for every
/// particle with B0 = M_s/(πR² μ (M/Φ)_crit). Phantom's π throughout. With `isolated` the medium
/// is left out and every sphere particle rotates.
pub fn sphere_in_box(p: &SphereInBoxParams) -> Result<SphereInBox> {
    p.validate()?;
    let units = CodeUnits::new(p.udist, p.umass)?;
    let r = p.r_sphere;
    let half = 0.5 * p.lbox * r;
    let (box_lo, box_hi) = ([-half; 3], [half; 3]);
    let side = 2.0 * half;
    let vol_box = side * side * side;
    let vol_sphere = 4.0 / 3.0 * PHANTOM_PI * r.powi(3);
    let rho_sphere = p.totmass_sphere / vol_sphere;
    let rho_medium = rho_sphere / p.density_contrast;
    let cs_sphere = p.cs_sphere_cgs / units.velocity();
    let cs_medium = cs_sphere * p.density_contrast.sqrt();
    let t_ff = (3.0 * PHANTOM_PI / (32.0 * rho_sphere)).sqrt();

    let masstoflux_crit = 2.0 / 3.0 * 0.53 * (5.0 / PHANTOM_PI).sqrt();
    let area = PHANTOM_PI * r * r;
    let (bzero, masstoflux) = match p.bzero_gauss {
        Some(bg) => {
            let b = bg / units.umagfd;
            let mu = if b > 0.0 {
                p.totmass_sphere / (area * b * masstoflux_crit)
            } else {
                f64::INFINITY
            };
            (b, mu)
        }
        None if p.masstoflux > f64::MIN_POSITIVE => (
            p.totmass_sphere / (area * p.masstoflux * masstoflux_crit),
            p.masstoflux,
        ),
        None => (0.0, 0.0),
    };
    let ang = p.ang_bomega * PHANTOM_PI / 180.0;
    let b_field = [bzero * ang.sin(), 0.0, bzero * ang.cos()];

    let sphere = lattice_sphere(p.np, r)?;
    let n_sphere = sphere.points.len();
    let psep_box = sphere.delta_returned * p.density_contrast.powf(1.0 / 3.0);
    let boxl = if p.isolated {
        LatticePoints {
            points: Vec::new(),
            n: [0; 3],
            spacing: [psep_box; 3],
        }
    } else {
        ClosePacked {
            lo: box_lo,
            hi: box_hi,
            delta: psep_box,
            periodic: true,
            r_min: r,
            r_max: f64::INFINITY,
        }
        .generate()?
    };
    let n_box = boxl.points.len();
    let n = n_sphere + n_box;
    let m = p.totmass_sphere / n_sphere as f64;

    let mut h = vec![p.hfact * sphere.delta_lattice; n_sphere];
    h.resize(n, p.hfact * boxl.spacing[0]);
    let mut pos = sphere.points;
    pos.extend_from_slice(&boxl.points);
    let mut parts = IcParticles {
        pos,
        vel: vec![[0.0; 3]; n],
        mass: vec![m; n],
        h,
        b: Some(vec![b_field; n]),
        u: None,
    };
    let com_shift = parts.reset_centre_of_mass();
    let omega = p.angvel * units.utime;
    for (x, v) in parts.pos.iter().zip(parts.vel.iter_mut()) {
        if p.isolated || crate::vec3::norm2(*x) < r * r {
            *v = [-omega * x[1], omega * x[0], 0.0];
        }
    }
    let rho_crit0_cgs = 4.0 * rho_medium * units.density();
    let derived = SphereInBoxDerived {
        units,
        n_sphere,
        n_box,
        n_lattice: sphere.n,
        box_rows: boxl.n,
        psep_sphere: sphere.delta_returned,
        psep_box,
        box_lo,
        box_hi,
        vol_sphere,
        vol_box,
        rho_sphere,
        rho_medium,
        particle_mass: m,
        totmass_box_nominal: (vol_box - vol_sphere) * rho_medium,
        mass_sphere: n_sphere as f64 * m,
        mass_box: n_box as f64 * m,
        mass_total: n as f64 * m,
        cs_sphere,
        cs_medium,
        polyk: cs_sphere * cs_sphere,
        polyk2: cs_medium * cs_medium,
        pressure: cs_sphere * cs_sphere * rho_sphere,
        omega,
        masstoflux_crit,
        masstoflux,
        bzero,
        bzero_gauss: bzero * units.umagfd,
        b_field,
        bextz: bzero,
        plasma_beta: if bzero > 0.0 {
            2.0 * cs_sphere * cs_sphere * rho_sphere / (bzero * bzero)
        } else {
            f64::INFINITY
        },
        v_alfven: bzero / rho_sphere.sqrt(),
        t_ff,
        tmax: 1.21 * t_ff,
        dtmax: t_ff / 100.0,
        rho_crit0_cgs,
        rho_crit0_cgs_infile: round_es10_3(rho_crit0_cgs),
        com_shift,
    };
    Ok(SphereInBox {
        particles: parts,
        derived,
    })
}

/// A real as Phantom's `.in` writer prints it with `es10.3` (4 significant digits) and reads it back.
pub fn round_es10_3(x: f64) -> f64 {
    format!("{x:.3e}").parse().unwrap_or(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vec3::{cross, norm2};

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn units_match_phantom() {
        let u = CodeUnits::new(1e16, SOLAR_MASS_G).unwrap();
        // Spec §1.1 quotes 9 digits: agreement to 5e-9 relative.
        for (name, got, want) in [
            ("utime", u.utime, 8.68045196e10),
            ("unit velocity", u.velocity(), 1.15201375e5),
            ("unit density", u.density(), 1.9891e-15),
            ("umagfd", u.umagfd, 1.82133948e-2),
            ("unit energy", u.energy(), 2.63980557e43),
        ] {
            println!(
                "{name}: {got:.9e} vs spec {want:.9e}, rel {:.2e}",
                rel(got, want)
            );
            assert!(rel(got, want) < 5e-9, "{name}");
        }
        assert!(CodeUnits::new(-1.0, 1.0).is_err());
    }

    #[test]
    fn lattice_sphere_picks_smallest_n_reaching_the_request() {
        // Spec §1.3: n = 31 gives 29 796, n = 32 gives 32 799 ≥ 30 000.
        let s = lattice_sphere(30_000, 4.0).unwrap();
        println!(
            "np 30000: n = {}, N_s = {}, δ_n = {:.6}, δ_s = {:.6}",
            s.n,
            s.points.len(),
            s.delta_lattice,
            s.delta_returned
        );
        assert_eq!((s.n, s.points.len()), (32, 32_799));
        assert!((s.delta_lattice - 0.226175).abs() < 5e-7);
        assert_eq!(s.delta_returned, 8.0 / 35.0);
        // Asking for exactly 29 796 stops at n = 31; one more forces n = 32.
        assert_eq!(lattice_sphere(29_796, 4.0).unwrap().points.len(), 29_796);
        assert_eq!(lattice_sphere(29_797, 4.0).unwrap().points.len(), 32_799);
        assert!(lattice_sphere(0, 4.0).is_err());
    }

    #[test]
    fn periodic_box_lattice_stacks_across_the_boundaries() {
        // With n_y even and n_z a multiple of 3 the ABC stacking continues through the periodic
        // faces: no point has a minimum-image neighbour closer (or farther) than the interior
        // points' nearest neighbours. A broken stacking would put two rows Δy = 0.87δ or two
        // layers Δz = 0.82δ apart with equal offsets, below the interior nearest distance.
        let delta = 0.4 * 30f64.powf(1.0 / 3.0);
        let lat = ClosePacked {
            lo: [-8.0; 3],
            hi: [8.0; 3],
            delta,
            periodic: true,
            r_min: 0.0,
            r_max: f64::INFINITY,
        }
        .generate()
        .unwrap();
        assert_eq!(lat.n, [13, 14, 15]);
        let pts = &lat.points;
        let nn = |i: usize, image: bool| {
            let mut best = f64::INFINITY;
            for (j, q) in pts.iter().enumerate() {
                if j == i {
                    continue;
                }
                let mut d2 = 0.0;
                for a in 0..3 {
                    let mut dx = pts[i][a] - q[a];
                    if image && dx.abs() > 8.0 {
                        dx -= 16.0 * dx.signum();
                    }
                    d2 += dx * dx;
                }
                best = best.min(d2);
            }
            best.sqrt()
        };
        let (mut lo_in, mut hi_in) = (f64::INFINITY, 0.0f64);
        let (mut lo_all, mut hi_all) = (f64::INFINITY, 0.0f64);
        for (i, x) in pts.iter().enumerate() {
            let d = nn(i, true);
            lo_all = lo_all.min(d);
            hi_all = hi_all.max(d);
            if x.iter().all(|c| c.abs() < 8.0 - 2.0 * delta) {
                let d0 = nn(i, false);
                lo_in = lo_in.min(d0);
                hi_in = hi_in.max(d0);
            }
        }
        println!(
            "nearest neighbours: interior {lo_in:.6}..{hi_in:.6}, all with images \
             {lo_all:.6}..{hi_all:.6} (δ = {delta:.6})"
        );
        assert!(lo_all >= lo_in - 1e-12 && hi_all <= hi_in + 1e-12);
    }

    #[test]
    fn particle_counts_match_phantom_table() {
        // Spec §1.3 table: (np, n, N_s, box rows, N_b, N), all reproduced exactly.
        for (np, n, ns, rows, nb, ntot) in [
            (5_000, 18, 5_836, [13, 14, 15], 2_551, 8_387),
            (15_000, 25, 15_621, [19, 20, 21], 7_455, 23_076),
            (30_000, 32, 32_799, [23, 26, 27], 15_085, 47_884),
        ] {
            let s = sphere_in_box(&SphereInBoxParams {
                np,
                ..Default::default()
            })
            .unwrap();
            let d = &s.derived;
            println!(
                "np {np}: n {} N_s {} rows {:?} N_b {} N {} m {:.5e}",
                d.n_lattice,
                d.n_sphere,
                d.box_rows,
                d.n_box,
                s.particles.len(),
                d.particle_mass
            );
            assert_eq!(d.n_lattice, n);
            assert_eq!(d.n_sphere, ns);
            assert_eq!(d.box_rows, rows);
            assert_eq!(d.n_box, nb);
            assert_eq!(s.particles.len(), ntot);
        }
    }

    #[test]
    fn default_derived_parameters_match_spec() {
        let s = sphere_in_box(&SphereInBoxParams::default()).unwrap();
        let d = &s.derived;
        // Spec §1.2 quotes these to 9 significant digits (6 for μG, β, v_A): 5e-9 (5e-6) relative.
        for (name, got, want, tol) in [
            ("vol_sphere", d.vol_sphere, 268.08257, 5e-8),
            ("rho0", d.rho_sphere, 3.73019398e-3, 5e-9),
            (
                "rho0 cgs",
                d.rho_sphere * d.units.density(),
                7.41972884e-18,
                5e-9,
            ),
            ("rho_med", d.rho_medium, 1.24339799e-4, 5e-9),
            ("cs", d.cs_sphere, 0.189997733, 5e-9),
            ("cs_med", d.cs_medium, 1.04066044, 5e-9),
            ("polyk", d.polyk, 0.0360991384, 5e-9),
            ("polyk2", d.polyk2, 1.08297415, 5e-9),
            ("P", d.pressure, 1.34657e-4, 5e-6),
            ("omega", d.omega, 0.0153643999, 5e-9),
            ("omega t_ff", d.omega * d.t_ff, 0.136524, 5e-6),
            ("(M/Phi)_crit", d.masstoflux_crit, 0.445753412, 5e-9),
            ("B0", d.bzero, 8.92617638e-3, 5e-9),
            ("B0 [uG]", d.bzero_gauss * 1e6, 162.576, 5e-6),
            ("beta", d.plasma_beta, 3.38008, 5e-6),
            ("v_A", d.v_alfven, 0.146150, 5e-6),
            ("t_ff", d.t_ff, 8.88576588, 5e-9),
            ("t_ff [yr]", d.t_ff * d.units.utime / YEAR_S, 24_442.0, 5e-5),
            ("tmax", d.tmax, 10.7517767, 5e-9),
            ("dtmax", d.dtmax, 0.0888576588, 5e-9),
            ("rho_crit0 cgs", d.rho_crit0_cgs, 9.89297e-19, 5e-6),
            ("m", d.particle_mass, 3.04887e-5, 5e-6),
        ] {
            println!(
                "{name}: {got:.9e} vs spec {want:.9e}, rel {:.2e}",
                rel(got, want)
            );
            assert!(rel(got, want) < tol, "{name}: {got} vs {want}");
        }
        assert_eq!(d.rho_crit0_cgs_infile, 9.893e-19);
        assert_eq!(d.box_lo, [-8.0; 3]);
        assert_eq!(d.box_hi, [8.0; 3]);
    }

    #[test]
    fn masses_and_mean_densities() {
        let s = sphere_in_box(&SphereInBoxParams::default()).unwrap();
        let d = &s.derived;
        let p = &s.particles;
        // Every particle has m = M_s/N_s, so Σm = N/N_s exactly up to summation round-off
        // (N additions of m: ≤ N ε relative).
        let total = p.total_mass();
        let want = p.len() as f64 / d.n_sphere as f64;
        println!(
            "Σm = {total:.9} vs N/N_s = {want:.9} (spec 1.45992); box {:.6} nominal {:.6}",
            d.mass_box, d.totmass_box_nominal
        );
        assert!(rel(total, want) < p.len() as f64 * f64::EPSILON);
        assert!(rel(total, 1.45992) < 5e-6);
        assert!(rel(d.mass_box + d.mass_sphere, total) < 1e-12);
        // Mean density inside: the N_s sphere particles carry M_s in V, ρ0 exactly.
        let rho_in = d.n_sphere as f64 * d.particle_mass / d.vol_sphere;
        // Outside: N_b m/(L³ − V) = 1.2015e-4 (spec), below ρ_med because the box count follows
        // from rounding each row count to an integer (and n_y even, n_z a multiple of 3), not
        // from ρ_med: Δa = L/n_a differs from the ideal spacing by up to 1/n_x + 2/n_y + 3/n_z in
        // volume per point, the physical bound on |ρ_out/ρ_med − 1| (≈ 0.23 here).
        let rho_out = d.mass_box / (d.vol_box - d.vol_sphere);
        let [nx, ny, nz] = d.box_rows.map(|v| v as f64);
        let bound = 1.0 / nx + 2.0 / ny + 3.0 / nz;
        println!(
            "ρ_in = {rho_in:.9e} (ρ0 {:.9e}); ρ_out = {rho_out:.5e} (spec 1.2015e-4), \
             ρ_out/ρ_med − 1 = {:.4} (bound ±{bound:.3})",
            d.rho_sphere,
            rho_out / d.rho_medium - 1.0
        );
        assert!(rel(rho_in, d.rho_sphere) < 1e-14);
        assert!(rel(rho_out, 1.2015e-4) < 5e-5);
        assert!((rho_out / d.rho_medium - 1.0).abs() < bound);
        // Number density of the particles within R (after the COM shift), against ρ0: the lattice
        // cut is at R, so counting |r| < R − 2δ_s (clear of the surface and the shift) must give
        // ρ0 to the lattice's cell-count noise, ≈ (surface cells)/(cells) ~ 3δ/R = 0.17 at most.
        let rc = 4.0 - 2.0 * d.psep_sphere;
        let inner = p.pos[..d.n_sphere]
            .iter()
            .filter(|x| norm2(**x) < rc * rc)
            .count();
        let rho_inner = inner as f64 * d.particle_mass / (4.0 / 3.0 * PHANTOM_PI * rc.powi(3));
        let err = rho_inner / d.rho_sphere - 1.0;
        let bound = 3.0 * d.psep_sphere / rc;
        println!("ρ(r < {rc:.3}) / ρ0 − 1 = {err:.2e} (bound {bound:.2e})");
        assert!(err.abs() < bound);
    }

    #[test]
    fn pressure_equilibrium_through_the_barotropic_eos() {
        // Phantom's equilibrium is between the nominal densities: P_sphere = K ρ0 with K = c_s²,
        // P_box = K₂ ρ_med with K₂ = c_s² contrast. Evaluated through ieos = 8 with the set-up's
        // ρ_crit0 (as the run reads it): ρ0 is above ρ_crit0 (branch K), ρ_med below ρ_T (K₂).
        let s = sphere_in_box(&SphereInBoxParams::default()).unwrap();
        let d = &s.derived;
        let eos = d.barotropic_eos().unwrap();
        let (ps, pb) = (
            eos.pressure(d.rho_sphere).unwrap(),
            eos.pressure(d.rho_medium).unwrap(),
        );
        println!(
            "P_sphere = {ps:.10e}, P_box = {pb:.10e}, rel {:.2e}; medium as built (ρ = {:.4e}) \
             would give {:.4e}",
            rel(ps, pb),
            d.mass_box / (d.vol_box - d.vol_sphere),
            eos.pressure(d.mass_box / (d.vol_box - d.vol_sphere))
                .unwrap()
        );
        // Round-off of c_s² ρ0 vs (c_s √30)² ρ0/30: a few ε.
        assert!(rel(ps, pb) < 1e-14);
        assert!(rel(ps, d.pressure) < 1e-15);
    }

    #[test]
    fn centre_of_mass_rotation_and_angular_momentum() {
        let s = sphere_in_box(&SphereInBoxParams::default()).unwrap();
        let d = &s.derived;
        let p = &s.particles;
        // Spec §1.4 (verified): COM shift (1.56, −0.85, −0.69)e-3; 3 digits quoted.
        println!("COM shift {:?}", d.com_shift);
        for (got, want) in d.com_shift.iter().zip([1.56e-3, -0.85e-3, -0.69e-3]) {
            assert!((got - want).abs() < 0.005e-3, "{got} vs {want}");
        }
        let com = p.centre_of_mass();
        assert!(norm2(com).sqrt() < 1e-15 * 8.0 * p.len() as f64);
        // 10 sphere particles end outside R after the shift and do not rotate; no box one does.
        let still = p.vel[..d.n_sphere]
            .iter()
            .filter(|v| norm2(**v) == 0.0)
            .count();
        let moving_box = p.vel[d.n_sphere..]
            .iter()
            .filter(|v| norm2(**v) > 0.0)
            .count();
        println!("non-rotating sphere particles {still}, rotating box particles {moving_box}");
        assert_eq!((still, moving_box), (10, 0));
        // Solid body: v = Ω ẑ × r exactly where set.
        for (x, v) in p.pos.iter().zip(&p.vel) {
            if norm2(*v) > 0.0 {
                let w = cross([0.0, 0.0, d.omega], *x);
                assert!(norm2(crate::vec3::sub(w, *v)) == 0.0);
            }
        }
        let l = p.angular_momentum();
        let mom = norm2(p.momentum()).sqrt();
        // L_z = (2/5) M R² Ω for a uniform sphere (moment of inertia 2/5 M R²). The lattice sphere
        // differs from the continuum at its surface: particles sit up to δ_s/2 from R, so
        // Σ m ρ_xy² misses or gains at most a shell of that thickness, I ∝ R⁵ → ≤ 5(δ_s/2)/R;
        // spec: L_z = 9.83268e-2 (verified, 6 digits).
        let lz_cont = 0.4 * 1.0 * 16.0 * d.omega;
        let bound = 5.0 * 0.5 * d.psep_sphere / 4.0;
        println!(
            "L = {l:?}; L_z/(2/5 M R² Ω) − 1 = {:.2e} (bound {bound:.2e}); |Σ m v| = {mom:.4e}",
            l[2] / lz_cont - 1.0
        );
        assert!(rel(l[2], 9.83268e-2) < 5e-6);
        assert!((l[2] / lz_cont - 1.0).abs() < bound);
        // |L_xy| = 4.78e-5 and |Σ m v| = 3.633e-5 (spec, verified; 3-4 digits).
        assert!(rel(l[0].hypot(l[1]), 4.78e-5) < 5e-3);
        assert!(rel(mom, 3.633e-5) < 5e-4);
    }

    #[test]
    fn order_of_operations_at_23076() {
        // Spec §1.4 (verified at N = 23 076): after the COM shift 23 sphere particles lie outside
        // R and do not rotate, 1 box particle lies inside and does; L_z = 9.79607e-2,
        // |Σ m v| = 6.43e-5. These fix the order lattice → masses → COM reset → rotation.
        let s = sphere_in_box(&SphereInBoxParams {
            np: 15_000,
            ..Default::default()
        })
        .unwrap();
        let d = &s.derived;
        let p = &s.particles;
        let still = p.vel[..d.n_sphere]
            .iter()
            .filter(|v| norm2(**v) == 0.0)
            .count();
        let moving_box = p.vel[d.n_sphere..]
            .iter()
            .filter(|v| norm2(**v) > 0.0)
            .count();
        let lz = p.angular_momentum()[2];
        let mom = norm2(p.momentum()).sqrt();
        println!(
            "N = {}: still {still}, rotating box {moving_box}, L_z {lz:.6e}, |Σmv| {mom:.3e}",
            p.len()
        );
        assert_eq!((still, moving_box), (23, 1));
        assert!(rel(lz, 9.79607e-2) < 5e-6);
        assert!(rel(mom, 6.43e-5) < 1e-3);
    }

    #[test]
    fn isolated_variant_rotates_as_a_solid_body() {
        let s = sphere_in_box(&SphereInBoxParams {
            isolated: true,
            ..Default::default()
        })
        .unwrap();
        let (d, p) = (&s.derived, &s.particles);
        assert_eq!((p.len(), d.n_box), (32_799, 0));
        assert!(rel(p.total_mass(), 1.0) < p.len() as f64 * f64::EPSILON);
        assert!(p.vel.iter().all(|v| norm2(*v) > 0.0));
        // Σ m Ω ẑ × r = Ω M ẑ × x_com = 0 after the COM reset, to round-off.
        let mom = norm2(p.momentum()).sqrt();
        let lz = p.angular_momentum()[2];
        let lz_cont = 0.4 * 16.0 * d.omega;
        // Bound on L_z as in the periodic test: 5(δ_s/2)/R for the ragged edge.
        let bound = 2.5 * d.psep_sphere / 4.0;
        println!(
            "isolated: |Σmv| = {mom:.2e}, L_z/(2/5 M R² Ω) − 1 = {:.2e} (bound {bound:.2e})",
            lz / lz_cont - 1.0
        );
        // Worst-case round-off: the reset leaves |x_com| ≤ N ε R, the sum adds N ε m Ω R per term.
        assert!(mom < 2.0 * p.len() as f64 * f64::EPSILON * d.omega * 4.0);
        assert!((lz / lz_cont - 1.0).abs() < bound);
    }

    #[test]
    fn field_from_mass_to_flux_ratio() {
        let s = sphere_in_box(&SphereInBoxParams::default()).unwrap();
        let d = &s.derived;
        let b = s.particles.b.as_ref().unwrap();
        // Every particle carries the same field, along −z (θ_B = 180° with Phantom's π leaves
        // B_x = B0 sin(π_Phantom) = −9.11e-14).
        assert!(b.iter().all(|bi| *bi == d.b_field));
        println!("B = {:?} (code), |B| = {:.6e} G", d.b_field, d.bzero_gauss);
        assert!(d.b_field[2] < 0.0 && (d.b_field[2] + d.bzero).abs() < 1e-18);
        assert!((d.b_field[0] + 9.11e-14).abs() < 0.01e-14);
        assert_eq!(d.bextz, d.bzero);
        // μ recomputed from the flux through the sphere's cross-section, in cgs with the
        // Mouschovias & Spitzer critical value c₁/(3π) √(5/G), c₁ = 0.53 [g G⁻¹ cm⁻²]:
        // μ = (M/Φ)/(M/Φ)_crit must return the input 5 to round-off.
        let u = d.units;
        let m_g = d.mass_sphere * u.umass;
        let phi = PHANTOM_PI * (4.0 * u.udist).powi(2) * d.bzero_gauss;
        let crit_cgs = 0.53 / (3.0 * PHANTOM_PI) * (5.0 / G_CGS).sqrt();
        let mu = m_g / phi / crit_cgs;
        println!("μ from cgs flux = {mu:.12} (input 5)");
        assert!(rel(mu, 5.0) < 1e-12);
        // Setting the field in gauss instead returns the same μ.
        let s2 = sphere_in_box(&SphereInBoxParams {
            np: 2_000,
            bzero_gauss: Some(d.bzero_gauss),
            ..Default::default()
        })
        .unwrap();
        assert!(rel(s2.derived.masstoflux, 5.0) < 1e-12);
        // μ = 0: no field.
        let s3 = sphere_in_box(&SphereInBoxParams {
            np: 2_000,
            masstoflux: 0.0,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(s3.derived.bzero, 0.0);
    }

    #[test]
    fn params_deserialise_with_defaults_and_reject_bad_values() {
        let p: SphereInBoxParams = toml::from_str("np = 5000\nmasstoflux = 10.0").unwrap();
        assert_eq!(p.np, 5000);
        assert_eq!(p.masstoflux, 10.0);
        assert_eq!(p.r_sphere, 4.0);
        assert!(toml::from_str::<SphereInBoxParams>("nope = 1").is_err());
        for bad in [
            SphereInBoxParams {
                lbox: 1.5,
                ..Default::default()
            },
            SphereInBoxParams {
                density_contrast: 0.5,
                ..Default::default()
            },
            SphereInBoxParams {
                r_sphere: f64::NAN,
                ..Default::default()
            },
        ] {
            let e = sphere_in_box(&bad).unwrap_err().to_string();
            println!("{e}");
            assert!(e.contains("invalid parameter"));
        }
    }
}
