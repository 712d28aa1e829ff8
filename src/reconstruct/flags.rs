//! What a result must say about itself: the warnings and per-feature flags of a
//! reconstruction, read from its input and its solve.
//!
//! * `frame_warnings`: the frame's own (a pixel size nothing recorded, many pixels
//!   without an angle, how many of them slope beyond the calibrated range).
//! * `feature_flags`: per feature, its invalid, over-range and aliased pixels
//!   ([`crate::reconstruct::validity`], [`crate::reconstruct::huemap`]), the frame border
//!   it touches and the places one image cannot decide, each with its warning; its
//!   over-range pixels become NaN in the heights (their heights are only bounds).
//! * `background_aliased`: undersampled pixels that read as level background.
//! * `no_level_message`: why a frame has no level reference, from what it shows.
//!
//! Counts are pixels; angles degrees.

use crate::grid::Grid;
use crate::io::image::PixelSizeSource;
use crate::reconstruct::angles::AngleInput;
use crate::reconstruct::height::FeatureSummary;
use crate::reconstruct::validity::INVALID_WARN_SHARE;

/// Share of a feature's pixels that may be ambiguous before it gets a warning.
pub const AMBIGUOUS_WARN_SHARE: f64 = 0.05;

/// Each feature's aliased pixels (in `features`' order), with a warning for every
/// feature that has any.
fn aliased_counts(
    features: &[FeatureSummary],
    label: &[u32],
    a: &AngleInput,
    warnings: &mut Vec<String>,
) -> Vec<usize> {
    let mut n = vec![0usize; features.len()];
    let (nx, ny) = (a.theta_deg.nx(), a.theta_deg.ny());
    // A contact line's own pixels straddle the flat and the rim's slope: their hue is
    // a mix that steps by anything, so they tell nothing of sampling.
    // A pixel with no θ among them is one whose branch is unknown (huemap): one flags
    // its feature.
    let line = |l: usize| features.get(l).is_some_and(|f| f.contact_line.is_some());
    let mut unknown = vec![false; features.len()];
    for &k in &a.aliased_px {
        let Some(l) = (label[k] as usize).checked_sub(1).filter(|l| *l < n.len()) else {
            continue;
        };
        if !a.theta_deg.data()[k].is_finite() {
            unknown[l] = true;
            n[l] += 1;
        } else if !(line(l) && near_background(k, label, nx, ny)) {
            n[l] += 1;
        }
    }
    use crate::reconstruct::huemap::{ALIAS_MIN_PX, ALIAS_WRAPPED_STEP_DEG};
    // A few near the limit are a well-sampled surface close to it, unless the flat
    // around holds many (a feature too small to sample, read in specks).
    let flat_px = background_aliased(a, label);
    let flat = flat_px.len();
    // A speck next to such a flat pixel is a piece of the same unsampled feature.
    let mut touching = vec![false; features.len()];
    for q in flat_px
        .iter()
        .flat_map(|&k| crate::grid::neighbours4(k, nx, ny))
    {
        if let Some(t) = (label[q] as usize)
            .checked_sub(1)
            .and_then(|l| touching.get_mut(l))
        {
            *t = true;
        }
    }
    for (c, t) in n.iter_mut().zip(&touching) {
        *c = (*c).max(usize::from(*t));
    }
    let min = if flat > 0 { 1 } else { ALIAS_MIN_PX };
    n.iter_mut()
        .zip(&unknown)
        .filter(|(c, u)| **c < min && !**u)
        .for_each(|(c, _)| *c = 0);
    let px_um = a.theta_deg.pixel_um();
    let (why, fix) = if a.blur.is_some_and(|b| b.mixed_px > 0) {
        (
            ", or its colours lie off the filter's colour locus: the lens's blur or chromatic aberration mixes them",
            "; focus the camera, image the part near the field's centre, or at a finer pixel size",
        )
    } else {
        ("", "; image it at a finer pixel size")
    };
    for (f, &c) in features.iter().zip(&n).filter(|(_, c)| **c > 0) {
        warnings.push(format!(
            "feature {}: on {c} of its pixels the hue changes by more than {ALIAS_WRAPPED_STEP_DEG:.0}° between neighbouring pixels, too fast to unwrap for sure (the surface curves faster than {px_um:.2} µm pixels sample{why}): its θ and heights may be off by whole hue turns, and their uncertainty is unknown (NaN in uncertainty.tiff){fix}",
            f.label
        ));
    }
    if flat > 0 {
        warnings.push(format!(
            "{flat} pixels read as level background where the hue changes by more than {ALIAS_WRAPPED_STEP_DEG:.0}° between neighbouring pixels: a feature there too small or too curved for {px_um:.2} µm pixels may read flat or in specks; their uncertainty is unknown (NaN in uncertainty.tiff); image it at a finer pixel size"
        ));
    }
    n
}

