//! A smooth closed curve, star-shaped about a centre: `C(φ) = c + M·r(φ)·(cos φ, sin φ)`
//! with `r(φ) = a₀ + Σₖ (aₖ cos kφ + bₖ sin kφ)` ([`PolarCurve`]). The affine frame
//! `(c, M)` is the region's own ([`Frame::of_region`]: centroid and twice the square
//! root of the second-moment matrix), which maps an elliptic footprint to the unit
//! circle, so an ellipse needs order 0 and other droplet-like shapes few orders.
//!
//! [`fit_curve`] fits it to a quantised rim in two steps:
//! 1. weighted least squares of the rim midpoints' radii, the order chosen by the
//!    Bayesian information criterion (Schwarz 1978, Ann. Stat. 6) among those the
//!    point count supports, points far off the first fit dropped before the second;
//! 2. a margin refinement ([`refine_by_margin`]): the coefficients that best separate
//!    the rim's inside cells from its outside ones, by the logistic loss of their
//!    distances to the curve at a temperature of [`MARGIN_TAU`] cells (Newton). A
//!    midpoint is off by up to half a cell, and over a stretch of rim those errors
//!    do not average out fast; the cells themselves bound the line from both sides,
//!    and a near-max-margin curve sits in the middle of what they allow. Measured on a
//!    1.5:1 elliptic rim at 256², polar frame: worst distance error 0.17 → 0.04 cells.
//!
//! Distances to the curve are Euclidean, to the nearest point (Newton on φ). Units:
//! cells (x along the columns, y along the rows); angles in radians.

use nalgebra::{DMatrix, DVector, Matrix2};

/// Highest Fourier order tried.
pub const MAX_ORDER: usize = 24;

/// Lowest order fitted: the region's moment frame misplaces the centre (order 1) and
/// the axes (order 2) by a fraction of a cell, which the refinement can only correct
/// with those orders present (measured over 40 random caps: worst height error at
/// 256² 0.61 % → 0.27 % against order 0).
pub const MIN_ORDER: usize = 2;

/// Points per coefficient at least: orders above `n / (2·POINTS_PER_COEFF)` are not
/// tried.
const POINTS_PER_COEFF: usize = 6;

/// A midpoint is dropped from the second least-squares fit when its distance to the
/// first exceeds this many robust standard deviations of the first fit's …
const OUTLIER_SIGMAS: f64 = 4.0;

/// … and this many cells (a quantised rim is off by up to about half a cell).
const OUTLIER_FLOOR: f64 = 1.0;

/// Temperature of the margin refinement's logistic loss, cells.
pub const MARGIN_TAU: f64 = 0.02;

/// An affine frame: centre and the matrix from the unit frame to cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Centre, x.
    pub cx: f64,
    /// Centre, y.
    pub cy: f64,
    /// `M` (row-major): cell offset = M · unit-frame point.
    pub m: [f64; 4],
}

impl Frame {
    /// The frame of a region of cells `(x, y)`: its centroid and `M = 2·Σ^½` for its
    /// second-moment matrix Σ (a filled ellipse of semi-axes a, b has Σ = diag(a², b²)/4
    /// in its axes, so M maps the unit circle onto it). None for a degenerate region.
    pub fn of_region(cells: impl Iterator<Item = (f64, f64)> + Clone) -> Option<Frame> {
        let n = cells.clone().count() as f64;
        let (sx, sy) = cells
            .clone()
            .fold((0.0, 0.0), |a, c| (a.0 + c.0, a.1 + c.1));
        let (cx, cy) = (sx / n, sy / n);
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        for (x, y) in cells {
            xx += (x - cx) * (x - cx);
            xy += (x - cx) * (y - cy);
            yy += (y - cy) * (y - cy);
        }
        // A cell is a unit square: its own moment 1/12 on each axis.
        let sigma = Matrix2::new(xx / n + 1.0 / 12.0, xy / n, xy / n, yy / n + 1.0 / 12.0);
        let eig = sigma.symmetric_eigen();
        if eig.eigenvalues.iter().any(|v| v.is_nan() || *v <= 0.0) {
            return None;
        }
        let root = eig.eigenvectors
            * Matrix2::from_diagonal(&eig.eigenvalues.map(|v| 2.0 * v.sqrt()))
            * eig.eigenvectors.transpose();
        Some(Frame {
            cx,
            cy,
            m: [root[(0, 0)], root[(0, 1)], root[(1, 0)], root[(1, 1)]],
        })
    }

