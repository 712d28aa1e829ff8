//! The rings inside a feature's rim that [`crate::reconstruct::feet`] reads its foot
//! from: every pixel's pixel ring (a breadth-first search in from the rim pixels, those
//! with a 4-neighbour on the level background), and per feature the rings' summed
//! slope (tan α), counts, noise variance and the rim's height and spacing along the
//! normal, for the whole rim and for [`SECTORS`] sectors of it around the feature's
//! centroid. Ring r of width w holds the pixel rings (r − 1)·w + 1 … r·w; the spacing
//! is max(|cos φ|, |sin φ|) pixels for a rim at angle φ to the pixel grid, read from
//! the direction of θ's gradient. Slopes dimensionless, heights µm, distances pixels.

use crate::grid::{Grid, neighbours4};

/// How many rings inside the rim the slope profile is read from.
pub const RINGS: usize = 5;

/// The slope's length α/α′ (pixels, mid-span) a ring of one pixel is made for: a
/// tail longer than this is read in rings `ring_width` pixels wide, so that the four
/// rings span the same share of it whatever the pixel size (on fine pixels, rings of
/// one pixel see too little of the tail's bend for the noise).
pub const RING_TAIL_PX: f64 = 9.0;

/// The widest ring, pixels.
pub const MAX_RING_WIDTH: usize = 6;

/// How many sectors around its centroid a rim's spread is read from.
pub const SECTORS: usize = 8;

/// One rim (a feature's, or a sector of it): the rings' Σ α and counts, the rim
/// pixels' Σ |h| (µm) and its count, the feature's area, and the rim pixels'
/// Σ 1/spacing (rings per pixel along the normal) with their count.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Rings {
    pub(crate) alpha: [f64; RINGS],
    pub(crate) h_rim_um: f64,
    pub(crate) n_h: usize,
    pub(crate) n: [usize; RINGS],
    pub(crate) area_px: usize,
    pub(crate) inv_spacing: f64,
    pub(crate) n_dir: usize,
    /// The largest α of the feature's pixels.
    pub(crate) alpha_max: f64,
    /// Pixel rings per ring (1 … [`MAX_RING_WIDTH`]).
    pub(crate) width: usize,
    /// The rings' summed variance of α from the image's noise.
    pub(crate) noise_var: [f64; RINGS],
}

/// The mean distance of ring `i` from the rim, pixels: ring i of width w holds the
/// pixel rings (i − 1)·w + 1 … i·w.
pub(crate) fn ring_t_px(r: &Rings, i: usize, spacing_px: f64) -> f64 {
    let w = r.width as f64;
    ((i as f64 - 1.0) * w + (w + 1.0) / 2.0) * spacing_px
}

/// The rings' spacing along the normal, pixels (the rim pixels' mean); None where a
/// ring past the rim holds under 3 pixels or no rim pixel gave a direction.
pub(crate) fn spacing_px(r: &Rings) -> Option<f64> {
    (r.n[1..].iter().all(|&n| n >= 3) && r.n_dir > 0).then(|| r.n_dir as f64 / r.inv_spacing)
}

/// The ring width for a rim read with rings of one pixel: its slope's length α/α′
/// (a straight line through the rings' mean slopes, robust where the curvature is
/// lost in the noise) over [`RING_TAIL_PX`], rounded, 1 … [`MAX_RING_WIDTH`] (1 where
/// the slope does not rise inward).
pub(crate) fn ring_width(r: &Rings) -> usize {
    let Some(line) = fit_rings::<2>(r, Some) else {
        return 1;
    };
    let (sa, sw) = (1..RINGS).fold((0.0, 0.0), |(a, w), i| (a + r.alpha[i], w + r.n[i] as f64));
    let len = sa / sw / line[1];
    if len.is_finite() && len > 0.0 {
        ((len / RING_TAIL_PX).round() as usize).clamp(1, MAX_RING_WIDTH)
    } else {
        1
    }
}

/// Least squares of `f` of rings 1 … [`RINGS`] − 1's mean slopes, weighted by their
/// counts, in the `N` coefficients of c₀ + c₁t + c₂t²/2 + … + cₖtᵏ/k! (`N` = 2 a
/// straight line, 3 a quadratic), t each ring's mean distance inward
/// ([`ring_t_px`], pixels); None where `f` cannot read a ring, the rings have no
/// spacing or the fit is singular.
pub(crate) fn fit_rings<const N: usize>(
    r: &Rings,
    f: impl Fn(f64) -> Option<f64>,
) -> Option<nalgebra::SVector<f64, N>> {
    let spacing_px = spacing_px(r)?;
    let (mut m, mut v) = (
        nalgebra::SMatrix::<f64, N, N>::zeros(),
        nalgebra::SVector::<f64, N>::zeros(),
    );
    for i in 1..RINGS {
        let (t, n) = (ring_t_px(r, i, spacing_px), r.n[i] as f64);
        let y = f(r.alpha[i] / n)?;
        let mut row = nalgebra::SVector::<f64, N>::zeros();
        let mut term = 1.0;
        for k in 0..N {
            row[k] = term;
            term *= t / (k + 1) as f64;
        }
        m += row * row.transpose() * n;
        v += row * (y * n);
    }
    m.try_inverse().map(|m| m * v)
}

