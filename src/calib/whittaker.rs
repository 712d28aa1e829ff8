//! The Whittaker–Eilers smoother (Whittaker 1923; Eilers 2003, "A perfect smoother",
//! Anal. Chem. 75(14)): the sequence g closest to the data y in weighted least squares
//! with a penalty on its third differences,
//! minimise Σ wᵢ(yᵢ − gᵢ)² + λ·Σ (Δ³g)ᵢ²,
//! a discrete smoothing spline that leaves quadratics untouched (its bias follows the
//! third derivative, not the curvature, so the hue's bends at the filter's colour
//! transitions keep their shape far better than block means). For unevenly spaced x
//! (a cross-validation's fold leaves gaps) the differences are third divided
//! differences scaled by the mean spacing cubed, so λ counts in samples whatever x's
//! unit. Weights are scaled to a mean of 1, so λ is relative to the data's own weight.
//! The normal equations (W + λDᵀD)g = Wy are a symmetric band of half-width 3, solved
//! by a banded LDLᵀ in O(n).

/// Half-width of the band (the penalty's difference order).
const ORDER: usize = 3;

/// The third divided difference's coefficients on x[k..k+4], scaled by `h³`.
fn row(x: &[f64], k: usize, h: f64) -> [f64; ORDER + 1] {
    let mut c = [0.0; ORDER + 1];
    for (j, cj) in c.iter_mut().enumerate() {
        let mut d = 1.0;
        for i in 0..=ORDER {
            if i != j {
                d *= x[k + j] - x[k + i];
            }
        }
        // Σ_j y_j / Π_{i≠j}(x_j − x_i) is the divided difference; 3! times it is Δ³ on
        // an even grid of spacing h.
        *cj = 6.0 * h.powi(3) / d;
    }
    c
}

/// The band of W + λDᵀD: `band[k][j]` is the entry (k, k + j), j ≤ ORDER.
fn normal_band(x: &[f64], w_rel: &[f64], lambda: f64) -> Vec<[f64; ORDER + 1]> {
    let n = x.len();
    let mut band = vec![[0.0; ORDER + 1]; n];
    for k in 0..n {
        band[k][0] = w_rel[k];
    }
    if n > ORDER {
        let h = (x[n - 1] - x[0]) / (n - 1) as f64;
        for k in 0..n - ORDER {
            let c = row(x, k, h);
            for a in 0..=ORDER {
                for b in a..=ORDER {
                    band[k + a][b - a] += lambda * c[a] * c[b];
                }
            }
        }
    }
    band
}

/// Solves the banded symmetric positive definite system in place (LDLᵀ); None where a
/// pivot is not positive.
fn solve_band(mut band: Vec<[f64; ORDER + 1]>, mut rhs: Vec<f64>) -> Option<Vec<f64>> {
    let n = band.len();
    for k in 0..n {
        let d = band[k][0];
        if d.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        for j in 1..=ORDER.min(n - 1 - k) {
            let l = band[k][j] / d;
            for i in j..=ORDER.min(n - 1 - k) {
                band[k + j][i - j] -= l * band[k][i];
            }
            rhs[k + j] -= l * rhs[k];
            band[k][j] = l;
        }
    }
    for k in 0..n {
        rhs[k] /= band[k][0];
    }
    for k in (0..n).rev() {
        for j in 1..=ORDER.min(n - 1 - k) {
            rhs[k] -= band[k][j] * rhs[k + j];
        }
    }
    Some(rhs)
}

/// Weights scaled to a mean of 1 (non-finite or negative ones count as 0).
fn relative(w: &[f64]) -> Vec<f64> {
    let clean: Vec<f64> = w
        .iter()
        .map(|&v| if v.is_finite() && v > 0.0 { v } else { 0.0 })
        .collect();
    let mean = clean.iter().sum::<f64>() / clean.len().max(1) as f64;
    clean
        .iter()
        .map(|v| v / mean.max(f64::MIN_POSITIVE))
        .collect()
}

/// The smoothed sequence (see the module doc); `y` itself for λ = 0 or fewer than
/// four points; None where x does not increase strictly or the system is singular.
pub fn smooth(x: &[f64], y: &[f64], w: &[f64], lambda: f64) -> Option<Vec<f64>> {
    if x.windows(2)
        .any(|p| p[1].partial_cmp(&p[0]) != Some(std::cmp::Ordering::Greater))
    {
        return None;
    }
    if lambda <= 0.0 || x.len() <= ORDER {
        return Some(y.to_vec());
    }
    let w_rel = relative(w);
    let rhs = y.iter().zip(&w_rel).map(|(a, b)| a * b).collect();
    solve_band(normal_band(x, &w_rel, lambda), rhs)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense solve of the same normal equations, for reference.
    fn dense(x: &[f64], y: &[f64], w: &[f64], lambda: f64) -> Vec<f64> {
        let n = x.len();
        let w_rel = relative(w);
        let h = (x[n - 1] - x[0]) / (n - 1) as f64;
        let mut d = nalgebra::DMatrix::<f64>::zeros(n - ORDER, n);
        for k in 0..n - ORDER {
            for (j, c) in row(x, k, h).iter().enumerate() {
                d[(k, k + j)] = *c;
            }
        }
        let a = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(w_rel.clone()))
            + d.transpose() * d * lambda;
        let b = nalgebra::DVector::from_iterator(n, y.iter().zip(&w_rel).map(|(a, b)| a * b));
        a.lu().solve(&b).unwrap().iter().copied().collect()
    }

    #[test]
    fn the_band_solve_matches_a_dense_one_on_uneven_x() {
        let x: Vec<f64> = (0..40)
            .filter(|i| i % 5 != 2)
            .map(|i| i as f64 * 0.02)
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|v| (7.0 * v).sin() + 0.3 * (31.0 * v).cos())
            .collect();
        let w: Vec<f64> = (0..x.len()).map(|i| 1.0 + (i % 3) as f64).collect();
        for lambda in [0.1, 10.0, 1e4] {
            let g = smooth(&x, &y, &w, lambda).unwrap();
            let r = dense(&x, &y, &w, lambda);
            for (a, b) in g.iter().zip(&r) {
                assert!((a - b).abs() < 1e-9, "λ {lambda}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn quadratics_stay_and_noise_shrinks() {
        let x: Vec<f64> = (0..60)
            .map(|i| 1.0 + i as f64 * 0.5 + 0.01 * (i % 2) as f64)
            .collect();
        let q: Vec<f64> = x.iter().map(|v| 2.0 - 0.3 * v + 0.04 * v * v).collect();
        let g = smooth(&x, &q, &vec![1.0; x.len()], 1e3).unwrap();
        for (a, b) in g.iter().zip(&q) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        // Monte Carlo: unit-variance noise keeps a fraction of its variance, less the
        // stronger the penalty.
        let mut z = 1u64;
        let mut next = || {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let trials = 2000;
        let mut var = |lambda: f64| {
            (0..trials)
                .map(|_| {
                    let y: Vec<f64> = x.iter().map(|_| next() * 12f64.sqrt()).collect();
                    smooth(&x, &y, &vec![1.0; x.len()], lambda).unwrap()[30].powi(2)
                })
                .sum::<f64>()
                / trials as f64
        };
        let (v0, v1, v100) = (var(0.0), var(1.0), var(100.0));
        assert!((v0 - 1.0).abs() < 0.1, "{v0}");
        assert!(v1 < 0.8 * v0 && v100 < 0.6 * v1, "{v0} {v1} {v100}");
    }
}
