//! From a camera image to the ray-angle field θ through the calibration.
//!
//! Per pixel: linear RGB (sRGB decoded when asked) → the toolkit's hue ([`crate::hue`])
//! → the wrapped hue descent `w = (origin − hue) mod 360`. Pixels that are dark,
//! clipped or unsaturated are masked. The 360° ambiguity is removed by quality-guided
//! unwrapping: seeds are the dead-zone patches (w ≈ 0: the level background and compact
//! flat tops), and pixels are
//! added most reliable first (the smallest hue step from an unwrapped neighbour, by a
//! bucket queue of whole degrees), each taking the
//! branch `w + 360k` nearest to the mean of its already unwrapped 4-neighbours, those
//! across a jump of the hue left out (a contact line: the flat next to a rim slope
//! several hue turns up, whose hue tells nothing about the rim's branch; inside a
//! contact line with no flat top, the apex seeds, [`crate::reconstruct::branch`]). The
//! unwrapped u maps to θ through the calibration's dense table; u within the dead-zone
//! tolerance maps to θ = 0 (flat), u beyond the calibrated range is masked.
//!
//! Unwrapping needs the hue to change by less than half a turn between neighbouring
//! pixels (Nyquist): where the surface curves faster than the pixel size samples, the
//! nearest branch is the wrong one, by whole turns (1.09° of θ on the paper's filter).
//! Pixels whose unwrapped u differs from a 4-neighbour's by more than
//! [`ALIAS_STEP_DEG`], or whose wrapped descent does by more than
//! [`ALIAS_WRAPPED_STEP_DEG`], both outside the dead zone, are listed as *aliased*:
//! their θ and every height whose path crosses them may be off by whole turns (the
//! job flags a feature or the flat background holding [`ALIAS_MIN_PX`] of them).

use crate::calib::fitfile::Calibration;
use crate::grid::Grid;
use crate::hue::{hue_fast, srgb_to_linear};
use crate::reconstruct::branch::{aliased, dead_zone_patches};
use crate::reconstruct::lap;
use crate::reconstruct::noise_shape::NoiseShape;
use crate::reconstruct::regions::{
    box_mask, box_pixels, components8, flood_from_outside, grown, neighbours4, patch4,
};
use rayon::prelude::*;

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
    /// Inside a contact line with no flat top or apex to start the hue from: which
    /// hue turn it is on cannot be told (`branch`).
    UnknownBranch = 6,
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
    /// Indices of the aliased pixels (see the module doc), ascending; usually none.
    pub aliased_px: Vec<usize>,
    /// How the noise spreads over neighbouring pixels, read on the dead zone's hue
    /// (the level background, flat tops: [`crate::reconstruct::noise_shape`]); None
    /// where too little of it is in the frame.
    pub noise_shape: Option<NoiseShape>,
}

pub use crate::reconstruct::branch::{ALIAS_MIN_PX, ALIAS_STEP_DEG, ALIAS_WRAPPED_STEP_DEG};

/// The per-pixel part of the hue map: thresholds, the calibration's hue origin and the
/// dead-zone tolerance, all in the units the pixel loop uses (full scale, degrees).
#[derive(Debug, Clone, Copy)]
struct PixelRule {
    dark: f32,
    clip: f32,
    sat: f32,
    srgb: bool,
    origin_deg: f32,
    tol_deg: f32,
}

impl PixelRule {
    fn new(p: &HueMapParams, origin_deg: f64, tol_deg: f32) -> Self {
        Self {
            dark: p.dark as f32,
            clip: p.clip as f32,
            sat: p.min_saturation as f32,
            srgb: p.srgb,
            origin_deg: origin_deg as f32,
            tol_deg,
        }
    }

    /// One pixel: the wrapped hue descent `(origin − hue) mod 360` (NaN when unreadable)
    /// and why it is unreadable. The reference the block version is tested against.
    fn classify(&self, c: &[f32; 3]) -> (f32, Invalid) {
        let mut rgb = *c;
        if rgb.iter().any(|v| !v.is_finite()) {
            return (f32::NAN, Invalid::Dark);
        }
        if rgb.iter().any(|&v| v >= self.clip) {
            return (f32::NAN, Invalid::Clipped);
        }
        if self.srgb {
            rgb = rgb.map(|v| srgb_to_linear(v as f64) as f32);
        }
        let (h, ch, v) = hue_fast(rgb[0], rgb[1], rgb[2]);
        if v < self.dark {
            (f32::NAN, Invalid::Dark)
        } else if ch <= 0.0 || ch < self.sat * v {
            (f32::NAN, Invalid::LowChroma)
        } else {
            let d = self.origin_deg - h;
            // rem_euclid without the libm call where one wrap suffices (same value).
            let w = if (0.0..360.0).contains(&d) {
                d
            } else if (-360.0..0.0).contains(&d) {
                d + 360.0
            } else {
                d.rem_euclid(360.0)
            };
            (w, Invalid::None)
        }
    }

