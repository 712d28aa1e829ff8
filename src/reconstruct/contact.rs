//! A feature's contact angle and contact line, as `summary.json` reports them.
//!
//! Where the feature's slope jumps at its rim (a droplet, a weld toe), the height stage
//! locates the contact line to a fraction of a pixel and solves from it
//! ([`crate::solver::contact`]); the contact angle is then α extrapolated to that line
//! and averaged along it ([`ContactAngleMethod::ContactLineFit`]). Where the rim pixels
//! mix the two sides (a θ field from central differences of sampled heights, an
//! area-averaged one), the line is still fitted and the angle extrapolated from the
//! pixels further in, but the heights are solved from the pixels as they are. Elsewhere (a slope
//! that falls to zero at the edge, a feature cut by the frame or touching another, a
//! rim that is not one closed curve star-shaped about the footprint's centroid) it is
//! the mean α of the feature's pixels next to the background
//! ([`ContactAngleMethod::RimMean`]), which on a contact line reads low by about one
//! pixel × dα/dr and, on images, by the rim pixels' mixed colours.
//!
//! Units: degrees, pixels of the frame, mm and mm².

use crate::grid::Grid;
use crate::reconstruct::regions::neighbours4;
use crate::solver::contact::{ContactLine, Rim};

/// A rim is a contact line only where its slope is at least this many times the dead
/// zone's: just above it, the dead zone has cut a foot that falls to zero (a low
/// bump whose largest slope is a few times the threshold looks like a jump relative to
/// that slope), which [`crate::reconstruct::feet`] corrects instead.
pub const LINE_OVER_FLAT: f64 = 3.0;

/// The inclination α (degrees) from which a rim is steep: [`LINE_OVER_FLAT`] times
/// the dead zone's α, for a dead zone of θ `dead_zone_theta_deg`. A feature whose
/// contact angle reaches it starts its heights at its rim pixels.
pub fn steep_rim_deg(dead_zone_theta_deg: f64) -> f64 {
    LINE_OVER_FLAT * dead_zone_theta_deg / 2.0
}

/// How a feature's contact angle was measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactAngleMethod {
    /// α extrapolated to the fitted contact line, mean along it.
    ContactLineFit,
    /// Mean α of the feature's pixels next to the background.
    RimMean,
}

/// The fitted contact line of a feature.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ContactLineSummary {
    /// Centre of the footprint's frame `[x, y]`, pixels of the frame.
    pub centre_px: [f64; 2],
    /// Area inside the line, mm².
    pub area_mm2: f64,
    /// Length of the line, mm.
    pub length_mm: f64,
    /// `sharp`: the rim pixels hold the slope up to the line, and the heights were
    /// solved from it; `mixed`: they read less (mixed or blurred pixels), so the angle
    /// is extrapolated from the pixels further in and the heights were solved from the
    /// pixels as they are.
    pub rim: Rim,
    /// Fourier order of the line's radius.
    pub order: usize,
    /// RMS distance of the rim midpoints from the line, pixels.
    pub rim_rms_px: f64,
    /// Smallest and largest contact angle along the line, degrees.
    pub contact_angle_range_deg: [f64; 2],
    /// Where the angle was read: from this many pixels inside the line (0; more
    /// where the rim pixels read low or off the interior's model: they mix the two
    /// sides of the line, as a camera that integrates over each pixel sees it),
    /// extrapolated to the line.
    pub angle_from_px: f64,
    /// Mean dα/dd along the line, degrees per pixel inside: what an error of the
    /// line's position moves the angle by.
    pub angle_gradient_deg_per_px: f64,
    /// Where the angle was read from further in because the rim pixels read off the
    /// interior (not low), the angle fitted from the line itself, degrees: the
    /// contact angle's U holds the difference (null otherwise).
    pub angle_at_rim_deg: Option<f64>,
}

/// A feature's contact angle, how it was measured and its line if one was fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactResult {
    /// Contact angle, degrees.
    pub angle_deg: f64,
    /// How.
    pub method: ContactAngleMethod,
    /// The line.
    pub line: Option<ContactLineSummary>,
}

/// The contact result of a feature solved on a patch whose top-left pixel is
/// `origin` (frame pixels), with `line` its fitted contact line if any and `rim_mean`
/// the mean α of its pixels next to the background (degrees).
pub fn contact_result(
    line: Option<&ContactLine>,
    rim_mean: f64,
    origin: [usize; 2],
    pixel_um: f64,
) -> ContactResult {
    let Some(l) = line else {
        return ContactResult {
            angle_deg: rim_mean,
            method: ContactAngleMethod::RimMean,
            line: None,
        };
    };
    let f = l.curve.frame;
    ContactResult {
        angle_deg: l.angle.mean_deg,
        method: ContactAngleMethod::ContactLineFit,
        line: Some(ContactLineSummary {
            centre_px: [origin[0] as f64 + f.cx, origin[1] as f64 + f.cy],
            area_mm2: l.curve.area() * pixel_um * pixel_um * 1e-6,
            length_mm: l.curve.length() * pixel_um * 1e-3,
            rim: l.rim,
            order: l.curve.order(),
            rim_rms_px: l.rms_cells,
            contact_angle_range_deg: [l.angle.min_deg, l.angle.max_deg],
            angle_from_px: l.angle.from_cells,
            angle_gradient_deg_per_px: l.angle.gradient_deg_per_cell,
            angle_at_rim_deg: l.angle.at_rim_deg,
        }),
    }
}

/// The mean α = θ/2 (degrees) of the valid pixels of `pix` (frame indices) with a
/// background 4-neighbour; 0 when there are none.
pub fn rim_mean_deg(theta_deg: &Grid<f64>, bg: &[bool], pix: &[usize]) -> f64 {
    let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
    let (mut sum, mut n) = (0.0, 0usize);
    for &k in pix {
        let t = theta_deg.data()[k];
        if t.is_finite() && neighbours4(k, nx, ny).any(|q| bg[q]) {
            sum += t / 2.0;
            n += 1;
        }
    }
    if n > 0 { sum / n as f64 } else { 0.0 }
}
