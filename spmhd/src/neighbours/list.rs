//! The neighbour list in compressed-sparse-row form: particle a's neighbours are
//! `j[start[a]..start[a + 1]]`.
use rayon::prelude::*;

/// The pairs each particle interacts with in the force loop: j with |r_aj| < R max(h_a, h_j).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NeighbourList {
    pub start: Vec<usize>,
    pub j: Vec<u32>,
}

impl NeighbourList {
    #[inline]
    pub fn of(&self, a: usize) -> &[u32] {
        &self.j[self.start[a]..self.start[a + 1]]
    }
    pub fn mean_count(&self) -> f64 {
        self.j.len() as f64 / (self.start.len().max(2) - 1) as f64
    }
}

/// Concatenate slices into one vector, copying in parallel (the neighbour lists are tens of MB).
pub(crate) fn concat_par(parts: &[&[u32]]) -> Vec<u32> {
    let total = parts.iter().map(|p| p.len()).sum();
    let mut out = vec![0u32; total];
    let mut dst: Vec<&mut [u32]> = Vec::with_capacity(parts.len());
    let mut rest = &mut out[..];
    for p in parts {
        let (a, b) = rest.split_at_mut(p.len());
        dst.push(a);
        rest = b;
    }
    dst.into_par_iter()
        .zip(parts.par_iter())
        .for_each(|(d, s)| d.copy_from_slice(s));
    out
}
