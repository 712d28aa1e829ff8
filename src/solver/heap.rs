//! An indexed `D`-ary min-heap of cells with their tentative heights stored inline, with
//! decrease-key, for fast marching: every cell is in the heap at most once, so a march
//! pops exactly the cells it accepts (no stale entries), and the heap also remembers
//! which cells are final (accepted, or flagged so by the caller), so a march needs no
//! separate state or tentative-height array.
//!
//! Where each cell's heap position is kept is the caller's choice ([`Positions`]): a
//! table of its own (`Vec<u32>`), or a field inside the caller's per-cell records, so
//! that a march reads a neighbour's height, slope and heap position from one cache line
//! (on large grids the march waits on memory).
//!
//! Layout: keys live next to the cell index, so sifting reads contiguous memory instead
//! of chasing the height array; a node has `D` children (8 by default: a pop walks a
//! third of a binary heap's levels); and the smallest of the children is found by a
//! branch-free tournament.

/// Position code of a cell not in the heap and not final.
pub const FAR: u32 = u32::MAX;
/// Position code of a final cell: accepted, or excluded by the caller.
pub const FINAL: u32 = u32::MAX - 1;

/// Per-cell heap positions: [`FAR`], [`FINAL`] or the cell's index in the heap.
pub trait Positions {
    /// The position code of cell `q`.
    fn get(&self, q: usize) -> u32;
    /// Sets the position code of cell `q`.
    fn set(&mut self, q: usize, code: u32);
}

impl Positions for Vec<u32> {
    #[inline(always)]
    fn get(&self, q: usize) -> u32 {
        self[q]
    }
    #[inline(always)]
    fn set(&mut self, q: usize, code: u32) {
        self[q] = code;
    }
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    key: f64,
    q: u32,
}

/// A popped cell and its key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Popped {
    /// Cell index.
    pub q: usize,
    /// Its key (the accepted height).
    pub key: f64,
}

/// The heap, `D`-ary (`D` children per node, a power of two; 8 by default), keeping
/// positions in `P`.
#[derive(Debug)]
pub struct IndexedHeap<const D: usize = 8, P: Positions = Vec<u32>> {
    heap: Vec<Entry>,
    pos: P,
}

impl<const D: usize> IndexedHeap<D> {
    /// An empty heap for cells `0..n` (at most `u32::MAX - 2` of them), none final.
    pub fn new(n: usize) -> Self {
        const { assert!(D >= 2 && D.is_power_of_two(), "D must be a power of two") };
        assert!(n < FINAL as usize, "too many cells for a u32 index");
        Self {
            heap: Vec::new(),
            pos: vec![FAR; n],
        }
    }
}

impl<const D: usize, P: Positions> IndexedHeap<D, P> {
    /// An empty heap over the caller's position table, whose codes must all be [`FAR`]
    /// or [`FINAL`]; cell indices must fit below [`FINAL`].
    pub fn with_positions(pos: P) -> Self {
        const { assert!(D >= 2 && D.is_power_of_two(), "D must be a power of two") };
        Self {
            heap: Vec::new(),
            pos,
        }
    }

    /// The position table (read access to the caller's records).
    #[inline(always)]
    pub fn positions(&self) -> &P {
        &self.pos
    }

    /// The position table, writable: the caller may change anything but the codes.
    #[inline(always)]
    pub fn positions_mut(&mut self) -> &mut P {
        &mut self.pos
    }

    /// Gives the position table back.
    pub fn into_positions(self) -> P {
        self.pos
    }

    /// The cell's tentative key: +∞ before it was pushed, its key while in the heap,
    /// −∞ once final (flagged at construction, or popped).
    #[inline]
    pub fn tentative(&self, q: usize) -> f64 {
        match self.pos.get(q) {
            FAR => f64::INFINITY,
            FINAL => f64::NEG_INFINITY,
            i => self.heap[i as usize].key,
        }
    }

    /// Inserts `q` with `key`, or lowers its key to `key` (never raises it). `q` must
    /// not be final.
    #[inline]
    pub fn push_or_decrease(&mut self, q: usize, key: f64) {
        let code = self.pos.get(q);
        debug_assert!(code != FINAL);
        let i = if code == FAR {
            self.heap.push(Entry { key, q: q as u32 });
            self.heap.len() - 1
        } else {
            let i = code as usize;
            self.heap[i].key = key;
            i
        };
        self.sift_up(i);
    }

