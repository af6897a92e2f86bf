//! The computational box: periodic or open along each axis, with the one minimum-image rule
//! ([`Domain::nearest`]) every pair loop uses.
use crate::vec3::Vec3;
use serde::{Deserialize, Serialize};

/// The computational box. Periodic axes use `lo..hi`; open axes ignore them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    pub lo: Vec3,
    pub hi: Vec3,
    pub periodic: [bool; 3],
}

impl Domain {
    pub fn periodic_box(lo: Vec3, hi: Vec3) -> Self {
        Domain {
            lo,
            hi,
            periodic: [true; 3],
        }
    }
    pub fn side(&self, d: usize) -> f64 {
        self.hi[d] - self.lo[d]
    }
    /// Wrap a position into the box along periodic axes.
    #[inline]
    pub fn wrap(&self, mut x: Vec3) -> Vec3 {
        for d in 0..3 {
            if self.periodic[d] {
                let l = self.side(d);
                if x[d] < self.lo[d] || x[d] >= self.hi[d] {
                    x[d] -= l * ((x[d] - self.lo[d]) / l).floor();
                    if x[d] >= self.hi[d] {
                        x[d] -= l;
                    }
                }
            }
        }
        x
    }
    /// Nearest image of a separation whose components are already within one box side (as for
    /// any two wrapped positions): one branch per periodic axis, no rounding.
    #[inline(always)]
    pub fn nearest(&self, mut dx: Vec3) -> Vec3 {
        for d in 0..3 {
            if self.periodic[d] {
                let l = self.hi[d] - self.lo[d];
                if dx[d] > 0.5 * l {
                    dx[d] -= l;
                } else if dx[d] < -0.5 * l {
                    dx[d] += l;
                }
            }
        }
        dx
    }
}
