//! From the ray-angle field to the height map, touching only what the scene needs.
//!
//! The flat reference is the level background: pixels with θ at or below the flat
//! threshold that connect (4-neighbour) to the frame border; h = 0 there. Everything
//! else splits into 8-connected features; each is solved on its own bounding box plus a
//! margin, in parallel (rayon), with the other features' pixels left out, so the cost
//! grows with the features' area, not the frame's. Invalid pixels inside a feature get
//! θ filled smoothly (iterated neighbour means) before solving and NaN heights after.
//! Eq. (5) cannot tell a bump from a dent: each feature's polarity is chosen by the
//! caller, and where a feature's slope vanishes inside it (a pit, a saddle, an enclosed
//! flat) the surface is not decided either: [`ambiguity`] measures the area that
//! depends on it, and a [`Pin`] (a height the user knows, e.g. a crater floor on the
//! substrate) decides it. Heights µm, angles degrees.

use crate::grid::Grid;
use crate::reconstruct::ambiguity;
use crate::reconstruct::contact::{
    ContactAngleMethod, ContactLineSummary, LINE_OVER_FLAT, contact_result, rim_mean_deg,
};
pub use crate::reconstruct::pins::Pin;
use crate::reconstruct::pins::{PatchGeom, PinTarget, apply_pins};
use crate::reconstruct::regions::{
    box_mask, box_pixels, clusters8_par, flood_from_outside, grown, neighbours4, on_frame, patch4,
};
use crate::solver::fmm::{FastMarching, Stencil};
use crate::solver::{Cell, HeightSolver, Problem, SolveReport, SolverError};
use rayon::prelude::*;

/// Bump or dent for one feature.
pub use crate::optics::scene::Polarity;

/// One feature's measurements.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FeatureSummary {
    /// Label, from 1.
    pub label: usize,
    /// Bounding box `[x0, y0, x1, y1]`, pixels, inclusive.
    pub bbox_px: [usize; 4],
    /// Polarity used.
    pub polarity: Polarity,
    /// Largest |height| above (bump) or below (dent) its base, µm.
    pub peak_height_um: f64,
    /// The feature whose enclosed flat plateau this one stands on (a particle on a
    /// crater's floor); `None` on the level background.
    pub stands_on: Option<usize>,
    /// Height of its base: 0 on the background, the plateau's height otherwise, µm.
    pub base_height_um: f64,
    /// Pixel of the peak `[x, y]`.
    pub peak_px: [usize; 2],
    /// Volume above (bump) or below (dent) the reference, µm³.
    pub volume_um3: f64,
    /// Footprint area, mm².
    pub footprint_mm2: f64,
    /// Largest inclination α, degrees.
    pub max_inclination_deg: f64,
    /// Contact angle, degrees: α extrapolated to the fitted contact line and averaged
    /// along it, or the mean α along the feature's edge (`contact_angle_method`).
    pub contact_angle_deg: f64,
    /// How `contact_angle_deg` was measured: `contact-line-fit` or `rim-mean`.
    pub contact_angle_method: ContactAngleMethod,
    /// The fitted contact line, where the slope jumps at the rim (a droplet, a weld
    /// toe) and the line is one closed curve in view; on a sharp rim the heights were
    /// solved from it.
    pub contact_line: Option<ContactLineSummary>,
    /// Invalid pixels filled before solving.
    pub filled_px: usize,
    /// The feature reaches the frame border: its heights are relative to the reference
    /// seen in the frame; the part beyond the frame is unknown.
    pub touches_frame: bool,
    /// Pixels of the feature without a valid angle (NaN in the maps).
    pub invalid_px: usize,
    /// Of those, pixels whose slope lies beyond the calibrated range (filled by the job).
    pub over_range_px: usize,
    /// The peak and volume are lower bounds (slopes beyond the range were solved at the
    /// top of the range).
    pub peak_is_lower_bound: bool,
    /// Pixels of the feature where the hue changes too fast between neighbours to be
    /// unwrapped for sure ([`crate::reconstruct::huemap`]), counted where there are
    /// [`crate::reconstruct::huemap::ALIAS_MIN_PX`] or more (else 0); where any, its θ
    /// and heights may be off by whole hue turns and its uncertainty is unknown (filled
    /// in by the job).
    pub aliased_px: usize,
    /// Places inside the feature where the slope vanishes and the surface may turn
    /// (pits, saddles, flats, second summits) that no pin decides.
    pub ambiguous_regions: usize,
    /// Pixels whose height depends on those places' choice (`ambiguous.png`).
    pub ambiguous_area_px: usize,
    /// Pixels held at a height given by `--reference`.
    pub pinned_px: usize,
    /// ISO 25178-2 height parameters over the bounding box (filled in by the job).
    pub iso: Option<crate::metrology::iso::IsoHeight>,
    /// Height added to the whole feature for the foot the reference plane swallowed
    /// (slopes under the dead zone read as flat), µm; 0 for a steep rim
    /// ([`crate::reconstruct::feet::feet`]). Included in the peak and volume.
    pub foot_correction_um: f64,
    /// Expanded uncertainty (k = 2) of `peak_height_um`, µm; absent when not computed
    /// ([`crate::reconstruct::uncertainty`]) or unknown (an aliased hue, slopes over
    /// the range).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_u_um: Option<f64>,
    /// Expanded uncertainty of `volume_um3`, µm³: U summed over the footprint (the
    /// errors it holds are mostly systematic, so they add).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub volume_u_um3: Option<f64>,
    /// Expanded uncertainty of `contact_angle_deg`, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_angle_u_deg: Option<f64>,
    /// The solver's report.
    pub solve: SolveReport,
}