/// The warning for an image the lens blurs ([`crate::reconstruct::blur`]), where the
/// blur read from its colours is significant.
pub(crate) fn blur_warning(a: &AngleInput) -> Option<String> {
    let b = a.blur.filter(|b| b.significant)?;
    let px_um = a.theta_deg.pixel_um();
    let mixed = if b.mixed_px > 0 {
        format!(
            "; {} pixel(s) mix angles too far apart to read and count as aliased",
            b.mixed_px
        )
    } else {
        String::new()
    };
    let u = if a.reblurred.is_some() {
        "every feature height's U includes the change a second blur gives (the bias itself is not corrected)"
    } else {
        "no uncertainty was computed to bound the bias"
    };
    Some(format!(
        "the image is blurred: its colours mix neighbouring pixels' as a Gaussian blur of σ ≈ {:.2} px ({:.1} µm) does, read from their saturation (lens defocus or diffraction; chroma subsampling reads the same); slopes are smoothed and edges spread, so heights are biased: {u}{mixed}; focus the camera, or open the aperture if the lens is diffraction-limited",
        b.sigma_px,
        b.sigma_px * px_um
    ))
}

/// How far into a feature a contact line's mixed pixels reach, pixels (the rim pixel
/// and the blur of the optics inside it).
const LINE_BAND_PX: usize = 2;

/// Whether pixel `k` lies within [`LINE_BAND_PX`] 4-steps of the level background.
fn near_background(k: usize, label: &[u32], nx: usize, ny: usize) -> bool {
    let (x, y, r) = ((k % nx) as isize, (k / nx) as isize, LINE_BAND_PX as isize);
    (-r..=r).any(|dy| {
        (-(r - dy.abs())..=r - dy.abs()).any(|dx| {
            let (qx, qy) = (x + dx, y + dy);
            qx >= 0
                && qy >= 0
                && (qx as usize) < nx
                && (qy as usize) < ny
                && label[qy as usize * nx + qx as usize] == 0
        })
    })
}

/// The aliased pixels that read as level background, where they are
/// [`crate::reconstruct::huemap::ALIAS_MIN_PX`] or more (else none).
pub(crate) fn background_aliased(a: &AngleInput, label: &[u32]) -> Vec<usize> {
    let v: Vec<usize> = a
        .aliased_px
        .iter()
        .copied()
        .filter(|&k| label[k] == 0)
        .collect();
    if v.len() >= crate::reconstruct::huemap::ALIAS_MIN_PX {
        v
    } else {
        Vec::new()
    }
}

/// Of the invalid pixels, those beyond the calibrated slope range.
pub(crate) fn over_range_px(a: &AngleInput) -> usize {
    a.over_range
        .as_ref()
        .map_or(0, |(m, _)| m.iter().filter(|b| **b).count())
}

