//! A sum tree over f32 priorities with exact f64 sums: the data structure behind
//! proportional prioritized replay (Schaul et al. 2016, *Prioritized Experience Replay*,
//! ICLR; Appendix B.2.1), where leaf `i` is drawn with probability `p_i / Σ p`.
//!
//! # Layout
//!
//! The leaves are f32 priorities in blocks of [`BLOCK`] (32 leaves, two cache lines); a
//! binary tree of f64 sums sits over the block totals, padded to a power of two. A draw
//! walks the tree to a block, then scans that block's leaves. Memory is 4 bytes per leaf
//! plus 16 bytes per padded block: about 4.5 bytes per leaf, at most 5 (see
//! [`SumTree::bytes_for`]).
//!
//! # Why f64 where
//!
//! * **Leaves are f32**: a priority `(δ + ε)^α` needs no more than f32's 24 bits, and the
//!   leaves are nearly all of the memory.
//! * **Every sum is f64**, and every node is recomputed from its children (a block total
//!   from its leaves), never updated by deltas, so nothing drifts. Every f32 at least
//!   `2^-e` is a multiple of `2^-(e+23)`, and an f64 holds such multiples exactly below
//!   `2^(30-e)`. With the paper's priorities (at least `0.1^0.6 > 2^-2`) every sum is
//!   therefore *exact* while the total stays below `2^28`, i.e. for trees of up to
//!   ~250 M leaves: leaf `i` is found for exactly the masses in `[P_i, P_i + p_i)`, where
//!   `P_i` is the exact sum of the leaves before it. A descent compares the mass with such
//!   prefix sums and never subtracts, so no rounding enters there either. Past that range
//!   sums round at a relative 2^-53, still far below an f32 priority's resolution.
//! * **Draw masses are f64** (53 random bits) for the same reason.
//!
//! **What changed.** This tree used to be a plain binary tree of f32 nodes (8 bytes per
//! leaf, padded to a power of two) searched with f32 masses. The spacing of f32 values
//! reaches the smallest priority (0.25) at a total of 2^21, about 2 M pairs; beyond, a
//! leaf's chance was set by how many f32 masses fall in its interval (1 or 2 there) rather
//! than by its priority. Draws now take an f64 from the RNG where they took an f32, so a
//! seed draws other pairs than it did before this change.

use mad_envs::Rng;
use rand::Rng as _;

/// Leaves per block: the tree's bottom level holds one f64 total per block.
pub const BLOCK: usize = 32;

/// Draws per pass of [`SumTree::find_many`] (the bookkeeping lives on the stack).
const FIND_CHUNK: usize = 256;

/// A sum tree over `n` non-negative f32 priorities (see the module docs).
#[derive(Debug, Clone)]
pub struct SumTree {
    /// Number of real leaves.
    n: usize,
    /// The priorities, padded with zeros to a whole number of blocks.
    leaves: Vec<f32>,
    /// Slots at the tree's bottom level: the number of blocks, rounded up to a power of two.
    cap: usize,
    /// `nodes[1]` is the root, `nodes[cap + b]` the total of block `b`, and node `k` is the
    /// sum of nodes `2k` and `2k + 1`.
    nodes: Vec<f64>,
}

impl SumTree {
    /// `n` leaves, all set to `value`.
    pub fn new(n: usize, value: f32) -> Self {
        check_priority(value);
        let n_blocks = n.div_ceil(BLOCK).max(1);
        let cap = n_blocks.next_power_of_two();
        let mut leaves = vec![0.0f32; n_blocks * BLOCK];
        leaves[..n].fill(value);
        let mut tree = SumTree {
            n,
            leaves,
            cap,
            nodes: vec![0.0; 2 * cap],
        };
        tree.rebuild();
        tree
    }

    /// Bytes a tree over `n` leaves needs.
    pub fn bytes_for(n: u64) -> u64 {
        let n_blocks = n.div_ceil(BLOCK as u64).max(1);
        n_blocks * BLOCK as u64 * 4 + 2 * n_blocks.next_power_of_two() * 8
    }

