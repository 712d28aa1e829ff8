//! Stress fields for the solvers without a closed-form eikonal solution: analytic
//! surfaces (rough, terraced, creased) whose slope magnitude is sampled on the grid,
//! with a **fine-grid reference** ([`refined_reference`]): the same samples bilinearly
//! interpolated onto a grid [`REFINE`]× finer (every coarse node is a fine node),
//! solved with second-order fast marching and read back at the coarse nodes. It is the
//! eikonal solution of the data the solver was given, with a discretisation error
//! about REFINE² times smaller: what a solver's error is judged against.
//!
//! Every field lives on ±1.2 mm with its support inside ρ < 1 mm; outside it the slope
//! is 0 and the cells are the flat reference. Units: µm, slopes tan α.

use super::cases::Case;
use super::fmm::{FastMarching, Stencil};
use super::{Cell, HeightSolver, Problem};

/// Refinement of the reference grid.
pub const REFINE: usize = 4;

/// Half-width of the domain, µm.
const HALF_UM: f64 = 1200.0;
/// Support radius, µm.
const R_UM: f64 = 1000.0;

/// A surface h(x, y) in µm (zero outside the support), by name.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Field {
    /// A smooth cosine bump (peak `peak_um`) carrying band-limited roughness of
    /// wavelengths 4–16 coarse cells at n = 256 (38–150 µm), `share` of the bump's
    /// height: the texture of a measured machined or blasted part.
    Rough {
        /// Bump peak, µm.
        peak_um: f64,
        /// Roughness amplitude as a share of the peak.
        share: f64,
        /// Phase seed.
        seed: u64,
    },
    /// A stepped mound: ramps of constant slope separated by level terraces (a
    /// ziggurat), as on a printed or etched part.
    Terraced {
        /// Ramp slope, tan α.
        slope: f64,
        /// Number of ramps.
        steps: usize,
    },
    /// A cosine bump with a crease: its slope magnitude is continuous, but the surface
    /// folds along the x = 0 line (a weld's centre line, a scratch's ridge).
    Creased {
        /// Peak, µm.
        peak_um: f64,
    },
    /// A spherical cap (a droplet) of footprint radius 1 mm and the given contact
    /// angle: the slope jumps from tan(contact angle) to 0 at the contact line.
    Cap {
        /// Contact angle, degrees.
        contact_deg: f64,
    },
}

fn mix(k: u64) -> u64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit(k: u64) -> f64 {
    (mix(k) >> 11) as f64 / (1u64 << 53) as f64
}

impl Field {
    /// The height at (x, y), µm.
    pub fn height_um(&self, x: f64, y: f64) -> f64 {
        let rho = x.hypot(y);
        if rho >= R_UM {
            return 0.0;
        }
        let bump = 0.5 * (1.0 + (std::f64::consts::PI * rho / R_UM).cos());
        match *self {
            Field::Rough {
                peak_um,
                share,
                seed,
            } => {
                let mut r = 0.0;
                for k in 0..12u64 {
                    let lambda = 38.0 + 112.0 * unit(seed * 97 + 3 * k);
                    let dir = std::f64::consts::TAU * unit(seed * 97 + 3 * k + 1);
                    let phase = std::f64::consts::TAU * unit(seed * 97 + 3 * k + 2);
                    let kx = std::f64::consts::TAU / lambda;
                    r += (kx * (x * dir.cos() + y * dir.sin()) + phase).sin() / 12f64.sqrt();
                }
                peak_um * bump * (1.0 + share * r)
            }
            Field::Terraced { slope, steps } => {
                let ramp = R_UM / (2.0 * steps as f64);
                let d = R_UM - rho;
                let k = (d / (2.0 * ramp)).floor();
                let within = (d - 2.0 * k * ramp).min(ramp);
                slope * (k * ramp + within)
            }
            Field::Creased { peak_um } => {
                let fold = 1.0 - 0.3 * (x.abs() / R_UM);
                peak_um * bump * fold
            }
            Field::Cap { contact_deg } => {
                let radius = R_UM / contact_deg.to_radians().sin();
                (radius * radius - rho * rho).sqrt() - (radius * radius - R_UM * R_UM).sqrt()
            }
        }
    }

    /// |∇h| at (x, y) by central differences of the analytic height (δ = 1e-3 µm).
    pub fn slope(&self, x: f64, y: f64) -> f64 {
        if x.hypot(y) >= R_UM {
            return 0.0;
        }
        let d = 1e-3;
        let gx = (self.height_um(x + d, y) - self.height_um(x - d, y)) / (2.0 * d);
        let gy = (self.height_um(x, y + d) - self.height_um(x, y - d)) / (2.0 * d);
        gx.hypot(gy)
    }

