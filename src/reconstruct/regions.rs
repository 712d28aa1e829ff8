//! Region tools shared by the hue unwrapping and the height stage, which both work on
//! the few pixels that are not flat background and leave the rest of the frame alone.
//!
//! * [`clusters8`] – 8-connected clusters of the pixels a mask does not exclude, with
//!   their bounding boxes (breadth-first, sequential: the reference);
//!   [`components8`] – the same clusters' first pixels and boxes by runs (fast);
//!   [`clusters8_par`] – the same clusters as `clusters8`, searched in parallel.
//! * [`flood_from_outside`] – inside the union of boxes, the mask pixels connected
//!   through mask pixels to the mask outside every box (or to the frame border): the
//!   part of the background that reaches into the boxes.
//! * [`patch4`] – one 4-connected patch by breadth-first search; [`on_frame`].

pub use crate::grid::neighbours4;

/// One 8-connected cluster.
#[derive(Debug, Clone)]
pub struct Cluster {
    /// Its pixels (frame indices).
    pub pixels: Vec<usize>,
    /// Bounding box `[x0, y0, x1, y1]`, inclusive.
    pub bbox: [usize; 4],
}

/// 8-connected clusters of the pixels with `excluded[k] == false`.
pub fn clusters8(excluded: &[bool], nx: usize, ny: usize) -> Vec<Cluster> {
    let mut seen = vec![false; nx * ny];
    let mut out = Vec::new();
    let n = nx * ny;
    let mut s0 = 0;
    while s0 < n {
        // Skip runs of excluded pixels (the background, most of a frame) eight at a time.
        if s0.is_multiple_of(8)
            && s0 + 8 <= n
            && <[bool; 8]>::try_from(&excluded[s0..s0 + 8]).is_ok_and(|c| c == [true; 8])
        {
            s0 += 8;
            continue;
        }
        let here = s0;
        s0 += 1;
        if excluded[here] || seen[here] {
            continue;
        }
        let s0 = here;
        seen[s0] = true;
        let mut pixels = vec![s0];
        let mut i = 0;
        let (mut x0, mut y0, mut x1, mut y1) = (nx, ny, 0, 0);
        while i < pixels.len() {
            let k = pixels[i];
            i += 1;
            let (x, y) = (k % nx, k / nx);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            for yy in y.saturating_sub(1)..=(y + 1).min(ny - 1) {
                for xx in x.saturating_sub(1)..=(x + 1).min(nx - 1) {
                    let q = yy * nx + xx;
                    if !excluded[q] && !seen[q] {
                        seen[q] = true;
                        pixels.push(q);
                    }
                }
            }
        }
        out.push(Cluster {
            pixels,
            bbox: [x0, y0, x1, y1],
        });
    }
    out
}

