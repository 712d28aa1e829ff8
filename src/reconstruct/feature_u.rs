//! The uncertainty of each feature's numbers, and where it is unknown: the U of its
//! peak, volume and contact angle from `uncertainty.tiff` (`feature_uncertainty`),
//! and the pixels and features whose U cannot be known: an aliased hue, heights
//! resting on slopes over the range (lower bounds: along a characteristic the solved
//! |h| only grows, so every pixel of the feature at or above the lowest of its
//! over-range pixels), a foot too small to read. Heights µm, volumes µm³, angles
//! degrees. Called by [`crate::reconstruct::job`] after the height stage.

use crate::grid::Grid;
use crate::reconstruct::feet::Foot;
use crate::reconstruct::height::{FeatureSummary, Polarity};
use crate::reconstruct::uncertainty::UncertaintyBudget;

/// Each feature's U of its peak, volume (U summed over the footprint) and contact
/// angle, after adding its edge's position to every pixel's U (module docs of
/// [`crate::reconstruct::uncertainty`]). The angle's U combines the calibration's
/// band `u_cal_deg` at θ = twice the angle, the rim's noise over √(n/τ) for the
/// noise's path factor τ, the line position's uncertainty times the angle's gradient
/// there, and for a rim mean the dead zone; where the rim reads off the interior, the
/// range to the angle read from the line itself is added to U.
///
/// The peak's U is the peak pixel's, or more where another pixel's |h| + U reaches
/// higher: the true summit may lie there (a flat top read as flat, whose highest
/// point the dead zone hides; an apex between pixels).
pub(crate) fn feature_uncertainty(
    features: &mut [FeatureSummary],
    label: &[u32],
    h_um: &Grid<f64>,
    b: &UncertaintyBudget,
    u_cal_deg: &dyn Fn(f64) -> f64,
    u_um: &mut Grid<f64>,
) {
    let k = crate::reconstruct::uncertainty::K;
    let nx = u_um.nx();
    let (px_um, area_um2) = (u_um.pixel_um(), u_um.pixel_um() * u_um.pixel_um());
    let n_labels = features.iter().map(|f| f.label + 1).max().unwrap_or(0);
    // A feature solved from a fitted contact line shifts with the line: its position's
    // standard error times the slope there. A mixed rim's heights start at its pixels
    // instead, whose own place relative to the line is no better known: the same term
    // stands in for it. The angle, extrapolated to the line, moves with it too.
    let mut u_line = vec![0.0; n_labels];
    let mut u_line_angle = vec![0.0; n_labels];
    // A steep rim with no line fitted (cut, touching, not star-shaped) starts its
    // heights at its pixels, which lie anywhere within a pixel's half-diagonal of the
    // edge for a pixel response that is not known.
    let steep_deg = crate::reconstruct::contact::steep_rim_deg(b.dead_zone_theta_deg);
    for f in features.iter() {
        let tan_rim = f.contact_angle_deg.to_radians().tan();
        if let Some(line) = &f.contact_line {
            let u_pos_px = line_position_u_px(line, px_um);
            u_line[f.label] = tan_rim * u_pos_px * px_um;
            u_line_angle[f.label] = line.angle_gradient_deg_per_px.abs() * u_pos_px;
        } else if f.contact_angle_deg >= steep_deg {
            u_line[f.label] = tan_rim * PIXEL_RESPONSE_U_PX * px_um;
        }
    }
    // One pass over the frame for every feature.
    let (mut vol_u, mut n) = (vec![0.0; n_labels], vec![0usize; n_labels]);
    // The highest |h − base| + U of each feature (heights from its base, as its peak).
    let mut reach = vec![f64::NEG_INFINITY; n_labels];
    let mut base = vec![0.0; n_labels];
    for f in features.iter() {
        base[f.label] = f.base_height_um;
    }
    for ((x, &l), h) in u_um.data_mut().iter_mut().zip(label).zip(h_um.data()) {
        let l = l as usize;
        if l == 0 || l >= n_labels || !x.is_finite() {
            continue;
        }
        if u_line[l] != 0.0 {
            *x = k * ((*x / k).powi(2) + u_line[l] * u_line[l]).sqrt();
        }
        vol_u[l] += *x * area_um2;
        n[l] += 1;
        if h.is_finite() {
            reach[l] = reach[l].max((h - base[l]).abs() + *x);
        }
    }
    for f in features.iter_mut() {
        let k_peak = f.peak_px[1] * nx + f.peak_px[0];
        let top = reach.get(f.label).map_or(0.0, |r| r - f.peak_height_um);
        f.peak_u_um = u_um
            .data()
            .get(k_peak)
            .copied()
            .filter(|v| v.is_finite())
            .map(|u| u.max(top));
        f.volume_u_um3 = Some(vol_u[f.label]);
        // About the perimeter of a disk of the footprint's area.
        let rim_n = (4.0 * std::f64::consts::PI * n[f.label] as f64)
            .sqrt()
            .max(1.0);
        let dead = match f.contact_angle_method {
            crate::reconstruct::contact::ContactAngleMethod::RimMean => {
                b.dead_zone_theta_deg / 2.0 / 3f64.sqrt()
            }
            _ => 0.0,
        };
        let theta_rim = 2.0 * f.contact_angle_deg;
        let u_cal = if theta_rim.is_finite() {
            u_cal_deg(theta_rim)
        } else {
            b.calibration_u_theta_deg
        };
        let line = u_line_angle.get(f.label).copied().unwrap_or(0.0);
        let u_alpha = ((u_cal / 2.0).powi(2)
            + (b.theta_noise_median_deg / 2.0).powi(2) * b.noise_shape.path_factor / rim_n
            + dead * dead
            + line * line)
            .sqrt();
        // The two readings of an angle whose rim reads off its interior: a range.
        let range = f
            .contact_line
            .as_ref()
            .and_then(|l| l.angle_at_rim_deg)
            .map_or(0.0, |a| (a - f.contact_angle_deg).abs());
        f.contact_angle_u_deg = Some(k * u_alpha + range);
    }
}

