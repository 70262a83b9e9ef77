//! A sum tree for proportional prioritized sampling (PER, Schaul et al. 2016), sized for the paper's
//! 2×10⁷-sample buffers.
//!
//! The classic layout stores every node as f64: 16 bytes per sample, 320 MB per paper-size buffer. Here the
//! per-sample priorities are f32 leaves (4 bytes) grouped in blocks of [`BLOCK`] leaves, and only the block
//! sums form an f64 binary tree (≈ 0.25 bytes per sample). Sampling descends the f64 tree to a block and then
//! scans at most [`BLOCK`] leaves, accumulating in f64. Every block sum is *recomputed* from its leaves on
//! every write (never updated by deltas) and every internal node is recomputed from its two children, so the
//! tree cannot drift however long a training run overwrites it.
//!
//! The tree works for any capacity, not only powers of two: block sums sit at `nb..2nb` of an array whose node
//! `i < nb` has children `2i` and `2i+1`. Every node has one parent chain to the root, so the root is the total
//! and the descent reaches each block with probability proportional to its sum; the order in which blocks are
//! visited does not matter for proportional sampling.

use rand::Rng;
use thiserror::Error;

use super::experience_state::{StateReader, StateWriter};

/// Leaves per block: the linear scan per draw is at most this long.
pub const BLOCK: usize = 64;

/// Errors from [`SumTree`].
#[derive(Debug, Error, PartialEq)]
pub enum SumTreeError {
    /// A tree needs at least one leaf.
    #[error("sum tree capacity must be at least 1 (got 0); set the buffer capacity to a positive number")]
    ZeroCapacity,
    /// A leaf index past the capacity.
    #[error("leaf {index} is out of range for a sum tree of capacity {capacity}")]
    OutOfRange {
        /// The offending index.
        index: usize,
        /// Tree capacity.
        capacity: usize,
    },
    /// Priorities must be finite and non-negative.
    #[error("priority {0} is not a finite non-negative number; check the score that produced it")]
    BadPriority(f64),
    /// The machine cannot hold a tree this large.
    #[error("cannot allocate a sum tree for {capacity} samples; lower the buffer capacity")]
    Alloc {
        /// Requested capacity.
        capacity: usize,
    },
    /// Sampling needs some positive priority.
    #[error("cannot sample: every priority is zero (is the buffer empty?)")]
    Empty,
}

/// Proportional-sampling sum tree over `capacity` f32 priorities (see the module docs).
#[derive(Debug, Clone)]
pub struct SumTree {
    capacity: usize,
    /// Leaf priorities of slots `0..leaves.len()`; slots past the end are zero. The vector is reserved at full
    /// capacity and grows as slots are first written, so memory becomes resident as a FIFO buffer fills.
    leaves: Vec<f32>,
    /// Binary tree over block sums: `tree[nb + b]` is block `b`'s sum, `tree[1]` the total (`tree[0]` unused).
    tree: Vec<f64>,
    n_blocks: usize,
}

impl SumTree {
    /// A tree of `capacity` zero priorities. Leaves are reserved, not written, so untouched pages of a huge
    /// tree cost no resident memory; an impossible size is an error, not an abort.
    pub fn new(capacity: usize) -> Result<Self, SumTreeError> {
        if capacity == 0 {
            return Err(SumTreeError::ZeroCapacity);
        }
        let n_blocks = capacity.div_ceil(BLOCK);
        let mut leaves = Vec::new();
        leaves.try_reserve_exact(capacity).map_err(|_| SumTreeError::Alloc { capacity })?;
        let mut tree = Vec::new();
        tree.try_reserve_exact(2 * n_blocks).map_err(|_| SumTreeError::Alloc { capacity })?;
        tree.resize(2 * n_blocks, 0.0);
        Ok(Self { capacity, leaves, tree, n_blocks })
    }

