//! Where one image cannot decide the surface.
//!
//! Eq. (5) gives only the slope magnitude. Where the slope vanishes inside a feature —
//! a pit, a saddle, an enclosed flat, a second summit — the surface may turn either
//! way, and many surfaces share the measured |∇h|; the eikonal solver returns one of
//! them, the viscosity solution, which makes every such place as high as its
//! surroundings allow (Lions 1982, "Generalized solutions of Hamilton–Jacobi
//! equations"; the heights are unique once they are given at these *singular* points:
//! Bruss 1982, Prados & Faugeras 2005). [`analyse`] finds them and measures what they
//! decide:
//!
//! * singular cells: unknown cells whose slope is below the flat threshold, or at most
//!   half of its largest 8-neighbour's: where the slope grows about linearly from a
//!   zero, every cell within about 1.4 cells of it (a blob round a point, a band along
//!   a crest, so one region each);
//! * their 8-connected regions, leaving out those next to a reference cell (the
//!   feature's own rim, a plateau, a pinned height);
//! * the region holding the feature's highest solved point is its summit, as the
//!   polarity says; every other region is a choice the image cannot make;
//! * the **ambiguous area**: the cells whose height changes by more than
//!   [`TOLERANCE_SHARE`] of the feature's peak when those regions are pinned at the
//!   base height instead (the other extreme: a pit down to the substrate).
//!
//! Units: cell indices of the feature's problem patch; heights µm.

use crate::grid::neighbours8;
use crate::solver::{Cell, Problem, SolverError};

/// Solves a variant of the feature's problem the way the feature was solved.
pub type Solve<'a> = dyn Fn(&Problem) -> Result<Vec<f64>, SolverError> + 'a;

/// Height change, as a share of the feature's peak, above which a cell depends on a
/// singular region's choice.
pub const TOLERANCE_SHARE: f64 = 0.01;

/// What a feature's singular regions decide.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ambiguity {
    /// Singular regions other than the summit.
    pub regions: usize,
    /// Cells (of the patch) whose height depends on them.
    pub cells: Vec<usize>,
}

/// The singular cells of a problem (module docs), pinned cells aside.
fn singular(p: &Problem, flat_slope: f64, pinned: &[bool]) -> Vec<bool> {
    (0..p.cells.len())
        .map(|k| {
            if p.cells[k] != Cell::Unknown || pinned[k] {
                return false;
            }
            let s = p.slope[k];
            if s <= flat_slope {
                return true;
            }
            let max_nb = neighbours8(k, p.nx, p.ny)
                .filter(|&q| p.cells[q] == Cell::Unknown)
                .map(|q| p.slope[q])
                .fold(0.0f64, f64::max);
            2.0 * s <= max_nb
        })
        .collect()
}

/// The 8-connected regions of singular cells that touch no reference or pinned cell.
fn interior_regions(p: &Problem, sing: &[bool], pinned: &[bool]) -> Vec<Vec<usize>> {
    let mut seen = vec![false; sing.len()];
    let mut out = Vec::new();
    for s in 0..sing.len() {
        if !sing[s] || seen[s] {
            continue;
        }
        seen[s] = true;
        let (mut region, mut i, mut at_reference) = (vec![s], 0, false);
        while i < region.len() {
            let k = region[i];
            i += 1;
            for q in neighbours8(k, p.nx, p.ny) {
                at_reference |= p.cells[q] == Cell::Reference || pinned[q];
                if sing[q] && !seen[q] {
                    seen[q] = true;
                    region.push(q);
                }
            }
        }
        if !at_reference {
            out.push(region);
        }
    }
    out
}