/// Where a pixel that an edge crosses reads as inside depends on the share of its
/// area inside and on the colours mixed: anywhere within its half-diagonal, a uniform
/// ±1/√2 pixel, of standard uncertainty (1/√2)/√3 pixel.
const PIXEL_RESPONSE_U_PX: f64 = std::f64::consts::FRAC_1_SQRT_2 / 1.732_050_807_568_877_2;

/// The standard uncertainty of a contact line's position, pixels: the rim midpoints'
/// scatter over the square root of the points per fitted coefficient; where the rim
/// pixels read off the interior (the angle read from further in) they mix the two
/// sides of the line, and a pixel reads as inside for some share of its area on the
/// droplet, which depends on the colours mixed: the line lies anywhere within the
/// pixel's half-diagonal, a uniform ±1/√2 pixel more (measured on cameras that
/// integrate over each pixel: 1.8° and 2.9° droplets had their lines 0.47 px outside
/// the truth, a 1° one 0.22–0.30 px, while their scatter terms were 0.04 px).
fn line_position_u_px(line: &crate::reconstruct::contact::ContactLineSummary, px_um: f64) -> f64 {
    let n_rim = (line.length_mm * 1e3 / px_um).max(1.0);
    let n_eff = (n_rim / (2 * line.order + 1) as f64).max(1.0);
    let scatter = line.rim_rms_px / n_eff.sqrt();
    let mixing = if line.angle_from_px > 0.0 {
        PIXEL_RESPONSE_U_PX
    } else {
        0.0
    };
    scatter.hypot(mixing)
}

/// A feature with aliased pixels has no known uncertainty: NaN U on its pixels, and
/// no U of its peak, volume or contact angle; nor have the aliased pixels that read as
/// level background (`flat_px`).
pub(crate) fn unknown_where_aliased(
    features: &mut [FeatureSummary],
    label: &[u32],
    flat_px: &[usize],
    u_um: &mut Grid<f64>,
) {
    for &k in flat_px {
        u_um.data_mut()[k] = f64::NAN;
    }
    if features.iter().all(|f| f.aliased_px == 0) {
        return;
    }
    let n_labels = features.iter().map(|f| f.label + 1).max().unwrap_or(0);
    let mut bad = vec![false; n_labels];
    for f in features.iter().filter(|f| f.aliased_px > 0) {
        bad[f.label] = true;
    }
    for (x, &l) in u_um.data_mut().iter_mut().zip(label) {
        if bad.get(l as usize).copied().unwrap_or(false) {
            *x = f64::NAN;
        }
    }
    for f in features.iter_mut().filter(|f| f.aliased_px > 0) {
        f.peak_u_um = None;
        f.volume_u_um3 = None;
        f.contact_angle_u_deg = None;
    }
}

