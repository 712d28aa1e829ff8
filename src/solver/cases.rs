//! Analytic test surfaces for the solvers: the paper's trigonometric convex surface
//! (Eq. 8–10) sampled on an n×n grid over ±1.2 mm with R0 = 2 mm, as in the paper's
//! analytic verification — and stress cases with exact solutions: a cone (kinks at the
//! apex and the rim), a square pyramid (ridges along the diagonals, where characteristics
//! collide at 45° to the grid) and θ noise patterns (uniform, checkerboard).
//!
//! Units: spacing and heights µm, slopes tan α, noise in degrees of θ.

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
    /// Largest distance from an unknown cell to the reference, µm: a height error per
    /// unit of slope error bound (the solution is Lipschitz in the slope with this
    /// constant).
    pub reach_um: f64,
}

/// SplitMix64's finaliser (Steele et al. 2014): a fixed, well-mixed hash of a cell index,
/// so noise and masks are reproducible without a random stream.
fn mix(k: u64) -> u64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// How θ noise is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoisePattern {
    /// Uniform in ±σ√3 (standard deviation σ), from a fixed hash of the cell index.
    Uniform,
    /// +σ and −σ alternating like a checkerboard: the pattern central differences
    /// cannot see and that provokes odd–even decoupling.
    Checkerboard,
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
        reach_um: r0 / 2.0,
    }
}

/// A case on n×n cells over ±1.2 mm with a constant slope where `dist_um(x, y)` (the
/// distance to the feature's edge, µm) is positive, and the exact height `s · dist`.
fn constant_slope(n: usize, slope: f64, dist_um: impl Fn(f64, f64) -> Option<f64>) -> Case {
    let half = 1200.0;
    let spacing = 2.0 * half / (n as f64 - 1.0);
    let (mut s, mut cells, mut exact) = (Vec::new(), Vec::new(), Vec::new());
    let mut reach: f64 = 0.0;
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (-half + i as f64 * spacing, -half + j as f64 * spacing);
            match dist_um(x, y) {
                Some(d) if d > 0.0 => {
                    s.push(slope);
                    cells.push(Cell::Unknown);
                    exact.push(slope * d);
                    reach = reach.max(d);
                }
                _ => {
                    s.push(0.0);
                    cells.push(Cell::Reference);
                    exact.push(0.0);
                }
            }
        }
    }
    Case {
        n,
        spacing_um: spacing,
        slope: s,
        cells,
        exact_um: exact,
        peak_um: slope * reach,
        reach_um: reach + spacing,
    }
}

/// A cone of radius 1 mm and constant slope `tan α`: h = s·(R − ρ), a kink at the apex
/// (a shock) and at the rim; the rim's reference cells lie up to one cell outside R, an
/// O(spacing·s) error of the problem itself.
pub fn cone(n: usize, slope: f64) -> Case {
    constant_slope(n, slope, |x, y| Some(1000.0 - x.hypot(y)))
}

/// A square pyramid of half-side 1 mm and constant slope: h = s·(a − max(|x|, |y|)),
/// ridges along both diagonals.
pub fn pyramid(n: usize, slope: f64) -> Case {
    constant_slope(n, slope, |x, y| Some(1000.0 - x.abs().max(y.abs())))
}

/// A droplet's footprint: an ellipse of semi-axes `axes_um` turned by `rot_deg` about
/// `centre_um`, its radius modulated by lobes `1 + Σ εₖ cos kψ` (ψ the angle in the
/// ellipse's normalised frame; no lobes: the ellipse).
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Centre, µm.
    pub centre_um: [f64; 2],
    /// Semi-axes, µm.
    pub axes_um: [f64; 2],
    /// Turn of the first axis from +x, degrees.
    pub rot_deg: f64,
    /// `(k, εₖ)`: the lobes.
    pub lobes: Vec<(u32, f64)>,
}