    /// A block of pixels into the descent, the reason and the dead-zone flag (w within
    /// the tolerance of 0 or 360). Linear RGB with the origin in [0, 360) — the normal
    /// case — runs in lanes of 8 pixels: the colours are split into three arrays and
    /// each step is an element-wise pass without early exits or the libm wrap, which
    /// the compiler vectorises, with the same arithmetic in the same order as
    /// [`Self::classify`] (tested bit for bit); otherwise each pixel goes through
    /// `classify`.
    fn classify_block(&self, px: &[[f32; 3]], w: &mut [f32], r: &mut [Invalid], z: &mut [bool]) {
        let zero = |w: f32| w < self.tol_deg || w > 360.0 - self.tol_deg;
        if self.srgb || !(0.0..360.0).contains(&self.origin_deg) {
            for (((c, w), r), z) in px.iter().zip(w).zip(r).zip(z) {
                (*w, *r) = self.classify(c);
                *z = zero(*w);
            }
            return;
        }
        const L: usize = 8;
        // r and z are sliced by `done` rather than zipped in with the lane chunks of px
        // and w: the zipped form is slower on the hue pass.
        let mut blocks = px.chunks_exact(L).zip(w.chunks_exact_mut(L));
        let mut done = 0;
        for (c, w) in &mut blocks {
            let (r, z) = (&mut r[done..done + L], &mut z[done..done + L]);
            done += L;
            // Element-wise passes over fixed-size lanes, which the compiler vectorises;
            // the same arithmetic, in the same order, as `hue_fast` and `classify`.
            let mut red = [0f32; L];
            let mut green = [0f32; L];
            let mut blue = [0f32; L];
            for i in 0..L {
                (red[i], green[i], blue[i]) = (c[i][0], c[i][1], c[i][2]);
            }
            let mut code = [0u8; L];
            let mut wrapped = [0f32; L];
            for i in 0..L {
                let (rr, gg, bb) = (red[i], green[i], blue[i]);
                let finite = rr.is_finite() & gg.is_finite() & bb.is_finite();
                let clipped = (rr >= self.clip) | (gg >= self.clip) | (bb >= self.clip);
                let (h, ch, max) = hue_fast(rr, gg, bb);
                let dark = max < self.dark;
                let low = (ch <= 0.0) | (ch < self.sat * max);
                let d = self.origin_deg - h;
                wrapped[i] = if d < 0.0 { d + 360.0 } else { d };
                code[i] = if !finite {
                    1
                } else if clipped {
                    2
                } else if dark {
                    1
                } else if low {
                    3
                } else {
                    0
                };
            }
            for i in 0..L {
                let ok = code[i] == 0;
                w[i] = if ok { wrapped[i] } else { f32::NAN };
                z[i] = ok && zero(wrapped[i]);
                r[i] = match code[i] {
                    0 => Invalid::None,
                    1 => Invalid::Dark,
                    2 => Invalid::Clipped,
                    _ => Invalid::LowChroma,
                };
            }
        }
        // The last few pixels one by one.
        for k in done..px.len() {
            (w[k], r[k]) = self.classify(&px[k]);
            z[k] = zero(w[k]);
        }
    }
}

