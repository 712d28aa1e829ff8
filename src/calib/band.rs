//! The calibration's own uncertainty, for `fit.json` (schema 3): the band u_cal(θ), the
//! standard uncertainty of the fitted curve θ(u), and the repeatability between
//! repeated frames.
//!
//! * [`curve_band`]: the live samples in θ order, cut into [`BAND_BINS`] bins of equal
//!   count; per bin its mean θ and the curve's error. A held-out residual is not that
//!   error: it adds the sample's own noise σ_θ (σ of its hue through dθ/du) and the
//!   error of a curve with a gap twice the spacing where the sample was left out. So
//!   per bin, with e₂² = mean(r²) − mean(σ_θ²) of the 5-fold residuals (gap 2Δ) and
//!   e₄² the same of the wide cross-validation (gap 4Δ, [`crate::calib::smooth`]), the
//!   interpolation error at the full curve's spacing Δ follows from the measured
//!   order, e_Δ = e₂ · clamp(e₂/e₄, ½, 1) (error ∝ Δᵖ: e₂/e₄ = 2⁻ᵖ; never a faster
//!   fall than first order, p = 1, all the Fritsch–Carlson cubic keeps at a kink such
//!   as a ring's edge: on the simulator the wide and narrow gaps fall as p ≈ 2 while the
//!   check on tilts between the sweep's angles falls as p ≈ 1.4; taken at the gap's
//!   centre, where it is largest), and
//!   u_cal² = e_Δ² + mean(σ_θ²)/block (the noise the knots keep, partly counted in e₂
//!   already: conservative; a fit whose hue was smoothed over θ first, one sample per
//!   knot, takes no credit for it here). The fall is a spacing law for one sample per knot only:
//!   with blocks of several samples both cross-validations keep block means of 4/5 of
//!   the samples, so there e_Δ = e₂. Schema-2 files hold
//!   the held-out RMS per bin, larger than this: they still read, conservatively.
//!   [`crate::calib::fitfile::Residuals::u_theta_deg`] interpolates the band.
//! * [`repeatability_deg`]: the pooled standard deviation of θ between the repeats of
//!   each forward angle (`--repeats` ≥ 2), the hue spread turned into θ through the
//!   fitted curve's slope, degrees.

use crate::calib::fit::SampleResidual;
use crate::calib::fitfile::BandPoint;
use crate::calib::pchip::MonotoneCubic;
use crate::calib::sweepfile::{Pass, SweepRow};
use crate::hue::unwrap_delta_deg;
use std::collections::BTreeMap;

/// Bins of the band.
pub const BAND_BINS: usize = 8;

/// The curve's standard uncertainty per θ bin (see the module doc); empty with fewer
/// than 2 samples per bin. `block` is the fit's samples per knot.
pub fn curve_band(samples: &[SampleResidual], block: usize) -> Vec<BandPoint> {
    let mut live: Vec<&SampleResidual> = samples
        .iter()
        .filter(|s| s.live && s.heldout_deg.is_finite())
        .collect();
    if live.len() < 2 * BAND_BINS {
        return vec![];
    }
    live.sort_by(|a, b| a.theta_deg.total_cmp(&b.theta_deg));
    (0..BAND_BINS)
        .map(|b| {
            let bin = &live[b * live.len() / BAND_BINS..(b + 1) * live.len() / BAND_BINS];
            let mean = |f: &dyn Fn(&SampleResidual) -> f64| {
                let v: Vec<f64> = bin.iter().map(|s| f(s)).filter(|v| v.is_finite()).collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            };
            let noise2 = mean(&|s| s.sigma_theta_deg.powi(2)).unwrap_or(0.0);
            let excess = |r2: Option<f64>| r2.map(|r2| (r2 - noise2).max(0.0).sqrt());
            let e2 = excess(mean(&|s| s.heldout_deg.powi(2))).unwrap_or(0.0);
            let e4 = excess(mean(&|s| s.heldout_wide_deg.powi(2)));
            // At least first order, all the Fritsch–Carlson cubic keeps at a kink; none
            // with blocks of several samples, whose knots the gaps do not space out.
            let fall = match e4 {
                Some(e4) if e4 > e2 && block <= 1 => (e2 / e4).max(0.5),
                _ => 1.0,
            };
            BandPoint {
                theta_deg: bin.iter().map(|s| s.theta_deg).sum::<f64>() / bin.len() as f64,
                u_deg: (e2 * fall).hypot((noise2 / block.max(1) as f64).sqrt()),
            }
        })
        .collect()
}