impl Footprint {
    /// A circle of radius `r_um` about `centre_um`.
    pub fn circle(centre_um: [f64; 2], r_um: f64) -> Self {
        Self {
            centre_um,
            axes_um: [r_um, r_um],
            rot_deg: 0.0,
            lobes: Vec::new(),
        }
    }

    /// The normalised radius q (1 on the contact line) at (x, y) µm.
    fn q(&self, x: f64, y: f64) -> f64 {
        let (s, c) = self.rot_deg.to_radians().sin_cos();
        let (dx, dy) = (x - self.centre_um[0], y - self.centre_um[1]);
        let (u, v) = (
            (c * dx + s * dy) / self.axes_um[0],
            (-s * dx + c * dy) / self.axes_um[1],
        );
        let psi = v.atan2(u);
        let lobes: f64 = self
            .lobes
            .iter()
            .map(|&(k, e)| e * (k as f64 * psi).cos())
            .sum();
        u.hypot(v) / (1.0 + lobes)
    }

    /// |∇q| at (x, y), per µm (central differences, δ = 1e-4 µm).
    fn grad_q(&self, x: f64, y: f64) -> f64 {
        let d = 1e-4;
        let gx = (self.q(x + d, y) - self.q(x - d, y)) / (2.0 * d);
        let gy = (self.q(x, y + d) - self.q(x, y - d)) / (2.0 * d);
        gx.hypot(gy)
    }

    /// The contact line's point at angle ψ of the normalised frame, µm.
    fn line_point(&self, psi: f64) -> (f64, f64) {
        let lobes: f64 = self
            .lobes
            .iter()
            .map(|&(k, e)| e * (k as f64 * psi).cos())
            .sum();
        let (u, v) = (
            self.axes_um[0] * (1.0 + lobes) * psi.cos(),
            self.axes_um[1] * (1.0 + lobes) * psi.sin(),
        );
        let (s, c) = self.rot_deg.to_radians().sin_cos();
        (
            self.centre_um[0] + c * u - s * v,
            self.centre_um[1] + s * u + c * v,
        )
    }
}

/// A droplet: the spherical cap `H` of contact angle `contact_deg` on a circle of
/// radius `R = 1 mm`, carried onto `footprint`: `h(x, y) = H(R·q)` with q the
/// footprint's normalised radius. On a circle of radius R it is the spherical cap; on
/// an ellipse the cap stretched along its axes. The slope jumps to 0 at the contact
/// line, where the contact angle is `contact_deg` on a circle of radius R and varies
/// along other footprints ([`cap_contact_deg`]). n×n samples over ±1.2 mm, slopes
/// from the analytic height (`dH/dρ = ρ/z` times |∇(Rq)|); reference outside the
/// footprint.
pub fn cap(n: usize, contact_deg: f64, footprint: &Footprint) -> Case {
    let half = 1200.0;
    let spacing = 2.0 * half / (n as f64 - 1.0);
    let rs = CAP_R_UM / contact_deg.to_radians().sin();
    let base = (rs * rs - CAP_R_UM * CAP_R_UM).sqrt();
    let (mut slope, mut cells, mut exact) = (Vec::new(), Vec::new(), Vec::new());
    let mut reach: f64 = 0.0;
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (-half + i as f64 * spacing, -half + j as f64 * spacing);
            let rho = CAP_R_UM * footprint.q(x, y);
            if rho < CAP_R_UM {
                let z = (rs * rs - rho * rho).sqrt();
                slope.push(rho / z * CAP_R_UM * footprint.grad_q(x, y));
                cells.push(Cell::Unknown);
                exact.push(z - base);
                let (cx, cy) = (x - footprint.centre_um[0], y - footprint.centre_um[1]);
                reach = reach.max(cx.hypot(cy));
            } else {
                slope.push(0.0);
                cells.push(Cell::Reference);
                exact.push(0.0);
            }
        }
    }
    Case {
        n,
        spacing_um: spacing,
        slope,
        cells,
        exact_um: exact,
        peak_um: rs - base,
        reach_um: reach + spacing,
    }
}