/// Computes θ for every pixel.
pub fn angle_map(img: &Grid<[f32; 3]>, cal: &Calibration, p: &HueMapParams) -> AngleMap {
    let (nx, ny) = (img.nx(), img.ny());
    let mut t = std::time::Instant::now();
    // Per pixel: the wrapped hue descent (NaN when unreadable), the reason and the
    // dead-zone flag, in blocks written in parallel into their arrays.
    let tol = p.dead_tolerance_deg.max(cal.u_tolerance_deg) as f32;
    let px = PixelRule::new(p, cal.origin_deg, tol);
    let n = nx * ny;
    // Zeroed allocations of plain types come as untouched zero pages (no fill pass; the
    // block loop's writes fault them in, in parallel); the enum needs a fill.
    let mut wv: Vec<f32> = vec![0.0; n];
    let mut reason: Vec<Invalid> = (0..n).into_par_iter().map(|_| Invalid::None).collect();
    let mut zero_mask: Vec<bool> = vec![false; n];
    const BLOCK: usize = 1 << 14;
    wv.par_chunks_mut(BLOCK)
        .zip(reason.par_chunks_mut(BLOCK))
        .zip(zero_mask.par_chunks_mut(BLOCK))
        .zip(img.data().par_chunks(BLOCK))
        .for_each(|(((w, r), z), c)| px.classify_block(c, w, r, z));
    lap(&mut t, "hue pass");
    let start_value = |w: f32| if w > 180.0 { w - 360.0 } else { w };
    // Seeds. Only the few pixels outside the dead zone (the features) are labelled:
    // 8-connected clusters of them, each with its bounding box. Dead-zone pixels outside
    // every box are the level background. Inside a box, dead-zone pixels reached from
    // the box's edge are background too; the others are interior patches, seeds only
    // where the hue *starts* (an apex, a droplet's flat top): around those the hue
    // descent rises on every side (w just above 0), whereas where u merely crosses a
    // multiple of 360° w is just below 360 on one side.
    let boxes: Vec<[usize; 4]> = components8(&zero_mask, nx, ny)
        .into_iter()
        .map(|(_, b)| grown(b, nx, ny))
        .collect();
    lap(&mut t, "clusters");
    let in_box = box_mask(&boxes, nx, ny);
    let noise_shape = {
        let background = |k: usize| {
            (zero_mask[k] && reason[k] == Invalid::None).then(|| start_value(wv[k]) as f64)
        };
        crate::reconstruct::noise_shape::measure(&background, nx, ny)
    };
    lap(&mut t, "noise shape");
    // Inside the boxes, background is what connects through dead-zone pixels to the
    // background outside every box. Dead-zone pixels on the frame border are not
    // background by themselves: where a feature is cut by the frame, the lines where u
    // crosses a multiple of 360° reach the border too; each remaining dead-zone patch
    // is classified below by its hue.
    let reached = flood_from_outside(&zero_mask, &in_box, &boxes, nx, ny);
    lap(&mut t, "background flood");
    let mut u: Vec<f32> = vec![0.0; n];
    for &b in &boxes {
        for y in b[1]..=b[3] {
            u[y * nx + b[0]..=y * nx + b[2]].fill(f32::NAN);
        }
    }
    for &b in &boxes {
        for k in box_pixels(b, nx) {
            if zero_mask[k] && reached[k] {
                u[k] = start_value(wv[k]);
            }
        }
    }
    let patches = dead_zone_patches(&zero_mask, &wv, &u, reached.clone(), &boxes, nx, ny);
    // A patch on the frame border where the hue starts is level background cut by the
    // frame (a corner of a frame filled by a feature): it seeds like the background.
    for p in &patches.frame_flats {
        for &k in p {
            u[k] = start_value(wv[k]);
        }
    }
    // What the patches seed: level background cut by the frame (an apex's regrow must
    // not run over it) and the flat tops inside (they seed the regrow with the apex).
    let mut frame_flat = vec![false; n];
    for &k in patches.frame_flats.iter().flatten() {
        frame_flat[k] = true;
    }
    let mut flat_top = vec![false; n];
    for &k in patches.interior.iter().flatten() {
        flat_top[k] = true;
    }
    let interior = patches.interior;
    lap(&mut t, "seeds and patches");
    // No background at all (nothing outside the boxes, nothing reached) and no patch
    // where the hue starts: every dead-zone pixel seeds. (With such patches, the
    // cut-off regrow below starts from them.)
    let background_outside = zero_mask.par_iter().zip(&in_box).any(|(z, b)| *z && !*b);
    let any_reached = boxes
        .iter()
        .any(|&b| box_pixels(b, nx).any(|k| !u[k].is_nan()));
    let every_flat_seeds = !background_outside && !any_reached && interior.is_empty();
    if every_flat_seeds {
        for &b in &boxes {
            for k in box_pixels(b, nx) {
                if zero_mask[k] {
                    u[k] = start_value(wv[k]);
                }
            }
        }
    }
    // Quality-guided growth, from the background alone first. Smooth features unwrap
    // correctly from outside (their apex comes out at u ≈ 0 by itself). A hue jump of
    // more than 180° at a slope discontinuity (a droplet's rim) takes a wrong branch,
    // which shows as an impossible u < 0 inside; then the growth is redone with the
    // interior patches where the hue starts (the droplet's flat top) as extra seeds.
    let grow = |u: &mut Vec<f32>| grow_groups(u, &wv, &boxes, nx, ny);
    // The seeds-only state, kept for a regrow: only the boxes' pixels (u is not used
    // outside them), not a copy of the frame.
    let box_px = || boxes.iter().flat_map(|&b| box_pixels(b, nx));
    let seeds_only: Option<Vec<f32>> =
        (!interior.is_empty()).then(|| box_px().map(|k| u[k]).collect());
    grow(&mut u);
    // Regions the background cannot reach (cut off by unreadable pixels, e.g. slopes
    // beyond the filter's edge) start from their own interior patches.
    let cut_off: Vec<&Vec<usize>> = interior
        .iter()
        .filter(|p| p.iter().all(|&k| u[k].is_nan()))
        .collect();
    if !cut_off.is_empty() {
        for patch in cut_off {
            for &k in patch {
                u[k] = start_value(wv[k]);
            }
        }
        grow(&mut u);
    }
    let impossible = -(30.0f32.max(10.0 * tol));
    if let Some(saved) = seeds_only
        && box_px().any(|k| u[k] < impossible)
    {
        for (k, v) in box_px().zip(saved) {
            u[k] = v;
        }
        for patch in &interior {
            for &k in patch {
                u[k] = start_value(wv[k]);
            }
        }
        grow(&mut u);
    }
    // Still below 0 inside a contact line (its top too small to read as flat, or the
    // background's branch came in before the top's): the apexes seed (`branch`), with
    // the flat tops there, over what the background flood did not reach around them
    // (the feature inside its contact line) and nothing else, so that the background's
    // branch cannot come in. What stays impossible gets no angle.
    let apexes = if every_flat_seeds {
        Vec::new()
    } else {
        crate::reconstruct::branch::apex_seeds(&u, &wv, impossible, tol, &boxes, nx, ny)
    };
    let mut seen = vec![false; n];
    for (k0, start) in apexes {
        if !seen[k0] {
            let region = patch4(k0, nx, ny, &mut seen, |q| {
                in_box[q] && !reached[q] && !frame_flat[q]
            });
            let seeds: Vec<(usize, f32)> = std::iter::once((k0, start))
                .chain(
                    region
                        .iter()
                        .filter(|&&k| flat_top[k])
                        .map(|&k| (k, start_value(wv[k]))),
                )
                .collect();
            crate::reconstruct::branch::regrow_from(&mut u, &wv, &region, &seeds, nx);
        }
    }
    let mut unknown: Vec<usize> = Vec::new();
    for k in box_px() {
        if u[k] < impossible && reason[k] == Invalid::None {
            reason[k] = Invalid::UnknownBranch;
            unknown.push(k);
        }
    }
    lap(&mut t, "unwrapping");
    // Their branch is unknown: every height whose path crosses them may be off by
    // whole turns, as where the hue aliases.
    let mut aliased_px = aliased(&u, &wv, &reason, tol, &boxes, nx);
    if !unknown.is_empty() {
        aliased_px.extend(unknown);
        aliased_px.sort_unstable();
        aliased_px.dedup();
    }
    let (_, u_max) = cal.u_range_deg();
    // θ per pixel; the reason is updated in place (unreached, out of range). θ starts
    // as untouched zero pages: the readable background outside every box (most of a
    // frame) is 0 and is never written.
    let mut theta: Vec<f64> = vec![0.0; n];
    theta
        .par_chunks_mut(BLOCK)
        .zip(reason.par_chunks_mut(BLOCK))
        .enumerate()
        .for_each(|(b, (theta, reason))| {
            let k0 = b * BLOCK;
            for (i, (t, r)) in theta.iter_mut().zip(reason.iter_mut()).enumerate() {
                let k = k0 + i;
                if *r != Invalid::None {
                    *t = f64::NAN;
                    continue;
                }
                if !in_box[k] {
                    continue;
                }
                let uk = u[k] as f64;
                if uk.is_nan() {
                    *r = Invalid::Unreached;
                    *t = f64::NAN;
                } else if uk < tol as f64 {
                } else if uk > u_max {
                    *r = Invalid::OutOfRange;
                    *t = f64::NAN;
                } else {
                    *t = cal.theta_deg(uk).unwrap_or_else(|| {
                        *r = Invalid::OutOfRange;
                        f64::NAN
                    });
                }
            }
        });
    lap(&mut t, "hue to θ");
    AngleMap {
        theta_deg: Grid::from_vec(nx, ny, img.pixel_um(), theta).expect("sized"),
        invalid: Grid::from_vec(nx, ny, img.pixel_um(), reason).expect("sized"),
        aliased_px,
        noise_shape,
    }
}