/// What the input's angles alone warn of: a pixel size nothing recorded, and a frame
/// with many pixels without a valid angle (every such pixel has exactly one reason).
pub(crate) fn frame_warnings(a: &AngleInput) -> Vec<String> {
    let mut warnings = Vec::new();
    let (nx, ny) = (a.theta_deg.nx(), a.theta_deg.ny());
    if matches!(
        a.pixel_source,
        PixelSizeSource::Default | PixelSizeSource::Calibration
    ) {
        warnings.push(format!(
            "{} records no pixel size: using {} µm from {}; pass --pixel-size if it was taken at another magnification (heights scale with it)",
            a.input,
            a.theta_deg.pixel_um(),
            if a.pixel_source == PixelSizeSource::Default { "the paper's system" } else { "the calibration's system" }
        ));
    }
    let n_invalid: usize = a.invalid_px.values().sum();
    let invalid_share = n_invalid as f64 / (nx * ny) as f64;
    let over = over_range_px(a);
    if invalid_share > INVALID_WARN_SHARE {
        warnings.push(format!(
            "{:.1} % of the frame's pixels have no valid angle ({}){}: they are NaN in the maps, and features are filled through them; check the exposure, focus and the slope range",
            invalid_share * 100.0,
            a.invalid_px
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", "),
            if over > 0 {
                format!(", {over} of them beyond the calibrated slope range")
            } else {
                String::new()
            }
        ));
    }
    if let Some(n) = a.invalid_px.get("UnknownBranch").filter(|n| **n > 0) {
        warnings.push(format!(
            "{n} pixels inside a contact line have no flat top or apex the hue could start from: which hue turn they are on cannot be told from one image, so they have no angle and the heights around them no uncertainty; check the part for a sloped plateau inside a droplet's rim, or pin a known height with --reference X,Y,H_UM"
        ));
    }
    warnings
}

/// Per feature: the invalid and over-range pixels it holds, a frame border it touches,
/// and the warnings those call for; over-range pixels become NaN in the height map (they
/// were solved at the top of the range, so their heights are only bounds).
pub(crate) fn feature_flags(
    features: &mut [FeatureSummary],
    label: &[u32],
    a: &AngleInput,
    h: &mut Grid<f64>,
    warnings: &mut Vec<String>,
) {
    let theta = a.theta_deg.data();
    let over = a.over_range.as_ref().map(|(m, _)| m);
    let mut counts = vec![(0usize, 0usize, 0usize); features.len()];
    for (k, &l) in label.iter().enumerate() {
        if l == 0 {
            continue;
        }
        let c = &mut counts[l as usize - 1];
        c.0 += 1;
        if !theta[k].is_finite() {
            c.1 += 1;
            if over.is_some_and(|m| m[k]) {
                c.2 += 1;
                h.data_mut()[k] = f64::NAN;
            }
        }
    }
    let aliased = aliased_counts(features, label, a, warnings);
    for ((f, &(area, invalid, over_n)), &alias_n) in features.iter_mut().zip(&counts).zip(&aliased)
    {
        f.invalid_px = invalid;
        f.over_range_px = over_n;
        f.peak_is_lower_bound = over_n > 0;
        f.aliased_px = alias_n;
        if f.touches_frame {
            warnings.push(format!(
                "feature {} (box {:?} px) touches the frame border: its heights are relative to the level reference seen in the frame, and the part beyond the frame is unknown",
                f.label, f.bbox_px
            ));
        }
        if over_n > 0 {
            warnings.push(format!(
                "feature {}: {over_n} of its {area} pixels ({:.1} %) slope beyond the calibrated range (θ > {:.2}°: rays blocked by the filter's edge); its peak {:.3} µm and volume are lower bounds",
                f.label,
                100.0 * over_n as f64 / area.max(1) as f64,
                a.over_range.as_ref().map_or(0.0, |o| o.1),
                f.peak_height_um
            ));
        } else if invalid * 20 > area {
            warnings.push(format!(
                "feature {}: {invalid} of its {area} pixels have no valid angle and were filled from their neighbours before solving",
                f.label
            ));
        }
        if (f.ambiguous_area_px as f64) > AMBIGUOUS_WARN_SHARE * area as f64 {
            warnings.push(format!(
                "feature {}: {} of its {area} pixels ({:.0} %) depend on {} place(s) inside it where the slope vanishes (a pit, saddle, flat or second summit): one image cannot tell which way the surface turns there, and the heights shown are the highest surface with these slopes (ambiguous.png); pin a known height with --reference X,Y[,H_UM] or mark a dent with --dent X,Y",
                f.label,
                f.ambiguous_area_px,
                100.0 * f.ambiguous_area_px as f64 / area.max(1) as f64,
                f.ambiguous_regions
            ));
        }
    }
}

