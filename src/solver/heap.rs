//! An indexed binary min-heap of cell indices with their heights stored inline, with
//! decrease-key, for fast marching: every cell is in the heap at most once, so a march
//! pops exactly the cells it accepts (no stale entries). Keys live next to the cell
//! index, so sifting reads contiguous memory instead of chasing the height array (the
//! indirect version spent ~40 % of a 256² march in `sift_down`).

/// Not in the heap.
const ABSENT: u32 = u32::MAX;

#[derive(Debug, Clone, Copy)]
struct Entry {
    key: f64,
    cell: u32,
}

/// The heap.
#[derive(Debug)]
pub struct IndexedHeap {
    heap: Vec<Entry>,
    pos: Vec<u32>,
}

impl IndexedHeap {
    /// An empty heap for `n` cells.
    pub fn new(n: usize) -> Self {
        Self {
            heap: Vec::new(),
            pos: vec![ABSENT; n],
        }
    }

    /// Inserts `k` with `key`, or lowers its key to `key` (never raises it).
    #[inline]
    pub fn push_or_decrease(&mut self, k: usize, key: f64) {
        let i = if self.pos[k] == ABSENT {
            self.heap.push(Entry {
                key,
                cell: k as u32,
            });
            self.heap.len() - 1
        } else {
            let i = self.pos[k] as usize;
            self.heap[i].key = key;
            i
        };
        self.sift_up(i);
    }

    /// Removes and returns the cell with the smallest key.
    #[inline]
    pub fn pop(&mut self) -> Option<usize> {
        let top = self.heap.first()?.cell;
        let last = self.heap.pop().expect("non-empty");
        self.pos[top as usize] = ABSENT;
        if !self.heap.is_empty() {
            self.heap[0] = last;
            self.pos[last.cell as usize] = 0;
            self.sift_down(0);
        }
        Some(top as usize)
    }

    #[inline]
    fn sift_up(&mut self, mut i: usize) {
        let e = self.heap[i];
        while i > 0 {
            let parent = (i - 1) / 2;
            let p = self.heap[parent];
            if p.key <= e.key {
                break;
            }
            self.heap[i] = p;
            self.pos[p.cell as usize] = i as u32;
            i = parent;
        }
        self.heap[i] = e;
        self.pos[e.cell as usize] = i as u32;
    }

    #[inline]
    fn sift_down(&mut self, mut i: usize) {
        let n = self.heap.len();
        let e = self.heap[i];
        loop {
            let l = 2 * i + 1;
            if l >= n {
                break;
            }
            let r = l + 1;
            let c = if r < n && self.heap[r].key < self.heap[l].key {
                r
            } else {
                l
            };
            let ce = self.heap[c];
            if ce.key >= e.key {
                break;
            }
            self.heap[i] = ce;
            self.pos[ce.cell as usize] = i as u32;
            i = c;
        }
        self.heap[i] = e;
        self.pos[e.cell as usize] = i as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn pops_in_key_order_with_decreases(keys in proptest::collection::vec(0.0f64..100.0, 1..200), dec in proptest::collection::vec((0usize..200, 0.0f64..1.0), 0..100)) {
            let mut u = keys.clone();
            let mut h = IndexedHeap::new(u.len());
            for (k, &key) in u.iter().enumerate() {
                h.push_or_decrease(k, key);
            }
            for (k, f) in dec {
                let k = k % u.len();
                u[k] *= f;
                h.push_or_decrease(k, u[k]);
            }
            let mut prev = f64::NEG_INFINITY;
            let mut count = 0;
            while let Some(k) = h.pop() {
                prop_assert!(u[k] >= prev);
                prev = u[k];
                count += 1;
            }
            prop_assert_eq!(count, u.len());
        }
    }
}
