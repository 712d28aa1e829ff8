//! Region tools shared by the hue unwrapping and the height stage, which both work on
//! the few pixels that are not flat background and leave the rest of the frame alone.
//!
//! * [`clusters8`] – 8-connected clusters of the pixels a mask does not exclude, with
//!   their bounding boxes.
//! * [`flood_from_outside`] – inside the union of boxes, the mask pixels connected
//!   through mask pixels to the mask outside every box (or to the frame border): the
//!   part of the background that reaches into the boxes.

/// The in-frame 4-neighbours of pixel `k`.
#[inline]
pub fn neighbours4(k: usize, nx: usize, ny: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (k % nx, k / nx);
    [
        (x > 0).then(|| k - 1),
        (x + 1 < nx).then(|| k + 1),
        (y > 0).then(|| k - nx),
        (y + 1 < ny).then(|| k + nx),
    ]
    .into_iter()
    .flatten()
}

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

/// The bounding boxes of [`clusters8`], in the same order (by each cluster's first
/// pixel in row-major order), found in parallel: the frame is cut into bands of rows,
/// each band labelled on its own, and clusters that touch across a band's edge (8-
/// connectivity) merged by union–find. For when only the boxes are needed.
pub fn cluster_boxes8(excluded: &[bool], nx: usize, ny: usize) -> Vec<[usize; 4]> {
    use rayon::prelude::*;
    let bands = (rayon::current_num_threads() * 4).min(ny / 64).max(1);
    if bands == 1 {
        return clusters8(excluded, nx, ny)
            .into_iter()
            .map(|c| c.bbox)
            .collect();
    }
    let rows = ny.div_ceil(bands);
    // Per band: its clusters as (first pixel, box) in frame coordinates, and the
    // cluster (1-based, 0: none) of each pixel of its first and last rows.
    type Band = (Vec<(usize, [usize; 4])>, Vec<u32>, Vec<u32>);
    let per_band: Vec<Band> = (0..ny.div_ceil(rows))
        .into_par_iter()
        .map(|b| {
            let (y0, y1) = (b * rows, ((b + 1) * rows).min(ny));
            let local = clusters8(&excluded[y0 * nx..y1 * nx], nx, y1 - y0);
            let (mut first_row, mut last_row) = (vec![0u32; nx], vec![0u32; nx]);
            let last = y1 - y0 - 1;
            let found = local
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    if c.bbox[1] == 0 || c.bbox[3] == last {
                        for &k in &c.pixels {
                            let (x, y) = (k % nx, k / nx);
                            if y == 0 {
                                first_row[x] = i as u32 + 1;
                            }
                            if y == last {
                                last_row[x] = i as u32 + 1;
                            }
                        }
                    }
                    let bb = c.bbox;
                    (
                        c.pixels[0] + y0 * nx,
                        [bb[0], bb[1] + y0, bb[2], bb[3] + y0],
                    )
                })
                .collect();
            (found, first_row, last_row)
        })
        .collect();
    // Union–find over all bands' clusters.
    let offsets: Vec<usize> = per_band
        .iter()
        .scan(0, |acc, b| {
            let o = *acc;
            *acc += b.0.len();
            Some(o)
        })
        .collect();
    let total = offsets
        .last()
        .map_or(0, |o| o + per_band.last().map_or(0, |b| b.0.len()));
    let mut parent: Vec<usize> = (0..total).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for b in 0..per_band.len().saturating_sub(1) {
        let (above, below) = (&per_band[b].2, &per_band[b + 1].1);
        for (x, &a) in above.iter().enumerate() {
            if a == 0 {
                continue;
            }
            let near = &below[x.saturating_sub(1)..=(x + 1).min(nx - 1)];
            for &c in near.iter().filter(|&&c| c != 0) {
                let i = offsets[b] + a as usize - 1;
                let j = offsets[b + 1] + c as usize - 1;
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                parent[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let mut merged: Vec<Option<(usize, [usize; 4])>> = vec![None; total];
    for (b, band) in per_band.iter().enumerate() {
        for (i, &(first, bb)) in band.0.iter().enumerate() {
            let r = root(&mut parent, offsets[b] + i);
            merged[r] = Some(match merged[r] {
                None => (first, bb),
                Some((f, m)) => (
                    f.min(first),
                    [
                        m[0].min(bb[0]),
                        m[1].min(bb[1]),
                        m[2].max(bb[2]),
                        m[3].max(bb[3]),
                    ],
                ),
            });
        }
    }
    let mut out: Vec<(usize, [usize; 4])> = merged.into_iter().flatten().collect();
    out.sort_unstable_by_key(|&(first, _)| first);
    out.into_iter().map(|(_, bb)| bb).collect()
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

/// Inside the boxes, the `mask` pixels connected through `mask` pixels to a `mask`
/// pixel outside every box or to the frame border.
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
            let on_frame = x == 0 || y == 0 || x + 1 == nx || y + 1 == ny;
            if on_frame || neighbours4(k, nx, ny).any(|q| !in_box[q] && mask[q]) {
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

    /// The parallel boxes are the sequential clusters' boxes, in the same order: on
    /// masks whose clusters cross band edges straight, diagonally and as U shapes that
    /// join below, plus noise.
    #[test]
    fn parallel_boxes_equal_the_clusters_boxes() {
        let (nx, ny) = (300, 1000);
        let mut ex = vec![true; nx * ny];
        let mut set = |x: usize, y: usize| ex[y * nx + x] = false;
        // A tall bar through every band edge, a diagonal line (8-connected only), a U
        // whose arms meet only at the bottom, and scattered single pixels.
        (0..ny).for_each(|y| set(10, y));
        (0..280).for_each(|i| set(20 + i, i));
        (0..190).for_each(|i| set(20 + i, 400 + 3 * i));
        for y in 100..900 {
            set(200, y);
            set(260, y);
        }
        (200..=260).for_each(|x| set(x, 900));
        for k in 0..400 {
            let v = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
            set((v as usize) % nx, (v as usize / nx) % ny);
        }
        let seq: Vec<[usize; 4]> = clusters8(&ex, nx, ny).into_iter().map(|c| c.bbox).collect();
        assert!(seq.len() > 50);
        assert_eq!(cluster_boxes8(&ex, nx, ny), seq);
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