/// Heights and per-feature results.
#[derive(Debug, Clone)]
pub struct HeightResult {
    /// Height, µm (NaN where the angle was invalid).
    pub height_um: Grid<f64>,
    /// Feature summaries.
    pub features: Vec<FeatureSummary>,
    /// Pixels in the level background.
    pub background_px: usize,
    /// Median α of non-flat border pixels when most of the border is not flat and
    /// nearly uniform, degrees: the reference is probably tilted.
    pub background_tilt_deg: Option<f64>,
    /// Feature label per pixel (0: background), row-major.
    pub label: Vec<u32>,
    /// Frame indices of the ambiguous pixels of every feature.
    pub ambiguous: Vec<usize>,
}

/// Why heights could not be computed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HeightError {
    /// No background.
    #[error(
        "no level background touches the frame border (θ ≤ {flat_deg:.4}° nowhere on it): Eq. (5) needs h = 0 on a flat reference; level the part or image a larger field"
    )]
    NoBackground {
        /// Flat threshold.
        flat_deg: f64,
    },
    /// The solver failed.
    #[error("solver: {0}")]
    Solver(#[from] SolverError),
    /// A pinned height the feature's polarity cannot reach.
    #[error(transparent)]
    Pin(#[from] crate::reconstruct::pins::PinError),
}

/// Settings of the height stage.
pub struct HeightParams<'a> {
    /// θ at or below which a pixel is flat, degrees.
    pub flat_theta_deg: f64,
    /// θ under which slopes read as flat (an image's calibration dead zone; an angle
    /// field's flat threshold), degrees: a rim under [`LINE_OVER_FLAT`] times its slope
    /// is a foot, not a contact line.
    pub dead_zone_theta_deg: f64,
    /// Solver.
    pub solver: &'a dyn HeightSolver,
    /// Polarity of a feature, given its label and pixel list.
    pub polarity: &'a (dyn Fn(usize, &[usize]) -> Polarity + Sync),
    /// Margin around each feature's bounding box, pixels.
    pub margin_px: usize,
    /// Heights the user knows.
    pub pins: &'a [Pin],
    /// Locate contact lines and solve such features from them
    /// ([`crate::solver::contact`]).
    pub contact_line: bool,
}