/// Pooled θ standard deviation between repeats of the same forward angle, degrees;
/// `None` without repeats. `u_of_hue` gives the unwrapped hue descent of a frame's hue
/// near a known one (the fit's own unwrapping).
pub fn repeatability_deg(
    rows: &[SweepRow],
    curve: &MonotoneCubic,
    u_at: &BTreeMap<usize, f64>,
) -> Option<f64> {
    let mut groups: BTreeMap<usize, Vec<&SweepRow>> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.pass == Pass::Up && r.n_pixels > 0 && r.hue_deg.is_finite())
    {
        groups.entry(r.index).or_default().push(r);
    }
    let (lo, hi) = (curve.xs()[1], *curve.xs().last()?);
    let (mut ss, mut dof) = (0.0, 0usize);
    for (k, g) in groups.iter().filter(|(_, g)| g.len() >= 2) {
        let Some(&u) = u_at.get(k) else { continue };
        if !(u > lo && u < hi) {
            continue;
        }
        // Hue descents of the repeats around the first one's, then θ through the curve.
        let th: Vec<f64> = g
            .iter()
            .map(|r| curve.eval(u - unwrap_delta_deg(g[0].hue_deg, r.hue_deg)))
            .collect();
        let mean = th.iter().sum::<f64>() / th.len() as f64;
        ss += th.iter().map(|t| (t - mean).powi(2)).sum::<f64>();
        dof += th.len() - 1;
    }
    (dof > 0).then(|| (ss / dof as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(theta: f64, held: f64, wide: f64, sigma: f64) -> SampleResidual {
        SampleResidual {
            theta_deg: theta,
            u_deg: theta * 100.0,
            residual_deg: 0.0,
            heldout_deg: held,
            heldout_wide_deg: wide,
            sigma_theta_deg: sigma,
            live: true,
        }
    }

    /// Residuals ±a below θ = 2°, ±4a above (a = 0.001°), the wide ones four times
    /// larger (a second-order fall, taken as first order), no noise: the band is a/2
    /// and 2a, and follows θ.
    #[test]
    fn the_band_is_the_curve_error_at_the_full_spacing() {
        let s: Vec<SampleResidual> = (0..160)
            .map(|i| {
                let t = i as f64 * 0.025;
                let a = if t < 2.0 { 0.001 } else { 0.004 };
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                sample(
                    t,
                    sign * a,
                    if i % 3 == 1 { 4.0 * sign * a } else { f64::NAN },
                    0.0,
                )
            })
            .collect();
        let band = curve_band(&s, 1);
        assert_eq!(band.len(), BAND_BINS);
        assert!((band[0].u_deg - 0.0005).abs() < 1e-12, "{band:?}");
        assert!((band[BAND_BINS - 1].u_deg - 0.002).abs() < 1e-12);
        assert!(band.windows(2).all(|w| w[0].theta_deg < w[1].theta_deg));
        assert!(curve_band(&s[..10], 1).is_empty());
    }

    /// Residuals that are the samples' own noise only leave the knots' noise, σ/√block;
    /// a wide error no larger than the narrow one is never extrapolated down.
    #[test]
    fn noise_is_not_counted_as_curve_error_and_flat_errors_stay() {
        let sigma = 0.002;
        let noisy: Vec<SampleResidual> = (0..160)
            .map(|i| {
                let r = if i % 2 == 0 { sigma } else { -sigma };
                sample(i as f64 * 0.025, r, r, sigma)
            })
            .collect();
        for u in curve_band(&noisy, 4) {
            assert!((u.u_deg - sigma / 2.0).abs() < 1e-12, "{u:?}");
        }
        let flat: Vec<SampleResidual> = (0..160)
            .map(|i| sample(i as f64 * 0.025, 0.003, 0.002, 0.0))
            .collect();
        for u in curve_band(&flat, 1) {
            assert!((u.u_deg - 0.003).abs() < 1e-12, "{u:?}");
        }
    }

    /// A curve with kinks (as at the rings' edges), sampled with a little noise and
    /// fitted as a sweep is: per bin and over the range, the band against the fitted
    /// curve's true error at the gaps' centres (where a pixel's u falls worst).
    #[test]
    fn the_band_bounds_the_true_curve_error_without_being_vacuous() {
        for sigma in [2e-5, 1e-4] {
            band_against_truth(sigma);
        }
    }

    fn band_against_truth(sigma: f64) {
        use crate::calib::smooth::{Samples, smooth_fit};
        let g = |u: f64| 0.12 + 5.5 * u / 1980.0 + 0.02 * (u / 120.0).sin().abs();
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n = 300;
        let u: Vec<f64> = (1..=n).map(|k| k as f64 * 6.5).collect();
        let th: Vec<f64> = u
            .iter()
            .map(|&x| {
                let z: f64 = StandardNormal.sample(&mut rng);
                g(x) + sigma * z
            })
            .collect();
        let w = vec![1.0 / (sigma * sigma); n];
        let s = Samples {
            theta_deg: &th,
            u_deg: &u,
            weight: &w,
            anchor: (0.0, g(0.0) - 1e-3),
        };
        let fit = smooth_fit(&s, None).unwrap();
        let samples: Vec<SampleResidual> = (0..n)
            .map(|i| SampleResidual {
                theta_deg: th[i],
                u_deg: u[i],
                residual_deg: 0.0,
                heldout_deg: fit.heldout_deg[i],
                heldout_wide_deg: fit.heldout_wide_deg[i],
                sigma_theta_deg: sigma,
                live: true,
            })
            .collect();
        let band = curve_band(&samples, fit.block);
        let mid: Vec<(f64, f64)> = u
            .windows(2)
            .map(|p| 0.5 * (p[0] + p[1]))
            .map(|x| (g(x), fit.curve.eval(x) - g(x)))
            .collect();
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let u_all = rms(&band.iter().map(|b| b.u_deg).collect::<Vec<_>>());
        let e_all = rms(&mid.iter().map(|m| m.1).collect::<Vec<_>>());
        assert!(
            u_all <= 3.0 * e_all,
            "σ {sigma}: band {u_all} vs true {e_all}"
        );
        // Per bin (the bins' θ edges halfway between the band's points).
        for (k, b) in band.iter().enumerate() {
            let lo = if k == 0 {
                f64::MIN
            } else {
                0.5 * (band[k - 1].theta_deg + b.theta_deg)
            };
            let hi = band
                .get(k + 1)
                .map_or(f64::MAX, |c| 0.5 * (b.theta_deg + c.theta_deg));
            let e: Vec<f64> = mid
                .iter()
                .filter(|m| m.0 >= lo && m.0 < hi)
                .map(|m| m.1)
                .collect();
            assert!(
                b.u_deg >= rms(&e),
                "σ {sigma}, bin {k}: band {:.2e}, true {:.2e}",
                b.u_deg,
                rms(&e)
            );
        }
    }
}
