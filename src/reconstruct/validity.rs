//! What the image could not measure, and what that means for the heights.
//!
//! * Over-range pixels: rays whose angle θ lies beyond the calibrated range. A hue
//!   beyond the calibration is `OutOfRange`; a ray beyond the filter's outer radius is
//!   blocked, so the pixel is dark. A dark region counts as over-range when most of the
//!   readable pixels around it are near the top of the calibrated range (at least
//!   [`NEAR_TOP`] of θ_max): the slope rose out of range there. Elsewhere (a dark speck
//!   on a flat area) it is only dark.
//! * For the solve, over-range pixels take θ_max: the viscosity solution of the eikonal
//!   equation is monotone in the slope, so with the true slopes (> θ_max there) the
//!   heights could only be higher: the feature's peak and volume are lower bounds.
//! * [`INVALID_WARN_SHARE`]: above this share of invalid pixels in the frame the
//!   result carries a warning.

use crate::grid::Grid;
use crate::reconstruct::huemap::Invalid;
use crate::reconstruct::regions::{neighbours4, patch4};

/// A dark region is over-range when the median θ of the readable pixels around it is
/// at least this share of the calibrated θ_max.
pub const NEAR_TOP: f64 = 0.75;

/// Share of invalid pixels in the frame above which the field gets a warning.
pub const INVALID_WARN_SHARE: f64 = 0.01;

/// The over-range mask of an image's angle map (see the module doc).
pub fn over_range(theta_deg: &Grid<f64>, invalid: &Grid<Invalid>, theta_max_deg: f64) -> Vec<bool> {
    let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
    let reason = invalid.data();
    let theta = theta_deg.data();
    let mut out: Vec<bool> = reason.iter().map(|r| *r == Invalid::OutOfRange).collect();
    let mut seen = vec![false; nx * ny];
    for s0 in 0..nx * ny {
        if seen[s0] || reason[s0] != Invalid::Dark {
            continue;
        }
        let region = patch4(s0, nx, ny, &mut seen, |q| reason[q] == Invalid::Dark);
        let mut around = Vec::new();
        for q in region.iter().flat_map(|&k| neighbours4(k, nx, ny)) {
            if theta[q].is_finite() {
                around.push(theta[q]);
            } else if reason[q] == Invalid::OutOfRange {
                around.push(f64::INFINITY);
            }
        }
        if around.is_empty() {
            continue;
        }
        around.sort_by(f64::total_cmp);
        if around[around.len() / 2] >= NEAR_TOP * theta_max_deg {
            region.iter().for_each(|&k| out[k] = true);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dark_ring_past_the_top_of_the_range_is_over_range_a_dark_speck_is_not() {
        let (nx, ny) = (40, 20);
        let mut theta = vec![0.0; nx * ny];
        let mut reason = vec![Invalid::None; nx * ny];
        // Left: a dark 4×4 block surrounded by θ = 5.8° (θ_max 6°). Right: a dark
        // block on flat ground.
        for y in 4..12 {
            for x in 2..12 {
                theta[y * nx + x] = 5.8;
            }
        }
        for y in 6..10 {
            for x in 4..8 {
                theta[y * nx + x] = f64::NAN;
                reason[y * nx + x] = Invalid::Dark;
            }
            for x in 26..30 {
                theta[y * nx + x] = f64::NAN;
                reason[y * nx + x] = Invalid::Dark;
            }
        }
        reason[nx + 35] = Invalid::OutOfRange;
        theta[nx + 35] = f64::NAN;
        let m = over_range(
            &Grid::from_vec(nx, ny, 1.0, theta).unwrap(),
            &Grid::from_vec(nx, ny, 1.0, reason).unwrap(),
            6.0,
        );
        assert!(m[7 * nx + 5] && m[nx + 35]);
        assert!(!m[7 * nx + 27]);
        assert_eq!(m.iter().filter(|b| **b).count(), 17);
    }
}
