//! The neighbour list in compressed-sparse-row form: particle a's neighbours are
//! `j[start[a]..start[a + 1]]`.
use rayon::prelude::*;
use std::mem::MaybeUninit;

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
    let lens: Vec<usize> = parts.iter().map(|p| p.len()).collect();
    fill_par(&lens, |k, out| {
        for (d, &s) in out.iter_mut().zip(parts[k]) {
            d.write(s);
        }
        parts[k].len()
    })
}

/// A vector of consecutive pieces of lengths `lens`, written in parallel without zeroing it
/// first (a substep builds two lists of ~10 MB at 47 884 particles; zeroing them was a serial
/// memset): `fill(k, piece)` writes piece k from its start and returns how many it wrote, which
/// must be all of it (checked: a short piece panics before the vector is used).
pub(crate) fn fill_par(
    lens: &[usize],
    fill: impl Fn(usize, &mut [MaybeUninit<u32>]) -> usize + Sync,
) -> Vec<u32> {
    let total: usize = lens.iter().sum();
    let mut out: Vec<u32> = Vec::with_capacity(total);
    let mut pieces: Vec<&mut [MaybeUninit<u32>]> = Vec::with_capacity(lens.len());
    let mut rest = &mut out.spare_capacity_mut()[..total];
    for &l in lens {
        let (a, b) = rest.split_at_mut(l);
        pieces.push(a);
        rest = b;
    }
    let complete = pieces
        .into_par_iter()
        .enumerate()
        .with_max_len(1)
        .all(|(k, piece)| {
            let l = piece.len();
            fill(k, piece) == l
        });
    assert!(complete, "a neighbour-list piece was not filled");
    // SAFETY: the pieces tile the first `total` elements and each was written in full.
    unsafe { out.set_len(total) };
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concat_par_is_the_concatenation() {
        let parts: Vec<Vec<u32>> = (0..300u32)
            .map(|k| (0..k % 17).map(|i| k * 100 + i).collect())
            .collect();
        let refs: Vec<&[u32]> = parts.iter().map(|p| &p[..]).collect();
        assert_eq!(concat_par(&refs), parts.concat());
        assert!(concat_par(&[]).is_empty());
    }

    #[test]
    #[should_panic(expected = "not filled")]
    fn fill_par_refuses_a_short_piece() {
        fill_par(&[3, 4], |k, out| {
            for d in out.iter_mut().take(3) {
                d.write(k as u32);
            }
            3
        });
    }
}
