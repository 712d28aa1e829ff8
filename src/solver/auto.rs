//! `auto`: the defect correction where the field is smooth, the plain second-order
//! march where it is not, decided per cell from a measured smoothness indicator.
//!
//! The defect correction ([`super::correct`]) assumes a smooth solution: its target
//! takes fourth-order central differences, which are meaningless across a kink, a
//! ridge, a terrace's edge or pixel-scale roughness, and there it moves the heights
//! *away* from the eikonal solution (6.6 % against fmm2's 4.4 % of the peak on a rough
//! field, BENCHMARKS.md). The indicator is the first march's own relative defect
//! |G₂ − G_c| / f²: its truncation error where the field is smooth (≤ 0.03 on the
//! paper's surface at 256²), O(1) where it is not. [`Auto`] corrects only the cells
//! under [`Params::gate`] that are at least two cells (the central stencil's reach)
//! from any cell over it ([`super::correct::rough_cells`]), and when more than
//! [`Params::max_rough_share`] of a problem is rough it skips the correction
//! altogether (the plain march, at a fifth of the time).
//!
//! Units as in [`super`]: heights µm, slopes tan α.

use super::correct::{
    DefectCorrected, Gate, central_slope_sq, discrete_slope_sq, rough_cells_except,
};
use super::fmm::{FastMarching, Stencil};
use super::{Cell, HeightSolver, Problem, Solution, SolverError};

/// The policy's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Where a cell counts as not smooth.
    pub gate: Gate,
    /// Share of rough unknown cells above which the problem is left to the march.
    pub max_rough_share: f64,
    /// Defect corrections where smooth.
    pub corrections: usize,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            gate: Gate {
                defect: 0.05,
                curvature: 0.05,
            },
            max_rough_share: 0.01,
            corrections: 2,
        }
    }
}

/// The per-cell choice between `fmm2dc2` and `fmm2` (module docs).
#[derive(Debug, Clone, Copy, Default)]
pub struct Auto {
    /// Settings.
    pub params: Params,
}

/// The share of a problem's unknown cells that the first march finds rough.
pub fn rough_share(p: &Problem, first: &[f64], gate: Gate) -> f64 {
    rough_share_except(p, first, gate, &[])
}

/// [`rough_share`], the cells marked in `skip` (given heights) not taken as rough.
fn rough_share_except(p: &Problem, first: &[f64], gate: Gate, skip: &[bool]) -> f64 {
    let lo = discrete_slope_sq(first, p, 2);
    let hi = central_slope_sq(first, p);
    let mut defect: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| a - b).collect();
    for (d, s) in defect.iter_mut().zip(skip) {
        if *s {
            *d = 0.0;
        }
    }
    let rough = rough_cells_except(&defect, first, p, gate, skip);
    let unknown = p.cells.iter().filter(|c| **c == Cell::Unknown).count();
    let n = rough
        .iter()
        .zip(p.cells)
        .filter(|(r, c)| **r && **c == Cell::Unknown)
        .count();
    n as f64 / unknown.max(1) as f64
}

impl HeightSolver for Auto {
    fn name(&self) -> String {
        "auto".into()
    }

    fn solve(&self, p: &Problem) -> Result<Solution, SolverError> {
        self.solve_with_heights(p, &[])
    }
}

impl Auto {
    /// [`HeightSolver::solve`] with some unknown cells' heights given
    /// (`(cell index, height µm)`, e.g. a contact line's band,
    /// [`super::contact`]), kept by both marches; the given cells do not count as
    /// rough (their stencils may reach across the edge they stand for).
    pub fn solve_with_heights(
        &self,
        p: &Problem,
        given: &[(usize, f64)],
    ) -> Result<Solution, SolverError> {
        let t0 = std::time::Instant::now();
        p.validate()?;
        let plain = FastMarching::new(2, Stencil::Four).solve_with_heights(p, given)?;
        let mut skip = vec![false; if given.is_empty() { 0 } else { p.cells.len() }];
        let n = skip.len();
        given
            .iter()
            .filter(|g| g.0 < n)
            .for_each(|g| skip[g.0] = true);
        let share = rough_share_except(p, &plain.height_um, self.params.gate, &skip);
        let mut sol = if share > self.params.max_rough_share {
            plain
        } else {
            DefectCorrected {
                base: 2,
                corrections: self.params.corrections,
                gate: Some(self.params.gate),
            }
            .solve_with_heights(p, given)?
        };
        sol.report.solver = format!("auto:{}", sol.report.solver);
        sol.report.elapsed = t0.elapsed();
        Ok(sol)
    }
}
