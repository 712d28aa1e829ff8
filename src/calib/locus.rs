//! The filter's colour locus: the colour a level pixel sees at each ray angle θ, as
//! the sweep measured it, stored in `fit.json` (schema 4, `colour_locus`) so that
//! `reconstruct` can tell a pixel whose colour lies on the locus from one that mixes
//! the colours of several angles ([`crate::reconstruct::blur`]: a lens that blurs
//! the image at the sensor).
//!
//! Per sweep angle of the forward pass: θ (degrees), the hue descent u (degrees, as
//! [`crate::calib::unwrap`] gives it, made non-decreasing), the HSV saturation as the
//! frame's mean chroma over its mean brightness ([`crate::hue`]: per-pixel statistics,
//! so the noise's upward bias of the chroma is in it, as in an image's pixels) and
//! the brightness relative to the sweep's brightest angle. A colour on the locus at descent u is
//! the HSV colour (origin − u, saturation(u), brightness(u)); between samples the
//! locus is interpolated linearly.

use crate::calib::sweepfile::{Pass, SweepRow};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The colour locus, sampled at the sweep's angles (all vectors of one length,
/// θ and u non-decreasing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColourLocus {
    /// Ray angle θ = 2α of each sample, degrees.
    pub theta_deg: Vec<f64>,
    /// Hue descent u of each sample, degrees.
    pub u_deg: Vec<f64>,
    /// HSV saturation (chroma / brightness, 0–1) of each sample.
    pub saturation: Vec<f64>,
    /// Brightness of each sample over the brightest sample's (0–1).
    pub brightness_rel: Vec<f64>,
}

impl ColourLocus {
    /// The locus of a sweep's forward pass: `order` lists the plan indices of the
    /// samples sorted by θ with their θ, and `u_deg` their hue descents (as the fit
    /// unwrapped them). Repeats at one angle are averaged. None with fewer than two
    /// usable samples.
    pub fn from_sweep(rows: &[SweepRow], order: &[(usize, f64)], u_deg: &[f64]) -> Option<Self> {
        let mut by_index: BTreeMap<usize, (f64, f64, usize)> = BTreeMap::new();
        for r in rows
            .iter()
            .filter(|r| r.pass == Pass::Up && r.n_pixels > 0 && r.brightness > 0.0)
        {
            let e = by_index.entry(r.index).or_insert((0.0, 0.0, 0));
            e.0 += r.chroma;
            e.1 += r.brightness;
            e.2 += 1;
        }
        let mut locus = Self {
            theta_deg: Vec::new(),
            u_deg: Vec::new(),
            saturation: Vec::new(),
            brightness_rel: Vec::new(),
        };
        let mut u_max = f64::NEG_INFINITY;
        for ((k, theta), &u) in order.iter().zip(u_deg) {
            let Some(&(c, b, n)) = by_index.get(k) else {
                continue;
            };
            if !(theta.is_finite() && u.is_finite()) {
                continue;
            }
            u_max = u_max.max(u);
            locus.theta_deg.push(*theta);
            locus.u_deg.push(u_max);
            locus.saturation.push((c / b).clamp(0.0, 1.0));
            locus.brightness_rel.push(b / n as f64);
        }
        let top = locus.brightness_rel.iter().copied().fold(0.0, f64::max);
        if locus.theta_deg.len() < 2 || top <= 0.0 {
            return None;
        }
        locus.brightness_rel.iter_mut().for_each(|b| *b /= top);
        Some(locus)
    }

    /// Why the stored locus is unusable, if it is.
    pub fn check(&self) -> Result<(), String> {
        let n = self.theta_deg.len();
        if n < 2 {
            return Err(format!(
                "colour_locus has {n} samples; at least 2 are needed"
            ));
        }
        if [&self.u_deg, &self.saturation, &self.brightness_rel]
            .iter()
            .any(|v| v.len() != n)
        {
            return Err("colour_locus's lists differ in length".into());
        }
        let all = [
            &self.theta_deg,
            &self.u_deg,
            &self.saturation,
            &self.brightness_rel,
        ];
        if all.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err("colour_locus holds a value that is not a number".into());
        }
        let rising = |v: &[f64]| v.windows(2).all(|w| w[1] >= w[0]);
        if !rising(&self.theta_deg) || !rising(&self.u_deg) {
            return Err("colour_locus's theta_deg and u_deg must not decrease".into());
        }
        Ok(())
    }

    /// The hue descent, saturation and relative brightness on the locus at ray angle
    /// `theta_deg` (clamped to the sampled range).
    pub fn at_theta(&self, theta_deg: f64) -> (f64, f64, f64) {
        let (i, t) = bracket(&self.theta_deg, theta_deg);
        let lerp = |v: &[f64]| v[i] + t * (v[i + 1] - v[i]);
        (
            lerp(&self.u_deg),
            lerp(&self.saturation),
            lerp(&self.brightness_rel),
        )
    }

    /// The saturation on the locus at hue descent `u_deg` (clamped to the range).
    pub fn saturation_at_u(&self, u_deg: f64) -> f64 {
        let (i, t) = bracket(&self.u_deg, u_deg);
        self.saturation[i] + t * (self.saturation[i + 1] - self.saturation[i])
    }
}

/// The interval `[xs[i], xs[i + 1]]` holding `x` and the fraction along it, clamped to
/// the ends (`xs` non-decreasing, at least two long).
fn bracket(xs: &[f64], x: f64) -> (usize, f64) {
    let n = xs.len();
    let i = xs.partition_point(|v| *v <= x).clamp(1, n - 1) - 1;
    let span = xs[i + 1] - xs[i];
    let t = if span > 0.0 {
        ((x - xs[i]) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (i, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(index: usize, chroma: f64, brightness: f64) -> SweepRow {
        SweepRow {
            index,
            pass: Pass::Up,
            repeat: 0,
            angle_deg: index as f64 * 0.01,
            stage_deg: index as f64 * 0.01,
            hue_deg: 10.0,
            spread_deg: 0.1,
            chroma,
            brightness,
            n_pixels: 100,
        }
    }

    #[test]
    fn the_locus_averages_repeats_and_interpolates() {
        let mut rows = vec![row(0, 0.4, 0.8), row(1, 0.3, 0.6), row(2, 0.2, 0.4)];
        rows.push(SweepRow {
            repeat: 1,
            chroma: 0.2,
            ..row(1, 0.0, 0.6)
        });
        let order = [(0, 0.0), (1, 0.02), (2, 0.04)];
        let l = ColourLocus::from_sweep(&rows, &order, &[0.0, 5.0, 4.0]).unwrap();
        l.check().unwrap();
        assert_eq!(l.u_deg, vec![0.0, 5.0, 5.0], "made non-decreasing");
        assert!(
            (l.saturation[1] - 0.25 / 0.6).abs() < 1e-12,
            "repeats averaged"
        );
        assert_eq!(l.brightness_rel[0], 1.0);
        let (u, s, b) = l.at_theta(0.01);
        assert!((u - 2.5).abs() < 1e-12 && (b - 0.875).abs() < 1e-12);
        assert!((s - (0.5 + 0.25 / 0.6) / 2.0).abs() < 1e-12);
        assert_eq!(l.at_theta(9.0).0, 5.0, "clamped");
        assert!((l.saturation_at_u(-1.0) - 0.5).abs() < 1e-12);
        let mut bad = l.clone();
        bad.saturation.pop();
        assert!(bad.check().is_err());
        bad = l;
        bad.theta_deg[2] = f64::NAN;
        assert!(bad.check().unwrap_err().contains("not a number"));
    }
}