/// The pixels whose height may rest on an over-range pixel (solved at the top of the
/// range, so a lower bound): along a characteristic the height away from the
/// feature's base, sign·(h − base) (sign −1 for a dent), only grows, so those of the
/// same feature at or above the lowest of its over-range pixels.
pub(crate) fn downstream_of_over_range(
    over: Option<&[bool]>,
    features: &[FeatureSummary],
    label: &[u32],
    h_um: &Grid<f64>,
) -> Vec<bool> {
    let n_labels = label.iter().copied().max().unwrap_or(0) as usize + 1;
    let mut away = vec![(0.0, 1.0); n_labels];
    for f in features.iter().filter(|f| f.label < n_labels) {
        let sign = if f.polarity == Polarity::Dent {
            -1.0
        } else {
            1.0
        };
        away[f.label] = (f.base_height_um, sign);
    }
    over.map_or_else(Vec::new, |over| downstream_of(over, &away, label, h_um))
}

/// A patch of a feature's pixels without a valid angle larger than this (pixels,
/// 4-connected) is more than the fill from its neighbours can be trusted over: the
/// heights that may rest on it have no known U. Smaller holes (a noise dropout, a
/// speck of dust) are filled to second order on a smooth surface.
pub const FILLED_PATCH_MAX_PX: usize = 9;

/// The pixels of features (label > 0) whose angle is missing (NaN in `theta_deg`,
/// not over the range: `over`) in 4-connected patches of more than
/// [`FILLED_PATCH_MAX_PX`] pixels or making up their whole feature (the solve filled
/// them from their neighbours: clipped or dark pixels, a glint), with the feature's
/// pixels next to them: the
/// patch's own heights are NaN in the map, its border's say where the paths through
/// it start.
pub(crate) fn large_filled_patches(
    theta_deg: &Grid<f64>,
    label: &[u32],
    over: Option<&[bool]>,
) -> Vec<bool> {
    let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
    let missing =
        |k: usize| label[k] > 0 && theta_deg.data()[k].is_nan() && !over.is_some_and(|o| o[k]);
    // Pixels of each feature with a measured angle.
    let mut measured = vec![0usize; label.iter().copied().max().unwrap_or(0) as usize + 1];
    for (k, &l) in label.iter().enumerate() {
        measured[l as usize] += usize::from(!missing(k));
    }
    let mut out = vec![false; nx * ny];
    let mut seen = vec![false; nx * ny];
    for s in 0..nx * ny {
        if seen[s] || !missing(s) {
            continue;
        }
        seen[s] = true;
        let mut patch = vec![s];
        let mut i = 0;
        while i < patch.len() {
            for q in crate::grid::neighbours4(patch[i], nx, ny) {
                if !seen[q] && missing(q) {
                    seen[q] = true;
                    patch.push(q);
                }
            }
            i += 1;
        }
        // A feature with no valid angle at all is no measurement, however small.
        if patch.len() > FILLED_PATCH_MAX_PX || measured[label[s] as usize] == 0 {
            for k in patch {
                out[k] = true;
                for q in crate::grid::neighbours4(k, nx, ny) {
                    out[q] |= label[q] == label[k];
                }
            }
        }
    }
    out
}

/// [`downstream_of_over_range`] with each label's (base µm, sign) in `away`.
fn downstream_of(over: &[bool], away: &[(f64, f64)], label: &[u32], h_um: &Grid<f64>) -> Vec<bool> {
    let rise = |k: usize, l: u32| {
        let (base, sign) = away[l as usize];
        sign * (h_um.data()[k] - base)
    };
    let mut lowest = vec![f64::INFINITY; away.len()];
    for (k, &l) in label.iter().enumerate() {
        let v = rise(k, l);
        if over[k] && l > 0 && v.is_finite() {
            lowest[l as usize] = lowest[l as usize].min(v);
        }
    }
    label
        .iter()
        .enumerate()
        .map(|(k, &l)| l > 0 && rise(k, l) >= lowest[l as usize])
        .collect()
}