    /// Number of leaves.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the tree has no leaves.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Σ of all priorities.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    /// Priority of leaf `i`.
    pub fn get(&self, i: usize) -> f32 {
        assert!(i < self.n, "leaf {i} of a sum tree of {} leaves", self.n);
        self.leaves[i]
    }

    /// Set leaf `i`, then its block's total and that block's ancestors.
    pub fn set(&mut self, i: usize, value: f32) {
        assert!(i < self.n, "leaf {i} of a sum tree of {} leaves", self.n);
        check_priority(value);
        self.leaves[i] = value;
        let mut at = self.cap + i / BLOCK;
        self.nodes[at] = self.block_total(i / BLOCK);
        while at > 1 {
            at /= 2;
            self.nodes[at] = self.nodes[2 * at] + self.nodes[2 * at + 1];
        }
    }

    /// Set many leaves (later entries win over earlier ones for the same leaf), then
    /// recompute each touched block total and ancestor once, level by level. Same tree,
    /// bit for bit, as repeated [`SumTree::set`].
    pub fn set_many(&mut self, leaves: &[usize], values: &[f32], scratch: &mut Vec<usize>) {
        assert_eq!(leaves.len(), values.len(), "set_many: one value per leaf");
        scratch.clear();
        for (&leaf, &value) in leaves.iter().zip(values) {
            assert!(
                leaf < self.n,
                "leaf {leaf} of a sum tree of {} leaves",
                self.n
            );
            check_priority(value);
            self.leaves[leaf] = value;
            scratch.push(self.cap + leaf / BLOCK);
        }
        if scratch.is_empty() {
            return;
        }
        scratch.sort_unstable();
        scratch.dedup();
        for &at in scratch.iter() {
            self.nodes[at] = self.block_total(at - self.cap);
        }
        // Halving a sorted list of nodes of one level keeps it sorted: dedup suffices.
        while scratch[0] > 1 {
            scratch.iter_mut().for_each(|at| *at /= 2);
            scratch.dedup();
            for &at in scratch.iter() {
                self.nodes[at] = self.nodes[2 * at] + self.nodes[2 * at + 1];
            }
        }
    }

    /// The leaf whose interval `[P_i, P_i + p_i)` holds `mass`, `P_i` being the sum of the
    /// leaves before `i`. Never a zero-priority leaf: a mass at or past the total (which
    /// rounding of a draw can produce) gives the last positive leaf, a negative one the
    /// first.
    ///
    /// # Panics
    /// If the total is zero: there is nothing to draw.
    pub fn find(&self, mass: f64) -> usize {
        self.assert_has_mass();
        let (mut at, mut base) = (1, 0.0);
        while at < self.cap {
            (at, base) = self.step(at, base, mass);
        }
        self.find_in_block(at - self.cap, base, mass)
    }

    /// [`SumTree::find`] for many masses at once, descending level by level so that the
    /// memory loads of different queries overlap (a tree of millions of pairs does not fit
    /// in cache, and one descent is a chain of dependent misses). Same result as `find`.
    pub fn find_many(&self, masses: &[f64], out: &mut [usize]) {
        assert_eq!(masses.len(), out.len(), "find_many: one output per mass");
        self.assert_has_mass();
        let depth = self.cap.trailing_zeros();
        let mut bases = [0.0f64; FIND_CHUNK];
        for (masses, out) in masses.chunks(FIND_CHUNK).zip(out.chunks_mut(FIND_CHUNK)) {
            let bases = &mut bases[..masses.len()];
            bases.fill(0.0);
            out.fill(1);
            for _ in 0..depth {
                for ((at, base), &mass) in out.iter_mut().zip(bases.iter_mut()).zip(masses) {
                    (*at, *base) = self.step(*at, *base, mass);
                }
            }
            for ((at, &base), &mass) in out.iter_mut().zip(bases.iter()).zip(masses) {
                *at = self.find_in_block(*at - self.cap, base, mass);
            }
        }
    }

