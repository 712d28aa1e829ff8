//! Monotone piecewise-cubic interpolation (PCHIP), after Fritsch & Carlson (1980),
//! "Monotone piecewise cubic interpolation", SIAM J. Numer. Anal. 17(2).
//!
//! Knot slopes are the Fritsch–Carlson (Fritsch–Butland harmonic-mean) choice, which
//! keeps every segment monotone when the data are. Each segment is evaluated through the
//! `splines` crate as a cubic Bézier (`Interpolation::StrokeBezier`) whose control
//! points are `y_k ± m_k·h/3`, i.e. exactly the cubic Hermite segment. (The crate's own
//! Catmull-Rom overshoots at steps; a test below shows it.) [`MonotoneCubic::inverse`]
//! inverts the curve by bisection.

use splines::{Interpolation, Key, Spline};

/// A strictly increasing monotone cubic through `(x_k, y_k)`.
#[derive(Debug, Clone)]
pub struct MonotoneCubic {
    x: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>,
    spline: Spline<f64, f64>,
}

/// Why knots cannot make a monotone curve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PchipError {
    /// Fewer than two knots.
    #[error("need at least two knots, got {0}")]
    TooFew(usize),
    /// x not strictly increasing or y decreasing (or not finite).
    #[error("knot {0} breaks monotonicity (x must increase strictly, y must not decrease)")]
    NotMonotone(usize),
}

/// Fritsch–Carlson knot slopes for monotone data.
pub fn fritsch_carlson_slopes(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let d: Vec<f64> = (0..n - 1)
        .map(|k| (y[k + 1] - y[k]) / (x[k + 1] - x[k]))
        .collect();
    let h: Vec<f64> = (0..n - 1).map(|k| x[k + 1] - x[k]).collect();
    let mut m = vec![0.0; n];
    if n == 2 {
        return vec![d[0], d[0]];
    }
    for k in 1..n - 1 {
        if d[k - 1] * d[k] <= 0.0 {
            m[k] = 0.0;
        } else {
            let w1 = 2.0 * h[k] + h[k - 1];
            let w2 = h[k] + 2.0 * h[k - 1];
            m[k] = (w1 + w2) / (w1 / d[k - 1] + w2 / d[k]);
        }
    }
    // Three-point end formulas, limited to keep monotone.
    let end = |h0: f64, h1: f64, d0: f64, d1: f64| {
        let s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
        if s * d0 <= 0.0 {
            0.0
        } else if d0 * d1 <= 0.0 && s.abs() > 3.0 * d0.abs() {
            3.0 * d0
        } else {
            s
        }
    };
    m[0] = end(h[0], h[1], d[0], d[1]);
    m[n - 1] = end(h[n - 2], h[n - 3], d[n - 2], d[n - 3]);
    m
}

impl MonotoneCubic {
    /// Builds the curve; x must increase strictly and y must not decrease.
    pub fn new(x: Vec<f64>, y: Vec<f64>) -> Result<Self, PchipError> {
        let n = x.len();
        if n < 2 || y.len() != n {
            return Err(PchipError::TooFew(n.min(y.len())));
        }
        for k in 0..n {
            if !x[k].is_finite()
                || !y[k].is_finite()
                || (k > 0 && (x[k] <= x[k - 1] || y[k] < y[k - 1]))
            {
                return Err(PchipError::NotMonotone(k));
            }
        }
        let m = fritsch_carlson_slopes(&x, &y);
        let keys = (0..n)
            .map(|k| {
                let hin = if k > 0 { x[k] - x[k - 1] } else { 0.0 };
                let hout = if k + 1 < n { x[k + 1] - x[k] } else { 0.0 };
                Key::new(
                    x[k],
                    y[k],
                    Interpolation::StrokeBezier(y[k] - m[k] * hin / 3.0, y[k] + m[k] * hout / 3.0),
                )
            })
            .collect();
        Ok(Self {
            x,
            y,
            m,
            spline: Spline::from_vec(keys),
        })
    }

    /// Knot abscissae.
    pub fn xs(&self) -> &[f64] {
        &self.x
    }
    /// Knot values.
    pub fn ys(&self) -> &[f64] {
        &self.y
    }
    /// Knot slopes.
    pub fn slopes(&self) -> &[f64] {
        &self.m
    }

    /// Value at `x`, clamped to the end values outside the knots.
    pub fn eval(&self, x: f64) -> f64 {
        let n = self.x.len();
        if x.is_nan() {
            return f64::NAN;
        }
        if x <= self.x[0] {
            return self.y[0];
        }
        if x >= self.x[n - 1] {
            return self.y[n - 1];
        }
        self.spline.clamped_sample(x).unwrap_or(f64::NAN)
    }

