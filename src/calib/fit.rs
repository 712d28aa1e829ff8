//! From a recorded sweep to the calibration: θ as a strictly increasing function of the
//! hue descent u.
//!
//! 1. Repeats at one angle are combined by a circular mean weighted by `1/σ²`.
//! 2. The hue is unwrapped along θ ([`crate::calib::unwrap`]); the central dead zone
//!    and the outer plateau (where the hue stops changing) are cut off.
//! 3. θ(u) is a monotone smoothing fit ([`crate::calib::smooth`]): the hue smoothed
//!    over θ (a Whittaker penalty) or block means of the knots, isotonic regression,
//!    the Fritsch–Carlson cubic through them, anchored at u = 0 on the dead zone's
//!    last angle; the smoothness is chosen by 5-fold cross-validation
//!    ([`Smoothing::CrossValidated`], the default), or a block is given.
//!
//! Reported: per-sample residuals (in-sample and held out), the held-out RMS and max,
//! the local θ uncertainty `σ_u · dθ/du` from the hue noise, and the hysteresis between
//! forward and return passes. θ = 2α in degrees.

use crate::calib::fitfile::*;
use crate::calib::pchip::MonotoneCubic;
use crate::calib::smooth::{Samples, smooth_fit};
use crate::calib::sweepfile::{Pass, SweepRow};
use crate::calib::unwrap::{HueSample, UnwrapError, unwrap_sweep};
use crate::hue::unwrap_delta_deg;
use crate::optics::system::SystemDefinition;
use std::collections::BTreeMap;

/// Why a sweep cannot be fitted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    /// Unwrapping failed.
    #[error(transparent)]
    Unwrap(#[from] UnwrapError),
    /// The knots are degenerate.
    #[error("the sweep gives a degenerate curve ({0}); measure more angles in the valid range")]
    Degenerate(String),
}

/// One sample's fit diagnostics.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SampleResidual {
    /// θ of the sample, degrees.
    pub theta_deg: f64,
    /// Hue descent, degrees.
    pub u_deg: f64,
    /// θ − fit(u), degrees.
    pub residual_deg: f64,
    /// θ − fit(u) with the sample's fold left out of the fit (cross-validation), degrees.
    pub heldout_deg: f64,
    /// θ − fit(u) with the run of [`crate::calib::smooth::WIDE_RUN`] samples around this
    /// one left out (the wide cross-validation), degrees; NaN for a sample that is not
    /// a run's middle.
    pub heldout_wide_deg: f64,
    /// Local θ uncertainty from the hue noise, degrees.
    pub sigma_theta_deg: f64,
    /// In the fitted range (false: dead zone or outer plateau).
    pub live: bool,
}

/// Everything the fit produced.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The file to write.
    pub fit: FitFile,
    /// Per-sample diagnostics, θ order.
    pub samples: Vec<SampleResidual>,
}

/// Inputs besides the rows.
#[derive(Debug, Clone)]
pub struct FitContext {
    /// System definition used for the sweep.
    pub system: SystemDefinition,
    /// Camera settings.
    pub camera: serde_json::Value,
    /// Stage identity.
    pub stage: serde_json::Value,
    /// Date of the sweep.
    pub date: String,
    /// SHA-256 of the sweep file.
    pub sweep_sha256: String,
    /// How smooth the curve is.
    pub smoothing: Smoothing,
}

/// The smoothness of θ(u).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Smoothing {
    /// Chosen by cross-validation (the default).
    #[default]
    CrossValidated,
    /// Knots from blocks of this many samples (1: the interpolant).
    Block(usize),
}

struct Combined {
    theta_deg: f64,
    hue_deg: f64,
    sigma_deg: f64,
}

