//! What the unwrapped hue's branches tell, after [`crate::reconstruct::huemap`]'s
//! growth: where a branch may be wrong.
//!
//! * *Aliasing* (`aliased`): unwrapping needs the hue to change by less than half a
//!   turn between neighbouring pixels (Nyquist); a larger step of the unwrapped u, or
//!   of the wrapped descent, between pixels outside the dead zone means a branch may
//!   be off by whole turns (1.09° of θ on the paper's filter).
//! * *Where the hue starts* (`dead_zone_patches`): the dead-zone patches inside a
//!   feature around which the descent rises on every side (an apex, a droplet's flat
//!   top), which seed the growth as the background does.
//! * *Impossible branches* (`apex_seeds`): inside a contact line the hue tells
//!   nothing about the branch (the rim is several turns above the flat next to it), so
//!   the growth from the background can carry the flat's branch inside, which shows as
//!   u well below 0. A droplet's flat top seeds the right branch; where the top is too
//!   small to read as flat (a steep, small cap), each such region's lowest pixel, its
//!   apex, seeds instead, when its wrapped descent reads as the hue just starting
//!   (under [`APEX_MAX_DEG`]), and the region inside the contact line grows again
//!   from it and the flat tops there alone (`regrow_from`). Pixels left on
//!   an impossible branch get no angle (`Invalid::UnknownBranch`) and count as
//!   aliased: their feature is flagged, its U unknown (the rest of the region may sit
//!   on the same wrong turn).
//!
//! Hue descents in degrees; pixel indices row-major.

use crate::reconstruct::huemap::Invalid;
use crate::reconstruct::regions::{box_pixels, neighbours4, on_frame, patch4};

/// The largest wrapped descent (degrees) an apex seed may read: the hue just past the
/// dead zone (θ under about 0.4° on the paper's filter).
pub const APEX_MAX_DEG: f32 = 120.0;

/// The largest step of the unwrapped hue descent between 4-neighbours outside the dead
/// zone that the unwrapping can resolve, degrees: half a turn (Nyquist). A larger step
/// means that one of the two pixels is not on the branch nearest the other's: the hue
/// changes too fast for the pixel size, or a branch is wrong. (A surface just past the
/// limit everywhere can alias consistently, every step read as a little under half a
/// turn the other way; one image cannot tell that from a true step.)
pub const ALIAS_STEP_DEG: f64 = 180.0;

/// The largest step of the *wrapped* hue descent between 4-neighbours outside the dead
/// zone that is surely sampled, degrees: beyond it a step may be one of more than half
/// a turn the other way (a surface just past the limit reads as steps a little under
/// half a turn, or as flat). A few such steps occur where a well-sampled surface comes
/// close to the limit (a steep hue at a Gaussian's apex); [`ALIAS_MIN_PX`] of them
/// make a region undersampled.
pub const ALIAS_WRAPPED_STEP_DEG: f64 = 150.0;

/// Aliased pixels a feature (or the flat background) must hold to be flagged.
pub const ALIAS_MIN_PX: usize = 16;