/// The 8-connected components of the pixels with `excluded[k] == false` as (first
/// pixel in row-major order, bounding box), sorted by first pixel — the order in which
/// [`clusters8`] finds them. By runs (Rosenfeld & Pfaltz 1966, run-length variant):
/// each row's runs of pixels are joined by union–find to the runs of the row above
/// that they touch (8-connectivity), so the cost is one scan of the frame plus one step
/// per run, not per pixel.
pub fn components8(excluded: &[bool], nx: usize, ny: usize) -> Vec<(usize, [usize; 4])> {
    // Per run: its component node; per node: parent, first pixel and box.
    let mut parent: Vec<usize> = Vec::new();
    let mut info: Vec<(usize, [usize; 4])> = Vec::new();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    // Runs of the previous and the current row: (first column, last column, node).
    type Run = (usize, usize, usize);
    let (mut prev, mut cur): (Vec<Run>, Vec<Run>) = (Vec::new(), Vec::new());
    for y in 0..ny {
        let row = &excluded[y * nx..(y + 1) * nx];
        cur.clear();
        let mut x = 0;
        while x < nx {
            // Skip excluded pixels (most of a frame) eight at a time.
            if x + 8 <= nx && <[bool; 8]>::try_from(&row[x..x + 8]).is_ok_and(|c| c == [true; 8]) {
                x += 8;
                continue;
            }
            if row[x] {
                x += 1;
                continue;
            }
            let xs = x;
            while x < nx && !row[x] {
                x += 1;
            }
            let node = parent.len();
            parent.push(node);
            info.push((y * nx + xs, [xs, y, x - 1, y]));
            cur.push((xs, x - 1, node));
        }
        // Join each run to the runs of the row above it touches (columns within one).
        let mut j = 0;
        for &(xs, xe, node) in &cur {
            while j < prev.len() && prev[j].1 + 1 < xs {
                j += 1;
            }
            let mut i = j;
            while i < prev.len() && prev[i].0 <= xe + 1 {
                let (ra, rb) = (root(&mut parent, node), root(&mut parent, prev[i].2));
                if ra != rb {
                    let (lo, hi) = (ra.min(rb), ra.max(rb));
                    parent[hi] = lo;
                    let (f, b) = (info[hi], info[lo]);
                    info[lo] = (
                        f.0.min(b.0),
                        [
                            f.1[0].min(b.1[0]),
                            f.1[1].min(b.1[1]),
                            f.1[2].max(b.1[2]),
                            f.1[3].max(b.1[3]),
                        ],
                    );
                }
                i += 1;
            }
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    let mut out: Vec<(usize, [usize; 4])> = (0..parent.len())
        .filter(|&i| root(&mut parent, i) == i)
        .map(|i| info[i])
        .collect();
    out.sort_unstable_by_key(|c| c.0);
    out
}

/// The same clusters as [`clusters8`] — the same pixels in the same breadth-first order,
/// the same boxes, in the same order — found by [`components8`] and then one
/// breadth-first search per cluster from its first pixel, the clusters in parallel.
pub fn clusters8_par(excluded: &[bool], nx: usize, ny: usize) -> Vec<Cluster> {
    use rayon::prelude::*;
    components8(excluded, nx, ny)
        .into_par_iter()
        .map(|(first, bb)| {
            // A cluster lies inside its box, so the search never leaves it.
            let bw = bb[2] - bb[0] + 1;
            let mut seen = vec![false; bw * (bb[3] - bb[1] + 1)];
            let at = |x: usize, y: usize| (y - bb[1]) * bw + (x - bb[0]);
            seen[at(first % nx, first / nx)] = true;
            let mut pixels = vec![first];
            let mut i = 0;
            while i < pixels.len() {
                let k = pixels[i];
                i += 1;
                let (x, y) = (k % nx, k / nx);
                for yy in y.saturating_sub(1).max(bb[1])..=(y + 1).min(bb[3]) {
                    for xx in x.saturating_sub(1).max(bb[0])..=(x + 1).min(bb[2]) {
                        let q = yy * nx + xx;
                        if !excluded[q] && !seen[at(xx, yy)] {
                            seen[at(xx, yy)] = true;
                            pixels.push(q);
                        }
                    }
                }
            }
            Cluster { pixels, bbox: bb }
        })
        .collect()
}

/// A box grown by one pixel, clamped to the frame.
pub fn grown(b: [usize; 4], nx: usize, ny: usize) -> [usize; 4] {
    [
        b[0].saturating_sub(1),
        b[1].saturating_sub(1),
        (b[2] + 1).min(nx - 1),
        (b[3] + 1).min(ny - 1),
    ]
}

/// Frame indices of a box, row by row.
pub fn box_pixels(b: [usize; 4], nx: usize) -> impl Iterator<Item = usize> {
    (b[1]..=b[3]).flat_map(move |y| (b[0]..=b[2]).map(move |x| y * nx + x))
}

/// The union of the boxes as a mask.
pub fn box_mask(boxes: &[[usize; 4]], nx: usize, ny: usize) -> Vec<bool> {
    let mut m = vec![false; nx * ny];
    for b in boxes {
        for y in b[1]..=b[3] {
            m[y * nx + b[0]..=y * nx + b[2]]
                .iter_mut()
                .for_each(|v| *v = true);
        }
    }
    m
}

/// Whether pixel `k` lies on the frame border.
#[inline]
pub fn on_frame(k: usize, nx: usize, ny: usize) -> bool {
    let (x, y) = (k % nx, k / nx);
    x == 0 || y == 0 || x + 1 == nx || y + 1 == ny
}

/// The 4-connected patch of pixels with `member` that holds `start`, breadth-first;
/// marks them in `seen` (a pixel already seen is not taken again).
pub fn patch4(
    start: usize,
    nx: usize,
    ny: usize,
    seen: &mut [bool],
    member: impl Fn(usize) -> bool,
) -> Vec<usize> {
    seen[start] = true;
    let mut patch = vec![start];
    let mut head = 0;
    while head < patch.len() {
        let k = patch[head];
        head += 1;
        for q in neighbours4(k, nx, ny) {
            if !seen[q] && member(q) {
                seen[q] = true;
                patch.push(q);
            }
        }
    }
    patch
}

/// Inside the boxes, the `mask` pixels connected through `mask` pixels to a `mask`
/// pixel outside every box. Mask pixels on the frame border do not count by
/// themselves: a flat crest or a hue wrap line of a feature cut by the frame reaches
/// the border too; the callers classify such patches themselves.
pub fn flood_from_outside(
    mask: &[bool],
    in_box: &[bool],
    boxes: &[[usize; 4]],
    nx: usize,
    ny: usize,
) -> Vec<bool> {
    let mut reached = vec![false; nx * ny];
    let mut stack = Vec::new();
    for b in boxes {
        let edge = (b[0]..=b[2])
            .flat_map(|x| [(x, b[1]), (x, b[3])])
            .chain((b[1]..=b[3]).flat_map(|y| [(b[0], y), (b[2], y)]));
        for (x, y) in edge {
            let k = y * nx + x;
            if !mask[k] || reached[k] {
                continue;
            }
            if neighbours4(k, nx, ny).any(|q| !in_box[q] && mask[q]) {
                reached[k] = true;
                stack.push(k);
            }
        }
    }
    while let Some(k) = stack.pop() {
        for q in neighbours4(k, nx, ny) {
            if in_box[q] && mask[q] && !reached[q] {
                reached[q] = true;
                stack.push(q);
            }
        }
    }
    reached
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The run-based components and the parallel clusters equal the sequential
    /// clusters (pixels in the same order, boxes, cluster order) on masks with a bar
    /// through the whole frame, an 8-connected diagonal, U shapes whose arms join only
    /// at the bottom (and an upside-down one), a ring, and noise.
    #[test]
    fn runs_and_parallel_clusters_equal_the_sequential_clusters() {
        let (nx, ny) = (300, 1000);
        let mut ex = vec![true; nx * ny];
        let mut set = |x: usize, y: usize| ex[y * nx + x] = false;
        (0..ny).for_each(|y| set(10, y));
        (0..280).for_each(|i| set(20 + i, i));
        (0..190).for_each(|i| set(20 + i, 400 + 3 * i));
        for y in 100..900 {
            set(200, y);
            set(260, y);
        }
        (200..=260).for_each(|x| set(x, 900));
        for y in 300..700 {
            set(120, y);
            set(180, y);
        }
        (120..=180).for_each(|x| set(x, 300));
        for t in 0..360 {
            let a = (t as f64).to_radians();
            set(
                (70.0 + 30.0 * a.cos()) as usize,
                (950.0 + 30.0 * a.sin()) as usize,
            );
        }
        for k in 0..400 {
            let v = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
            set((v as usize) % nx, (v as usize / nx) % ny);
        }
        let seq = clusters8(&ex, nx, ny);
        assert!(seq.len() > 50);
        let comps = components8(&ex, nx, ny);
        assert_eq!(comps.len(), seq.len());
        for (c, s) in comps.iter().zip(&seq) {
            assert_eq!(*c, (s.pixels[0], s.bbox));
        }
        let par = clusters8_par(&ex, nx, ny);
        for (p, s) in par.iter().zip(&seq) {
            assert_eq!(p.bbox, s.bbox);
            assert_eq!(p.pixels, s.pixels);
        }
        assert!(components8(&[true; 64], 8, 8).is_empty());
        assert_eq!(components8(&[false; 6], 3, 2), vec![(0, [0, 0, 2, 1])]);
    }

    #[test]
    fn a_ring_encloses_its_centre() {
        // A 7×7 frame, a ring of non-background pixels around (3, 3).
        let (nx, ny) = (7, 7);
        let bg: Vec<bool> = (0..nx * ny)
            .map(|k| {
                let (x, y) = (k % nx, k / nx);
                !((2..=4).contains(&x) && (2..=4).contains(&y) && !(x == 3 && y == 3))
            })
            .collect();
        let not_feature: Vec<bool> = bg.clone();
        let c = clusters8(&not_feature, nx, ny);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].bbox, [2, 2, 4, 4]);
        let boxes = vec![grown(c[0].bbox, nx, ny)];
        let in_box = box_mask(&boxes, nx, ny);
        let reached = flood_from_outside(&bg, &in_box, &boxes, nx, ny);
        assert!(!reached[3 * nx + 3], "the centre is enclosed");
        assert!(
            reached[nx + 1] && reached[5 * nx + 5],
            "the box's rim reaches the outside"
        );
        assert_eq!(box_pixels(boxes[0], nx).count(), 25);
    }
}
