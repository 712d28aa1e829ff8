//! The monotone smoothing fit θ(u) of a sweep, its smoothness chosen from the data.
//!
//! An interpolant through every sample passes the camera's noise into the calibration
//! and leaves nothing to check (every residual is 0). Here:
//! 1. u(θ) is made non-decreasing by weighted isotonic regression (PAVA,
//!    [`crate::calib::isotonic`]); tied blocks become one knot (θ and u averaged).
//! 2. Consecutive knots are averaged in blocks of `block` (weighted): block means of a
//!    monotone sequence are monotone, so the Fritsch–Carlson cubic through them
//!    ([`crate::calib::pchip`]) is a monotone regression spline whose knot spacing grows
//!    with `block` (`block = 1` is the interpolant).
//! 3. Or, one knot per sample, u is first smoothed over θ by the Whittaker–Eilers
//!    penalised least squares ([`crate::calib::whittaker`], penalty λ on third
//!    differences): the noise is in u, θ is the stage's, and the smoother keeps the
//!    curve's bends at the sample scale that block means flatten.
//! 4. The candidate (`block` over [`BLOCKS`], or λ over [`PENALTIES`]) is chosen by
//!    K-fold cross-validation ([`FOLDS`] interleaved folds in θ
//!    order): each fold is fitted without its samples and predicts their θ from their
//!    *measured* u; the candidate with the lowest held-out RMS wins (the interpolant,
//!    then the smaller block or λ, on a tie). The held-out residuals of the chosen one
//!    are reported: an honest check of the calibration that can fail.
//! 5. For the curve's own error (the band of [`crate::calib::band`]) the chosen one is
//!    cross-validated once more with runs of [`WIDE_RUN`] consecutive samples held out,
//!    the run's middle sample predicted: a gap twice as wide as step 4's, so the two
//!    tell how fast the error falls with the sample spacing.
//!
//! Units: θ and u in degrees.

use crate::calib::isotonic::isotonic_increasing;
use crate::calib::pchip::MonotoneCubic;
use crate::calib::whittaker;

/// Folds of the cross-validation.
pub const FOLDS: usize = 5;

/// Consecutive samples held out together by the wide cross-validation (odd: the
/// middle one is predicted, at the centre of a gap of `WIDE_RUN + 1` sample spacings).
pub const WIDE_RUN: usize = 3;

/// Block sizes tried (samples per knot).
pub const BLOCKS: [usize; 7] = [1, 2, 3, 4, 6, 8, 12];

/// Penalties tried with one sample per knot (λ in samples, see
/// [`crate::calib::whittaker`]; the smoother's width grows as λ^(1/6) samples).
pub const PENALTIES: [f64; 6] = [0.03, 0.3, 3.0, 30.0, 300.0, 3000.0];

/// One way to smooth: samples per knot, and the penalty on u over θ (0: none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoother {
    /// Samples averaged per knot.
    pub block: usize,
    /// Whittaker penalty λ (with `block` 1).
    pub lambda: f64,
}

/// The live samples of a sweep, in θ order, with the dead zone's anchor knot.
#[derive(Debug, Clone)]
pub struct Samples<'a> {
    /// θ of each sample, degrees, increasing.
    pub theta_deg: &'a [f64],
    /// Measured hue descent of each sample, degrees.
    pub u_deg: &'a [f64],
    /// Weight of each sample (1/σ²).
    pub weight: &'a [f64],
    /// The anchor knot (u = 0 at the dead zone's last angle), `(u, θ)`.
    pub anchor: (f64, f64),
}