/// Quality-guided growth of `u` (NaN: still to unwrap) over the features' boxes: boxes
/// that overlap or touch form a group; groups share no pixel and no edge, so each grows
/// on its own window, in parallel, with the same result as one growth over all boxes
/// (each group's sequence of pops is the same either way). Past 2 000 boxes they are
/// one group (the grouping is quadratic in the box count).
fn grow_groups(u: &mut [f32], wv: &[f32], boxes: &[[usize; 4]], nx: usize, ny: usize) {
    let nb = boxes.len();
    let mut parent: Vec<usize> = (0..nb).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    if nb <= 2000 {
        for a in 0..nb {
            for b in a + 1..nb {
                let (p, q) = (boxes[a], boxes[b]);
                if p[0] <= q[2] + 1 && q[0] <= p[2] + 1 && p[1] <= q[3] + 1 && q[1] <= p[3] + 1 {
                    let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    } else {
        parent.iter_mut().for_each(|p| *p = 0);
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut slot = vec![usize::MAX; nb];
    for i in 0..nb {
        let r = root(&mut parent, i);
        if slot[r] == usize::MAX {
            slot[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[slot[r]].push(i);
    }
    let u_in: &[f32] = u;
    let grown: Vec<([usize; 4], Vec<f32>, Vec<bool>)> = groups
        .par_iter()
        .map(|g| {
            let win = g.iter().fold([nx, ny, 0, 0], |w, &i| {
                let b = boxes[i];
                [
                    w[0].min(b[0]),
                    w[1].min(b[1]),
                    w[2].max(b[2]),
                    w[3].max(b[3]),
                ]
            });
            let (w, h) = (win[2] - win[0] + 1, win[3] - win[1] + 1);
            let rows = |a: &[f32]| -> Vec<f32> {
                (0..h)
                    .flat_map(|y| &a[(win[1] + y) * nx + win[0]..][..w])
                    .copied()
                    .collect()
            };
            let (mut lu, lw) = (rows(u_in), rows(wv));
            let local: Vec<[usize; 4]> = g
                .iter()
                .map(|&i| {
                    let b = boxes[i];
                    [b[0] - win[0], b[1] - win[1], b[2] - win[0], b[3] - win[1]]
                })
                .collect();
            let lin = box_mask(&local, w, h);
            // Pixels of the window outside every box are not part of the growth: NaN,
            // so no mean ever counts them (u there is not kept up to date).
            for (u, &inside) in lu.iter_mut().zip(&lin) {
                if !inside {
                    *u = f32::NAN;
                }
            }
            grow(&mut lu, &lw, &lin, &local, w, h);
            (win, lu, lin)
        })
        .collect();
    for (win, lu, lin) in grown {
        let w = win[2] - win[0] + 1;
        for (y, (lu, lin)) in lu.chunks(w).zip(lin.chunks(w)).enumerate() {
            let row = &mut u[(win[1] + y) * nx + win[0]..][..w];
            for ((u, &v), &inside) in row.iter_mut().zip(lu).zip(lin) {
                if inside {
                    *u = v;
                }
            }
        }
    }
}

/// A pixel's branch follows its unwrapped neighbours whose hue step to it is at most
/// this much (degrees) above the step it was reached by.
const JUMP_SLACK_DEG: f64 = 45.0;

/// The growth on one window: a bucket queue keyed by the hue step in whole degrees
/// (smallest first), O(1) per pixel, last in first out within a bucket; each pixel
/// takes the branch `w + 360k` nearest to the mean of its unwrapped 4-neighbours. Only
/// pixels inside `in_box` grow.
#[inline(never)]
pub(crate) fn grow(
    u: &mut [f32],
    wv: &[f32],
    in_box: &[bool],
    boxes: &[[usize; 4]],
    nx: usize,
    ny: usize,
) {
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); 181];
    let mut lowest = 181usize;
    let push = |k: usize, u: &[f32], buckets: &mut Vec<Vec<u32>>, lowest: &mut usize| {
        for q in neighbours4(k, nx, ny) {
            if u[q].is_nan() && wv[q].is_finite() && in_box[q] {
                let step = crate::hue::unwrap_delta_deg(wv[k] as f64, wv[q] as f64).abs();
                let b = (step.round() as usize).min(180);
                buckets[b].push(q as u32);
                *lowest = (*lowest).min(b);
            }
        }
    };
    // Only pixels in a box can border a pixel still to unwrap.
    for &b in boxes {
        for k in box_pixels(b, nx) {
            if !u[k].is_nan()
                && neighbours4(k, nx, ny).any(|q| u[q].is_nan() && wv[q].is_finite() && in_box[q])
            {
                push(k, u, &mut buckets, &mut lowest);
            }
        }
    }
    while lowest <= 180 {
        let Some(k) = buckets[lowest].pop() else {
            lowest += 1;
            continue;
        };
        let k = k as usize;
        if !u[k].is_nan() {
            continue;
        }
        let (mut sum, mut cnt) = (0.0f64, 0);
        let (mut all, mut n_all) = (0.0f64, 0);
        let mut open = [0usize; 4];
        let mut n_open = 0;
        let w = wv[k] as f64;
        for q in neighbours4(k, nx, ny) {
            if u[q].is_finite() {
                // Neighbours across a jump of the hue (a contact line: the flat next to
                // a slope many hue turns up) would drag the mean off the branch the
                // small step came from; only those within JUMP_SLACK_DEG of it count.
                let step = crate::hue::unwrap_delta_deg(wv[q] as f64, w).abs();
                if step <= lowest as f64 + JUMP_SLACK_DEG {
                    sum += u[q] as f64;
                    cnt += 1;
                }
                all += u[q] as f64;
                n_all += 1;
            } else if u[q].is_nan() && wv[q].is_finite() && in_box[q] {
                open[n_open] = q;
                n_open += 1;
            }
        }
        let mean = if cnt > 0 {
            sum / cnt as f64
        } else {
            all / n_all.max(1) as f64
        };
        u[k] = (w + 360.0 * ((mean - w) / 360.0).round()) as f32;
        // The neighbours still to unwrap, in `neighbours4` order (as `push` would).
        for &q in &open[..n_open] {
            let step = crate::hue::unwrap_delta_deg(w, wv[q] as f64).abs();
            let b = (step.round() as usize).min(180);
            buckets[b].push(q as u32);
            lowest = lowest.min(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The branch-free block loop gives exactly the per-pixel rule: every reason, the
    /// same descent bits and the dead-zone flag, over a sweep of colours with NaN, ∞,
    /// clipped, dark, grey and near-wrap pixels, for origins either side of the hues.
    #[test]
    fn the_block_loop_equals_the_pixel_rule() {
        let mut px: Vec<[f32; 3]> = Vec::new();
        let levels = [0.0, 0.01, 0.03, 0.2, 0.37, 0.5, 0.81, 0.994, 0.995, 1.2];
        for &r in &levels {
            for &g in &levels {
                for &b in &levels {
                    px.push([r, g, b]);
                }
            }
        }
        for k in 0..2000 {
            let t = k as f32 * 0.0031;
            px.push([
                0.5 + 0.4 * t.sin(),
                0.5 + 0.4 * (t + 2.1).sin(),
                0.5 + 0.4 * (t + 4.2).sin(),
            ]);
        }
        px.extend([
            [f32::NAN, 0.5, 0.5],
            [0.5, f32::INFINITY, 0.2],
            [0.3, 0.3, 0.3],
        ]);
        for origin in [0.0, 1.578894, 200.0, 359.9] {
            let rule = PixelRule::new(&HueMapParams::default(), origin, 1.5);
            let n = px.len();
            let (mut w, mut r, mut z) = (vec![0.0; n], vec![Invalid::None; n], vec![false; n]);
            rule.classify_block(&px, &mut w, &mut r, &mut z);
            let mut readable = 0;
            for k in 0..n {
                let (w1, r1) = rule.classify(&px[k]);
                assert_eq!(r[k], r1, "pixel {:?}", px[k]);
                assert!(w[k].to_bits() == w1.to_bits() || (w[k].is_nan() && w1.is_nan()));
                assert_eq!(z[k], w1.is_finite() && !(1.5..=358.5).contains(&w1));
                readable += usize::from(r1 == Invalid::None);
            }
            assert!(readable > 1000 && readable < n);
        }
    }

    /// Growing groups of boxes in parallel gives bit-for-bit the growth over all boxes
    /// at once: three hue-descent cones (wrapping several times), two of whose boxes
    /// touch (one group) and one apart.
    #[test]
    fn grouped_growth_equals_one_growth_over_all_boxes() {
        let (nx, ny) = (160, 90);
        let disks = [(30.0, 40.0, 22.0), (75.0, 40.0, 22.0), (130.0, 45.0, 25.0)];
        let mut wv = vec![0f32; nx * ny];
        let mut boxes = Vec::new();
        for &(cx, cy, r) in &disks {
            for y in 0..ny {
                for x in 0..nx {
                    let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                    if d < r {
                        // u rises by 60° per pixel towards the centre, wrapped.
                        wv[y * nx + x] = ((60.0 * (r - d)) % 360.0) as f32;
                    }
                }
            }
            let b = [
                (cx - r).floor() as usize - 1,
                (cy - r).floor() as usize - 1,
                (cx + r).ceil() as usize + 1,
                (cy + r).ceil() as usize + 1,
            ];
            boxes.push(b);
        }
        // Seeds: each box's rim (dead zone, u = 0).
        let mut u = vec![f32::NAN; nx * ny];
        for &b in &boxes {
            for k in box_pixels(b, nx) {
                let (x, y) = (k % nx, k / nx);
                if x == b[0] || x == b[2] || y == b[1] || y == b[3] {
                    u[k] = 0.0;
                }
            }
        }
        let in_box = box_mask(&boxes, nx, ny);
        let mut once = u.clone();
        grow(&mut once, &wv, &in_box, &boxes, nx, ny);
        let mut grouped = u;
        grow_groups(&mut grouped, &wv, &boxes, nx, ny);
        assert!(once.iter().filter(|v| v.is_finite()).count() > 3000);
        for (a, b) in once.iter().zip(&grouped) {
            assert!(a.to_bits() == b.to_bits(), "{a} vs {b}");
        }
    }

    /// A ramp of u rising 140° per pixel is sampled; one rising 170° may not be (its
    /// wrapped step could be 190° the other way) and one rising 190° is not; a step
    /// into or out of the dead zone (a contact line) or onto an unreadable pixel does
    /// not count.
    #[test]
    fn steps_past_half_a_turn_are_aliased() {
        let (nx, ny) = (12, 3);
        let boxes = [[0, 0, nx - 1, ny - 1]];
        let ramp = |step: f32| -> Vec<f32> {
            (0..nx * ny)
                .map(|k| 10.0 + step * (k % nx) as f32)
                .collect()
        };
        let wrap = |u: &[f32]| -> Vec<f32> { u.iter().map(|v| v.rem_euclid(360.0)).collect() };
        let ok = vec![Invalid::None; nx * ny];
        let on = |u: &[f32], r: &[Invalid]| aliased(u, &wrap(u), r, 5.0, &boxes, nx);
        assert!(on(&ramp(140.0), &ok).is_empty());
        assert_eq!(on(&ramp(170.0), &ok).len(), nx * ny);
        assert_eq!(on(&ramp(190.0), &ok).len(), nx * ny);
        let mut u = ramp(10.0);
        u[5] = 2.0; // dead zone (below the tolerance)
        u[6] = 400.0;
        u[nx + 6] = 400.0;
        let mut reason = ok.clone();
        reason[nx + 7] = Invalid::Dark;
        u[nx + 7] = 900.0;
        // Pixel 6 (400) next to the dead zone (not counted), to 80 on its right and to
        // 400 below (none); below that, 400 between 60 and 70: both counted; the dark
        // pixel's steps are not.
        let expected = vec![6, 7, nx + 5, nx + 6, 2 * nx + 6];
        assert_eq!(on(&u, &reason), expected);
    }
}
