//! The contact angle along a located contact line: α = atan(tan α) of the cells in a
//! band [`ANGLE_BAND_CELLS`] wide inside the curve (from the curve on a sharp rim, from
//! [`super::MIXED_FROM_CELLS`] inside on a mixed one), fitted by least squares as
//! `α(φ, d) = A(φ) + B(φ)·d` (A and B Fourier series in the curve's polar angle φ, `d`
//! the distance inside the curve in cells) and extrapolated to the line: `A(φ)` is the
//! contact angle there. Cells far off a first fit (rim pixels whose colour mixes the
//! two sides) are left out of the second. A cap's α grows about linearly towards its
//! rim, so the rim cells' own mean (up to a cell inside) reads low by about one cell ×
//! dα/dd; the fit has no such bias. The mean is taken along the line (by arc length).
//!
//! Units: degrees; distances in cells.

use super::curve::PolarCurve;
use crate::solver::Problem;
use nalgebra::{DMatrix, DVector};

/// Cells at most this far inside the curve enter the fit.
pub const ANGLE_BAND_CELLS: f64 = 4.0;

/// Highest Fourier order of A(φ).
const MAX_ORDER_A: usize = 6;

/// Highest Fourier order of B(φ).
const MAX_ORDER_B: usize = 2;

/// A cell leaves the second fit when its residual exceeds this many robust standard
/// deviations of the first fit's …
const OUTLIER_SIGMAS: f64 = 4.0;

/// … and this many degrees.
const OUTLIER_FLOOR_DEG: f64 = 0.01;

/// The contact angle along a line.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactAngle {
    /// Mean along the line (by arc length), degrees.
    pub mean_deg: f64,
    /// Smallest along the line, degrees.
    pub min_deg: f64,
    /// Largest along the line, degrees.
    pub max_deg: f64,
    /// Cells fitted.
    pub cells: usize,
    /// Mean dα/dd along the line, degrees per cell inside (B of the model): what an
    /// error of the line's position moves the extrapolated angle by.
    pub gradient_deg_per_cell: f64,
    /// The band's inner start, cells inside the line (0, or
    /// [`super::MIXED_FROM_CELLS`] where the rim cells read low or off the model).
    pub from_cells: f64,
    /// Median of the rim cells' (up to a cell inside the line) α less the model's,
    /// degrees, on a band starting inside (`from_cells` > 0); 0 otherwise. Rim cells
    /// that see the surface point-wise read the model to the noise; pixels that mix
    /// the two sides of the line read off it.
    pub rim_residual_deg: f64,
    /// RMS residual of the fitted cells, degrees.
    pub rms_deg: f64,
    /// Where this angle was read from further in because the rim cells read off the
    /// interior's model (not low), the mean angle fitted from the line itself,
    /// degrees: which of the two is right is not known.
    pub at_rim_deg: Option<f64>,
}

/// `[1, cos φ, sin φ, …]` up to `order`, appended to `row`.
fn push_basis(row: &mut Vec<f64>, phi: f64, order: usize, scale: f64) {
    row.push(scale);
    for k in 1..=order {
        let (s, c) = (k as f64 * phi).sin_cos();
        row.push(scale * c);
        row.push(scale * s);
    }
}