    /// `n` stratified proportional draws (Schaul et al. 2016, Appendix B.2.1): draw `b` is
    /// uniform in slice `b` of `n` equal slices of the total mass. `masses` is scratch;
    /// `leaves` receives the drawn leaves. Takes one `f64` (two ChaCha words) per draw.
    ///
    /// # Panics
    /// If the total is zero.
    pub fn draw_stratified(
        &self,
        rng: &mut Rng,
        n: usize,
        masses: &mut Vec<f64>,
        leaves: &mut Vec<usize>,
    ) {
        let slice = self.total() / n as f64;
        masses.clear();
        masses.extend((0..n).map(|b| slice * (b as f64 + rng.random::<f64>())));
        leaves.resize(n, 0);
        self.find_many(masses, leaves);
    }

    /// All leaf priorities (for checkpoints).
    pub fn leaves(&self) -> &[f32] {
        &self.leaves[..self.n]
    }

    /// Restore leaf priorities saved by [`SumTree::leaves`]; every sum is recomputed from
    /// them, so the restored tree equals the saved one bit for bit.
    pub fn set_leaves(&mut self, leaves: &[f32]) {
        assert_eq!(leaves.len(), self.n, "set_leaves: wrong count");
        leaves.iter().for_each(|&p| check_priority(p));
        self.leaves[..self.n].copy_from_slice(leaves);
        self.rebuild();
    }

    fn rebuild(&mut self) {
        let n_blocks = self.leaves.len() / BLOCK;
        for b in 0..self.cap {
            self.nodes[self.cap + b] = if b < n_blocks {
                self.block_total(b)
            } else {
                0.0
            };
        }
        for at in (1..self.cap).rev() {
            self.nodes[at] = self.nodes[2 * at] + self.nodes[2 * at + 1];
        }
    }

    /// Σ of block `b`'s leaves, in f64, in leaf order.
    fn block_total(&self, b: usize) -> f64 {
        self.leaves[b * BLOCK..(b + 1) * BLOCK]
            .iter()
            .map(|&p| f64::from(p))
            .sum()
    }

    /// One step down from node `at`, whose subtree's mass starts at `base`: to the right
    /// child when `mass` lies past the left child's mass, but never into an empty child.
    fn step(&self, at: usize, base: f64, mass: f64) -> (usize, f64) {
        let left = self.nodes[2 * at];
        let right = self.nodes[2 * at + 1];
        if right > 0.0 && (left == 0.0 || mass >= base + left) {
            (2 * at + 1, base + left)
        } else {
            (2 * at, base)
        }
    }

    /// The leaf of block `b` (whose mass starts at `base`) that holds `mass`: the first
    /// positive leaf whose running sum passes `mass`, else the block's last positive leaf.
    fn find_in_block(&self, b: usize, base: f64, mass: f64) -> usize {
        let first = b * BLOCK;
        let mut end = base;
        let mut last_positive = first;
        for (i, &p) in self.leaves[first..first + BLOCK].iter().enumerate() {
            if p > 0.0 {
                end += f64::from(p);
                last_positive = first + i;
                if mass < end {
                    break;
                }
            }
        }
        last_positive
    }

    fn assert_has_mass(&self) {
        assert!(
            self.total() > 0.0,
            "cannot draw from a sum tree whose priorities are all zero"
        );
    }
}

fn check_priority(p: f32) {
    assert!(
        p.is_finite() && p >= 0.0,
        "sum-tree priorities must be finite and ≥ 0, got {p}"
    );
}

