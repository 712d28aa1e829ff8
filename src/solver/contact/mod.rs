//! Contact lines: where a feature's slope jumps at its rim (a droplet's contact line, a
//! weld toe, a cone's foot), the rim located to a cell puts every height inside off by
//! up to one cell × tan(contact angle). This module locates the line to a fraction of
//! a cell and starts the march from it.
//!
//! For each 8-connected component of unknown cells that the reference surrounds
//! ([`contact_lines`]):
//! 1. the rim: the midpoints between each unknown cell and its reference 4-neighbours;
//! 2. a smooth closed curve fitted to them ([`curve::fit_curve`]: r(φ) as a Fourier
//!    series in the footprint's moment frame, order by BIC from 2, then refined to
//!    separate the rim's inside cells from its outside ones); the curve must separate
//!    the component from the reference to within [`SEPARATION_CELLS`] (else the
//!    footprint is not star-shaped about its centroid, or not one closed line, and the
//!    component is left to the plain march);
//! 3. the contact-line test: the slope extrapolated to the curve stays well above zero
//!    on most of the rim ([`JUMP_SHARE`], [`JUMP_CELLS`]): a [`Rim::Sharp`] line. A rim
//!    whose cells read under [`MIXED_RIM_SHARE`] of the slope the interior extrapolates
//!    to the line (a θ field from central differences of sampled heights, an
//!    area-averaged or blurred one, a camera that integrates over each pixel) has its
//!    contact angle from the cells further in ([`MIXED_FROM_CELLS`]); where it fails
//!    the jump test it is [`Rim::Mixed`], and only its contact angle is taken. A sharp
//!    rim whose cells' median α is off the interior's model extrapolated to them by
//!    more than the noise allows ([`MIXED_RIM_DEG`]) also has its angle from further
//!    in, and keeps the angle fitted from the line itself beside it
//!    ([`angle::ContactAngle::at_rim_deg`]: which is right is not known). A
//!    slope that falls to zero at the edge is left to the
//!    solvers (and the defect correction's sub-cell edge,
//!    [`super::correct::rim_values`]);
//! 4. the band (sharp rims): every unknown cell within [`BAND`] 4-steps of the
//!    reference gets the height of the slope integrated along the normal from the curve,
//!    `h = s·(f·d − g·d²/2)` with `d` the cell's distance to the curve (cells), `f` its
//!    tan α and `g` the slope's derivative along the inward normal (a least-squares
//!    plane over the component's cells within two cells); the band is two deep so that
//!    no other cell's second-order stencil reaches a reference cell (whose h = 0 lies
//!    beyond the line, not on the surface's extension);
//! 5. the contact angle ([`angle::fit_contact_angle`]): α fitted against (φ, d) over
//!    the cells within [`angle::ANGLE_BAND_CELLS`] of the curve (from
//!    [`MIXED_FROM_CELLS`] where the rim cells read low, step 3) and extrapolated to
//!    d = 0, averaged along the line.
//!
//! [`solve_from_lines`] solves the rest from the bands as given heights
//! ([`Auto::solve_with_heights`]: the defect correction where the rest is smooth).
//!
//! Units: cell coordinates (x along the columns, y along the rows, cell centres at
//! integers), heights µm, slopes tan α, angles degrees.

pub mod angle;
pub mod curve;

use super::auto::Auto;
use super::{Cell, Problem, Solution, SolverError};
use curve::{Frame, PolarCurve, fit_curve};

/// Depth of the band of given heights, in 4-steps from the reference.
pub const BAND: u8 = 2;

/// Fewest rim midpoints for a fit (a rim this short is a few cells across).
pub const MIN_RIM_POINTS: usize = 24;

/// The fitted curve must put every component cell inside it and every reference cell
/// near the component outside, to within this many cells.
pub const SEPARATION_CELLS: f64 = 0.75;

/// Largest RMS distance of the rim midpoints from the curve, cells (a quantised rim's
/// is about 0.2).
pub const MAX_RMS_CELLS: f64 = 0.5;

