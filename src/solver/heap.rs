//! An indexed binary min-heap of cell indices keyed by their current height, with
//! decrease-key, for fast marching: every cell is in the heap at most once, so a march
//! pops exactly the cells it accepts (no stale entries).

/// Not in the heap.
const ABSENT: u32 = u32::MAX;

/// The heap; keys live in the caller's height array.
#[derive(Debug)]
pub struct IndexedHeap {
    heap: Vec<u32>,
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

    /// Inserts `k`, or moves it up after its key in `u` decreased.
    #[inline]
    pub fn push_or_decrease(&mut self, k: usize, u: &[f64]) {
        let i = if self.pos[k] == ABSENT {
            self.heap.push(k as u32);
            self.heap.len() - 1
        } else {
            self.pos[k] as usize
        };
        self.sift_up(i, u);
    }

    /// Removes and returns the cell with the smallest key.
    #[inline]
    pub fn pop(&mut self, u: &[f64]) -> Option<usize> {
        let top = *self.heap.first()?;
        let last = self.heap.pop().expect("non-empty");
        self.pos[top as usize] = ABSENT;
        if !self.heap.is_empty() {
            self.heap[0] = last;
            self.pos[last as usize] = 0;
            self.sift_down(0, u);
        }
        Some(top as usize)
    }

    #[inline]
    fn sift_up(&mut self, mut i: usize, u: &[f64]) {
        let k = self.heap[i];
        let key = u[k as usize];
        while i > 0 {
            let parent = (i - 1) / 2;
            let pk = self.heap[parent];
            if u[pk as usize] <= key {
                break;
            }
            self.heap[i] = pk;
            self.pos[pk as usize] = i as u32;
            i = parent;
        }
        self.heap[i] = k;
        self.pos[k as usize] = i as u32;
    }

    #[inline]
    fn sift_down(&mut self, mut i: usize, u: &[f64]) {
        let n = self.heap.len();
        let k = self.heap[i];
        let key = u[k as usize];
        loop {
            let l = 2 * i + 1;
            if l >= n {
                break;
            }
            let r = l + 1;
            let c = if r < n && u[self.heap[r] as usize] < u[self.heap[l] as usize] {
                r
            } else {
                l
            };
            let ck = self.heap[c];
            if u[ck as usize] >= key {
                break;
            }
            self.heap[i] = ck;
            self.pos[ck as usize] = i as u32;
            i = c;
        }
        self.heap[i] = k;
        self.pos[k as usize] = i as u32;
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
            for k in 0..u.len() {
                h.push_or_decrease(k, &u);
            }
            for (k, f) in dec {
                let k = k % u.len();
                u[k] *= f;
                h.push_or_decrease(k, &u);
            }
            let mut prev = f64::NEG_INFINITY;
            let mut count = 0;
            while let Some(k) = h.pop(&u) {
                prop_assert!(u[k] >= prev);
                prev = u[k];
                count += 1;
            }
            prop_assert_eq!(count, u.len());
        }
    }
}
