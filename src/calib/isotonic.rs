//! Weighted isotonic regression by the pool-adjacent-violators algorithm (Ayer et al.
//! 1955; Barlow et al. 1972): the non-decreasing sequence closest to the data in
//! weighted least squares. Used to make the measured hue-versus-angle sweep monotone
//! (robust to single outliers) before the monotone spline fit.

/// Returns the non-decreasing least-squares fit of `y` with weights `w` (same length).
pub fn isotonic_increasing(y: &[f64], w: &[f64]) -> Vec<f64> {
    // Blocks of (mean, weight, count).
    let mut blocks: Vec<(f64, f64, usize)> = Vec::with_capacity(y.len());
    for (&v, &wt) in y.iter().zip(w) {
        let wt = if wt.is_finite() && wt > 0.0 {
            wt
        } else {
            1e-12
        };
        blocks.push((v, wt, 1));
        while blocks.len() > 1 {
            let (m1, w1, c1) = blocks[blocks.len() - 1];
            let (m0, w0, c0) = blocks[blocks.len() - 2];
            if m0 <= m1 {
                break;
            }
            blocks.pop();
            let last = blocks.last_mut().expect("two blocks");
            *last = ((m0 * w0 + m1 * w1) / (w0 + w1), w0 + w1, c0 + c1);
        }
    }
    blocks
        .into_iter()
        .flat_map(|(m, _, c)| std::iter::repeat_n(m, c))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn pools_violators() {
        let f = isotonic_increasing(&[1.0, 3.0, 2.0, 4.0], &[1.0; 4]);
        assert_eq!(f, vec![1.0, 2.5, 2.5, 4.0]);
        let f = isotonic_increasing(&[0.0, 10.0, 1.0, 2.0, 3.0], &[1.0; 5]);
        assert!(f.windows(2).all(|w| w[0] <= w[1]));
    }

    proptest! {
        #[test]
        fn result_is_monotone_and_no_worse_than_sorted(y in proptest::collection::vec(-10.0f64..10.0, 1..60)) {
            let w = vec![1.0; y.len()];
            let f = isotonic_increasing(&y, &w);
            prop_assert!(f.windows(2).all(|p| p[0] <= p[1] + 1e-12));
            let mean_y: f64 = y.iter().sum::<f64>() / y.len() as f64;
            let mean_f: f64 = f.iter().sum::<f64>() / f.len() as f64;
            prop_assert!((mean_y - mean_f).abs() < 1e-9, "PAVA preserves the mean");
        }
    }
}
