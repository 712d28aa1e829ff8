//! Analytic test surfaces for the solvers: the paper's trigonometric convex surface
//! (Eq. 8–10) sampled on an n×n grid over ±1.2 mm with R0 = 2 mm, as in the paper's
//! analytic verification.

use super::{Cell, Problem};

/// A sampled analytic case.
#[derive(Debug, Clone)]
pub struct Case {
    /// Grid size (n×n).
    pub n: usize,
    /// Spacing, µm.
    pub spacing_um: f64,
    /// tan α per cell.
    pub slope: Vec<f64>,
    /// Roles: reference where the slope is exactly 0 (outside the bump), else unknown.
    pub cells: Vec<Cell>,
    /// Exact height, µm.
    pub exact_um: Vec<f64>,
    /// Peak height α0·R0/π, µm.
    pub peak_um: f64,
}

/// Eq. (8) with α0 (degrees) and R0 = 2 mm on n×n samples over ±1.2 mm.
pub fn paper_trig(n: usize, alpha0_deg: f64) -> Case {
    let r0 = 2000.0;
    let half = 1200.0;
    let spacing = 2.0 * half / (n as f64 - 1.0);
    let a0 = alpha0_deg.to_radians();
    let mut slope = Vec::with_capacity(n * n);
    let mut exact = Vec::with_capacity(n * n);
    let mut cells = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (-half + i as f64 * spacing, -half + j as f64 * spacing);
            let rho = x.hypot(y);
            let ph = 2.0 * std::f64::consts::PI * rho / r0;
            if rho <= r0 / 2.0 {
                slope.push(a0 * ph.sin());
                exact.push(a0 * r0 / (2.0 * std::f64::consts::PI) * (ph.cos() + 1.0));
                cells.push(Cell::Unknown);
            } else {
                slope.push(0.0);
                exact.push(0.0);
                cells.push(Cell::Reference);
            }
        }
    }
    Case {
        n,
        spacing_um: spacing,
        slope,
        cells,
        exact_um: exact,
        peak_um: a0 * r0 / std::f64::consts::PI,
    }
}

impl Case {
    /// The eikonal problem of this case.
    pub fn problem(&self) -> Problem<'_> {
        Problem {
            nx: self.n,
            ny: self.n,
            spacing_um: self.spacing_um,
            slope: &self.slope,
            cells: &self.cells,
        }
    }

    /// Max and RMS |h − exact| over the grid, as fractions of the peak.
    pub fn errors(&self, h: &[f64]) -> (f64, f64) {
        let mut max: f64 = 0.0;
        let mut sq = 0.0;
        for (a, b) in h.iter().zip(&self.exact_um) {
            let e = if a.is_finite() {
                (a - b).abs()
            } else {
                f64::INFINITY
            };
            max = max.max(e);
            sq += e * e;
        }
        (
            max / self.peak_um,
            (sq / h.len() as f64).sqrt() / self.peak_um,
        )
    }
}
