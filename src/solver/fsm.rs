//! First-order fast sweeping for |∇h| = f (Zhao 2005, "A fast sweeping method for
//! eikonal equations", Math. Comp. 74): Gauss–Seidel updates with the Godunov upwind
//! scheme in the four alternating orderings, repeated until the largest change in a
//! full round falls below `tolerance_um`.

use super::{Cell, HeightSolver, Problem, Solution, SolveReport, SolverError, Termination};
use std::time::Instant;

/// Fast sweeping settings.
#[derive(Debug, Clone, Copy)]
pub struct FastSweeping {
    /// Stop when a round of four sweeps changes no height by more than this, µm.
    pub tolerance_um: f64,
    /// Most rounds of four sweeps.
    pub max_rounds: usize,
}

impl Default for FastSweeping {
    fn default() -> Self {
        Self {
            tolerance_um: 1e-9,
            max_rounds: 200,
        }
    }
}

impl HeightSolver for FastSweeping {
    fn name(&self) -> String {
        "fsm1".into()
    }

    fn solve(&self, p: &Problem) -> Result<Solution, SolverError> {
        p.validate()?;
        let t0 = Instant::now();
        let (nx, ny, s) = (p.nx, p.ny, p.spacing_um);
        let mut u: Vec<f64> = p
            .cells
            .iter()
            .map(|c| {
                if *c == Cell::Reference {
                    0.0
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let at = |u: &[f64], x: isize, y: isize| -> f64 {
            if x < 0 || y < 0 || x >= nx as isize || y >= ny as isize {
                return f64::INFINITY;
            }
            let k = y as usize * nx + x as usize;
            if p.cells[k] == Cell::Outside {
                f64::INFINITY
            } else {
                u[k]
            }
        };
        let mut rounds = 0;
        let mut change = f64::INFINITY;
        while rounds < self.max_rounds && change > self.tolerance_um {
            change = 0.0;
            for (rx, ry) in [(false, false), (true, false), (true, true), (false, true)] {
                for jj in 0..ny {
                    let j = if ry { ny - 1 - jj } else { jj };
                    for ii in 0..nx {
                        let i = if rx { nx - 1 - ii } else { ii };
                        let k = j * nx + i;
                        if p.cells[k] != Cell::Unknown {
                            continue;
                        }
                        let (x, y) = (i as isize, j as isize);
                        let a = at(&u, x - 1, y).min(at(&u, x + 1, y));
                        let b = at(&u, x, y - 1).min(at(&u, x, y + 1));
                        let r = s * p.slope[k];
                        let cand = if !a.is_finite() && !b.is_finite() {
                            f64::INFINITY
                        } else if (a - b).abs() >= r {
                            a.min(b) + r
                        } else {
                            0.5 * (a + b + (2.0 * r * r - (a - b) * (a - b)).sqrt())
                        };
                        if cand < u[k] {
                            let d = if u[k].is_finite() {
                                u[k] - cand
                            } else {
                                f64::INFINITY
                            };
                            change = change.max(d);
                            u[k] = cand;
                        }
                    }
                }
            }
            if change.is_infinite() {
                change = f64::MAX;
            }
            rounds += 1;
        }
        let mut unreached = 0;
        for (k, v) in u.iter_mut().enumerate() {
            if p.cells[k] == Cell::Outside {
                *v = f64::NAN;
            } else if !v.is_finite() {
                *v = f64::NAN;
                unreached += 1;
            }
        }
        Ok(Solution {
            height_um: u,
            report: SolveReport {
                solver: self.name(),
                iterations: rounds * 4,
                residual_um: change,
                termination: if change <= self.tolerance_um {
                    Termination::Converged
                } else {
                    Termination::MaxIterations
                },
                unreached,
                elapsed: t0.elapsed(),
            },
        })
    }
}
