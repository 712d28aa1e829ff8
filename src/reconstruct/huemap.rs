//! From a camera image to the ray-angle field θ through the calibration.
//!
//! Per pixel: linear RGB (sRGB decoded when asked) → the toolkit's hue ([`crate::hue`])
//! → the wrapped hue descent `w = (origin − hue) mod 360`. Pixels that are dark,
//! clipped or unsaturated are masked. The 360° ambiguity is removed by quality-guided
//! unwrapping: seeds are the dead-zone patches (w ≈ 0: the level background and compact
//! flat tops), and pixels are
//! added most reliable first (the smallest hue step from an unwrapped neighbour, then
//! the highest chroma), each taking the
//! branch `w + 360k` nearest to the mean of its already unwrapped 4-neighbours. The
//! unwrapped u maps to θ through the calibration's dense table; u within the dead-zone
//! tolerance maps to θ = 0 (flat), u beyond the calibrated range is masked.

use crate::calib::fitfile::Calibration;
use crate::grid::Grid;
use crate::hue::{hue_of, srgb_to_linear};
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Why a pixel has no angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[repr(u8)]
pub enum Invalid {
    /// Valid.
    None = 0,
    /// Too dark.
    Dark = 1,
    /// Clipped channel.
    Clipped = 2,
    /// Too little chroma to read a hue.
    LowChroma = 3,
    /// Hue beyond the calibrated range (θ beyond the filter).
    OutOfRange = 4,
    /// Not connected to the background through readable pixels.
    Unreached = 5,
}

/// Pixel selection thresholds (full-scale units).
#[derive(Debug, Clone, PartialEq)]
pub struct HueMapParams {
    /// Brightness below which a pixel is dark.
    pub dark: f64,
    /// Channel value at which a pixel is clipped.
    pub clip: f64,
    /// Minimum chroma/brightness.
    pub min_saturation: f64,
    /// Decode sRGB first.
    pub srgb: bool,
    /// Per-pixel dead-zone tolerance on u, degrees (hue noise of single pixels).
    pub dead_tolerance_deg: f64,
}

impl Default for HueMapParams {
    fn default() -> Self {
        Self {
            dark: 0.02,
            clip: 0.995,
            min_saturation: 0.1,
            srgb: false,
            dead_tolerance_deg: 1.5,
        }
    }
}

/// The angle field and its validity.
#[derive(Debug, Clone)]
pub struct AngleMap {
    /// θ, degrees; NaN where invalid.
    pub theta_deg: Grid<f64>,
    /// Reason per pixel.
    pub invalid: Grid<Invalid>,
}