    /// The slopes and roles on n×n nodes over ±1.2 mm, and the spacing.
    fn sample_raw(&self, n: usize) -> (Vec<f64>, Vec<Cell>, f64) {
        let spacing = 2.0 * HALF_UM / (n as f64 - 1.0);
        let mut slope = Vec::with_capacity(n * n);
        let mut cells = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (-HALF_UM + i as f64 * spacing, -HALF_UM + j as f64 * spacing);
                let inside = x.hypot(y) < R_UM;
                slope.push(if inside { self.slope(x, y) } else { 0.0 });
                cells.push(if inside {
                    Cell::Unknown
                } else {
                    Cell::Reference
                });
            }
        }
        (slope, cells, spacing)
    }

    /// The field on n×n nodes with the fine-grid reference as `exact_um`.
    pub fn sample(&self, n: usize) -> Case {
        let (slope, cells, spacing) = self.sample_raw(n);
        let exact = refined_reference(n, n, spacing, &slope, &cells);
        let peak = exact.iter().copied().fold(0.0, f64::max);
        Case {
            n,
            spacing_um: spacing,
            slope,
            cells,
            exact_um: exact,
            peak_um: peak,
            reach_um: R_UM + spacing,
        }
    }
}

/// The eikonal solution of a sampled problem on a [`REFINE`]× finer grid (slopes
/// bilinear between the samples; a fine node is reference only where every sample
/// around it is), read back at the samples: a reference for any solver's output on the
/// same samples.
pub fn refined_reference(
    nx: usize,
    ny: usize,
    spacing_um: f64,
    slope: &[f64],
    cells: &[Cell],
) -> Vec<f64> {
    let (mx, my) = ((nx - 1) * REFINE + 1, (ny - 1) * REFINE + 1);
    let mut fs = vec![0.0; mx * my];
    let mut fc = vec![Cell::Outside; mx * my];
    for j in 0..my {
        for i in 0..mx {
            let (ci, cj) = ((i / REFINE).min(nx - 2), (j / REFINE).min(ny - 2));
            let (tx, ty) = (
                (i - ci * REFINE) as f64 / REFINE as f64,
                (j - cj * REFINE) as f64 / REFINE as f64,
            );
            let mut v = 0.0;
            let mut roles = Vec::with_capacity(4);
            for (di, dj, w) in [
                (0, 0, (1.0 - tx) * (1.0 - ty)),
                (1, 0, tx * (1.0 - ty)),
                (0, 1, (1.0 - tx) * ty),
                (1, 1, tx * ty),
            ] {
                if w > 0.0 {
                    let k = (cj + dj) * nx + ci + di;
                    v += w * slope[k];
                    roles.push(cells[k]);
                }
            }
            let k = j * mx + i;
            fs[k] = v;
            fc[k] = if roles.contains(&Cell::Outside) {
                Cell::Outside
            } else if roles.iter().all(|c| *c == Cell::Reference) {
                Cell::Reference
            } else {
                Cell::Unknown
            };
        }
    }
    let fine = FastMarching::new(2, Stencil::Four)
        .solve(&Problem {
            nx: mx,
            ny: my,
            spacing_um: spacing_um / REFINE as f64,
            slope: &fs,
            cells: &fc,
        })
        .expect("the refined problem is valid")
        .height_um;
    (0..nx * ny)
        .map(|k| fine[(k / nx) * REFINE * mx + (k % nx) * REFINE])
        .collect()
}

/// The stress fields of the benchmark and the tests, with their names.
pub fn stress_fields() -> Vec<(&'static str, Field)> {
    vec![
        (
            "rough",
            Field::Rough {
                peak_um: 20.0,
                share: 0.05,
                seed: 1,
            },
        ),
        (
            "rough-strong",
            Field::Rough {
                peak_um: 20.0,
                share: 0.15,
                seed: 2,
            },
        ),
        (
            "terraced",
            Field::Terraced {
                slope: 0.03,
                steps: 4,
            },
        ),
        ("creased", Field::Creased { peak_um: 20.0 }),
        ("cap", Field::Cap { contact_deg: 2.5 }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_of_a_smooth_bump_is_its_analytic_height() {
        // With no roughness the field is a cosine bump whose eikonal solution is its
        // height: the refined reference matches it to far below fmm2's coarse error.
        let f = Field::Rough {
            peak_um: 20.0,
            share: 0.0,
            seed: 0,
        };
        let c = f.sample(129);
        let sp = c.spacing_um;
        let worst = (0..129 * 129)
            .map(|k| {
                let (x, y) = (
                    -HALF_UM + (k % 129) as f64 * sp,
                    -HALF_UM + (k / 129) as f64 * sp,
                );
                (c.exact_um[k] - f.height_um(x, y)).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst / c.peak_um < 2e-3, "{worst}");
    }
}