/// Test helper: assert that draws `counts[i]` of each leaf follow `priorities`: none of a
/// zero-priority leaf, and a chi-square statistic below `df + 6·sqrt(2·df)` (six standard
/// deviations of its normal approximation).
#[cfg(test)]
pub(crate) fn assert_counts_follow(counts: &[usize], priorities: &[f64]) {
    let n: usize = counts.iter().sum();
    let total: f64 = priorities.iter().sum();
    let mut chi_square = 0.0;
    let mut df = -1.0f64;
    for (i, (&c, &p)) in counts.iter().zip(priorities).enumerate() {
        if p == 0.0 {
            assert_eq!(c, 0, "leaf {i} has priority 0 but was drawn {c} times");
            continue;
        }
        let expected = n as f64 * p / total;
        chi_square += (c as f64 - expected).powi(2) / expected;
        df += 1.0;
    }
    let limit = df + 6.0 * (2.0 * df).sqrt();
    assert!(
        chi_square < limit,
        "chi-square {chi_square:.1} over {df} degrees of freedom (limit {limit:.1}): {counts:?}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A tree over `priorities`.
    fn tree(priorities: &[f32]) -> SumTree {
        let mut t = SumTree::new(priorities.len(), 0.0);
        t.set_leaves(priorities);
        t
    }

    #[test]
    fn finds_by_mass_and_updates() {
        let mut t = SumTree::new(5, 1.0);
        assert_eq!(t.total(), 5.0);
        assert_eq!(t.find(0.0), 0);
        assert_eq!(t.find(4.99), 4);
        t.set(2, 3.0);
        assert_eq!(t.total(), 7.0);
        assert_eq!(t.find(2.5), 2);
        assert_eq!(t.find(4.9), 2);
        assert_eq!(t.find(5.1), 3);
    }

    #[test]
    fn batched_find_and_set_match_the_scalar_ones() {
        let mut rng = Rng::seed_from_u64(3);
        // Several blocks and chunks, a partial last block and an empty tree slot.
        let n = 3000;
        let mut a = SumTree::new(n, 1.0);
        let mut b = a.clone();
        let mut scratch = Vec::new();
        for round in 0..20 {
            let leaves: Vec<usize> = (0..64).map(|_| rng.random_range(0..n)).collect();
            // Some zeros, so that empty leaves and blocks are crossed too.
            let values: Vec<f32> = (0..64)
                .map(|k| {
                    if (k + round) % 5 == 0 {
                        0.0
                    } else {
                        rng.random_range(0.1f32..2.0)
                    }
                })
                .collect();
            for (&l, &v) in leaves.iter().zip(&values) {
                a.set(l, v);
            }
            b.set_many(&leaves, &values, &mut scratch);
            assert_eq!(a.leaves, b.leaves);
            assert_eq!(a.nodes, b.nodes);
            let masses: Vec<f64> = (0..600).map(|_| rng.random::<f64>() * a.total()).collect();
            let want: Vec<usize> = masses.iter().map(|&m| a.find(m)).collect();
            let mut got = vec![0; masses.len()];
            b.find_many(&masses, &mut got);
            assert_eq!(got, want);
        }
    }

    #[test]
    fn sampling_frequencies_follow_priorities() {
        // 70 leaves: three blocks (the last partial) under a tree of four slots, with zeros.
        let priorities: Vec<f32> = (0..70)
            .map(|i| [4.0, 0.0, 1.0, 0.25, 2.5, 0.0, 0.5][i % 7])
            .collect();
        let t = tree(&priorities);
        let p: Vec<f64> = priorities.iter().map(|&p| f64::from(p)).collect();
        let mut rng = Rng::seed_from_u64(0);
        let mut counts = vec![0usize; p.len()];
        for _ in 0..200_000 {
            counts[t.find(rng.random::<f64>() * t.total())] += 1;
        }
        assert_counts_follow(&counts, &p);

        // Stratified draws follow them too.
        let mut counts = vec![0usize; p.len()];
        let (mut masses, mut leaves) = (Vec::new(), Vec::new());
        for _ in 0..2000 {
            t.draw_stratified(&mut rng, 100, &mut masses, &mut leaves);
            leaves.iter().for_each(|&l| counts[l] += 1);
        }
        assert_counts_follow(&counts, &p);
    }

    #[test]
    fn never_lands_on_a_zero_leaf_or_past_the_last_one() {
        // Zeros at both ends and across a whole block; 100 leaves, so 28 padding leaves.
        let mut priorities = vec![0.0f32; 100];
        priorities[3] = 1.0;
        priorities[70] = 0.5;
        priorities[95] = 2.0;
        let t = tree(&priorities);
        let total = t.total();
        let masses = [
            -1.0,
            0.0,
            1.0,
            1.5,
            total.next_down(),
            total,
            total + 1.0,
            f64::INFINITY,
            f64::NAN,
        ];
        for &m in &masses {
            let leaf = t.find(m);
            assert!(priorities[leaf] > 0.0, "mass {m} found leaf {leaf}");
        }
        assert_eq!(t.find(-1.0), 3);
        assert_eq!(t.find(total), 95);
        let mut got = vec![0; masses.len()];
        t.find_many(&masses, &mut got);
        assert_eq!(got, masses.map(|m| t.find(m)));
    }

    /// The bug the f64 sums fix: near a total of 10^6, f32 masses are 1/16 apart, so a
    /// leaf of the paper's smallest priority (0.1^0.6 ≈ 0.2512) was hit by 4 or 5 of them:
    /// equal priorities, chances 25% apart. In this tree each leaf owns exactly its interval.
    #[test]
    fn intervals_are_exact_in_a_large_tree() {
        let p = 0.1f32.powf(0.6);
        let n = 4_000_001; // small leaves, then one leaf of priority 1 (not block-aligned)
        let mut t = SumTree::new(n + 1, p);
        t.set(n, 1.0);
        // Sums of f32s of at least 2^-2 are exact in f64 below 2^28 (module docs).
        let prefix = |i: usize| i as f64 * f64::from(p);
        assert_eq!(t.total(), prefix(n) + 1.0);

        // With f32 masses the number of masses per leaf, i.e. its chance, varies.
        let f32_masses_in = |i: usize| {
            let (start, end) = (prefix(i), prefix(i + 1));
            let mut m = start as f32;
            if f64::from(m) < start {
                m = m.next_up();
            }
            let mut count = 0;
            while f64::from(m) < end {
                count += 1;
                m = m.next_up();
            }
            count
        };
        let counts: Vec<usize> = (n - 40..n).map(f32_masses_in).collect();
        assert!(counts.iter().any(|&c| c != counts[0]), "{counts:?}");

        // Here every boundary sits exactly at the prefix sum.
        let mut masses = Vec::new();
        let mut want = Vec::new();
        for i in n - 40..=n {
            let (start, end) = (prefix(i), if i == n { t.total() } else { prefix(i + 1) });
            masses.extend([start.next_down(), start, end.next_down()]);
            want.extend([i - 1, i, i]);
        }
        for (&m, &w) in masses.iter().zip(&want) {
            assert_eq!(t.find(m), w, "mass {m}");
        }
        let mut got = vec![0; masses.len()];
        t.find_many(&masses, &mut got);
        assert_eq!(got, want);
    }

    #[test]
    fn needs_no_more_memory_than_the_f32_tree() {
        let n: u64 = 100_500_000;
        let f32_tree = 2 * n.next_power_of_two() * 4;
        assert!(SumTree::bytes_for(n) <= f32_tree);
        // About 4.7 bytes per leaf at this size: under 60% of the f32 tree.
        assert!(
            SumTree::bytes_for(n) * 10 < f32_tree * 6,
            "{}",
            SumTree::bytes_for(n)
        );
        // bytes_for counts what a tree allocates.
        for n in [0, 1, 31, 32, 33, 1000, 4097] {
            let t = SumTree::new(n, 1.0);
            let bytes = t.leaves.capacity() * 4 + t.nodes.capacity() * 8;
            assert_eq!(bytes as u64, SumTree::bytes_for(n as u64), "n = {n}");
        }
    }

    #[test]
    fn restoring_leaves_gives_the_same_tree() {
        let mut rng = Rng::seed_from_u64(9);
        let mut t = SumTree::new(500, 1.0);
        for _ in 0..300 {
            t.set(rng.random_range(0..500), rng.random_range(0.0f32..3.0));
        }
        let mut restored = SumTree::new(500, 1.0);
        restored.set_leaves(t.leaves());
        assert_eq!(restored.nodes, t.nodes);
    }
}