/// Fits the contact angle of the component `comp` of `p` along `curve` (module docs)
/// over its cells between `from` and `from + ANGLE_BAND_CELLS` cells inside the curve;
/// None with too few cells for the model.
pub fn fit_contact_angle(
    p: &Problem,
    comp: &[usize],
    curve: &PolarCurve,
    from: f64,
) -> Option<ContactAngle> {
    let nx = p.nx;
    let mut samples = Vec::new();
    for &k in comp {
        let (x, y) = ((k % nx) as f64, (k / nx) as f64);
        let phi = curve.frame.polar(x, y).0;
        // Cheap radial test first: only cells near the curve need the distance.
        if curve.radial_gap(x, y) * curve.radial_scale(phi) > 2.0 * (from + ANGLE_BAND_CELLS) {
            continue;
        }
        let d = curve.signed_distance(x, y);
        if d > from && d <= from + ANGLE_BAND_CELLS {
            samples.push((phi, d, p.slope[k].atan().to_degrees()));
        }
    }
    let ka = MAX_ORDER_A.min(samples.len() / 40);
    let kb = MAX_ORDER_B.min(ka);
    let first = least_squares(&samples, ka, kb)?;
    // Cells far off the first fit (mixed or misread rim pixels) leave the second.
    let res: Vec<f64> = samples
        .iter()
        .map(|&(phi, d, a)| (a - model(&first, phi, d, ka, kb)).abs())
        .collect();
    let mut sorted = res.clone();
    sorted.sort_by(f64::total_cmp);
    let cut = (OUTLIER_SIGMAS * 1.4826 * sorted[sorted.len() / 2]).max(OUTLIER_FLOOR_DEG);
    let kept: Vec<(f64, f64, f64)> = samples
        .iter()
        .zip(&res)
        .filter(|(_, e)| **e <= cut)
        .map(|(s, _)| *s)
        .collect();
    let c = least_squares(&kept, ka, kb)?;
    let fitted = |phi: f64, d: f64| model(&c, phi, d, ka, kb);
    let rms_deg = (kept
        .iter()
        .map(|&(phi, d, a)| (a - fitted(phi, d)).powi(2))
        .sum::<f64>()
        / kept.len() as f64)
        .sqrt();
    let rim_residual_deg = if from > 0.0 {
        rim_median_residual(p, comp, curve, &fitted)
    } else {
        0.0
    };
    let at = |phi: f64| model(&c, phi, 0.0, ka, kb);
    let w = curve.arc_weights(720);
    let (mut num, mut den, mut grad) = (0.0, 0.0, 0.0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(phi, len) in &w {
        let a = at(phi);
        num += a * len;
        den += len;
        grad += (model(&c, phi, 1.0, ka, kb) - a) * len;
        lo = lo.min(a);
        hi = hi.max(a);
    }
    Some(ContactAngle {
        mean_deg: num / den,
        min_deg: lo,
        max_deg: hi,
        cells: kept.len(),
        gradient_deg_per_cell: grad / den,
        from_cells: from,
        rim_residual_deg,
        rms_deg,
        at_rim_deg: None,
    })
}

/// The median of `α − fitted(φ, d)` over the cells of `comp` within a cell inside
/// `curve` (0 where none).
fn rim_median_residual(
    p: &Problem,
    comp: &[usize],
    curve: &PolarCurve,
    fitted: &dyn Fn(f64, f64) -> f64,
) -> f64 {
    let nx = p.nx;
    let mut res = Vec::new();
    for &k in comp {
        let (x, y) = ((k % nx) as f64, (k / nx) as f64);
        let phi = curve.frame.polar(x, y).0;
        if curve.radial_gap(x, y) * curve.radial_scale(phi) > 2.0 {
            continue;
        }
        let d = curve.signed_distance(x, y);
        if d > 0.0 && d <= 1.0 {
            res.push(p.slope[k].atan().to_degrees() - fitted(phi, d));
        }
    }
    if res.is_empty() {
        return 0.0;
    }
    res.sort_by(f64::total_cmp);
    res[res.len() / 2]
}

/// The model's row at (φ, d): A's basis, then B's times d.
fn row_of(phi: f64, d: f64, ka: usize, kb: usize) -> Vec<f64> {
    let mut row = Vec::with_capacity(2 * (ka + kb) + 2);
    push_basis(&mut row, phi, ka, 1.0);
    push_basis(&mut row, phi, kb, d);
    row
}

/// α of the model with coefficients `c` at (φ, d).
fn model(c: &[f64], phi: f64, d: f64, ka: usize, kb: usize) -> f64 {
    row_of(phi, d, ka, kb)
        .iter()
        .zip(c)
        .map(|(a, b)| a * b)
        .sum()
}

/// Least squares of `(φ, d, α)` samples on the model; None with fewer than four samples
/// per coefficient or a singular system.
fn least_squares(samples: &[(f64, f64, f64)], ka: usize, kb: usize) -> Option<Vec<f64>> {
    let m = 2 * (ka + kb) + 2;
    if samples.len() < 4 * m {
        return None;
    }
    let mut ata = DMatrix::<f64>::zeros(m, m);
    let mut atb = DVector::<f64>::zeros(m);
    for &(phi, d, a) in samples {
        let row = row_of(phi, d, ka, kb);
        for i in 0..m {
            atb[i] += row[i] * a;
            for j in 0..=i {
                ata[(i, j)] += row[i] * row[j];
            }
        }
    }
    ata.fill_upper_triangle_with_lower_triangle();
    Some(ata.cholesky()?.solve(&atb).iter().copied().collect())
}