/// A fitted curve and its knots.
#[derive(Debug, Clone)]
pub struct Smoothed {
    /// The curve.
    pub curve: MonotoneCubic,
    /// Knot u, degrees (the anchor first).
    pub u_deg: Vec<f64>,
    /// Knot θ, degrees.
    pub theta_deg: Vec<f64>,
    /// Samples per knot.
    pub block: usize,
    /// The Whittaker penalty on u over θ (0: none).
    pub lambda: f64,
    /// Held-out residuals θ − fit(u) per sample (cross-validation of the chosen smoothing).
    pub heldout_deg: Vec<f64>,
    /// The wide cross-validation's residuals (step 5 of the module doc): the middle
    /// sample of each held-out run, NaN for the others.
    pub heldout_wide_deg: Vec<f64>,
}

/// Knots of the isotonic fit of the samples `keep` selects, smoothed by `m`.
fn knots(s: &Samples, keep: &[usize], m: Smoother) -> (Vec<f64>, Vec<f64>) {
    let u: Vec<f64> = keep.iter().map(|&i| s.u_deg[i]).collect();
    let w: Vec<f64> = keep.iter().map(|&i| s.weight[i]).collect();
    let th: Vec<f64> = keep.iter().map(|&i| s.theta_deg[i]).collect();
    let u = whittaker::smooth(&th, &u, &w, m.lambda).unwrap_or(u);
    let block = m.block;
    let iso = isotonic_increasing(&u, &w);
    // Tied isotonic blocks → one knot (θ averaged, weight summed).
    let mut tied: Vec<(f64, f64, f64)> = Vec::new();
    let mut k = 0;
    while k < iso.len() {
        let mut j = k;
        while j + 1 < iso.len() && iso[j + 1] <= iso[k] {
            j += 1;
        }
        let n = (j - k + 1) as f64;
        let wsum: f64 = w[k..=j].iter().sum();
        tied.push((iso[k], th[k..=j].iter().sum::<f64>() / n, wsum));
        k = j + 1;
    }
    let (mut ku, mut kt) = (vec![s.anchor.0], vec![s.anchor.1]);
    for chunk in tied.chunks(block.max(1)) {
        let wsum: f64 = chunk.iter().map(|c| c.2).sum();
        let u = chunk.iter().map(|c| c.0 * c.2).sum::<f64>() / wsum;
        let t = chunk.iter().map(|c| c.1).sum::<f64>() / chunk.len() as f64;
        if u > *ku.last().expect("anchor") && t > *kt.last().expect("anchor") {
            ku.push(u);
            kt.push(t);
        }
    }
    (ku, kt)
}

/// The held-out residuals of `m` by K-fold cross-validation, the samples held out
/// in runs of `run` consecutive ones (fold of sample i: (i / run) mod K), each run's
/// middle sample predicted (every sample when `run` is 1); NaN for the others and
/// where a fold's curve cannot predict (outside its range or degenerate).
fn cross_validate(s: &Samples, m: Smoother, run: usize) -> Vec<f64> {
    let n = s.theta_deg.len();
    let mut out = vec![f64::NAN; n];
    for fold in 0..FOLDS {
        let keep: Vec<usize> = (0..n).filter(|i| (i / run) % FOLDS != fold).collect();
        let (ku, kt) = knots(s, &keep, m);
        let Ok(curve) = MonotoneCubic::new(ku.clone(), kt) else {
            continue;
        };
        let (lo, hi) = (ku[0], *ku.last().expect("knots"));
        let predicted = |i: &usize| (i / run) % FOLDS == fold && i % run == run / 2;
        for i in (0..n).filter(predicted) {
            let u = s.u_deg[i];
            if (lo..=hi).contains(&u) {
                out[i] = s.theta_deg[i] - curve.eval(u);
            }
        }
    }
    out
}

fn rms(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.len() * 2 < v.len() {
        return f64::INFINITY;
    }
    (f.iter().map(|x| x * x).sum::<f64>() / f.len().max(1) as f64).sqrt()
}