/// Splits the frame into the level background and the features, visiting only the
/// non-flat pixels and their bounding boxes: non-flat pixels form 8-connected clusters;
/// flat pixels outside every cluster's box are background; inside a box, flat pixels
/// reached from the box's edge through flat pixels are background, the others (a flat
/// top, a crater floor) belong to the cluster. Returns the background mask, a label per
/// pixel (0: background) and each feature's pixels.
fn segment(theta: &Grid<f64>, flat: f64) -> (Vec<bool>, Vec<u32>, Vec<Vec<usize>>) {
    let (nx, ny) = (theta.nx(), theta.ny());
    let mut bg: Vec<bool> = theta.data().par_iter().map(|t| *t <= flat).collect();
    let clusters = clusters8_par(&bg, nx, ny);
    let mut label = vec![0u32; nx * ny];
    for (i, c) in clusters.iter().enumerate() {
        c.pixels.iter().for_each(|&k| label[k] = i as u32 + 1);
    }
    let boxes: Vec<[usize; 4]> = clusters.iter().map(|c| grown(c.bbox, nx, ny)).collect();
    let mut comps: Vec<Vec<usize>> = clusters.into_iter().map(|c| c.pixels).collect();
    // Flat pixels enclosed by a feature join it: inside the boxes, only flat pixels
    // connected through flat pixels to the flat ground outside every box (or to the
    // frame border) are background.
    let in_box = box_mask(&boxes, nx, ny);
    let mut reached = flood_from_outside(&bg, &in_box, &boxes, nx, ny);
    frame_flats(&bg, &mut reached, &in_box, &boxes, nx, ny);
    // Each enclosed flat patch (4-connected) joins the cluster that encloses it: one
    // that touches it and whose box holds all of it (the boundary of a 4-connected
    // patch is 8-connected, so one cluster surrounds it), not merely the first box
    // that overlaps it, whose solve could not reach it.
    let inside = |b: [usize; 4], k: usize| {
        let (x, y) = (k % nx, k / nx);
        x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3]
    };
    for (i, &b) in boxes.iter().enumerate() {
        for k0 in box_pixels(b, nx) {
            if !(bg[k0] && !reached[k0] && label[k0] == 0) {
                continue;
            }
            let mut patch = vec![k0];
            let mut touching = Vec::new();
            bg[k0] = false;
            let mut head = 0;
            while head < patch.len() {
                let k = patch[head];
                head += 1;
                for q in neighbours4(k, nx, ny) {
                    if bg[q] && !reached[q] && label[q] == 0 {
                        bg[q] = false;
                        patch.push(q);
                    } else if label[q] != 0 && !touching.contains(&label[q]) {
                        touching.push(label[q]);
                    }
                }
            }
            let owner = touching
                .iter()
                .map(|l| *l as usize - 1)
                .find(|&o| patch.iter().all(|&k| inside(boxes[o], k)))
                .unwrap_or(i);
            for &k in &patch {
                label[k] = owner as u32 + 1;
            }
            comps[owner].extend(patch);
        }
    }
    // A frame with no flat pixel on its border has no level reference at all.
    let border_flat = (0..nx).any(|x| bg[x] || bg[(ny - 1) * nx + x])
        || (0..ny).any(|y| bg[y * nx] || bg[y * nx + nx - 1]);
    if !border_flat {
        bg.iter_mut().for_each(|b| *b = false);
    }
    (bg, label, comps)
}

/// Flat patches inside the boxes that reach the frame border but not the background
/// outside the boxes: level background cut off by a feature that spans the frame (the
/// corners of a frame the feature fills), or a flat crest or plateau that the frame
/// cuts (a weld bead's crest runs to the border). A patch is taken as background when
/// the frame shows no other, or when it is at least [`THICK_PX`] pixels deep (a crest
/// is a line one or two pixels wide); the others stay with their feature.
fn frame_flats(
    bg: &[bool],
    reached: &mut [bool],
    in_box: &[bool],
    boxes: &[[usize; 4]],
    nx: usize,
    ny: usize,
) {
    let other = bg.iter().zip(in_box).any(|(b, i)| *b && !*i) || reached.iter().any(|r| *r);
    let mut seen = vec![false; nx * ny];
    for &b in boxes {
        for k0 in box_pixels(b, nx) {
            if !bg[k0] || reached[k0] || seen[k0] || !on_frame(k0, nx, ny) {
                continue;
            }
            let patch = patch4(k0, nx, ny, &mut seen, |q| bg[q] && !reached[q]);
            if !other || depth_px(&patch, bg, nx, ny) >= THICK_PX {
                patch.iter().for_each(|&k| reached[k] = true);
            }
        }
    }
}

/// A frame-touching flat patch at least this deep (pixels from its edge) is background.
pub const THICK_PX: usize = 3;