/// Computes θ for every pixel.
pub fn angle_map(img: &Grid<[f32; 3]>, cal: &Calibration, p: &HueMapParams) -> AngleMap {
    let (nx, ny) = (img.nx(), img.ny());
    let origin = cal.origin_deg;
    // (wrapped u, chroma) or the reason it is unreadable.
    let px: Vec<Result<(f64, f64), Invalid>> = img
        .data()
        .par_iter()
        .map(|c| {
            let mut rgb = [c[0] as f64, c[1] as f64, c[2] as f64];
            if rgb.iter().any(|v| !v.is_finite()) {
                return Err(Invalid::Dark);
            }
            if rgb.iter().any(|&v| v >= p.clip) {
                return Err(Invalid::Clipped);
            }
            if p.srgb {
                rgb = rgb.map(srgb_to_linear);
            }
            let s = hue_of(rgb);
            if s.brightness < p.dark {
                return Err(Invalid::Dark);
            }
            if s.chroma <= 0.0 || s.chroma < p.min_saturation * s.brightness {
                return Err(Invalid::LowChroma);
            }
            Ok(((origin - s.hue_deg).rem_euclid(360.0), s.chroma))
        })
        .collect();
    let tol = p.dead_tolerance_deg.max(cal.u_tolerance_deg);
    let mut u = vec![f64::NAN; nx * ny];
    let mut heap: BinaryHeap<(u64, Reverse<u32>)> = BinaryHeap::new();
    let near_zero = |w: f64| w < tol || w > 360.0 - tol;
    // Seeds: dead-zone patches (w ≈ 0 on 4-connected pixels). Those touching the frame
    // border are the level background; an interior patch (an apex, a droplet's flat top)
    // is a seed only where the hue starts, since inside a feature w ≈ 0 also where u
    // crosses a multiple of 360°.
    let zero = |k: usize| matches!(px[k], Ok((w, _)) if near_zero(w));
    let mut comp = vec![u32::MAX; nx * ny];
    let mut n_comp = 0u32;
    for start in 0..nx * ny {
        if comp[start] != u32::MAX || !zero(start) {
            continue;
        }
        let mut stack = vec![start];
        comp[start] = n_comp;
        let mut members = Vec::new();
        let mut border = false;
        while let Some(k) = stack.pop() {
            members.push(k);
            let (x, y) = (k % nx, k / nx);
            border |= x == 0 || y == 0 || x + 1 == nx || y + 1 == ny;
            let mut visit = |q: usize| {
                if comp[q] == u32::MAX && zero(q) {
                    comp[q] = n_comp;
                    stack.push(q);
                }
            };
            if x > 0 { visit(k - 1) }
            if x + 1 < nx { visit(k + 1) }
            if y > 0 { visit(k - nx) }
            if y + 1 < ny { visit(k + nx) }
        }
        n_comp += 1;
        // A true dead zone is where the hue *starts*: around it the hue descent rises on
        // every side (w just above 0). A patch where u crosses a multiple of 360° has
        // w just below 360 on one side.
        let (mut above, mut below) = (0usize, 0usize);
        for &k in &members {
            let (x, y) = (k % nx, k / nx);
            let mut look = |q: usize| {
                if comp[q] != n_comp - 1
                    && let Ok((w, _)) = px[q]
                {
                    if w < 180.0 { above += 1 } else { below += 1 }
                }
            };
            if x > 0 { look(k - 1) }
            if x + 1 < nx { look(k + 1) }
            if y > 0 { look(k - nx) }
            if y + 1 < ny { look(k + nx) }
        }
        let starts_here = members.len() >= 3 && above >= 3 && below * 20 <= above;
        if border || starts_here {
            for k in members {
                if let Ok((w, _)) = px[k] {
                    u[k] = if w > 180.0 { w - 360.0 } else { w };
                }
            }
        }
    }
    for k in 0..nx * ny {
        if u[k].is_nan() {
            continue;
        }
        push_neighbours(k, nx, ny, &px, &u, &mut heap);
    }
    while let Some((_, Reverse(k))) = heap.pop() {
        let k = k as usize;
        if !u[k].is_nan() {
            continue;
        }
        let Ok((w, _)) = px[k] else { continue };
        let (x, y) = (k % nx, k / nx);
        let (mut sum, mut n) = (0.0, 0);
        for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (xx, yy) = (x as i64 + dx, y as i64 + dy);
            if xx >= 0 && yy >= 0 && xx < nx as i64 && yy < ny as i64 {
                let v = u[yy as usize * nx + xx as usize];
                if v.is_finite() {
                    sum += v;
                    n += 1;
                }
            }
        }
        let mean = sum / n.max(1) as f64;
        u[k] = w + 360.0 * ((mean - w) / 360.0).round();
        push_neighbours(k, nx, ny, &px, &u, &mut heap);
    }
    let (_, u_max) = cal.u_range_deg();
    let mut theta = Vec::with_capacity(nx * ny);
    let mut why = Vec::with_capacity(nx * ny);
    for k in 0..nx * ny {
        let (t, r) = match px[k] {
            Err(r) => (f64::NAN, r),
            Ok(_) if u[k].is_nan() => (f64::NAN, Invalid::Unreached),
            Ok(_) if u[k] < tol => (0.0, Invalid::None),
            Ok(_) if u[k] > u_max => (f64::NAN, Invalid::OutOfRange),
            Ok(_) => match cal.theta_deg(u[k]) {
                Some(t) => (t, Invalid::None),
                None => (f64::NAN, Invalid::OutOfRange),
            },
        };
        theta.push(t);
        why.push(r);
    }
    AngleMap {
        theta_deg: Grid::from_vec(nx, ny, img.pixel_um(), theta).expect("sized"),
        invalid: Grid::from_vec(nx, ny, img.pixel_um(), why).expect("sized"),
    }
}

/// Queues the unwrapped pixel `k`'s neighbours, most reliable first: the smaller the
/// wrapped hue step from `k`, the earlier (large steps, as at a droplet's rim, last).
fn push_neighbours(
    k: usize,
    nx: usize,
    ny: usize,
    px: &[Result<(f64, f64), Invalid>],
    u: &[f64],
    heap: &mut BinaryHeap<(u64, Reverse<u32>)>,
) {
    let (x, y) = (k % nx, k / nx);
    let Ok((wk, _)) = px[k] else { return };
    for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
        if xx < 0 || yy < 0 || xx >= nx as i64 || yy >= ny as i64 {
            continue;
        }
        let q = yy as usize * nx + xx as usize;
        if let Ok((wq, chroma)) = px[q]
            && u[q].is_nan()
        {
            let step = crate::hue::unwrap_delta_deg(wk, wq).abs();
            // Reliability: small steps first, then high chroma.
            let score = (180.0 - step).max(0.0) * 1e3 + chroma;
            heap.push((score.to_bits(), Reverse(q as u32)));
        }
    }
}