/// Finds the singular regions of a solved feature and the cells their choice decides
/// (module docs); `height` is the (bump) solution of `p` by `solve`, `flat_slope` the
/// flat threshold as tan α, `pinned` the cells held at a known height. Costs one more
/// solve when there is a choice.
pub fn analyse(
    p: &Problem,
    height: &[f64],
    flat_slope: f64,
    pinned: &[bool],
    solve: &Solve,
) -> Result<Ambiguity, SolverError> {
    let sing = singular(p, flat_slope, pinned);
    let mut regions = interior_regions(p, &sing, pinned);
    let top = |r: &Vec<usize>| {
        r.iter()
            .map(|&k| height[k])
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max)
    };
    regions.sort_by(|a, b| top(b).total_cmp(&top(a)));
    if regions.len() < 2 {
        return Ok(Ambiguity::default());
    }
    let mut cells = p.cells.to_vec();
    for r in &regions[1..] {
        for &k in r {
            cells[k] = Cell::Reference;
        }
    }
    let alt = solve(&Problem {
        cells: &cells,
        ..p.clone()
    })?;
    let peak = height
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let tol = TOLERANCE_SHARE * peak;
    let changed = (0..cells.len())
        .filter(|&k| p.cells[k] == Cell::Unknown)
        .filter(|&k| {
            let (a, b) = (alt[k], height[k]);
            a.is_finite() && b.is_finite() && (a - b).abs() > tol
        })
        .collect();
    Ok(Ambiguity {
        regions: regions.len() - 1,
        cells: changed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::by_name;

    /// Slope field of h on an n×n grid of unit spacing inside radius `r`, reference
    /// outside.
    fn field(n: usize, r: f64, h: impl Fn(f64, f64) -> f64) -> (Vec<f64>, Vec<Cell>) {
        let c = (n as f64 - 1.0) / 2.0;
        let mut slope = vec![0.0; n * n];
        let mut cells = vec![Cell::Reference; n * n];
        for k in 0..n * n {
            let (x, y) = ((k % n) as f64 - c, (k / n) as f64 - c);
            if x.hypot(y) < r {
                let d = 1e-4;
                let gx = (h(x + d, y) - h(x - d, y)) / (2.0 * d);
                let gy = (h(x, y + d) - h(x, y - d)) / (2.0 * d);
                slope[k] = gx.hypot(gy);
                cells[k] = Cell::Unknown;
            }
        }
        (slope, cells)
    }

    fn run(n: usize, slope: &[f64], cells: &[Cell]) -> Ambiguity {
        let solver = by_name("fmm2").unwrap();
        let p = Problem {
            nx: n,
            ny: n,
            spacing_um: 1.0,
            slope,
            cells,
        };
        let h = solver.solve(&p).unwrap().height_um;
        let solve = |q: &Problem| Ok(solver.solve(q)?.height_um);
        analyse(&p, &h, 1e-9, &vec![false; n * n], &solve).unwrap()
    }

    #[test]
    fn a_single_bump_is_unambiguous_and_a_crater_is_not() {
        let n = 81;
        let bump = |x: f64, y: f64| 0.02 * (1.0 + (std::f64::consts::PI * x.hypot(y) / 38.0).cos());
        let (s, c) = field(n, 38.0, bump);
        assert_eq!(run(n, &s, &c), Ambiguity::default());
        // A crater: a rim ring at ρ = 20 around a pit at the centre.
        let crater = |x: f64, y: f64| {
            let r = x.hypot(y);
            0.4 * (1.0 - ((r - 20.0) / 18.0).powi(2)).max(0.0).powi(2)
        };
        let (s, c) = field(n, 38.0, crater);
        let a = run(n, &s, &c);
        assert_eq!(a.regions, 1, "the pit");
        // The eikonal answer fills the pit; the cells inside the rim depend on it.
        let inside = (0..n * n)
            .filter(|&k| {
                let (x, y) = ((k % n) as f64 - 40.0, (k / n) as f64 - 40.0);
                x.hypot(y) < 15.0
            })
            .count();
        assert!(
            a.cells.len() as f64 > 0.5 * inside as f64,
            "{} of {inside}",
            a.cells.len()
        );
    }

    #[test]
    fn a_pinned_pit_is_no_longer_ambiguous() {
        let n = 81;
        let crater = |x: f64, y: f64| {
            let r = x.hypot(y);
            0.4 * (1.0 - ((r - 20.0) / 18.0).powi(2)).max(0.0).powi(2)
        };
        let (s, mut c) = field(n, 38.0, crater);
        c[40 * n + 40] = Cell::Reference;
        assert_eq!(run(n, &s, &c).regions, 0);
    }
}