/// How many pixels deep a patch is: the largest 4-distance from a pixel of the patch to
/// a non-flat pixel (the frame border does not count as an edge).
fn depth_px(patch: &[usize], bg: &[bool], nx: usize, ny: usize) -> usize {
    let mut dist: std::collections::HashMap<usize, usize> = std::collections::HashMap::new();
    let mut queue = std::collections::VecDeque::new();
    for &k in patch {
        if neighbours4(k, nx, ny).any(|q| !bg[q]) {
            dist.insert(k, 1);
            queue.push_back(k);
        }
    }
    let inside: std::collections::HashSet<usize> = patch.iter().copied().collect();
    let mut best = usize::from(!queue.is_empty());
    while let Some(k) = queue.pop_front() {
        let d = dist[&k];
        best = best.max(d);
        if best >= THICK_PX {
            return best;
        }
        for q in neighbours4(k, nx, ny) {
            if inside.contains(&q) && !dist.contains_key(&q) {
                dist.insert(q, d + 1);
                queue.push_back(q);
            }
        }
    }
    if best == 0 { THICK_PX } else { best }
}

/// Solves every feature of the θ field (degrees, NaN invalid).
pub fn heights(theta_deg: &Grid<f64>, p: &HeightParams) -> Result<HeightResult, HeightError> {
    let (nx, ny, pix_um) = (theta_deg.nx(), theta_deg.ny(), theta_deg.pixel_um());
    let mut t = std::time::Instant::now();
    let (bg, label, comps) = segment(theta_deg, p.flat_theta_deg);
    crate::reconstruct::lap(&mut t, "segmentation");
    let background_px = bg.par_iter().filter(|b| **b).count();
    if background_px == 0 && !comps.is_empty() {
        return Err(HeightError::NoBackground {
            flat_deg: p.flat_theta_deg,
        });
    }
    let border: Vec<usize> = (0..nx)
        .flat_map(|x| [x, (ny - 1) * nx + x])
        .chain((0..ny).flat_map(|y| [y * nx, y * nx + nx - 1]))
        .collect();
    let non_flat: Vec<f64> = border
        .iter()
        .filter(|&&k| !bg[k] && theta_deg.data()[k].is_finite())
        .map(|&k| theta_deg.data()[k] / 2.0)
        .collect();
    // A tilted plate reads one θ all round the border; a feature cut by the frame
    // reads many, and is reported as touching the frame instead.
    let background_tilt_deg = (non_flat.len() * 2 > border.len())
        .then(|| {
            let mut v = non_flat.clone();
            v.sort_by(f64::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize];
            (q(0.9) - q(0.1) <= 0.25 * q(0.5) + 0.01).then(|| q(0.5))
        })
        .flatten();
    let plateaus = nested_on(&comps, &bg, &label, theta_deg, p.flat_theta_deg);
    let mut height = Grid::filled(nx, ny, pix_um, 0.0f64);
    let mut summaries: Vec<Option<FeatureSummary>> = vec![None; comps.len()];
    let mut ambiguous = Vec::new();
    // Features with a reference of their own first (in parallel); then, level by level,
    // the features standing on a plateau enclosed by a solved one, from that plateau.
    // Any left standing on nothing solved (cannot happen with a level border) are
    // solved last without a plateau, which reports why they have no reference.
    loop {
        let pending = (0..comps.len()).filter(|&i| summaries[i].is_none());
        let mut ready: Vec<usize> = pending
            .clone()
            .filter(|&i| {
                plateaus[i]
                    .as_ref()
                    .is_none_or(|(owner, _)| summaries[*owner].is_some())
            })
            .collect();
        let orphans = ready.is_empty();
        if orphans {
            ready = pending.collect();
        }
        if ready.is_empty() {
            break;
        }
        let h = &height;
        let results: Vec<Result<FeatureOut, HeightError>> = ready
            .par_iter()
            .map(|&i| {
                let base = plateaus[i]
                    .as_ref()
                    .filter(|_| !orphans)
                    .map(|(owner, rim)| {
                        let mean = rim.iter().map(|&k| h.data()[k]).sum::<f64>() / rim.len() as f64;
                        (*owner as u32 + 1, mean)
                    });
                solve_feature(theta_deg, &bg, &label, i + 1, &comps[i], base, p)
            })
            .collect();
        for (&i, r) in ready.iter().zip(results) {
            let (vals, unsure, summary) = r?;
            for (k, v) in vals {
                height.data_mut()[k] = v;
            }
            ambiguous.extend(unsure);
            summaries[i] = Some(summary);
        }
    }
    crate::reconstruct::lap(&mut t, "feature solves");
    let features: Vec<FeatureSummary> = summaries.into_iter().flatten().collect();
    Ok(HeightResult {
        height_um: height,
        features,
        background_px,
        background_tilt_deg,
        label,
        ambiguous,
    })
}

