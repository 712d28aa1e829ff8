//! ISO 25178-2 areal height parameters of a height map, after removing the
//! least-squares plane (solved with nalgebra) from the valid points.
//!
//! With `z` the levelled heights over the n valid points:
//! `Sa = mean|z|`, `Sq = √mean(z²)`, `Sp = max z`, `Sv = |min z|` (**sign convention:
//! Sv is reported as a positive depth**, the absolute value of the lowest point, as in
//! ISO 25178-2:2012), `Sz = Sp + Sv`, `Ssk = mean(z³)/Sq³`, `Sku = mean(z⁴)/Sq⁴`.
//! Heights in µm; Ssk and Sku are dimensionless.

use crate::grid::Grid;
use nalgebra::{Matrix3, Vector3};

/// The parameters; keys in `summary.json` are exactly these names.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct IsoHeight {
    /// Arithmetic mean height, µm.
    pub Sa: f64,
    /// Root-mean-square height, µm.
    pub Sq: f64,
    /// Maximum peak height, µm.
    pub Sp: f64,
    /// Maximum pit depth (positive), µm.
    pub Sv: f64,
    /// Maximum height Sp + Sv, µm.
    pub Sz: f64,
    /// Skewness.
    pub Ssk: f64,
    /// Kurtosis.
    pub Sku: f64,
    /// Valid points used.
    pub n: usize,
}

/// Parameters over the rectangle `[x0, x1] × [y0, y1]` (inclusive) of `h`, NaN skipped;
/// `None` with fewer than 3 valid points.
pub fn iso_height(h: &Grid<f64>, x0: usize, y0: usize, x1: usize, y1: usize) -> Option<IsoHeight> {
    let pts: Vec<(f64, f64, f64)> = (y0..=y1.min(h.ny() - 1))
        .flat_map(|j| (x0..=x1.min(h.nx() - 1)).map(move |i| (i, j)))
        .filter_map(|(i, j)| {
            let z = *h.get(i, j);
            z.is_finite().then(|| (h.x_um(i), h.y_um(j), z))
        })
        .collect();
    let n = pts.len();
    if n < 3 {
        return None;
    }
    // Normal equations of z = a + b·x + c·y, centred for conditioning.
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n as f64,
        pts.iter().map(|p| p.1).sum::<f64>() / n as f64,
    );
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for &(x, y, z) in &pts {
        let r = Vector3::new(1.0, x - mx, y - my);
        ata += r * r.transpose();
        atb += r * z;
    }
    let coef = ata
        .lu()
        .solve(&atb)
        .unwrap_or_else(|| Vector3::new(pts.iter().map(|p| p.2).sum::<f64>() / n as f64, 0.0, 0.0));
    let z: Vec<f64> = pts
        .iter()
        .map(|&(x, y, z)| z - (coef[0] + coef[1] * (x - mx) + coef[2] * (y - my)))
        .collect();
    let nf = n as f64;
    let sa = z.iter().map(|v| v.abs()).sum::<f64>() / nf;
    let sq = (z.iter().map(|v| v * v).sum::<f64>() / nf).sqrt();
    let sp = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sv = -z.iter().copied().fold(f64::INFINITY, f64::min);
    let (ssk, sku) = if sq > 0.0 {
        (
            z.iter().map(|v| v.powi(3)).sum::<f64>() / nf / sq.powi(3),
            z.iter().map(|v| v.powi(4)).sum::<f64>() / nf / sq.powi(4),
        )
    } else {
        (0.0, 0.0)
    };
    Some(IsoHeight {
        Sa: sa,
        Sq: sq,
        Sp: sp,
        Sv: sv,
        Sz: sp + sv,
        Ssk: ssk,
        Sku: sku,
        n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_cosine_matches_the_closed_forms() {
        // z = A·cos(2πx/λ) over whole periods, sampled symmetrically about the centre (so
        // it is orthogonal to the plane basis), plus a tilt that levelling must remove:
        // Sa = 2A/π, Sq = A/√2, Sp = Sv = A, Ssk = 0, Sku = 3/2.
        let (a, period) = (2.0, 40usize);
        let nx = 4 * period;
        let g = Grid::from_fn_par(nx, 30, 1.0, |i, j| {
            let xc = i as f64 + 0.5 - nx as f64 / 2.0;
            a * (2.0 * std::f64::consts::PI * xc / period as f64).cos() + 0.01 * i as f64
                - 0.02 * j as f64
                + 5.0
        });
        let p = iso_height(&g, 0, 0, nx - 1, 29).unwrap();
        assert!(
            (p.Sa - 2.0 * a / std::f64::consts::PI).abs() < 2e-3 * a,
            "{p:?}"
        );
        assert!((p.Sq - a / 2f64.sqrt()).abs() < 1e-9 * a);
        let peak = a * (std::f64::consts::PI / period as f64).cos();
        assert!(
            (p.Sp - peak).abs() < 1e-9
                && (p.Sv - peak).abs() < 1e-9
                && (p.Sz - 2.0 * peak).abs() < 1e-9
        );
        assert!(p.Ssk.abs() < 1e-9 && (p.Sku - 1.5).abs() < 1e-9);
        assert_eq!(p.n, nx * 30);
    }

    #[test]
    fn a_single_spike_is_strongly_skewed() {
        let mut g = Grid::filled(20, 20, 1.0, 0.0);
        *g.get_mut(10, 10) = 4.0;
        let p = iso_height(&g, 0, 0, 19, 19).unwrap();
        assert!(p.Ssk > 10.0 && p.Sku > 100.0 && (p.Sp - 4.0).abs() < 0.05);
        assert!(iso_height(&Grid::filled(1, 2, 1.0, 0.0), 0, 0, 0, 1).is_none());
    }
}
