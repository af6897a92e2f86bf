//! Neighbours: the box ([`Domain`], whose [`Domain::nearest`] is the one minimum-image rule), the
//! CSR [`NeighbourList`] the pair loops read, and the search behind one trait,
//! [`NeighbourSearch`]. [`CellList`] implements it today; a tree (`tree.rs`) is the next
//! implementation and needs only that trait (the density loop is generic over it).
mod cell_list;
mod domain;
mod list;
pub mod tree;

pub use cell_list::{CellList, ScanPath, ScanStats};
pub use domain::Domain;
pub use list::NeighbourList;
pub(crate) use list::{concat_par, fill_par};

use crate::error::Result;
use crate::vec3::Vec3;

/// A fixed-radius neighbour search over one set of positions.
pub trait NeighbourSearch: Sized + Sync {
    /// Build over `x` for queries of radius ≤ `reach`; `min_radius` is the smallest query radius
    /// expected (a cell list sizes its cells from it, a tree may ignore it).
    fn build(x: &[Vec3], domain: &Domain, reach: f64, min_radius: f64) -> Result<Self>;

    /// The largest query radius answered exactly (∞ for a search without a limit).
    fn reach(&self) -> f64;

    /// r² of a pair found without a periodic image is norm2(p − x_j) bit for bit (dx per axis,
    /// then (dx² + dy²) + dz², no fused multiply-add), so a caller may use it in place of
    /// `norm2(domain.nearest(sub(p, x_j)))` (false unless a search guarantees it).
    const EXACT_R2: bool = false;

    /// Call `f(j, dx, r²)` for every particle j with |p − x_j| < `radius` (≤ [`Self::reach`]),
    /// dx = p − x_j with the nearest image on periodic axes, in an order fixed by the build (so
    /// sums over the result are reproducible).
    fn for_each_within<F: FnMut(usize, Vec3, f64)>(&self, p: Vec3, radius: f64, f: F);

    /// Append (j, r²) of every call [`Self::for_each_within`] would make, in its order, to `js`
    /// and `r2s` (a search may override it with a faster scan giving the same entries).
    #[inline]
    fn collect_within(&self, p: Vec3, radius: f64, js: &mut Vec<u32>, r2s: &mut Vec<f64>) {
        self.for_each_within(p, radius, |j, _, r2| {
            js.push(j as u32);
            r2s.push(r2);
        });
    }

    /// The CSR list {j ≠ a : |x_a − x_j| < `factor` h_a} of every a in `active` (an active set's
    /// `iter()`), row k for the k-th active particle.
    fn gather(
        &self,
        x: &[Vec3],
        h: &[f64],
        factor: f64,
        active: impl IntoIterator<Item = usize>,
    ) -> NeighbourList {
        let mut list = NeighbourList {
            start: vec![0],
            j: Vec::new(),
        };
        for a in active {
            self.for_each_within(x[a], factor * h[a], |j, _, _| {
                if j != a {
                    list.j.push(j as u32);
                }
            });
            list.start.push(list.j.len());
        }
        list
    }
}