/// Why no level reference was found, from what the frame shows.
pub(crate) fn no_level_message(a: &AngleInput) -> String {
    let g = &a.theta_deg;
    let (nx, ny) = (g.nx(), g.ny());
    let n = (nx * ny) as f64;
    let mut border: Vec<f64> = (0..nx)
        .flat_map(|x| [*g.get(x, 0), *g.get(x, ny - 1)])
        .chain((0..ny).flat_map(|y| [*g.get(0, y), *g.get(nx - 1, y)]))
        .filter(|t| t.is_finite())
        .collect();
    border.sort_by(f64::total_cmp);
    let count = |k: &str| a.invalid_px.get(k).copied().unwrap_or(0);
    let (dark, clipped, unreached) = (count("Dark"), count("Clipped"), count("Unreached"));
    let seen = if border.is_empty() && unreached > 0 {
        format!(
            "the hue is readable on {:.0} % of the frame, but no pixel reads the level background's hue (the dead zone)",
            100.0 * unreached as f64 / n
        )
    } else if border.is_empty() {
        "no pixel of the frame border has a readable angle".to_string()
    } else {
        // Enough digits that the two angles never print alike.
        let deg = |t: f64| {
            if t != 0.0 && t.abs() < 0.01 {
                format!("{t:.2e}")
            } else {
                format!("{t:.4}")
            }
        };
        format!(
            "the frame border reads θ ≈ {}° (median of {} readable pixels) where a level background reads θ ≤ {}°",
            deg(border[border.len() / 2]),
            border.len(),
            deg(a.dead_zone_deg())
        )
    };
    let exposure = if dark + clipped > 0 {
        format!(
            "; {:.0} % of the pixels are dark and {:.0} % saturated: check the exposure, the light and the lens cap",
            100.0 * dark as f64 / n,
            100.0 * clipped as f64 / n
        )
    } else {
        String::new()
    };
    let check = if a.calibration_u.is_some() {
        "and that an sRGB-encoded image (most cameras' JPEG and PNG output) is read with --srgb"
    } else {
        "and, for an angle field whose background is not exactly flat (a surface's long tails, a model's residual), raise --flat-theta-deg above the background's θ"
    };
    format!(
        "{}: no level reference (h = 0) found: {seen}{exposure}; check that the part is level (a tilted plate reads one θ everywhere), that the frame shows some flat background, {check}",
        a.input
    )
}

/// A warning per feature with pixels in or next to large patches without a valid
/// angle ([`crate::reconstruct::feature_u::large_filled_patches`]), whose heights
/// downstream have no known U.
pub(crate) fn warn_filled(
    features: &[FeatureSummary],
    label: &[u32],
    filled: &[bool],
    warnings: &mut Vec<String>,
) {
    let mut n = vec![0usize; features.iter().map(|f| f.label + 1).max().unwrap_or(0)];
    for (&l, _) in label.iter().zip(filled).filter(|(_, b)| **b) {
        if let Some(c) = n.get_mut(l as usize) {
            *c += 1;
        }
    }
    for f in features {
        let k = n.get(f.label).copied().unwrap_or(0);
        if k > 0 {
            warnings.push(format!(
                "feature {}: {k} of its pixels lie in or next to patches of more than {} pixels without a valid angle (clipped, dark or blocked), filled from their neighbours: the heights that may rest on them have no known uncertainty (NaN in uncertainty.tiff, no U of the peak where it is among them); check the exposure",
                f.label,
                crate::reconstruct::feature_u::FILLED_PATCH_MAX_PX
            ));
        }
    }
}