/// The radius of the circle a [`cap`] is carried from, µm.
const CAP_R_UM: f64 = 1000.0;

/// The contact angle of a [`cap`] along its contact line (degrees): its mean by arc
/// length, least and largest value; `tan β = tan β₀ · R·|∇q|` on the line.
pub fn cap_contact_deg(contact_deg: f64, footprint: &Footprint) -> (f64, f64, f64) {
    let t0 = contact_deg.to_radians().tan();
    let n = 20_000;
    let (mut num, mut den, mut lo, mut hi) = (0.0, 0.0, f64::INFINITY, 0.0f64);
    for i in 0..n {
        let psi = std::f64::consts::TAU * (i as f64 + 0.5) / n as f64;
        let (x, y) = footprint.line_point(psi);
        let (x1, y1) = footprint.line_point(psi + 1e-6);
        let len = (x1 - x).hypot(y1 - y);
        let beta = (t0 * CAP_R_UM * footprint.grad_q(x, y)).atan().to_degrees();
        num += beta * len;
        den += len;
        lo = lo.min(beta);
        hi = hi.max(beta);
    }
    (num / den, lo, hi)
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

    /// The slopes with θ noise of `sigma_deg` on the unknown cells (θ = 2α, clamped at
    /// 0); the reference stays exact. Returns the noisy slopes and the largest change
    /// of the slope, |Δ tan α|.
    pub fn noisy_slope(&self, sigma_deg: f64, pattern: NoisePattern) -> (Vec<f64>, f64) {
        let mut worst: f64 = 0.0;
        let s = self
            .slope
            .iter()
            .zip(&self.cells)
            .enumerate()
            .map(|(k, (v, c))| {
                if *c != Cell::Unknown {
                    return *v;
                }
                let u = match pattern {
                    NoisePattern::Uniform => {
                        3f64.sqrt()
                            * (((k as u64).wrapping_mul(2654435761) % 10000) as f64 / 5000.0 - 1.0)
                    }
                    NoisePattern::Checkerboard => {
                        if (k % self.n + k / self.n).is_multiple_of(2) {
                            1.0
                        } else {
                            -1.0
                        }
                    }
                };
                let theta = (2.0 * v.atan().to_degrees() + sigma_deg * u).max(0.0);
                let t = (theta.to_radians() / 2.0).tan();
                worst = worst.max((t - v).abs());
                t
            })
            .collect();
        (s, worst)
    }

    /// θ in degrees (θ = 2α) with about `frac` of all cells masked (NaN) at hashed,
    /// reproducible positions.
    pub fn masked_theta_deg(&self, frac: f64) -> Vec<f64> {
        let every = (1.0 / frac.clamp(1e-9, 1.0)).round() as u64;
        self.slope
            .iter()
            .enumerate()
            .map(|(k, s)| {
                if mix(k as u64).is_multiple_of(every) {
                    f64::NAN
                } else {
                    2.0 * s.atan().to_degrees()
                }
            })
            .collect()
    }

    /// Largest |e − mean of e over its 3×3 neighbourhood| of the error e = h − exact,
    /// over cells whose neighbourhood is finite, as a fraction of the peak: the
    /// oscillating (odd–even, checkerboard) part of the error.
    pub fn oscillation(&self, h: &[f64]) -> f64 {
        let n = self.n;
        let e: Vec<f64> = h.iter().zip(&self.exact_um).map(|(a, b)| a - b).collect();
        let mut worst: f64 = 0.0;
        for j in 1..n - 1 {
            for i in 1..n - 1 {
                let mut sum = 0.0;
                for dj in 0..3 {
                    for di in 0..3 {
                        sum += e[(j + dj - 1) * n + i + di - 1];
                    }
                }
                let d = (e[j * n + i] - sum / 9.0).abs();
                if d.is_finite() {
                    worst = worst.max(d);
                }
            }
        }
        worst / self.peak_um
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