fn combine(rows: &[&SweepRow]) -> Option<Combined> {
    let good: Vec<&&SweepRow> = rows
        .iter()
        .filter(|r| r.n_pixels > 0 && r.hue_deg.is_finite())
        .collect();
    if good.is_empty() {
        return None;
    }
    let (mut c, mut s, mut wsum, mut th) = (0.0, 0.0, 0.0, 0.0);
    for r in &good {
        let sigma = (r.spread_deg / (r.n_pixels as f64).sqrt()).max(1e-4);
        let w = 1.0 / (sigma * sigma);
        c += w * r.hue_deg.to_radians().cos();
        s += w * r.hue_deg.to_radians().sin();
        wsum += w;
        th += 2.0 * r.stage_deg;
    }
    let n = good.len() as f64;
    Some(Combined {
        theta_deg: th / n,
        hue_deg: s.atan2(c).to_degrees().rem_euclid(360.0),
        sigma_deg: (1.0 / wsum).sqrt(),
    })
}

fn by_index(rows: &[SweepRow], pass: Pass) -> BTreeMap<usize, Combined> {
    let mut groups: BTreeMap<usize, Vec<&SweepRow>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.pass == pass) {
        groups.entry(r.index).or_default().push(r);
    }
    groups
        .into_iter()
        .filter_map(|(k, g)| combine(&g).map(|c| (k, c)))
        .collect()
}