/// Heights of one feature's pixels (frame index, µm), its ambiguous pixels (frame
/// indices) and its summary.
type FeatureOut = (Vec<(usize, f64)>, Vec<usize>, FeatureSummary);

/// For each feature with no level background next to it, the enclosing feature whose
/// flat plateau it stands on (a particle on a crater's floor, a bump on a mesa) and the
/// plateau pixels next to it; `None` for features that touch the background.
#[allow(clippy::type_complexity)]
fn nested_on(
    comps: &[Vec<usize>],
    bg: &[bool],
    label: &[u32],
    theta: &Grid<f64>,
    flat: f64,
) -> Vec<Option<(usize, Vec<usize>)>> {
    let (nx, ny) = (theta.nx(), theta.ny());
    comps
        .par_iter()
        .enumerate()
        .map(|(i, pix)| {
            let id = i as u32 + 1;
            if pix.iter().any(|&k| neighbours4(k, nx, ny).any(|q| bg[q])) {
                return None;
            }
            let mut rim: Vec<(u32, usize)> = pix
                .iter()
                .flat_map(|&k| neighbours4(k, nx, ny))
                .filter(|&q| label[q] != id && label[q] != 0 && theta.data()[q] <= flat)
                .map(|q| (label[q], q))
                .collect();
            rim.sort_unstable();
            rim.dedup();
            // The owner with the most rim pixels.
            let mut best: Option<(u32, usize)> = None;
            let mut j = 0;
            while j < rim.len() {
                let l = rim[j].0;
                let n = rim[j..].iter().take_while(|r| r.0 == l).count();
                if best.is_none_or(|b| n > b.1) {
                    best = Some((l, n));
                }
                j += n;
            }
            best.map(|(l, _)| {
                let cells = rim.iter().filter(|r| r.0 == l).map(|r| r.1).collect();
                (l as usize - 1, cells)
            })
        })
        .collect()
}