    /// Derivative at `x` (Hermite form), 0 outside the knots.
    pub fn derivative(&self, x: f64) -> f64 {
        let n = self.x.len();
        if !(x > self.x[0] && x < self.x[n - 1]) {
            return 0.0;
        }
        let k = self.x.partition_point(|&v| v <= x) - 1;
        let h = self.x[k + 1] - self.x[k];
        let t = (x - self.x[k]) / h;
        let (y0, y1, m0, m1) = (self.y[k], self.y[k + 1], self.m[k], self.m[k + 1]);
        let dh00 = 6.0 * t * t - 6.0 * t;
        let dh10 = 3.0 * t * t - 4.0 * t + 1.0;
        let dh01 = -dh00;
        let dh11 = 3.0 * t * t - 2.0 * t;
        (dh00 * y0 + dh01 * y1) / h + dh10 * m0 + dh11 * m1
    }

    /// The `x` where the curve reaches `y` (bisection to 1e-12 of the knot span);
    /// clamped to the knot range.
    pub fn inverse(&self, y: f64) -> f64 {
        let n = self.x.len();
        if y <= self.y[0] {
            return self.x[0];
        }
        if y >= self.y[n - 1] {
            return self.x[n - 1];
        }
        let k = self.y.partition_point(|&v| v <= y).clamp(1, n - 1);
        let (mut lo, mut hi) = (self.x[k - 1], self.x[k]);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if self.eval(mid) < y {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-12 * (self.x[n - 1] - self.x[0]) {
                break;
            }
        }
        0.5 * (lo + hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Monotone data give a monotone curve through every knot.
        #[test]
        fn pchip_is_monotone_and_interpolates(steps in proptest::collection::vec((0.01f64..2.0, 0.0f64..3.0), 2..30)) {
            let mut x = vec![0.0];
            let mut y = vec![0.0];
            for (dx, dy) in &steps {
                x.push(x.last().unwrap() + dx);
                // Many flat runs and sudden jumps: where Catmull-Rom overshoots.
                y.push(y.last().unwrap() + if *dy < 1.5 { 0.0 } else { *dy });
            }
            let c = MonotoneCubic::new(x.clone(), y.clone()).unwrap();
            for k in 0..x.len() {
                prop_assert!((c.eval(x[k]) - y[k]).abs() < 1e-9);
            }
            let (a, b) = (x[0], *x.last().unwrap());
            let mut prev = c.eval(a);
            for i in 1..=2000 {
                let v = c.eval(a + (b - a) * i as f64 / 2000.0);
                prop_assert!(v >= prev - 1e-12, "not monotone");
                prop_assert!(v >= y[0] - 1e-12 && v <= *y.last().unwrap() + 1e-12);
                prev = v;
            }
        }

        /// The analytic derivative matches finite differences.
        #[test]
        fn derivative_matches_finite_differences(t in 0.02f64..0.98) {
            let x: Vec<f64> = (0..12).map(|k| k as f64 * 0.7 + (k as f64).sin() * 0.2).collect();
            let y: Vec<f64> = x.iter().map(|v| v + 0.3 * v.sin()).collect();
            let c = MonotoneCubic::new(x.clone(), y).unwrap();
            let p = x[0] + t * (x[11] - x[0]);
            prop_assume!(x.iter().all(|k| (k - p).abs() > 1e-4));
            let e = 1e-6;
            let fd = (c.eval(p + e) - c.eval(p - e)) / (2.0 * e);
            prop_assert!((fd - c.derivative(p)).abs() < 1e-5, "{fd} vs {}", c.derivative(p));
            prop_assert!((c.inverse(c.eval(p)) - p).abs() < 1e-9);
        }
    }

    #[test]
    fn catmull_rom_of_the_splines_crate_overshoots_where_pchip_does_not() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let keys = x
            .iter()
            .zip(&y)
            .map(|(&a, &b)| Key::new(a, b, Interpolation::CatmullRom))
            .collect();
        let cr = Spline::from_vec(keys);
        let pc = MonotoneCubic::new(x.to_vec(), y.to_vec()).unwrap();
        let (mut cr_min, mut pc_min) = (0.0f64, 0.0f64);
        for i in 0..=300 {
            let t = 1.0 + 3.0 * i as f64 / 300.0;
            if let Some(v) = cr.sample(t) {
                cr_min = cr_min.min(v);
            }
            pc_min = pc_min.min(pc.eval(t));
        }
        assert!(cr_min < -0.01, "Catmull-Rom dips below the data: {cr_min}");
        assert!(pc_min >= 0.0);
        assert!(MonotoneCubic::new(vec![0.0, 1.0, 1.0], vec![0.0, 1.0, 2.0]).is_err());
    }
}