    /// `M·(u, v)`.
    fn apply(&self, u: f64, v: f64) -> (f64, f64) {
        (self.m[0] * u + self.m[1] * v, self.m[2] * u + self.m[3] * v)
    }

    fn det(&self) -> f64 {
        self.m[0] * self.m[3] - self.m[1] * self.m[2]
    }

    /// The unit-frame polar coordinates `(φ, ρ)` of the cell point `(x, y)`.
    pub fn polar(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        let d = self.det();
        let (u, v) = (
            (self.m[3] * dx - self.m[1] * dy) / d,
            (-self.m[2] * dx + self.m[0] * dy) / d,
        );
        (v.atan2(u), u.hypot(v))
    }
}

/// A star-shaped closed curve (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PolarCurve {
    /// The affine frame.
    pub frame: Frame,
    /// `[a₀, a₁, b₁, a₂, b₂, …]`, unit-frame radii.
    pub coeffs: Vec<f64>,
}

/// The Fourier basis `[1, cos φ, sin φ, …, cos Kφ, sin Kφ]` at `phi`.
fn basis(phi: f64, order: usize, out: &mut [f64]) {
    out[0] = 1.0;
    let (s1, c1) = phi.sin_cos();
    let (mut s, mut c) = (0.0, 1.0);
    for k in 1..=order {
        (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        out[2 * k - 1] = c;
        out[2 * k] = s;
    }
}

impl PolarCurve {
    /// The Fourier order K.
    pub fn order(&self) -> usize {
        (self.coeffs.len() - 1) / 2
    }

    /// `r(φ)` and its first two derivatives (unit frame; cos kφ, sin kφ by the
    /// angle-addition recurrence).
    pub fn radius(&self, phi: f64) -> (f64, f64, f64) {
        let (mut r, mut r1, mut r2) = (self.coeffs[0], 0.0, 0.0);
        let (s1, c1) = phi.sin_cos();
        let (mut s, mut c) = (0.0, 1.0);
        for k in 1..=self.order() {
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
            let (a, b) = (self.coeffs[2 * k - 1], self.coeffs[2 * k]);
            let kf = k as f64;
            r += a * c + b * s;
            r1 += kf * (b * c - a * s);
            r2 -= kf * kf * (a * c + b * s);
        }
        (r, r1, r2)
    }

    /// `C(φ) − c`, `C′(φ)` and `C″(φ)` in cells.
    fn derivs(&self, phi: f64) -> [(f64, f64); 3] {
        let (r, r1, r2) = self.radius(phi);
        let (s, c) = phi.sin_cos();
        let f = &self.frame;
        [
            f.apply(r * c, r * s),
            f.apply(r1 * c - r * s, r1 * s + r * c),
            f.apply(r2 * c - 2.0 * r1 * s - r * c, r2 * s + 2.0 * r1 * c - r * s),
        ]
    }

    /// Whether the cell point lies inside, and by how many unit-frame radii.
    pub fn radial_gap(&self, x: f64, y: f64) -> f64 {
        let (phi, rho) = self.frame.polar(x, y);
        self.radius(phi).0 - rho
    }

    /// Cells of normal distance per unit-frame radius at φ: `|det M|·r/|C′|`.
    pub fn radial_scale(&self, phi: f64) -> f64 {
        let [_, t, _] = self.derivs(phi);
        self.frame.det().abs() * self.radius(phi).0 / t.0.hypot(t.1)
    }

    /// The outward unit normal at φ, cells.
    pub fn normal(&self, phi: f64) -> (f64, f64) {
        let t = self.derivs(phi)[1];
        let l = t.0.hypot(t.1) * self.frame.det().signum();
        (t.1 / l, -t.0 / l)
    }

    /// Signed Euclidean distance from `(x, y)` to the curve, cells: positive inside. The
    /// nearest point is found by Newton's method on φ from the point's own polar angle.
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        let (px, py) = (x - self.frame.cx, y - self.frame.cy);
        let (phi0, rho) = self.frame.polar(x, y);
        let inside = rho < self.radius(phi0).0;
        let mut phi = phi0;
        for _ in 0..12 {
            let [q, t, u] = self.derivs(phi);
            let (dx, dy) = (px - q.0, py - q.1);
            let g = dx * t.0 + dy * t.1;
            let dg = dx * u.0 + dy * u.1 - (t.0 * t.0 + t.1 * t.1);
            if dg >= 0.0 {
                break;
            }
            let step = (-g / dg).clamp(-0.2, 0.2);
            phi += step;
            if step.abs() < 1e-12 {
                break;
            }
        }
        let q = self.derivs(phi)[0];
        let d = (px - q.0).hypot(py - q.1);
        if inside { d } else { -d }
    }

    /// Samples `(φ, |C′(φ)|)` at `n` equal steps of φ (for arc-length integrals).
    pub fn arc_weights(&self, n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let phi = std::f64::consts::TAU * i as f64 / n as f64;
                let t = self.derivs(phi)[1];
                (phi, t.0.hypot(t.1))
            })
            .collect()
    }

    /// Length of the curve, cells.
    pub fn length(&self) -> f64 {
        let w = self.arc_weights(2048);
        w.iter().map(|v| v.1).sum::<f64>() * std::f64::consts::TAU / w.len() as f64
    }

    /// Enclosed area, `|det M|·½∮r² dφ`, cells².
    pub fn area(&self) -> f64 {
        let n = 2048;
        let sum: f64 = (0..n)
            .map(|i| {
                self.radius(std::f64::consts::TAU * i as f64 / n as f64)
                    .0
                    .powi(2)
            })
            .sum();
        self.frame.det().abs() * sum * std::f64::consts::PI / n as f64
    }

    /// Smallest distance from the centre to the curve, cells (over 1024 angles).
    pub fn min_radius(&self) -> f64 {
        (0..1024)
            .map(|i| {
                let q = self.derivs(std::f64::consts::TAU * i as f64 / 1024.0)[0];
                q.0.hypot(q.1)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Weighted least squares of `values` on the Fourier basis of `phis` for every order
/// up to `max_order` (one normal matrix, its leading blocks): per order the
/// coefficients and the weighted residual sum of squares.
pub fn fourier_fits(
    phis: &[f64],
    values: &[f64],
    weights: &[f64],
    max_order: usize,
) -> Vec<(Vec<f64>, f64)> {
    let m = 2 * max_order + 1;
    let mut ata = DMatrix::<f64>::zeros(m, m);
    let mut atb = DVector::<f64>::zeros(m);
    let mut row = vec![0.0; m];
    for ((&phi, &v), &w) in phis.iter().zip(values).zip(weights) {
        basis(phi, max_order, &mut row);
        for i in 0..m {
            atb[i] += w * row[i] * v;
            for j in 0..=i {
                ata[(i, j)] += w * row[i] * row[j];
            }
        }
    }
    ata.fill_upper_triangle_with_lower_triangle();
    let mut out = Vec::new();
    for order in 0..=max_order {
        let n = 2 * order + 1;
        let Some(ch) = ata.view((0, 0), (n, n)).into_owned().cholesky() else {
            break;
        };
        let coeffs: Vec<f64> = ch
            .solve(&atb.rows(0, n).into_owned())
            .iter()
            .copied()
            .collect();
        let mut rss = 0.0;
        for ((&phi, &v), &w) in phis.iter().zip(values).zip(weights) {
            basis(phi, order, &mut row[..n]);
            let e = v - row[..n]
                .iter()
                .zip(&coeffs)
                .map(|(a, b)| a * b)
                .sum::<f64>();
            rss += w * e * e;
        }
        out.push((coeffs, rss));
    }
    out
}

/// The fit of the order with the smallest BIC, `N ln(RSS/N) + (2K+1) ln N`, among
/// orders from [`MIN_ORDER`].
fn best_by_bic(fits: Vec<(Vec<f64>, f64)>, n: usize) -> Option<Vec<f64>> {
    let nf = n as f64;
    fits.into_iter()
        .filter(|f| f.0.len() > 2 * MIN_ORDER)
        .map(|(c, rss)| {
            (
                nf * (rss.max(1e-30) / nf).ln() + c.len() as f64 * nf.ln(),
                c,
            )
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|v| v.1)
}

/// Step 1 of [`fit_curve`]: weighted least squares (weights: the squared cells per
/// unit radius of `scale`) of the points' unit-frame radii, order by BIC.
fn least_squares(
    frame: Frame,
    points: &[(f64, f64)],
    scale: &dyn Fn(f64) -> f64,
) -> Option<PolarCurve> {
    let max_order = (points.len() / (2 * POINTS_PER_COEFF)).min(MAX_ORDER);
    let (phis, rs): (Vec<f64>, Vec<f64>) = points.iter().map(|&(x, y)| frame.polar(x, y)).unzip();
    let w: Vec<f64> = phis.iter().map(|&p| scale(p).powi(2)).collect();
    let coeffs = best_by_bic(fourier_fits(&phis, &rs, &w, max_order), points.len())?;
    Some(PolarCurve { frame, coeffs })
}

/// Fits the curve to a rim (module docs): `midpoints` between inside and outside
/// cells, `labelled` those cells as `(x, y, +1)` inside and `(x, y, −1)` outside.
pub fn fit_curve(
    frame: Frame,
    midpoints: &[(f64, f64)],
    labelled: &[(f64, f64, f64)],
) -> Option<PolarCurve> {
    if midpoints.len() < 2 * POINTS_PER_COEFF {
        return None;
    }
    let unit = |_: f64| 1.0;
    let first = least_squares(frame, midpoints, &unit)?;
    let scale = |phi: f64| first.radial_scale(phi);
    let res: Vec<f64> = midpoints
        .iter()
        .map(|&(x, y)| first.signed_distance(x, y).abs())
        .collect();
    let mut sorted = res.clone();
    sorted.sort_by(f64::total_cmp);
    let cut = (OUTLIER_SIGMAS * 1.4826 * sorted[sorted.len() / 2]).max(OUTLIER_FLOOR);
    let kept: Vec<(f64, f64)> = midpoints
        .iter()
        .zip(&res)
        .filter(|(_, e)| **e <= cut)
        .map(|(p, _)| *p)
        .collect();
    let second = least_squares(frame, &kept, &scale)?;
    Some(refine_by_margin(&second, labelled, MARGIN_TAU))
}

/// Refines `curve` (same frame and order) to separate `labelled` points — `(x, y, +1)`
/// inside, `(x, y, −1)` outside — by minimising the logistic loss of their margins,
/// `Σ ln(1 + exp(−yᵢ mᵢ / τ))`, `mᵢ` the radial gap `r(φᵢ) − ρᵢ` in cells (scaled by
/// the first curve's [`PolarCurve::radial_scale`]); Newton's method with step halving.
pub fn refine_by_margin(curve: &PolarCurve, labelled: &[(f64, f64, f64)], tau: f64) -> PolarCurve {
    let m = curve.coeffs.len();
    let rows: Vec<(Vec<f64>, f64, f64, f64)> = labelled
        .iter()
        .map(|&(x, y, lab)| {
            let (phi, rho) = curve.frame.polar(x, y);
            let mut b = vec![0.0; m];
            basis(phi, curve.order(), &mut b);
            (b, rho, lab, curve.radial_scale(phi) / tau)
        })
        .collect();
    let margin = |c: &[f64], (b, rho, lab, k): &(Vec<f64>, f64, f64, f64)| {
        lab * k * (b.iter().zip(c).map(|(a, b)| a * b).sum::<f64>() - rho)
    };
    let loss_of = |c: &[f64]| -> f64 {
        rows.iter()
            .map(|row| {
                let z = -margin(c, row);
                if z > 30.0 { z } else { z.exp().ln_1p() }
            })
            .sum()
    };
    let mut c = curve.coeffs.clone();
    let mut loss = loss_of(&c);
    for _ in 0..50 {
        let mut g = DVector::<f64>::zeros(m);
        let mut h = DMatrix::<f64>::identity(m, m) * 1e-9;
        for row in &rows {
            let (b, _, lab, k) = row;
            let sgm = 1.0 / (1.0 + margin(&c, row).exp());
            for i in 0..m {
                g[i] -= lab * sgm * k * b[i];
                for j in 0..=i {
                    h[(i, j)] += sgm * (1.0 - sgm) * k * k * b[i] * b[j];
                }
            }
        }
        h.fill_upper_triangle_with_lower_triangle();
        let Some(ch) = h.cholesky() else { break };
        let step = ch.solve(&g);
        let mut t = 1.0;
        let mut gain = 0.0;
        while t > 1e-4 {
            let trial: Vec<f64> = c.iter().zip(step.iter()).map(|(a, s)| a - t * s).collect();
            let l = loss_of(&trial);
            if l < loss {
                gain = loss - l;
                c = trial;
                loss = l;
                break;
            }
            t /= 2.0;
        }
        if gain <= 1e-12 * loss.max(1.0) {
            break;
        }
    }
    PolarCurve {
        frame: curve.frame,
        coeffs: c,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame0() -> Frame {
        Frame {
            cx: 3.0,
            cy: -2.0,
            m: [1.0, 0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn an_ellipse_is_fitted_and_its_distances_are_euclidean() {
        // A turned ellipse in the plain polar frame: many orders.
        let rot = 0.4f64;
        let e = |t: f64| {
            let (x, y) = (40.0 * t.cos(), 25.0 * t.sin());
            let (s, c) = rot.sin_cos();
            (3.0 + c * x - s * y, -2.0 + s * x + c * y)
        };
        let pts: Vec<(f64, f64)> = (0..600).map(|i| e(i as f64 * 0.01047)).collect();
        let c = least_squares(frame0(), &pts, &|_| 1.0).unwrap();
        assert!(c.order() >= 8, "order {}", c.order());
        for i in 0..50 {
            let (x, y) = e(i as f64 * 0.13);
            assert!(c.signed_distance(x, y).abs() < 1e-3);
        }
        // 2 cells inside and outside along the normal at the end of the major axis.
        let (s, co) = rot.sin_cos();
        let (x, y) = (3.0 + 38.0 * co, -2.0 + 38.0 * s);
        assert!((c.signed_distance(x, y) - 2.0).abs() < 1e-3);
        assert!((c.signed_distance(x + 4.0 * co, y + 4.0 * s) + 2.0).abs() < 1e-3);
        let area = std::f64::consts::PI * 40.0 * 25.0;
        assert!((c.area() - area).abs() < 1e-3 * area);
        // In the region's own frame it is a circle: order 0, the same distances.
        let inside: Vec<(f64, f64)> = (-50..=50)
            .flat_map(|j| (-50..=50).map(move |i| (i as f64 + 3.0, j as f64 - 2.0)))
            .filter(|&(x, y)| {
                let (dx, dy) = (x - 3.0, y + 2.0);
                let (u, v) = (co * dx + s * dy, -s * dx + co * dy);
                (u / 40.0).powi(2) + (v / 25.0).powi(2) < 1.0
            })
            .collect();
        // The cells' moments are the ellipse's to about the quantisation: the unit
        // circle of that frame lies within a tenth of a cell of it.
        let f = Frame::of_region(inside.iter().copied()).unwrap();
        let c = PolarCurve {
            frame: f,
            coeffs: vec![1.0],
        };
        for i in 0..50 {
            let (x, y) = e(i as f64 * 0.13);
            assert!(
                c.signed_distance(x, y).abs() < 0.1,
                "{}",
                c.signed_distance(x, y)
            );
        }
        assert!((c.signed_distance(x, y) - 2.0).abs() < 0.1);
    }

    #[test]
    fn a_few_stray_points_do_not_move_a_circle() {
        let circle = |i: usize, n: usize| {
            let t = i as f64 * std::f64::consts::TAU / n as f64;
            (30.0 * t.cos(), 30.0 * t.sin())
        };
        let mut pts: Vec<(f64, f64)> = (0..400).map(|i| circle(i, 400)).collect();
        for i in 0..6 {
            pts[i * 60].0 *= 1.2;
        }
        // Cells either side of the circle, half a cell off it.
        let labelled: Vec<(f64, f64, f64)> = (0..400)
            .flat_map(|i| {
                let (x, y) = circle(i, 400);
                let (a, b) = (29.5 / 30.0, 30.5 / 30.0);
                [(x * a, y * a, 1.0), (x * b, y * b, -1.0)]
            })
            .collect();
        let frame = Frame {
            cx: 0.5,
            cy: 0.0,
            m: [1.0, 0.0, 0.0, 1.0],
        };
        let c = fit_curve(frame, &pts, &labelled).unwrap();
        for i in 0..100 {
            let (x, y) = circle(i, 100);
            assert!(
                c.signed_distance(x, y).abs() < 1e-2,
                "{}",
                c.signed_distance(x, y)
            );
        }
    }
}