/// The aliased pixels of the boxes (see the module doc): readable pixels outside the
/// dead zone on both sides of a step of the unwrapped u larger than [`ALIAS_STEP_DEG`]
/// or of the wrapped descent `wv` larger than [`ALIAS_WRAPPED_STEP_DEG`].
pub(crate) fn aliased(
    u: &[f32],
    wv: &[f32],
    reason: &[Invalid],
    tol: f32,
    boxes: &[[usize; 4]],
    nx: usize,
) -> Vec<usize> {
    let readable = |k: usize| reason[k] == Invalid::None && wv[k].is_finite();
    let outside_dead = |k: usize| wv[k] >= tol && wv[k] <= 360.0 - tol;
    let live = |k: usize| readable(k) && u[k] >= tol;
    let mut out = Vec::new();
    for b in boxes {
        for k in box_pixels(*b, nx) {
            let (x, y) = (k % nx, k / nx);
            let steps = [(x < b[2]).then(|| k + 1), (y < b[3]).then(|| k + nx)];
            for q in steps.into_iter().flatten() {
                let unwrapped = live(k) && live(q) && ((u[k] - u[q]).abs() as f64) > ALIAS_STEP_DEG;
                let d = (wv[k] - wv[q]).abs().rem_euclid(360.0);
                let wrapped = readable(k)
                    && readable(q)
                    && outside_dead(k)
                    && outside_dead(q)
                    && (d.min(360.0 - d) as f64) > ALIAS_WRAPPED_STEP_DEG;
                if unwrapped || wrapped {
                    out.extend([k, q]);
                }
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// The dead-zone patches (4-connected) inside the boxes that the background flood did
/// not reach, kept where the hue *starts* (the descent rises on every side: w just
/// above 0 around it, rarely just below 360, as where u crosses a multiple of 360°).
pub(crate) struct Patches {
    /// Such patches on the frame border: level background cut off by a feature that
    /// fills the frame between them and the rest.
    pub frame_flats: Vec<Vec<usize>>,
    /// Such patches inside the frame (an apex, a droplet's flat top): extra seeds.
    pub interior: Vec<Vec<usize>>,
}

pub(crate) fn dead_zone_patches(
    zero_mask: &[bool],
    wv: &[f32],
    u: &[f32],
    mut seen: Vec<bool>,
    boxes: &[[usize; 4]],
    nx: usize,
    ny: usize,
) -> Patches {
    let mut out = Patches {
        frame_flats: Vec::new(),
        interior: Vec::new(),
    };
    for &b in boxes {
        for s0 in box_pixels(b, nx) {
            if seen[s0] || !zero_mask[s0] || !u[s0].is_nan() {
                continue;
            }
            let members = patch4(s0, nx, ny, &mut seen, |q| zero_mask[q]);
            let (mut above, mut below) = (0usize, 0usize);
            for &k in &members {
                for q in neighbours4(k, nx, ny) {
                    if !zero_mask[q] && wv[q].is_finite() {
                        if wv[q] < 180.0 {
                            above += 1
                        } else {
                            below += 1
                        }
                    }
                }
            }
            if members.len() >= 3 && above >= 3 && below * 20 <= above {
                if members.iter().any(|&k| on_frame(k, nx, ny)) {
                    out.frame_flats.push(members);
                } else {
                    out.interior.push(members);
                }
            }
        }
    }
    out
}

/// One seed per 4-connected region of box pixels whose u is below `impossible`: its
/// lowest pixel, where its wrapped descent `wv` reads from the dead zone's `tol` below
/// 0 to [`APEX_MAX_DEG`] and its four neighbours are readable (the apex of a cap whose
/// flat top is too small to read, or a pixel near it); `(pixel, u)` pairs.
pub(crate) fn apex_seeds(
    u: &[f32],
    wv: &[f32],
    impossible: f32,
    tol: f32,
    boxes: &[[usize; 4]],
    nx: usize,
    ny: usize,
) -> Vec<(usize, f32)> {
    let mut seen = vec![false; nx * ny];
    let mut out = Vec::new();
    for &b in boxes {
        for s0 in box_pixels(b, nx) {
            if seen[s0] || u[s0].is_nan() || u[s0] >= impossible {
                continue;
            }
            let region = patch4(s0, nx, ny, &mut seen, |q| u[q] < impossible);
            let k = region
                .iter()
                .copied()
                .min_by(|&a, &b| u[a].total_cmp(&u[b]))
                .expect("a region has its first pixel");
            // The descent as the growth starts it: just below 360 is just below 0.
            let start = if wv[k] > 180.0 { wv[k] - 360.0 } else { wv[k] };
            // Not the inner edge of a region around unreadable pixels (a ring whose apex
            // lies beyond them, on a turn of its own): all four neighbours readable.
            let inside = neighbours4(k, nx, ny).count() == 4
                && neighbours4(k, nx, ny).all(|q| wv[q].is_finite());
            if inside && (-tol..APEX_MAX_DEG).contains(&start) {
                out.push((k, start));
            }
        }
    }
    out
}

/// Unwraps `region` (pixel indices) again from its `seeds` `(pixel, u)` alone, on the
/// region's bounding window: nothing outside the region takes part; readable pixels
/// they do not reach get −∞ (impossible).
pub(crate) fn regrow_from(
    u: &mut [f32],
    wv: &[f32],
    region: &[usize],
    seeds: &[(usize, f32)],
    nx: usize,
) {
    let win = region.iter().fold([usize::MAX, usize::MAX, 0, 0], |b, &k| {
        [
            b[0].min(k % nx),
            b[1].min(k / nx),
            b[2].max(k % nx),
            b[3].max(k / nx),
        ]
    });
    let (w, h) = (win[2] - win[0] + 1, win[3] - win[1] + 1);
    let local = |k: usize| (k / nx - win[1]) * w + (k % nx - win[0]);
    let mut lu = vec![f32::NAN; w * h];
    let mut lin = vec![false; w * h];
    for &k in region {
        lin[local(k)] = true;
    }
    let lw: Vec<f32> = (0..h)
        .flat_map(|y| &wv[(win[1] + y) * nx + win[0]..][..w])
        .copied()
        .collect();
    for &(k, v) in seeds {
        lu[local(k)] = v;
    }
    crate::reconstruct::huemap::grow(&mut lu, &lw, &lin, &[[0, 0, w - 1, h - 1]], w, h);
    // A readable pixel the seeds cannot reach (past unreadable ones) keeps no branch:
    // −∞, impossible, so it gets no angle rather than its old, wrong one.
    for &k in region {
        let v = lu[local(k)];
        u[k] = if v.is_nan() && wv[k].is_finite() {
            f32::NEG_INFINITY
        } else {
            v
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_impossible_region_seeds_its_lowest_pixel_where_the_hue_starts() {
        let (nx, ny) = (8, 4);
        // Three regions below −30: the first's lowest pixel reads w = 10 (an apex), the
        // second's w = 300 (not where the hue starts: no seed), the third's 359 (just
        // below 0, in the dead zone: an apex). Where a neighbour of each lowest pixel is
        // unreadable (the inner edge of a ring around unreadable pixels), none seeds.
        let mut u = vec![0.0f32; nx * ny];
        for (k, v) in [
            (9, -400.0),
            (10, -700.0),
            (13, -500.0),
            (14, -600.0),
            (20, -90.0),
        ] {
            u[k] = v;
        }
        for (holes, expected) in [(false, vec![(10, 10.0), (20, -1.0)]), (true, vec![])] {
            let mut wv = vec![60.0; nx * ny];
            wv[10] = 10.0;
            wv[14] = 300.0;
            wv[20] = 359.0;
            if holes {
                wv[2] = f32::NAN;
                wv[28] = f32::NAN;
            }
            let seeds = apex_seeds(&u, &wv, -30.0, 1.5, &[[0, 0, nx - 1, ny - 1]], nx, ny);
            assert_eq!(seeds, expected, "holes: {holes}");
        }
    }
}