/// Rims whose mean slope is below this share of the component's largest slope are a
/// foot where the slope falls to zero, not a contact line; no curve is fitted.
pub const FOOT_SHARE: f64 = 0.05;

/// A rim cell is on a contact line when its slope extrapolated to the curve is at least
/// this share of the component's largest slope …
pub const JUMP_SHARE: f64 = 0.1;

/// … and, where it falls towards the edge, would take more than this many cells to
/// reach zero.
pub const JUMP_CELLS: f64 = 2.0;

/// Share of the rim cells that must pass for the component to have a contact line.
pub const JUMP_MAJORITY: f64 = 0.75;

/// Rim cells nearer the line than this (cells) are left out of a mixed rim's contact
/// angle fit: a θ field made by central differences of sampled heights, an
/// area-averaged one or a blurred image mixes the two sides over a cell or two.
pub const MIXED_FROM_CELLS: f64 = 2.5;

/// A rim is mixed when its cells' mean slope is below this share of the slope the
/// interior extrapolates to the line …
pub const MIXED_RIM_SHARE: f64 = 0.8;

/// … and a sharp rim reads off the interior, its cells' response to the line not
/// known to be point-wise, when the median of its cells' α less the interior's model
/// extrapolated to them is off by more than this many degrees plus [`MIXED_RIM_RMS`]
/// × the model's RMS residual. Measured on the simulator: rims of point-sampled
/// droplets read the model to 0.1–0.3 × its RMS residual on the paper's system and
/// to 1.2–1.8 × on the other, whose flat mid-ring hue bends the calibration; cameras
/// whose pixels integrate the light over their area (`pixel_samples` 2–8) misread
/// 1–2.9° droplets' rims by 11–55 × at 4.7 and 9.4 µm pixels, by 2.8 × on the other
/// system, and by 1.3–1.6 × a 2.8° droplet at its sampling limit. A point-sampled rim
/// read as mixed costs a wider U; a mixed one read as point-sampled, a U that
/// misses (a 1° droplet on the other system: 56 % of its pixels within ±U).
pub const MIXED_RIM_DEG: f64 = 0.002;

/// See [`MIXED_RIM_DEG`].
pub const MIXED_RIM_RMS: f64 = 1.0;

/// How the rim cells read the slope at the line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Rim {
    /// Most rim cells see the slope jump at the line (an exact, point sampled θ, or a
    /// pixel-integrated one that still reads most of it): the band's heights are given
    /// and the rest is solved from them.
    Sharp,
    /// The rim cells' slopes fall short of the line's too far for the jump test (a
    /// mixed or blurred rim): the contact angle is extrapolated from
    /// [`MIXED_FROM_CELLS`] inside, and the heights are left to the solver on the
    /// cells as they are.
    Mixed,
}

/// A located contact line and what it gives.
#[derive(Debug, Clone)]
pub struct ContactLine {
    /// The curve, in cell coordinates.
    pub curve: PolarCurve,
    /// The component's cells (problem indices).
    pub cells: Vec<usize>,
    /// Rim midpoints fitted.
    pub rim_points: usize,
    /// RMS distance of the rim midpoints from the curve, cells.
    pub rms_cells: f64,
    /// How the rim reads the line's slope.
    pub rim: Rim,
    /// Given heights of the band, `(cell index, height µm)`; none on a mixed rim.
    pub fixed: Vec<(usize, f64)>,
    /// The contact angle along the line.
    pub angle: angle::ContactAngle,
}

/// The 8-connected components of the unknown cells.
pub fn components(p: &Problem) -> Vec<Vec<usize>> {
    let mut seen = vec![false; p.cells.len()];
    let mut out = Vec::new();
    for s in 0..p.cells.len() {
        if seen[s] || p.cells[s] != Cell::Unknown {
            continue;
        }
        seen[s] = true;
        let mut comp = vec![s];
        let mut i = 0;
        while i < comp.len() {
            let k = comp[i];
            i += 1;
            for q in crate::grid::neighbours8(k, p.nx, p.ny) {
                if !seen[q] && p.cells[q] == Cell::Unknown {
                    seen[q] = true;
                    comp.push(q);
                }
            }
        }
        out.push(comp);
    }
    out
}