/// Heights that are lower bounds (resting on over-range slopes) have no known U:
/// NaN there, and no U of the peak or the volume of a feature with over-range pixels
/// or an unknown foot (whose pixels' U is NaN already); nor of the volume of any
/// feature with a height whose U is unknown.
pub(crate) fn unknown_where_bounded(
    features: &mut [FeatureSummary],
    label: &[u32],
    h_um: &Grid<f64>,
    bounded: &[bool],
    feet: &[Foot],
    u_um: &mut Grid<f64>,
) {
    for (x, &b) in u_um.data_mut().iter_mut().zip(bounded) {
        if b {
            *x = f64::NAN;
        }
    }
    let n_labels = features.iter().map(|f| f.label + 1).max().unwrap_or(0);
    let mut unknown = vec![false; n_labels];
    for ((&l, h), x) in label.iter().zip(h_um.data()).zip(u_um.data()) {
        if (l as usize) < n_labels && h.is_finite() && x.is_nan() {
            unknown[l as usize] = true;
        }
    }
    let nx = u_um.nx();
    let foot_unknown = |l: usize| feet.get(l).is_some_and(|f| f.u_um.is_nan());
    for f in features.iter_mut() {
        let k_peak = f.peak_px[1] * nx + f.peak_px[0];
        let peak_u = u_um.data().get(k_peak);
        // A feature with no height at all (every angle missing) has no peak to bound:
        // its peak pixel is not its own or has none.
        let no_peak = h_um.data().get(k_peak).is_none_or(|h| !h.is_finite())
            || label.get(k_peak).is_none_or(|&l| l as usize != f.label);
        if f.over_range_px > 0
            || foot_unknown(f.label)
            || peak_u.is_some_and(|u| u.is_nan())
            || no_peak
        {
            f.peak_u_um = None;
        }
        if f.over_range_px > 0 || unknown[f.label] {
            f.volume_u_um3 = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dome solved up its sides: the ring of over-range slopes at |h| = 2 µm caps
    /// every height above it (lower bounds), not those below, nor another feature's.
    #[test]
    fn heights_above_the_lowest_over_range_pixel_are_bounded() {
        let h = Grid::from_vec(6, 1, 1.0, vec![0.5, 1.0, 2.0, 3.0, 1.5, 4.0]).unwrap();
        let label = [1, 1, 1, 1, 1, 2];
        let over = [false, false, true, false, false, false];
        let b = downstream_of_over_range(Some(&over), &[], &label, &h);
        assert_eq!(b, [false, false, true, true, false, false]);
        assert!(downstream_of_over_range(None, &[], &label, &h).is_empty());
    }

    /// A patch of ten missing angles in a feature is large, one of nine is not, nor
    /// are missing angles on the background or over the range.
    #[test]
    fn only_large_patches_of_missing_angles_count() {
        let mut theta = Grid::filled(12, 4, 1.0, 1.0f64);
        let mut label = vec![1u32; 48];
        for k in 0..10 {
            theta.data_mut()[k] = f64::NAN; // row 0, x 0–9: ten
        }
        for k in [24, 25, 26, 36, 37, 38, 27, 39, 40] {
            theta.data_mut()[k] = f64::NAN; // nine, rows 2–3
        }
        let big = large_filled_patches(&theta, &label, None);
        // The ten, and the row under them (x 0–9) and the pixel after them.
        assert_eq!(big.iter().filter(|b| **b).count(), 21);
        assert!(big[..11].iter().all(|b| *b) && big[12..22].iter().all(|b| *b));
        label[..10].iter_mut().for_each(|l| *l = 0);
        assert!(
            !large_filled_patches(&theta, &label, None)
                .iter()
                .any(|b| *b)
        );
        // A one-pixel feature with no valid angle is all filled.
        label[3] = 2;
        assert!(large_filled_patches(&theta, &label, None)[3]);
        label[..10].iter_mut().for_each(|l| *l = 1);
        let over: Vec<bool> = (0..48).map(|k| k == 5).collect();
        // The over-range pixel splits the row into five and four.
        assert!(
            !large_filled_patches(&theta, &label, Some(&over))
                .iter()
                .any(|b| *b)
        );
    }

    /// A pit on a 5 µm mesa (label 2 stands on base 5 as a dent): its heights fall
    /// from 5 µm, and those past its over-range pixel at 4 µm are the bounds, the
    /// deeper ones (|h| smaller), not the shallower ones as |h| would say.
    #[test]
    fn a_dent_on_a_mesa_is_bounded_below_its_over_range_pixel() {
        let h = Grid::from_vec(5, 1, 1.0, vec![5.0, 4.5, 4.0, 3.5, 3.0]).unwrap();
        let (label, over) = ([2; 5], [false, false, true, false, false]);
        let away = [(0.0, 1.0), (0.0, 1.0), (5.0, -1.0)];
        let b = downstream_of(&over, &away, &label, &h);
        assert_eq!(b, [false, false, true, true, true]);
    }

    /// (The features' peak and volume U: `tests/other_system.rs`.)
    #[test]
    fn bounded_heights_have_no_u() {
        let mut u = Grid::from_vec(3, 1, 1.0, vec![0.1, 0.2, 0.3]).unwrap();
        let h = Grid::from_vec(3, 1, 1.0, vec![1.0; 3]).unwrap();
        unknown_where_bounded(&mut [], &[1; 3], &h, &[false, true, false], &[], &mut u);
        assert!(u.data()[1].is_nan() && u.data()[0] == 0.1 && u.data()[2] == 0.3);
    }
}