/// Solves one feature: from the level background, or, with `base = (owner label,
/// height µm)`, from the owner's flat pixels around it, which stand at that height.
fn solve_feature(
    theta: &Grid<f64>,
    bg: &[bool],
    label: &[u32],
    id: usize,
    pix: &[usize],
    base: Option<(u32, f64)>,
    p: &HeightParams,
) -> Result<FeatureOut, HeightError> {
    let (nx, ny) = (theta.nx(), theta.ny());
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &k in pix {
        let (x, y) = (k % nx, k / nx);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let m = p.margin_px;
    let (cx0, cy0, cx1, cy1) = (
        x0.saturating_sub(m),
        y0.saturating_sub(m),
        (x1 + m).min(nx - 1),
        (y1 + m).min(ny - 1),
    );
    let (w, h) = (cx1 - cx0 + 1, cy1 - cy0 + 1);
    let mut cells = vec![Cell::Outside; w * h];
    let mut slope = vec![0.0; w * h];
    let mut valid = vec![true; w * h];
    for j in 0..h {
        for i in 0..w {
            let k = (cy0 + j) * nx + cx0 + i;
            let c = j * w + i;
            let plateau = base
                .is_some_and(|(owner, _)| label[k] == owner && theta.data()[k] <= p.flat_theta_deg);
            if bg[k] || plateau {
                cells[c] = Cell::Reference;
            } else if label[k] as usize == id {
                cells[c] = Cell::Unknown;
                let t = theta.data()[k];
                if t.is_finite() {
                    slope[c] = (t.to_radians() / 2.0).tan();
                } else {
                    valid[c] = false;
                }
            }
        }
    }
    let filled_px = fill_invalid(&mut slope, &valid, &cells, w, h);
    let pol = (p.polarity)(id, pix);
    let sign = if pol == Polarity::Dent { -1.0 } else { 1.0 };
    let base_um = base.map_or(0.0, |b| b.1);
    let flat_slope = (p.flat_theta_deg.max(0.0).to_radians() / 2.0).tan();
    let dead_slope = (p.dead_zone_theta_deg.max(p.flat_theta_deg).to_radians() / 2.0).tan();
    let patch = PatchGeom {
        x0: cx0,
        y0: cy0,
        w,
        h,
    };
    let target = PinTarget {
        id,
        polarity: pol,
        base_um,
    };
    let (fixed, pinned) = apply_pins(
        p.pins, &target, label, nx, &patch, flat_slope, &slope, &mut cells,
    )?;
    let prob = Problem {
        nx: w,
        ny: h,
        spacing_um: theta.pixel_um(),
        slope: &slope,
        cells: &cells,
    };
    let fm2 = FastMarching::new(2, Stencil::Four);
    // One component per patch: this feature's.
    let lines = if p.contact_line {
        let steep = |l: &crate::solver::contact::ContactLine| {
            l.angle.mean_deg.to_radians().tan() >= LINE_OVER_FLAT * dead_slope
        };
        let mut lines = crate::solver::contact::contact_lines(&prob);
        lines.retain(steep);
        lines
    } else {
        Vec::new()
    };
    let solve = |q: &Problem| -> Result<crate::solver::Solution, SolverError> {
        if lines.iter().any(|l| !l.fixed.is_empty()) {
            crate::solver::contact::solve_from_lines(q, &lines, &fixed)
        } else if fixed.is_empty() {
            p.solver.solve(q)
        } else {
            fm2.solve_with_heights(q, &fixed)
        }
    };
    let sol = solve(&prob)?;
    let heights_of = |q: &Problem| Ok(solve(q)?.height_um);
    let unsure = ambiguity::analyse(&prob, &sol.height_um, flat_slope, &pinned, &heights_of)?;
    let unsure_px: Vec<usize> = unsure
        .cells
        .iter()
        .map(|&c| (cy0 + c / w) * nx + cx0 + c % w)
        .collect();
    let area_um2 = theta.pixel_um() * theta.pixel_um();
    let (mut peak, mut peak_px, mut vol, mut max_alpha) = (0.0f64, [x0, y0], 0.0, 0.0f64);
    let mut out = Vec::with_capacity(pix.len());
    for &k in pix {
        let (x, y) = (k % nx, k / nx);
        let c = (y - cy0) * w + (x - cx0);
        let hv = sol.height_um[c];
        let v = if valid[c] && hv.is_finite() {
            base_um + sign * hv
        } else {
            f64::NAN
        };
        out.push((k, v));
        if v.is_finite() {
            vol += hv * area_um2;
            if hv > peak {
                peak = hv;
                peak_px = [x, y];
            }
        }
        if valid[c] {
            // α = θ/2 (Eq. 6), read off θ rather than recovered from tan α by atan.
            max_alpha = max_alpha.max(theta.data()[k] / 2.0);
        }
    }
    let rim_mean = rim_mean_deg(theta, bg, pix);
    let contact = contact_result(lines.first(), rim_mean, [cx0, cy0], theta.pixel_um());
    let summary = FeatureSummary {
        label: id,
        bbox_px: [x0, y0, x1, y1],
        polarity: pol,
        peak_height_um: peak,
        stands_on: base.map(|b| b.0 as usize),
        base_height_um: base.map_or(0.0, |b| b.1),
        peak_px,
        volume_um3: vol,
        footprint_mm2: pix.len() as f64 * area_um2 * 1e-6,
        max_inclination_deg: max_alpha,
        contact_angle_deg: contact.angle_deg,
        contact_angle_method: contact.method,
        contact_line: contact.line,
        filled_px,
        touches_frame: x0 == 0 || y0 == 0 || x1 + 1 == nx || y1 + 1 == ny,
        invalid_px: filled_px,
        over_range_px: 0,
        peak_is_lower_bound: false,
        aliased_px: 0,
        ambiguous_regions: unsure.regions,
        ambiguous_area_px: unsure_px.len(),
        pinned_px: pinned.iter().filter(|b| **b).count(),
        iso: None,
        foot_correction_um: 0.0,
        peak_u_um: None,
        volume_u_um3: None,
        contact_angle_u_deg: None,
        solve: sol.report,
    };
    Ok((out, unsure_px, summary))
}

/// Fills invalid unknown cells with the mean of their filled neighbours, iterated until
/// nothing changes (a discrete harmonic fill); returns how many were filled.
fn fill_invalid(slope: &mut [f64], valid: &[bool], cells: &[Cell], w: usize, h: usize) -> usize {
    let holes: Vec<usize> = (0..w * h)
        .filter(|&c| cells[c] == Cell::Unknown && !valid[c])
        .collect();
    if holes.is_empty() {
        return 0;
    }
    let mut known: Vec<bool> = (0..w * h)
        .map(|c| cells[c] == Cell::Reference || (cells[c] == Cell::Unknown && valid[c]))
        .collect();
    // Grow inwards first so every hole has a value, then relax.
    let mut pending = holes.clone();
    while !pending.is_empty() {
        let mut next = Vec::new();
        let mut newly = Vec::new();
        for &c in &pending {
            let (mut s, mut n) = (0.0, 0);
            for q in neighbours4(c, w, h).filter(|&q| known[q]) {
                s += slope[q];
                n += 1;
            }
            if n > 0 {
                newly.push((c, s / n as f64));
            } else {
                next.push(c);
            }
        }
        if newly.is_empty() {
            break;
        }
        for (c, v) in newly {
            slope[c] = v;
            known[c] = true;
        }
        pending = next;
    }
    for _ in 0..200 {
        let mut change: f64 = 0.0;
        for &c in &holes {
            let (mut s, mut n) = (0.0, 0);
            for q in neighbours4(c, w, h).filter(|&q| cells[q] != Cell::Outside) {
                s += slope[q];
                n += 1;
            }
            if n > 0 {
                let v = s / n as f64;
                change = change.max((v - slope[c]).abs());
                slope[c] = v;
            }
        }
        if change < 1e-12 {
            break;
        }
    }
    holes.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::by_name;

    fn run(theta: &Grid<f64>) -> Result<HeightResult, HeightError> {
        let s = by_name("fmm2").unwrap();
        heights(
            theta,
            &HeightParams {
                flat_theta_deg: 0.0,
                dead_zone_theta_deg: 0.0,
                solver: s.as_ref(),
                polarity: &|_, _| Polarity::Bump,
                margin_px: 2,
                pins: &[],
                contact_line: true,
            },
        )
    }

    #[test]
    fn a_flat_field_has_no_feature_and_zero_height() {
        let r = run(&Grid::filled(50, 40, 5.0, 0.0)).unwrap();
        assert!(r.features.is_empty() && r.height_um.data().iter().all(|h| *h == 0.0));
        assert_eq!(r.background_px, 2000);
    }

    #[test]
    fn a_flat_top_inside_a_ring_belongs_to_the_feature_and_rises() {
        // A mesa: sloped ring (θ = 1°) around a flat top (θ = 0) — the top is not reference.
        let g = Grid::from_fn_par(60, 60, 5.0, |i, j| {
            let r = ((i as f64 - 29.5).powi(2) + (j as f64 - 29.5).powi(2)).sqrt();
            if (8.0..20.0).contains(&r) { 1.0 } else { 0.0 }
        });
        let r = run(&g).unwrap();
        assert_eq!(r.features.len(), 1);
        let top = *r.height_um.get(30, 30);
        let expect = 12.0 * 5.0 * (0.5f64.to_radians()).tan();
        assert!((top - expect).abs() < 0.1 * expect, "{top} vs {expect}");
        assert!(r.background_tilt_deg.is_none());
    }

    #[test]
    fn a_bump_on_an_enclosed_plateau_stands_on_it() {
        // A mesa (ring of θ = 1° from r = 20 to 30 around a flat top) with a cone
        // (θ = 1°, radius 8) on its top: the cone has no background next to it.
        let (px, t) = (5.0, (0.5f64.to_radians()).tan());
        let g = Grid::from_fn_par(80, 80, px, |i, j| {
            let r = ((i as f64 - 39.5).powi(2) + (j as f64 - 39.5).powi(2)).sqrt();
            if (20.0..30.0).contains(&r) || r < 8.0 {
                1.0
            } else {
                0.0
            }
        });
        let r = run(&g).unwrap();
        assert_eq!(r.features.len(), 2, "{:?}", r.features);
        let top = 10.0 * px * t;
        let cone = r.features.iter().find(|f| f.stands_on.is_some()).unwrap();
        assert!((cone.base_height_um - top).abs() < 0.1 * top, "{cone:?}");
        let apex = *r.height_um.get(40, 40);
        let expect = top + 8.0 * px * t;
        assert!((apex - expect).abs() < 0.1 * expect, "{apex} vs {expect}");
        assert!((cone.peak_height_um - 8.0 * px * t).abs() < 0.15 * 8.0 * px * t);
    }

    #[test]
    fn no_level_border_is_an_error() {
        let e = run(&Grid::filled(20, 20, 5.0, 0.4)).unwrap_err();
        assert!(e.to_string().contains("no level background"), "{e}");
    }
}