    /// Add the written leaves and the block sums to `w` under `prefix` (the sums are saved, not recomputed, so
    /// a restored tree samples exactly as the saved one did).
    pub fn save_state<'a>(&'a self, w: &mut StateWriter<'a>, prefix: &str) {
        w.column(&format!("{prefix}.leaves"), &self.leaves);
        w.column(&format!("{prefix}.sums"), &self.tree);
        w.counter(&format!("{prefix}.capacity"), self.capacity as u64);
    }

    /// Restore what [`SumTree::save_state`] wrote into this tree of the same capacity.
    pub fn load_state(&mut self, r: &mut StateReader, prefix: &str) -> Result<(), String> {
        r.expect_eq(&format!("{prefix}.capacity"), r.usize(&format!("{prefix}.capacity"))?, self.capacity)?;
        r.column_into(&format!("{prefix}.leaves"), &mut self.leaves)?;
        r.column_into(&format!("{prefix}.sums"), &mut self.tree)?;
        if self.leaves.len() > self.capacity || self.tree.len() != 2 * self.n_blocks {
            return Err(format!("{prefix}: tree columns do not match capacity {}", self.capacity));
        }
        Ok(())
    }

    /// Make slots `0..n` addressable (new ones zero), within the reserved capacity.
    fn ensure_len(&mut self, n: usize) {
        if self.leaves.len() < n {
            self.leaves.resize(n, 0.0);
        }
    }

    /// Number of leaves.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.tree[1]
    }

    /// Priority of leaf `i`.
    pub fn get(&self, i: usize) -> f32 {
        self.leaves.get(i).copied().unwrap_or(0.0)
    }

    /// Probability that a single proportional draw returns leaf `i`: `p_i / Σ p`.
    pub fn probability(&self, i: usize) -> f64 {
        let t = self.total();
        if t > 0.0 {
            self.get(i) as f64 / t
        } else {
            0.0
        }
    }

    /// Bytes held by the leaves and the block tree.
    pub fn allocated_bytes(&self) -> usize {
        self.leaves.capacity() * std::mem::size_of::<f32>() + self.tree.capacity() * std::mem::size_of::<f64>()
    }

    fn check(&self, index: usize, priority: f64) -> Result<(), SumTreeError> {
        if index >= self.capacity {
            return Err(SumTreeError::OutOfRange { index, capacity: self.capacity });
        }
        if !priority.is_finite() || priority < 0.0 || priority > f32::MAX as f64 {
            return Err(SumTreeError::BadPriority(priority));
        }
        Ok(())
    }

    /// Set leaf `i` to `priority`, keeping every sum consistent.
    pub fn set(&mut self, i: usize, priority: f64) -> Result<(), SumTreeError> {
        self.check(i, priority)?;
        self.ensure_len(i + 1);
        self.leaves[i] = priority as f32;
        self.refresh_block(i / BLOCK);
        Ok(())
    }

    /// Set the `len` leaves starting at `start` (wrapping past the end, as a FIFO ring does) to one priority,
    /// refreshing each touched block once. Used to insert a whole trajectory, whose samples share a score.
    pub fn set_run(&mut self, start: usize, len: usize, priority: f64) -> Result<(), SumTreeError> {
        if len == 0 {
            return Ok(());
        }
        self.check(start, priority)?;
        let cap = self.capacity;
        let len = len.min(cap);
        let p = priority as f32;
        let mut remaining = len;
        let mut i = start;
        while remaining > 0 {
            let run = remaining.min(cap - i);
            self.ensure_len(i + run);
            self.leaves[i..i + run].fill(p);
            let (b0, b1) = (i / BLOCK, (i + run - 1) / BLOCK);
            for b in b0..=b1 {
                self.refresh_block(b);
            }
            remaining -= run;
            i = 0;
        }
        Ok(())
    }

    fn refresh_block(&mut self, b: usize) {
        let lo = b * BLOCK;
        let hi = (lo + BLOCK).min(self.leaves.len());
        let s: f64 = self.leaves[lo..hi].iter().map(|&p| p as f64).sum();
        let mut node = self.n_blocks + b;
        self.tree[node] = s;
        node /= 2;
        while node >= 1 {
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1];
            node /= 2;
        }
    }

    /// The leaf whose cumulative-priority interval contains `u ∈ [0, total)`. Values at or past the total
    /// (from rounding) return a leaf with positive priority rather than an out-of-range index.
    pub fn find(&self, mut u: f64) -> Result<usize, SumTreeError> {
        if self.total() <= 0.0 {
            return Err(SumTreeError::Empty);
        }
        let mut node = 1;
        while node < self.n_blocks {
            let (l, r) = (self.tree[2 * node], self.tree[2 * node + 1]);
            // Descend only into subtrees with mass, so rounding can never land on a zero-priority block.
            if (u < l && l > 0.0) || r <= 0.0 {
                node *= 2;
            } else {
                u -= l;
                node = 2 * node + 1;
            }
        }
        let lo = (node - self.n_blocks) * BLOCK;
        let hi = (lo + BLOCK).min(self.leaves.len());
        let mut last_positive = lo;
        for j in lo..hi {
            let p = self.leaves[j] as f64;
            if p > 0.0 {
                if u < p {
                    return Ok(j);
                }
                u -= p;
                last_positive = j;
            }
        }
        Ok(last_positive)
    }

    /// `n` proportional draws, stratified as in PER: `[0, total)` is cut into `n` equal ranges and one value
    /// is drawn uniformly from each, which keeps the batch's composition close to the priorities while each
    /// draw is still marginally proportional. Returns leaf indices (with repetition).
    pub fn sample_stratified(&self, n: usize, rng: &mut impl Rng) -> Result<Vec<usize>, SumTreeError> {
        let total = self.total();
        if total <= 0.0 {
            return Err(SumTreeError::Empty);
        }
        let seg = total / n.max(1) as f64;
        (0..n).map(|k| self.find((k as f64 + rng.random::<f64>()) * seg)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn brute_total(t: &SumTree) -> f64 {
        t.leaves.iter().map(|&p| p as f64).sum()
    }

    #[test]
    fn rejects_bad_input() {
        assert_eq!(SumTree::new(0).unwrap_err(), SumTreeError::ZeroCapacity);
        let mut t = SumTree::new(10).unwrap();
        assert!(matches!(t.set(10, 1.0), Err(SumTreeError::OutOfRange { .. })));
        assert!(matches!(t.set(0, f64::NAN), Err(SumTreeError::BadPriority(_))));
        assert!(matches!(t.set(0, -1.0), Err(SumTreeError::BadPriority(_))));
        assert_eq!(t.find(0.0).unwrap_err(), SumTreeError::Empty);
        assert!(matches!(SumTree::new(1 << 50), Err(SumTreeError::Alloc { .. })));
        // Leaves past the highest slot written read as zero and are never sampled.
        t.set(3, 2.0).unwrap();
        assert_eq!((t.get(9), t.probability(3)), (0.0, 1.0));
        assert_eq!(t.find(1.99).unwrap(), 3);
    }

    #[test]
    fn totals_stay_consistent_under_ring_overwrites() {
        // 1000 leaves (16 blocks, not a power of two), overwritten ring-fashion many times over.
        let mut t = SumTree::new(1000).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut head = 0;
        for _ in 0..400 {
            let len = rng.random_range(1..120);
            let p = rng.random_range(0.0..3.0);
            t.set_run(head, len, p).unwrap();
            head = (head + len) % 1000;
            if rng.random_bool(0.3) {
                t.set(rng.random_range(0..1000), rng.random_range(0.0..5.0)).unwrap();
            }
        }
        let bt = brute_total(&t);
        assert!((t.total() - bt).abs() <= 1e-9 * bt, "{} vs {bt}", t.total());
    }

    #[test]
    fn find_walks_cumulative_intervals() {
        let mut t = SumTree::new(200).unwrap();
        for i in 0..200 {
            t.set(i, (i % 3) as f64).unwrap(); // priorities 0,1,2,0,1,2,...
        }
        // Cumulative sums: leaf 1 covers [0,1), leaf 2 covers [1,3), leaf 4 covers [3,4), ...
        assert_eq!(t.find(0.5).unwrap(), 1);
        assert_eq!(t.find(1.0).unwrap(), 2);
        assert_eq!(t.find(2.999).unwrap(), 2);
        assert_eq!(t.find(3.0).unwrap(), 4);
        // At or past the total: a valid positive leaf, never a zero one.
        let last = t.find(t.total() + 1.0).unwrap();
        assert!(t.get(last) > 0.0);
    }
}