/// 1 / max(|cos φ|, |sin φ|) for the direction φ of θ's central-difference gradient
/// at pixel `k` (None at the frame's edge or where it is not finite or zero).
fn inverse_spacing(t: &[f64], k: usize, nx: usize, ny: usize) -> Option<f64> {
    let (x, y) = (k % nx, k / nx);
    if x == 0 || y == 0 || x + 1 == nx || y + 1 == ny {
        return None;
    }
    let (gx, gy) = (t[k + 1] - t[k - 1], t[k + nx] - t[k - nx]);
    let norm = gx.hypot(gy);
    (norm > 0.0 && norm.is_finite()).then(|| norm / gx.abs().max(gy.abs()))
}

/// Every pixel's pixel ring: 0 on the rim (a 4-neighbour on the background), r for a
/// 4-neighbour of the same label in ring r − 1, up to 1 + (RINGS − 1)·MAX_RING_WIDTH
/// (u8::MAX beyond, and on the background): a breadth-first search from the rims.
pub(crate) fn pixel_rings(label: &[u32], nx: usize, ny: usize) -> Vec<u8> {
    let deepest = (1 + (RINGS - 1) * MAX_RING_WIDTH) as u8;
    let mut ring = vec![u8::MAX; nx * ny];
    let mut queue = std::collections::VecDeque::new();
    for k in 0..nx * ny {
        if label[k] > 0 && neighbours4(k, nx, ny).any(|q| label[q] == 0) {
            ring[k] = 0;
            queue.push_back(k);
        }
    }
    while let Some(k) = queue.pop_front() {
        if ring[k] >= deepest {
            continue;
        }
        for q in neighbours4(k, nx, ny) {
            if label[q] == label[k] && ring[q] == u8::MAX {
                ring[q] = ring[k] + 1;
                queue.push_back(q);
            }
        }
    }
    ring
}

/// The [`Rings`] of every label: the whole rim, then its [`SECTORS`] sectors, with
/// `width[label]` pixel rings per ring (1 where `width` is shorter).
pub(crate) fn rings(
    theta_deg: &Grid<f64>,
    h_um: &Grid<f64>,
    label: &[u32],
    depth: &[u8],
    width: &[usize],
    noise: &[f64],
) -> Vec<[Rings; SECTORS + 1]> {
    let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
    let (t, h) = (theta_deg.data(), h_um.data());
    let n_labels = label.iter().copied().max().unwrap_or(0) as usize + 1;
    // Every label's centroid, for its sectors.
    let mut centre = vec![[0.0f64; 3]; n_labels];
    for (k, &l) in label.iter().enumerate() {
        let c = &mut centre[l as usize];
        c[0] += (k % nx) as f64;
        c[1] += (k / nx) as f64;
        c[2] += 1.0;
    }
    let mut out: Vec<[Rings; SECTORS + 1]> = (0..n_labels)
        .map(|l| {
            let w = width.get(l).copied().unwrap_or(1).max(1);
            [Rings {
                width: w,
                ..Rings::default()
            }; SECTORS + 1]
        })
        .collect();
    for k in 0..nx * ny {
        let l = label[k] as usize;
        if l == 0 {
            continue;
        }
        let c = centre[l];
        let phi = ((k / nx) as f64 - c[1] / c[2]).atan2((k % nx) as f64 - c[0] / c[2]);
        let sector = 1 + ((phi / std::f64::consts::TAU + 0.5) * SECTORS as f64) as usize % SECTORS;
        let d = depth[k] as usize;
        let ring = if d == 0 || d == u8::MAX as usize {
            d
        } else {
            (d - 1) / out[l][0].width + 1
        };
        for i in [0, sector] {
            add_pixel(&mut out[l][i], k, ring, t, h, noise, nx);
        }
    }
    out
}

/// Adds pixel `k` (in ring `ring`) to a rim's sums.
fn add_pixel(r: &mut Rings, k: usize, ring: usize, t: &[f64], h: &[f64], noise: &[f64], nx: usize) {
    let ny = t.len() / nx;
    r.area_px += 1;
    if !t[k].is_finite() {
        return;
    }
    let alpha = (t[k] / 2.0).to_radians().tan();
    r.alpha_max = r.alpha_max.max(alpha);
    if ring >= RINGS {
        return;
    }
    r.alpha[ring] += alpha;
    r.n[ring] += 1;
    if noise[k].is_finite() {
        r.noise_var[ring] += ((1.0 + alpha * alpha) * (noise[k] / 2.0).to_radians()).powi(2);
    }
    if ring == 0 && h[k].is_finite() {
        r.h_rim_um += h[k].abs();
        r.n_h += 1;
    }
    if ring == 0
        && let Some(inv) = inverse_spacing(t, k, nx, ny)
    {
        r.inv_spacing += inv;
        r.n_dir += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_rings_count_inward_from_the_rim() {
        // A 5×5 feature in a 9×9 frame: its border ring 0, then 1, its centre 2.
        let n = 9;
        let label: Vec<u32> = (0..n * n)
            .map(|k| u32::from((2..7).contains(&(k % n)) && (2..7).contains(&(k / n))))
            .collect();
        let ring = pixel_rings(&label, n, n);
        assert_eq!(ring[2 * n + 2], 0);
        assert_eq!(ring[3 * n + 4], 1);
        assert_eq!(ring[4 * n + 4], 2);
        assert_eq!(ring[0], u8::MAX, "the background has no ring");
    }
}
