//! The active set: the particles one evaluation updates. Global timesteps make every particle
//! active ([`ActiveSet::all`]); block timesteps will pass the particles of the bins due.
/// Particles updated by one evaluation, in increasing index order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActiveSet {
    n: usize,
    /// None: all of 0..n.
    list: Option<Vec<u32>>,
}

impl ActiveSet {
    /// Every particle of a set of `n`.
    pub fn all(n: usize) -> Self {
        ActiveSet { n, list: None }
    }
    /// The given particles of a set of `n` (sorted, deduplicated; indices ≥ n are an error).
    pub fn some(n: usize, mut list: Vec<u32>) -> crate::Result<Self> {
        list.sort_unstable();
        list.dedup();
        if let Some(&i) = list.iter().find(|&&i| i as usize >= n) {
            return Err(crate::error::invalid(
                "active set",
                i,
                &format!("index beyond the {n} particles"),
            ));
        }
        Ok(ActiveSet {
            n,
            list: Some(list),
        })
    }
    /// True if every particle is active.
    pub fn is_all(&self) -> bool {
        match &self.list {
            None => true,
            Some(l) => l.len() == self.n,
        }
    }
    /// Number of active particles.
    pub fn len(&self) -> usize {
        self.list.as_ref().map_or(self.n, |l| l.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Size of the particle set the indices refer to.
    pub fn total(&self) -> usize {
        self.n
    }
    /// The active indices in increasing order.
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        let all = self.list.is_none().then_some(0..self.n);
        all.into_iter()
            .flatten()
            .chain(self.list.iter().flatten().map(|&i| i as usize))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_and_some() {
        let a = ActiveSet::all(4);
        assert!(a.is_all());
        assert_eq!(a.iter().collect::<Vec<_>>(), vec![0, 1, 2, 3]);
        let s = ActiveSet::some(4, vec![3, 1, 1]).unwrap();
        assert!(!s.is_all());
        assert_eq!((s.len(), s.iter().collect::<Vec<_>>()), (2, vec![1, 3]));
        let e = ActiveSet::some(4, vec![4]).unwrap_err().to_string();
        assert!(e.contains('4'), "{e}");
    }
}