/// The 4-neighbours of `k` as `Some(index)`, `None` off the grid.
fn nbrs4(k: usize, nx: usize, ny: usize) -> [Option<usize>; 4] {
    let (x, y) = (k % nx, k / nx);
    [
        (x > 0).then(|| k - 1),
        (x + 1 < nx).then(|| k + 1),
        (y > 0).then(|| k - nx),
        (y + 1 < ny).then(|| k + nx),
    ]
}

/// A component's rim: the midpoints between its cells and their reference
/// 4-neighbours, both cells of each such pair (`(x, y, +1)` inside, `(x, y, −1)`
/// outside) and the rim cells. None when some cell of it lies on the grid's border or
/// next to an outside cell (the frame or another feature cuts it: the line is not all
/// in view).
#[allow(clippy::type_complexity)]
fn rim(p: &Problem, comp: &[usize]) -> Option<(Vec<(f64, f64)>, Vec<(f64, f64, f64)>, Vec<usize>)> {
    let (nx, ny) = (p.nx, p.ny);
    let xy = |k: usize| ((k % nx) as f64, (k / nx) as f64);
    let (mut points, mut labelled, mut cells) = (Vec::new(), Vec::new(), Vec::new());
    for &k in comp {
        let mut on_rim = false;
        for q in nbrs4(k, nx, ny) {
            let q = q?;
            match p.cells[q] {
                Cell::Outside => return None,
                Cell::Reference => {
                    on_rim = true;
                    let (a, b) = (xy(k), xy(q));
                    points.push(((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0));
                    labelled.push((a.0, a.1, 1.0));
                    labelled.push((b.0, b.1, -1.0));
                }
                Cell::Unknown => {}
            }
        }
        if on_rim {
            cells.push(k);
        }
    }
    Some((points, labelled, cells))
}

/// Whether the curve separates the component (`inside[k]`) from the reference cells
/// around it to within [`SEPARATION_CELLS`], over the component's bounding box grown by
/// three cells.
fn separates(p: &Problem, comp: &[usize], inside: &[bool], c: &PolarCurve) -> bool {
    let (nx, ny) = (p.nx, p.ny);
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &k in comp {
        x0 = x0.min(k % nx);
        x1 = x1.max(k % nx);
        y0 = y0.min(k / nx);
        y1 = y1.max(k / nx);
    }
    let (x0, y0) = (x0.saturating_sub(3), y0.saturating_sub(3));
    let (x1, y1) = ((x1 + 3).min(nx - 1), (y1 + 3).min(ny - 1));
    (y0..=y1).all(|y| {
        (x0..=x1).all(|x| {
            let k = y * nx + x;
            let want = if inside[k] {
                1.0
            } else if p.cells[k] == Cell::Reference {
                -1.0
            } else {
                return true;
            };
            // The radial gap decides far from the curve; the distance near it.
            let (phi, _) = c.frame.polar(x as f64, y as f64);
            let gap = c.radial_gap(x as f64, y as f64) * c.radial_scale(phi);
            if want * gap > 4.0 {
                return true;
            }
            want * c.signed_distance(x as f64, y as f64) >= -SEPARATION_CELLS
        })
    })
}

/// The gradient of the slope at `k` (per cell): a least-squares plane through the
/// slopes of the component's cells within two cells; zero where too few.
fn slope_gradient(p: &Problem, inside: &[bool], k: usize) -> (f64, f64) {
    let (nx, ny) = (p.nx as isize, p.ny as isize);
    let (x, y) = (k as isize % nx, k as isize / nx);
    // Sums for the normal equations of f = c + gx·dx + gy·dy.
    let mut m = [[0.0f64; 3]; 3];
    let mut v = [0.0f64; 3];
    for dy in -2..=2isize {
        for dx in -2..=2isize {
            let (xx, yy) = (x + dx, y + dy);
            if xx < 0 || yy < 0 || xx >= nx || yy >= ny {
                continue;
            }
            let q = (yy * nx + xx) as usize;
            if !inside[q] {
                continue;
            }
            let row = [1.0, dx as f64, dy as f64];
            for i in 0..3 {
                v[i] += row[i] * p.slope[q];
                for j in 0..3 {
                    m[i][j] += row[i] * row[j];
                }
            }
        }
    }
    let mat = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    match mat.cholesky() {
        Some(ch) if m[0][0] >= 6.0 => {
            let s = ch.solve(&nalgebra::Vector3::new(v[0], v[1], v[2]));
            (s[1], s[2])
        }
        _ => (0.0, 0.0),
    }
}

/// The curve's outward unit normal at the polar angle of `(x, y)`.
fn outward_normal(c: &PolarCurve, x: f64, y: f64) -> (f64, f64) {
    c.normal(c.frame.polar(x, y).0)
}

/// Whether most rim cells see a slope jump (module docs, step 3).
fn jumps(p: &Problem, inside: &[bool], rim_cells: &[usize], c: &PolarCurve, f_max: f64) -> bool {
    let nx = p.nx;
    let pass = rim_cells
        .iter()
        .filter(|&&k| {
            let (x, y) = ((k % nx) as f64, (k / nx) as f64);
            let d = c.signed_distance(x, y).max(0.0);
            let (gx, gy) = slope_gradient(p, inside, k);
            let (ox, oy) = outward_normal(c, x, y);
            // Derivative inward; the slope at the line.
            let g_in = -(gx * ox + gy * oy);
            let f0 = p.slope[k] - g_in * d;
            f0 >= JUMP_SHARE * f_max && (g_in <= 0.0 || f0 > JUMP_CELLS * g_in)
        })
        .count();
    pass as f64 >= JUMP_MAJORITY * rim_cells.len() as f64
}

/// The band's cells (within [`BAND`] 4-steps of the reference) of a component.
fn band(p: &Problem, rim_cells: &[usize], inside: &[bool]) -> Vec<usize> {
    let (nx, ny) = (p.nx, p.ny);
    let mut depth = std::collections::HashMap::new();
    let mut out = rim_cells.to_vec();
    rim_cells.iter().for_each(|&k| {
        depth.insert(k, 1u8);
    });
    let mut i = 0;
    while i < out.len() {
        let k = out[i];
        i += 1;
        let d = depth[&k];
        if d >= BAND {
            continue;
        }
        for q in nbrs4(k, nx, ny).into_iter().flatten() {
            if inside[q] && !depth.contains_key(&q) {
                depth.insert(q, d + 1);
                out.push(q);
            }
        }
    }
    out
}

/// Locates the contact line of one component (module docs); None where the component
/// has none or the line cannot be fitted.
pub fn locate(p: &Problem, comp: &[usize]) -> Option<ContactLine> {
    let (nx, s) = (p.nx, p.spacing_um);
    let (points, labelled, rim_cells) = rim(p, comp)?;
    if points.len() < MIN_RIM_POINTS {
        return None;
    }
    // A slope that falls to zero at the edge (a bump's foot) has no contact line: leave
    // before fitting a curve (the rim of a sharp or mixed droplet reads a good part of
    // the largest slope, a bump's foot a few per cent at most).
    let f_top = comp.iter().map(|&k| p.slope[k]).fold(0.0, f64::max);
    let rim_mean =
        rim_cells.iter().map(|&k| p.slope[k]).sum::<f64>() / rim_cells.len().max(1) as f64;
    if rim_mean < FOOT_SHARE * f_top {
        return None;
    }
    let frame = Frame::of_region(comp.iter().map(|&k| ((k % nx) as f64, (k / nx) as f64)))?;
    let curve = fit_curve(frame, &points, &labelled)?;
    if curve.min_radius() < 2.0 {
        return None;
    }
    let rms_cells = (points
        .iter()
        .map(|&(x, y)| curve.signed_distance(x, y).powi(2))
        .sum::<f64>()
        / points.len() as f64)
        .sqrt();
    let mut inside = vec![false; p.cells.len()];
    comp.iter().for_each(|&k| inside[k] = true);
    if rms_cells > MAX_RMS_CELLS || !separates(p, comp, &inside, &curve) {
        return None;
    }
    let f_max = comp.iter().map(|&k| p.slope[k]).fold(0.0, f64::max);
    if f_max <= 0.0 {
        return None;
    }
    // Where the rim cells read well under the slope the interior extrapolates to the
    // line, the angle comes from the cells further in, even where most of the rim
    // cells still see a jump (a camera that integrates over each pixel: a 1°
    // droplet's rim cells read it as 0.73°); the heights still start at the line.
    // The feature's uncertainty then gives the line's position a pixel's width.
    let inner = angle::fit_contact_angle(p, comp, &curve, MIXED_FROM_CELLS)
        .filter(|a| a.mean_deg.to_radians().tan() >= JUMP_SHARE * f_max);
    let reads_low = inner.filter(|a| rim_mean <= MIXED_RIM_SHARE * a.mean_deg.to_radians().tan());
    let (rim, angle, fixed) = if jumps(p, &inside, &rim_cells, &curve, f_max) {
        // A sharp rim whose cells read off the interior's model (pixels that mix
        // the two sides but still see most of the jump) also takes the angle from
        // the cells further in.
        let off_model =
            inner.filter(|a| a.rim_residual_deg.abs() > MIXED_RIM_DEG + MIXED_RIM_RMS * a.rms_deg);
        let angle = match (reads_low, off_model) {
            (Some(a), _) => a,
            // Off the model but not low: the cells further in or the rim itself may
            // be the one misread (a calibration's bend at the rim's θ); both kept.
            (None, Some(a)) => angle::ContactAngle {
                at_rim_deg: angle::fit_contact_angle(p, comp, &curve, 0.0).map(|r| r.mean_deg),
                ..a
            },
            (None, None) => angle::fit_contact_angle(p, comp, &curve, 0.0)?,
        };
        let fixed = band(p, &rim_cells, &inside)
            .into_iter()
            .map(|k| (k, s * band_height(p, &inside, &curve, k)))
            .collect();
        (Rim::Sharp, angle, fixed)
    } else if let Some(angle) = reads_low {
        (Rim::Mixed, angle, Vec::new())
    } else {
        return None;
    };
    Some(ContactLine {
        curve,
        cells: comp.to_vec(),
        rim_points: points.len(),
        rms_cells,
        rim,
        fixed,
        angle,
    })
}

/// A band cell's height in cells × tan α: the slope integrated along the inward normal
/// from the curve, `f·d − g·d²/2` (module docs, step 4).
fn band_height(p: &Problem, inside: &[bool], curve: &PolarCurve, k: usize) -> f64 {
    let (x, y) = ((k % p.nx) as f64, (k / p.nx) as f64);
    let d = curve.signed_distance(x, y).max(0.0);
    let (gx, gy) = slope_gradient(p, inside, k);
    let (ox, oy) = outward_normal(curve, x, y);
    let g_in = -(gx * ox + gy * oy);
    (p.slope[k] * d - g_in * d * d / 2.0).max(0.0)
}

/// The contact lines of every component of `p` that has one.
pub fn contact_lines(p: &Problem) -> Vec<ContactLine> {
    components(p).iter().filter_map(|c| locate(p, c)).collect()
}

/// Solves `p` from the bands of `lines` (sharp rims; mixed ones give none) and the
/// heights in `extra` (which win where both give one) as given heights, by
/// [`Auto::solve_with_heights`] (the defect correction where the rest is smooth,
/// second-order fast marching elsewhere); the report's solver name ends in
/// `+contact-line`.
pub fn solve_from_lines(
    p: &Problem,
    lines: &[ContactLine],
    extra: &[(usize, f64)],
) -> Result<Solution, SolverError> {
    let mut fixed: std::collections::BTreeMap<usize, f64> =
        lines.iter().flat_map(|l| l.fixed.iter().copied()).collect();
    fixed.extend(extra.iter().copied());
    let fixed: Vec<(usize, f64)> = fixed.into_iter().collect();
    let mut sol = Auto::default().solve_with_heights(p, &fixed)?;
    sol.report.solver += "+contact-line";
    Ok(sol)
}

#[cfg(test)]
mod tests;