/// Fits the forward pass of a sweep (and measures hysteresis against the return pass).
pub fn fit_sweep(rows: &[SweepRow], ctx: &FitContext) -> Result<FitOutcome, FitError> {
    let up = by_index(rows, Pass::Up);
    let mut pts: Vec<(usize, &Combined)> = up.iter().map(|(k, c)| (*k, c)).collect();
    pts.sort_by(|a, b| a.1.theta_deg.total_cmp(&b.1.theta_deg));
    let samples: Vec<HueSample> = pts
        .iter()
        .map(|(_, c)| HueSample {
            theta_deg: c.theta_deg,
            hue_deg: c.hue_deg,
            sigma_deg: c.sigma_deg,
        })
        .collect();
    let uw = unwrap_sweep(&samples)?;
    let (a, b) = (uw.first_live, uw.end_live);
    let theta: Vec<f64> = samples[a..b].iter().map(|s| s.theta_deg).collect();
    let w: Vec<f64> = samples[a..b]
        .iter()
        .map(|s| 1.0 / s.sigma_deg.max(1e-4).powi(2))
        .collect();
    let block = match ctx.smoothing {
        Smoothing::CrossValidated => None,
        Smoothing::Block(n) => Some(n),
    };
    let fitted = smooth_fit(
        &Samples {
            theta_deg: &theta,
            u_deg: &uw.u_deg[a..b],
            weight: &w,
            anchor: (0.0, samples[a - 1].theta_deg),
        },
        block,
    )
    .map_err(|e| FitError::Degenerate(e.to_string()))?;
    let (ku, kt, curve) = (fitted.u_deg, fitted.theta_deg, fitted.curve);
    let mut sig_sorted: Vec<f64> = samples.iter().map(|s| s.sigma_deg).collect();
    sig_sorted.sort_by(f64::total_cmp);
    let hue_sigma = sig_sorted[sig_sorted.len() / 2];
    let out: Vec<SampleResidual> = samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let u = uw.u_deg[i];
            let live = i >= a && i < b;
            SampleResidual {
                theta_deg: s.theta_deg,
                u_deg: u,
                residual_deg: if live {
                    s.theta_deg - curve.eval(u)
                } else {
                    f64::NAN
                },
                heldout_deg: if live {
                    fitted.heldout_deg[i - a]
                } else {
                    f64::NAN
                },
                heldout_wide_deg: if live {
                    fitted.heldout_wide_deg[i - a]
                } else {
                    f64::NAN
                },
                sigma_theta_deg: if live {
                    s.sigma_deg * curve.derivative(u)
                } else {
                    f64::NAN
                },
                live,
            }
        })
        .collect();
    let live: Vec<&SampleResidual> = out.iter().filter(|r| r.live).collect();
    let rms = (live.iter().map(|r| r.residual_deg.powi(2)).sum::<f64>() / live.len() as f64).sqrt();
    let max_abs = live
        .iter()
        .map(|r| r.residual_deg.abs())
        .fold(0.0, f64::max);
    let held: Vec<f64> = live
        .iter()
        .map(|r| r.heldout_deg)
        .filter(|v| v.is_finite())
        .collect();
    let heldout_rms = (held.iter().map(|v| v * v).sum::<f64>() / held.len().max(1) as f64).sqrt();
    let heldout_max = held.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let hysteresis = hysteresis_deg(rows, &up, &uw.u_deg, &pts, &curve);
    let u_at: BTreeMap<usize, f64> = pts
        .iter()
        .zip(&uw.u_deg)
        .map(|((k, _), u)| (*k, *u))
        .collect();
    let repeatability = crate::calib::band::repeatability_deg(rows, &curve, &u_at);
    let sigma_knots: Vec<f64> = ku
        .iter()
        .map(|&u| hue_sigma * curve.derivative(u))
        .collect();
    let mut fit = FitFile {
        format: FIT_FORMAT.into(),
        version: FIT_VERSION,
        hue: HueSpec {
            definition: HUE_DEFINITION.into(),
            origin_deg: uw.origin_deg,
            direction: "decreasing".into(),
            wrap_period_deg: 360.0,
        },
        curve: Curve {
            kind: "pchip-fritsch-carlson".into(),
            block: Some(fitted.block),
            penalty: (fitted.lambda > 0.0).then_some(fitted.lambda),
            u_deg: ku.clone(),
            theta_deg: kt.clone(),
            sigma_theta_deg: sigma_knots,
        },
        valid: Valid {
            theta_min_deg: kt[0],
            theta_max_deg: *kt.last().expect("knots"),
            u_min_deg: ku[0],
            u_max_deg: *ku.last().expect("knots"),
        },
        dead_zone: DeadZone {
            theta_max_deg: samples[a - 1].theta_deg,
            u_tolerance_deg: uw.u_tolerance_deg,
        },
        residuals: Residuals {
            n: live.len(),
            rms_deg: rms,
            max_abs_deg: max_abs,
            heldout_rms_deg: Some(heldout_rms),
            heldout_max_deg: Some(heldout_max),
            hysteresis_deg: hysteresis,
            band: vec![],
            repeatability_deg: repeatability,
            local: live
                .iter()
                .map(|r| crate::calib::fitfile::BandPoint {
                    theta_deg: r.theta_deg,
                    u_deg: r.residual_deg.abs(),
                })
                .collect(),
        },
        noise: Noise {
            hue_sigma_deg: hue_sigma,
        },
        system: ctx.system.clone(),
        camera: ctx.camera.clone(),
        provenance: Provenance {
            sweep_sha256: ctx.sweep_sha256.clone(),
            stage: ctx.stage.clone(),
            date: ctx.date.clone(),
            tool: format!("oneshot-brdf {}", env!("CARGO_PKG_VERSION")),
        },
        colour_locus: {
            let order: Vec<(usize, f64)> = pts.iter().map(|(k, c)| (*k, c.theta_deg)).collect();
            crate::calib::locus::ColourLocus::from_sweep(rows, &order, &uw.u_deg)
        },
    };

    fit.residuals.band = crate::calib::band::curve_band(&out, fitted.block);
    fit.residuals
        .local
        .sort_by(|a, b| a.theta_deg.total_cmp(&b.theta_deg));
    Ok(FitOutcome { fit, samples: out })
}

/// Mean θ(return) − θ(forward) over angles measured in both passes, via the fit.
fn hysteresis_deg(
    rows: &[SweepRow],
    up: &BTreeMap<usize, Combined>,
    u_up: &[f64],
    order: &[(usize, &Combined)],
    curve: &MonotoneCubic,
) -> Option<f64> {
    let down = by_index(rows, Pass::Down);
    let u_of: BTreeMap<usize, f64> = order.iter().zip(u_up).map(|((k, _), u)| (*k, *u)).collect();
    let diffs: Vec<f64> = down
        .iter()
        .filter_map(|(k, d)| {
            let (c, u) = (up.get(k)?, *u_of.get(k)?);
            let ud = u - unwrap_delta_deg(c.hue_deg, d.hue_deg);
            let (lo, hi) = (curve.xs()[1], *curve.xs().last()?);
            (u > lo && u < hi).then(|| curve.eval(ud) - curve.eval(u))
        })
        .collect();
    (!diffs.is_empty()).then(|| diffs.iter().sum::<f64>() / diffs.len() as f64)
}
