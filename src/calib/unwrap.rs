//! Unwrapping the hue along a calibration sweep.
//!
//! The filter's colours R→B→G→Y→R run *down* the hue circle, 360° every four rings, so
//! the wrapped hue repeats 5.5 times over the default filter. Along a sweep sorted by
//! angle, each step is taken the short way round ([`crate::hue::unwrap_delta_deg`]);
//! the result is expressed as the **hue descent** `u = h₀ − H` (degrees, growing with
//! θ from 0 in the central dead zone), where `h₀` is the dead zone's hue and `H` the
//! unwrapped hue. A step is only resolvable while the true change stays well below
//! 180°; steps above [`MAX_STEP_DEG`] or clearly backwards are refused as too coarse.

use crate::hue::unwrap_delta_deg;

/// Largest hue step accepted between neighbouring sweep samples, degrees.
pub const MAX_STEP_DEG: f64 = 120.0;

/// One angle of a sweep, ready to unwrap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HueSample {
    /// Reflected-ray angle θ = 2α, degrees.
    pub theta_deg: f64,
    /// Wrapped hue, degrees.
    pub hue_deg: f64,
    /// Standard error of the hue, degrees.
    pub sigma_deg: f64,
}

/// The unwrapped sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Unwrapped {
    /// Hue of the dead zone (θ ≈ 0), degrees.
    pub origin_deg: f64,
    /// Hue descent per sample, degrees.
    pub u_deg: Vec<f64>,
    /// Tolerance under which the hue counts as unchanged, degrees.
    pub u_tolerance_deg: f64,
    /// Index of the first sample out of the dead zone.
    pub first_live: usize,
    /// Index one past the last sample before the outer plateau.
    pub end_live: usize,
}

/// Why a sweep cannot be unwrapped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum UnwrapError {
    /// Too few valid samples.
    #[error(
        "only {0} angles gave a usable hue; at least 8 are needed (is the plate lit and in view?)"
    )]
    TooFew(usize),
    /// A step too large to unwrap.
    #[error(
        "sweep step too coarse to unwrap: the hue changed by {step_deg:.1}° between θ = {from_deg:.4}° and {to_deg:.4}° (at most {MAX_STEP_DEG}° can be resolved); use a step at most {suggest_deg:.4}° in α"
    )]
    TooCoarse {
        /// θ before, degrees.
        from_deg: f64,
        /// θ after, degrees.
        to_deg: f64,
        /// The hue step (short way), degrees.
        step_deg: f64,
        /// Suggested tilt step α, degrees.
        suggest_deg: f64,
    },
    /// The sweep does not start in the dead zone.
    #[error(
        "the sweep does not start in the central dead zone (hue changes by {0:.2}° over its first angles): start it at α = 0, with at least two angles in the dead zone (α < 0.065° on the paper's system)"
    )]
    NoDeadZone(f64),
}

/// Unwraps samples sorted by θ (increasing).
pub fn unwrap_sweep(samples: &[HueSample]) -> Result<Unwrapped, UnwrapError> {
    let n = samples.len();
    if n < 8 {
        return Err(UnwrapError::TooFew(n));
    }
    let mut sig: Vec<f64> = samples
        .iter()
        .map(|s| s.sigma_deg)
        .filter(|s| s.is_finite())
        .collect();
    sig.sort_by(f64::total_cmp);
    let sigma = sig.get(sig.len() / 2).copied().unwrap_or(0.01);
    let tol = (8.0 * sigma).max(0.05);
    let mut unwrapped = Vec::with_capacity(n);
    let mut acc = samples[0].hue_deg;
    unwrapped.push(acc);
    for k in 1..n {
        let d = unwrap_delta_deg(samples[k - 1].hue_deg, samples[k].hue_deg);
        // Hue must go down; an upward jump beyond noise means an aliased (too big) step.
        if d.abs() > MAX_STEP_DEG || d > (30.0f64).max(10.0 * tol) {
            let dtheta = samples[k].theta_deg - samples[k - 1].theta_deg;
            let true_step = if d > 0.0 { 360.0 - d } else { -d };
            return Err(UnwrapError::TooCoarse {
                from_deg: samples[k - 1].theta_deg,
                to_deg: samples[k].theta_deg,
                step_deg: true_step,
                suggest_deg: 0.5 * dtheta * 0.5 * MAX_STEP_DEG / true_step,
            });
        }
        acc += d;
        unwrapped.push(acc);
    }
    // The dead zone: leading samples whose hue stays within tolerance of the first.
    let origin = samples[0].hue_deg;
    let u: Vec<f64> = unwrapped.iter().map(|h| samples[0].hue_deg - h).collect();
    let first_live = u.iter().position(|&v| v.abs() > tol).unwrap_or(n);
    if first_live < 2 {
        return Err(UnwrapError::NoDeadZone(u[1].abs()));
    }
    let dead: Vec<f64> = unwrapped[..first_live].to_vec();
    let origin_unwrapped = dead.iter().sum::<f64>() / dead.len() as f64;
    let shift = origin - origin_unwrapped;
    let u: Vec<f64> = u.iter().map(|v| v + shift).collect();
    let u_max = u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let end_live = u
        .iter()
        .position(|&v| v >= u_max - tol)
        .map_or(n, |k| k + 1);
    if end_live.saturating_sub(first_live) < 4 {
        return Err(UnwrapError::TooFew(end_live.saturating_sub(first_live)));
    }
    Ok(Unwrapped {
        origin_deg: origin_unwrapped.rem_euclid(360.0),
        u_deg: u,
        u_tolerance_deg: tol,
        first_live,
        end_live,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synth(step: f64) -> Vec<HueSample> {
        // Dead zone to θ = 0.13°, then the hue falls 330° per degree θ, plateau after 5.85°.
        (0..)
            .map(|k| k as f64 * step)
            .take_while(|&t| t <= 6.0)
            .map(|t| {
                let u = (t.clamp(0.13, 5.85) - 0.13) * 330.0;
                HueSample {
                    theta_deg: t,
                    hue_deg: (3.0 - u).rem_euclid(360.0),
                    sigma_deg: 0.01,
                }
            })
            .collect()
    }

    #[test]
    fn unwraps_a_fine_sweep() {
        let s = synth(0.02);
        let u = unwrap_sweep(&s).unwrap();
        assert!((u.origin_deg - 3.0).abs() < 1e-9);
        assert!((u.u_deg.last().unwrap() - 5.72 * 330.0).abs() < 1e-6);
        assert!((s[u.first_live].theta_deg - 0.14).abs() < 1e-9);
        assert!((s[u.end_live - 1].theta_deg - 5.86).abs() < 0.011);
    }

    #[test]
    fn refuses_a_coarse_sweep_and_says_by_how_much() {
        let e = unwrap_sweep(&synth(0.5)).unwrap_err();
        match e {
            UnwrapError::TooCoarse {
                step_deg,
                suggest_deg,
                ..
            } => {
                assert!(step_deg > 120.0, "{step_deg}");
                assert!(suggest_deg <= 0.125, "{suggest_deg}");
            }
            other => panic!("{other}"),
        }
        assert!(e_msg(&synth(0.5)).contains("too coarse"));
    }

    fn e_msg(s: &[HueSample]) -> String {
        unwrap_sweep(s).unwrap_err().to_string()
    }
}