/// Fits the samples with a given block size, or the cross-validated best of [`BLOCKS`]
/// and [`PENALTIES`] when `block` is `None` (penalties only where θ increases strictly,
/// as the smoother needs).
pub fn smooth_fit(
    s: &Samples,
    block: Option<usize>,
) -> Result<Smoothed, crate::calib::pchip::PchipError> {
    let plain = |block| Smoother { block, lambda: 0.0 };
    let candidates: Vec<Smoother> = match block {
        Some(b) => vec![plain(b.max(1))],
        None => std::iter::once(plain(1))
            .chain(
                PENALTIES
                    .iter()
                    .map(|&lambda| Smoother { block: 1, lambda }),
            )
            .chain(BLOCKS[1..].iter().map(|&b| plain(b)))
            .filter(|m| s.theta_deg.len() >= 4 * m.block * FOLDS)
            .filter(|m| m.lambda == 0.0 || s.theta_deg.windows(2).all(|p| p[1] > p[0]))
            .collect(),
    };
    let candidates = if candidates.is_empty() {
        vec![plain(1)]
    } else {
        candidates
    };
    let mut best: Option<(f64, Smoother, Vec<f64>)> = None;
    for m in candidates {
        let cv = cross_validate(s, m, 1);
        let e = rms(&cv);
        if best
            .as_ref()
            .is_none_or(|(be, _, _)| e < *be * (1.0 - 1e-9))
        {
            best = Some((e, m, cv));
        }
    }
    let (_, m, heldout_deg) = best.expect("one candidate at least");
    let all: Vec<usize> = (0..s.theta_deg.len()).collect();
    let (ku, kt) = knots(s, &all, m);
    let curve = MonotoneCubic::new(ku.clone(), kt.clone())?;
    Ok(Smoothed {
        curve,
        u_deg: ku,
        theta_deg: kt,
        block: m.block,
        lambda: m.lambda,
        heldout_deg,
        heldout_wide_deg: cross_validate(s, m, WIDE_RUN),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// θ = g(u) sampled with noise on θ: the cross-validated fit is closer to g than the
    /// interpolant, and smooths (a block over 1 or a penalty); without noise it keeps the interpolant's
    /// accuracy.
    #[test]
    fn noise_gets_smoothed_and_exact_data_stays_sharp() {
        let g = |u: f64| 0.12 + 5.5 * u / 1980.0 + 0.05 * (u / 150.0).sin();
        let n = 300;
        let u: Vec<f64> = (1..=n).map(|k| k as f64 * 6.5).collect();
        // Uniform in ±0.004° from a fixed hash of the index (SplitMix64's finaliser).
        let noise = |k: usize| {
            let mut z = (k as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            0.004 * ((z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
        };
        for sigma in [0.0, 1.0] {
            let th: Vec<f64> = u
                .iter()
                .enumerate()
                .map(|(k, &x)| g(x) + sigma * noise(k))
                .collect();
            let w = vec![1.0; n];
            let s = Samples {
                theta_deg: &th,
                u_deg: &u,
                weight: &w,
                anchor: (0.0, g(0.0) - 1e-3),
            };
            let err = |f: &Smoothed| {
                u.iter()
                    .skip(5)
                    .take(n - 10)
                    .map(|&x| (f.curve.eval(x) - g(x)).abs())
                    .fold(0.0, f64::max)
            };
            let interp = smooth_fit(&s, Some(1)).unwrap();
            let cv = smooth_fit(&s, None).unwrap();
            eprintln!(
                "sigma {sigma}: interp {:.2e}, cv {:.2e} (block {}, λ {})",
                err(&interp),
                err(&cv),
                cv.block,
                cv.lambda
            );
            if sigma > 0.0 {
                assert!(cv.block > 1 || cv.lambda > 0.0, "noise calls for smoothing");
                assert!(
                    err(&cv) < 0.7 * err(&interp),
                    "{} vs {}",
                    err(&cv),
                    err(&interp)
                );
                assert!(rms(&cv.heldout_deg) > 0.0);
            } else {
                assert!(err(&cv) < 2e-5, "exact data stays sharp: {}", err(&cv));
            }
        }
    }
}