    /// Removes the cell with the smallest key, marks it final and returns it.
    #[inline]
    pub fn pop(&mut self) -> Option<Popped> {
        let top = *self.heap.first()?;
        let last = self.heap.pop().expect("non-empty");
        self.pos.set(top.q as usize, FINAL);
        if !self.heap.is_empty() {
            self.sift_down(last);
        }
        Some(Popped {
            q: top.q as usize,
            key: top.key,
        })
    }

    #[inline]
    fn sift_up(&mut self, mut i: usize) {
        let e = self.heap[i];
        while i > 0 {
            let parent = (i - 1) / D;
            let p = self.heap[parent];
            if p.key <= e.key {
                break;
            }
            self.heap[i] = p;
            self.pos.set(p.q as usize, i as u32);
            i = parent;
        }
        self.heap[i] = e;
        self.pos.set(e.q as usize, i as u32);
    }

    /// The smallest of the `D` children from `first` (all present) and its key: a
    /// tournament of branch-free pairwise minima (depth log2 D rather than a chain of
    /// D − 1 comparisons); the first of equal keys wins, as in a linear scan.
    #[inline(always)]
    fn min_of_full(&self, first: usize) -> (usize, f64) {
        let kids = &self.heap[first..first + D];
        let mut idx = [0usize; D];
        let mut key = [0.0f64; D];
        for j in 0..D {
            idx[j] = j;
            key[j] = kids[j].key;
        }
        let mut width = D;
        while width > 1 {
            width /= 2;
            for t in 0..width {
                let (a, b) = (2 * t, 2 * t + 1);
                let less = key[b] < key[a];
                idx[t] = if less { idx[b] } else { idx[a] };
                key[t] = if less { key[b] } else { key[a] };
            }
        }
        (first + idx[0], key[0])
    }

    /// The smallest of the children `first..n` (fewer than `D`) and its key.
    #[inline(always)]
    fn min_of_partial(&self, first: usize, n: usize) -> (usize, f64) {
        let (mut c, mut ck) = (first, self.heap[first].key);
        for j in first + 1..n {
            let k = self.heap[j].key;
            let less = k < ck;
            c = if less { j } else { c };
            ck = if less { k } else { ck };
        }
        (c, ck)
    }

    /// Places `e` in the hole at the root and moves it down to its place.
    #[inline]
    fn sift_down(&mut self, e: Entry) {
        let n = self.heap.len();
        let mut i = 0;
        loop {
            let first = D * i + 1;
            if first >= n {
                break;
            }
            let (c, ck) = if first + D <= n {
                self.min_of_full(first)
            } else {
                self.min_of_partial(first, n)
            };
            if ck >= e.key {
                break;
            }
            let ce = self.heap[c];
            self.heap[i] = ce;
            self.pos.set(ce.q as usize, i as u32);
            i = c;
        }
        self.heap[i] = e;
        self.pos.set(e.q as usize, i as u32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn drains_in_order<const D: usize>(
        keys: &[f64],
        dec: &[(usize, f64)],
    ) -> Result<(), TestCaseError> {
        let mut u = keys.to_vec();
        // One more cell than keys, final from the start.
        let mut codes = vec![FAR; u.len() + 1];
        codes[u.len()] = FINAL;
        let mut h = IndexedHeap::<D>::with_positions(codes);
        prop_assert_eq!(h.tentative(u.len()), f64::NEG_INFINITY);
        prop_assert_eq!(h.tentative(0), f64::INFINITY);
        for (k, &key) in u.iter().enumerate() {
            h.push_or_decrease(k, key);
        }
        for &(k, f) in dec {
            let k = k % u.len();
            u[k] *= f;
            h.push_or_decrease(k, u[k]);
            prop_assert_eq!(h.tentative(k), u[k]);
        }
        let mut prev = f64::NEG_INFINITY;
        let mut count = 0;
        while let Some(p) = h.pop() {
            prop_assert!(u[p.q] >= prev && p.key == u[p.q]);
            prop_assert_eq!(h.tentative(p.q), f64::NEG_INFINITY);
            prev = u[p.q];
            count += 1;
        }
        prop_assert_eq!(count, u.len());
        Ok(())
    }

    proptest! {
        #[test]
        fn pops_in_key_order_with_decreases(keys in proptest::collection::vec(0.0f64..100.0, 1..200), dec in proptest::collection::vec((0usize..200, 0.0f64..1.0), 0..100)) {
            drains_in_order::<2>(&keys, &dec)?;
            drains_in_order::<4>(&keys, &dec)?;
            drains_in_order::<8>(&keys, &dec)?;
        }
    }
}
