//! `fit.json`, the calibration consumed by `reconstruct`: schema version 4 (versions 1
//! to 3 still read: they have no colour locus), and the
//! runtime [`Calibration`] built from it (a dense look-up table for speed).
//!
//! Schema (all angles in degrees):
//! ```text
//! format            "oneshot-brdf-fit"           version  4
//! hue               {definition, origin_deg, direction: "decreasing", wrap_period_deg: 360}
//! curve             {kind: "pchip-fritsch-carlson", u_deg[], theta_deg[], sigma_theta_deg[]}
//!                   θ (reflected-ray angle) against the hue descent u = origin − unwrapped hue;
//!                   both strictly increasing
//! valid             {theta_min_deg, theta_max_deg, u_min_deg, u_max_deg}
//! dead_zone         {theta_max_deg, u_tolerance_deg}: below u_tolerance the hue cannot tell θ
//!                   from 0 (the spot lies inside the central disk)
//! residuals         {n, rms_deg, max_abs_deg, heldout_rms_deg, heldout_max_deg,
//!                   hysteresis_deg, band[{theta_deg, u_deg}], repeatability_deg}: band is
//!                   u_cal(θ), the fitted curve's standard uncertainty per θ bin
//!                   ([`crate::calib::band`], version 3); version 2 held the held-out
//!                   RMS per bin there (larger: read as it is, conservatively); version 1
//!                   has no band (the global held-out RMS stands in); local[{theta_deg,
//!                   u_deg}] the in-fit |residual| of every live sample (optional)
//! noise             {hue_sigma_deg}: median standard error of one sample's hue
//! system            the system definition the sweep was measured with
//! camera            camera settings (free-form JSON)
//! provenance        {sweep_sha256, stage, date, tool}
//! colour_locus      {theta_deg[], u_deg[], saturation[], brightness_rel[]}: the colour
//!                   of each sweep angle ([`crate::calib::locus`], version 4; optional:
//!                   without it `reconstruct` cannot read the lens's blur)
//! ```

use crate::calib::pchip::MonotoneCubic;
use crate::optics::system::SystemDefinition;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The format tag.
pub const FIT_FORMAT: &str = "oneshot-brdf-fit";
/// The schema version this build reads and writes.
pub const FIT_VERSION: u32 = 4;

/// The oldest schema version this build still reads (version 1 has no uncertainty
/// band; it reads as the global held-out RMS; version 2's band is the held-out RMS per
/// bin, an upper bound of version 3's).
pub const FIT_VERSION_OLDEST: u32 = 1;
/// The hue definition's name, as recorded.
pub const HUE_DEFINITION: &str = "HSV hexcone hue of linear camera RGB (palette crate), degrees";

/// Hue conventions of the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HueSpec {
    /// The hue definition.
    pub definition: String,
    /// Hue at θ = 0 (the central colour), degrees.
    pub origin_deg: f64,
    /// `"decreasing"`: hue falls as θ grows.
    pub direction: String,
    /// Wrap period, degrees (360).
    pub wrap_period_deg: f64,
}

/// The monotone curve θ(u).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Interpolation kind.
    pub kind: String,
    /// Sweep samples averaged per knot (the smoothing; 1: through every sample); absent
    /// in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub block: Option<usize>,
    /// The Whittaker penalty λ the sweep's hue was smoothed with over θ before the
    /// knots (`calib::whittaker`); absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub penalty: Option<f64>,
    /// Hue descent at the knots, degrees, strictly increasing.
    pub u_deg: Vec<f64>,
    /// θ at the knots, degrees, strictly increasing.
    pub theta_deg: Vec<f64>,
    /// Local θ uncertainty at the knots from the hue noise, degrees.
    pub sigma_theta_deg: Vec<f64>,
}

impl Curve {
    /// The smoothing in words, for screens and tables.
    pub fn smoothing_label(&self) -> String {
        match (self.block.unwrap_or(1), self.penalty) {
            (1, Some(l)) => format!("hue over θ, λ = {l}"),
            (1, None) => "none (1 sample per knot)".into(),
            (b, _) => format!("{b} samples per knot"),
        }
    }
}

/// Valid range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Valid {
    /// Smallest θ measured, degrees.
    pub theta_min_deg: f64,
    /// Largest θ measured, degrees.
    pub theta_max_deg: f64,
    /// u at `theta_min_deg`.
    pub u_min_deg: f64,
    /// u at `theta_max_deg`.
    pub u_max_deg: f64,
}

/// Dead zone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeadZone {
    /// θ up to which the hue does not change, degrees.
    pub theta_max_deg: f64,
    /// Hue-descent tolerance of "unchanged", degrees.
    pub u_tolerance_deg: f64,
}

/// Residual statistics of the fit, θ degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Residuals {
    /// Samples used.
    pub n: usize,
    /// RMS residual.
    pub rms_deg: f64,
    /// Largest |residual|.
    pub max_abs_deg: f64,
    /// RMS of the held-out residuals (5-fold cross-validation), degrees; absent in
    /// files written before it was measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heldout_rms_deg: Option<f64>,
    /// Largest held-out |residual|, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heldout_max_deg: Option<f64>,
    /// Mean θ difference between return and forward passes, when measured.
    pub hysteresis_deg: Option<f64>,
    /// The calibration's uncertainty band u_cal(θ): the curve's standard uncertainty
    /// per θ bin (schema 3; the held-out RMS per bin in schema 2; empty in version 1).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub band: Vec<BandPoint>,
    /// Pooled θ standard deviation between repeated frames of one angle, degrees
    /// (schema 2; with `--repeats` ≥ 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repeatability_deg: Option<f64>,
    /// |θ − fit(u)| of every live sample in θ order (`u_deg` holds the residual): the
    /// curve's local bias where the sweep was smoothed, with the sample's own noise;
    /// absent in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub local: Vec<BandPoint>,
}

/// How many of the sweep's samples around an angle [`Residuals::local_deg`] reads.
pub const LOCAL_SAMPLES: usize = 3;

/// One point of the calibration's uncertainty band.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BandPoint {
    /// Mean θ of the bin, degrees.
    pub theta_deg: f64,
    /// The curve's standard uncertainty in the bin, degrees.
    pub u_deg: f64,
}

impl Residuals {
    /// The calibration's standard uncertainty of θ at `theta_deg`: the band
    /// interpolated linearly (its end values outside), combined with the
    /// repeatability; the global held-out RMS (or the in-fit RMS) without a band.
    pub fn u_theta_deg(&self, theta_deg: f64) -> f64 {
        let band = match self.band.as_slice() {
            [] => self.no_band_deg(),
            [only] => only.u_deg,
            b => {
                let i = b.partition_point(|p| p.theta_deg < theta_deg);
                if i == 0 {
                    b[0].u_deg
                } else if i == b.len() {
                    b[b.len() - 1].u_deg
                } else {
                    let (p, q) = (b[i - 1], b[i]);
                    let t = (theta_deg - p.theta_deg) / (q.theta_deg - p.theta_deg);
                    p.u_deg + t * (q.u_deg - p.u_deg)
                }
            }
        };
        self.with_repeatability(band)
    }

    /// One standard uncertainty of θ for the whole range (degrees), for what has no
    /// single θ (a contact angle's budget, the report): the band's RMS with the
    /// repeatability; the global held-out RMS (or the in-fit RMS) without a band.
    pub fn u_theta_global_deg(&self) -> f64 {
        let band = if self.band.is_empty() {
            self.no_band_deg()
        } else {
            let n = self.band.len() as f64;
            (self.band.iter().map(|b| b.u_deg * b.u_deg).sum::<f64>() / n).sqrt()
        };
        self.with_repeatability(band)
    }

    /// The curve's local error at `theta_deg` as the sweep's own samples show it: the
    /// RMS in-fit residual of the [`LOCAL_SAMPLES`] samples nearest in θ, degrees (0
    /// for a curve through every sample, whose error lies between the samples and is
    /// common to neighbouring angles); None where the file does not record them.
    pub fn local_deg(&self, theta_deg: f64) -> Option<f64> {
        let l = &self.local;
        if l.len() < LOCAL_SAMPLES {
            return None;
        }
        // Grow the window [lo, hi) from where θ falls by the nearer neighbour.
        let (mut lo, mut hi) = (l.partition_point(|p| p.theta_deg < theta_deg), 0);
        hi += lo;
        while hi - lo < LOCAL_SAMPLES {
            let below = lo.checked_sub(1).map(|k| theta_deg - l[k].theta_deg);
            let above = l.get(hi).map(|p| p.theta_deg - theta_deg);
            match (below, above) {
                (Some(b), Some(a)) if b <= a => lo -= 1,
                (Some(_), None) => lo -= 1,
                _ => hi += 1,
            }
        }
        let w = &l[lo..hi];
        Some((w.iter().map(|p| p.u_deg * p.u_deg).sum::<f64>() / w.len() as f64).sqrt())
    }

    /// What stands in for a band a file does not have (version 1).
    fn no_band_deg(&self) -> f64 {
        self.heldout_rms_deg.unwrap_or(self.rms_deg)
    }

    fn with_repeatability(&self, band_deg: f64) -> f64 {
        band_deg.hypot(self.repeatability_deg.unwrap_or(0.0))
    }
}

/// Noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Median standard error of a sample's hue, degrees.
    pub hue_sigma_deg: f64,
}

/// Provenance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// SHA-256 of the sweep file, hex.
    pub sweep_sha256: String,
    /// Stage identity (free-form).
    pub stage: serde_json::Value,
    /// Date of the sweep (RFC 3339).
    pub date: String,
    /// Tool and version.
    pub tool: String,
}

/// The whole `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitFile {
    /// `"oneshot-brdf-fit"`.
    pub format: String,
    /// Schema version.
    pub version: u32,
    /// Hue conventions.
    pub hue: HueSpec,
    /// θ(u).
    pub curve: Curve,
    /// Valid range.
    pub valid: Valid,
    /// Dead zone.
    pub dead_zone: DeadZone,
    /// Residuals.
    pub residuals: Residuals,
    /// Noise.
    pub noise: Noise,
    /// System definition.
    pub system: SystemDefinition,
    /// Camera settings.
    pub camera: serde_json::Value,
    /// Provenance.
    pub provenance: Provenance,
    /// The colour of each sweep angle (schema 4; None in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colour_locus: Option<crate::calib::locus::ColourLocus>,
}

/// Why a fit file is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FitFileError {
    /// Cannot read.
    #[error("cannot read calibration {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not JSON of the right shape.
    #[error("calibration {path} is malformed: {msg}")]
    Parse {
        /// File.
        path: String,
        /// Message.
        msg: String,
    },
    /// Wrong format or version.
    #[error("calibration {path}: {msg}")]
    Version {
        /// File.
        path: String,
        /// Message.
        msg: String,
    },
    /// A field is inconsistent.
    #[error("calibration {path}: field `{field}` {msg}")]
    Invalid {
        /// File.
        path: String,
        /// Field.
        field: String,
        /// Message.
        msg: String,
    },
}

impl FitFile {
    /// Reads and validates `fit.json`.
    pub fn load(path: &Path) -> Result<Self, FitFileError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| FitFileError::Io {
            path: p.clone(),
            source,
        })?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| FitFileError::Parse {
                path: p.clone(),
                msg: e.to_string(),
            })?;
        let fmt = v.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if fmt != FIT_FORMAT {
            return Err(FitFileError::Version {
                path: p,
                msg: format!(
                    "is not an oneshot-brdf fit (format {fmt:?}); make one with `gonio-calibrate`"
                ),
            });
        }
        let ver = v.get("version").and_then(|f| f.as_u64()).unwrap_or(0);
        if !(FIT_VERSION_OLDEST as u64..=FIT_VERSION as u64).contains(&ver) {
            return Err(FitFileError::Version {
                path: p,
                msg: format!(
                    "has schema version {ver}; this build reads versions {FIT_VERSION_OLDEST} to {FIT_VERSION}: refit with this build or update oneshot-brdf"
                ),
            });
        }
        let fit: FitFile = serde_json::from_value(v).map_err(|e| FitFileError::Parse {
            path: p.clone(),
            msg: e.to_string(),
        })?;
        fit.validate()
            .map_err(|(field, msg)| FitFileError::Invalid {
                path: p,
                field,
                msg,
            })?;
        Ok(fit)
    }

    /// Writes pretty JSON.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        std::fs::write(
            path,
            serde_json::to_string_pretty(self).map_err(std::io::Error::other)? + "\n",
        )
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let c = &self.curve;
        let n = c.u_deg.len();
        if n < 2 || c.theta_deg.len() != n || c.sigma_theta_deg.len() != n {
            return Err((
                "curve".into(),
                format!(
                    "needs matching u_deg/theta_deg/sigma_theta_deg of at least 2 knots (got {n}, {}, {})",
                    c.theta_deg.len(),
                    c.sigma_theta_deg.len()
                ),
            ));
        }
        for k in 0..n {
            if !c.u_deg[k].is_finite() || !c.theta_deg[k].is_finite() {
                return Err((format!("curve knot {k}"), "is not finite".into()));
            }
            if k > 0 && (c.u_deg[k] <= c.u_deg[k - 1] || c.theta_deg[k] <= c.theta_deg[k - 1]) {
                return Err((
                    format!("curve knot {k}"),
                    "breaks monotonicity: u_deg and theta_deg must both increase strictly".into(),
                ));
            }
        }
        let local = &self.residuals.local;
        for (k, w) in local.iter().enumerate() {
            let sorted = k == 0 || w.theta_deg >= local[k - 1].theta_deg;
            if !(w.theta_deg.is_finite() && w.u_deg.is_finite() && w.u_deg >= 0.0 && sorted) {
                return Err((
                    format!("residuals.local point {k}"),
                    "must be finite with u_deg ≥ 0, in increasing theta_deg".into(),
                ));
            }
        }
        if (self.hue.wrap_period_deg - 360.0).abs() > 1e-9 || self.hue.direction != "decreasing" {
            return Err((
                "hue".into(),
                "must have wrap_period_deg 360 and direction \"decreasing\"".into(),
            ));
        }
        self.system
            .validate()
            .map_err(|e| ("system".into(), e.to_string()))?;
        if let Some(l) = &self.colour_locus {
            l.check().map_err(|e| ("colour_locus".into(), e))?;
        }
        Ok(())
    }

    /// The runtime calibration.
    pub fn calibration(&self) -> Calibration {
        Calibration::new(self)
    }
}

/// θ from the hue descent, through a dense table of the monotone curve.
#[derive(Debug, Clone)]
pub struct Calibration {
    curve: MonotoneCubic,
    u0: f64,
    inv_du: f64,
    table_theta_deg: Vec<f32>,
    /// Hue at θ = 0, degrees.
    pub origin_deg: f64,
    /// Tolerance of the dead zone, degrees of u.
    pub u_tolerance_deg: f64,
    /// θ at the end of the dead zone, degrees.
    pub dead_zone_theta_deg: f64,
}

/// Entries of the dense table.
const TABLE: usize = 1 << 16;

impl Calibration {
    fn new(f: &FitFile) -> Self {
        let curve = MonotoneCubic::new(f.curve.u_deg.clone(), f.curve.theta_deg.clone())
            .expect("validated monotone knots");
        let (u0, u1) = (f.curve.u_deg[0], *f.curve.u_deg.last().expect("knots"));
        let du = (u1 - u0) / (TABLE - 1) as f64;
        let table_theta_deg = (0..TABLE)
            .map(|k| curve.eval(u0 + k as f64 * du) as f32)
            .collect();
        Self {
            curve,
            u0,
            inv_du: 1.0 / du,
            table_theta_deg,
            origin_deg: f.hue.origin_deg,
            u_tolerance_deg: f.dead_zone.u_tolerance_deg,
            dead_zone_theta_deg: f.dead_zone.theta_max_deg,
        }
    }

    /// Exact θ (degrees) of the curve at `u`; `None` outside the calibrated range.
    pub fn theta_exact_deg(&self, u_deg: f64) -> Option<f64> {
        let xs = self.curve.xs();
        (u_deg >= xs[0] && u_deg <= xs[xs.len() - 1]).then(|| self.curve.eval(u_deg))
    }

    /// θ (degrees) at `u` from the dense table (linear interpolation); `None` outside.
    #[inline]
    pub fn theta_deg(&self, u_deg: f64) -> Option<f64> {
        let x = (u_deg - self.u0) * self.inv_du;
        if !(0.0..=(TABLE - 1) as f64).contains(&x) {
            return None;
        }
        let k = (x as usize).min(TABLE - 2);
        let t = x - k as f64;
        let (a, b) = (
            self.table_theta_deg[k] as f64,
            self.table_theta_deg[k + 1] as f64,
        );
        Some(a + t * (b - a))
    }

    /// The hue descent u (degrees) of θ (degrees), by inverting the curve.
    pub fn u_of_theta_deg(&self, theta_deg: f64) -> f64 {
        self.curve.inverse(theta_deg)
    }

    /// Range of u covered, degrees.
    pub fn u_range_deg(&self) -> (f64, f64) {
        let xs = self.curve.xs();
        (xs[0], xs[xs.len() - 1])
    }

    /// Local slope dθ/du at u.
    pub fn slope(&self, u_deg: f64) -> f64 {
        self.curve.derivative(u_deg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> FitFile {
        FitFile {
            format: FIT_FORMAT.into(),
            version: FIT_VERSION,
            hue: HueSpec {
                definition: HUE_DEFINITION.into(),
                origin_deg: 1.5,
                direction: "decreasing".into(),
                wrap_period_deg: 360.0,
            },
            curve: Curve {
                kind: "pchip-fritsch-carlson".into(),
                block: None,
                penalty: None,
                u_deg: vec![0.0, 10.0, 30.0, 60.0],
                theta_deg: vec![0.12, 0.2, 0.3, 0.4],
                sigma_theta_deg: vec![0.0; 4],
            },
            valid: Valid {
                theta_min_deg: 0.12,
                theta_max_deg: 0.4,
                u_min_deg: 0.0,
                u_max_deg: 60.0,
            },
            dead_zone: DeadZone {
                theta_max_deg: 0.12,
                u_tolerance_deg: 0.1,
            },
            residuals: Residuals {
                n: 4,
                rms_deg: 0.0,
                max_abs_deg: 0.0,
                heldout_rms_deg: None,
                heldout_max_deg: None,
                hysteresis_deg: None,
                band: vec![],
                repeatability_deg: None,
                local: vec![],
            },
            noise: Noise {
                hue_sigma_deg: 0.01,
            },
            system: SystemDefinition::default(),
            camera: serde_json::Value::Null,
            provenance: Provenance {
                sweep_sha256: String::new(),
                stage: serde_json::Value::Null,
                date: String::new(),
                tool: String::new(),
            },
            colour_locus: None,
        }
    }

    fn load_text(text: &str) -> Result<FitFile, FitFileError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("fit.json");
        std::fs::write(&p, text).unwrap();
        FitFile::load(&p)
    }

    #[test]
    fn a_version_1_file_reads_with_the_global_heldout_error_as_its_band() {
        let mut f = sample();
        f.residuals.heldout_rms_deg = Some(0.002);
        let mut v = serde_json::to_value(&f).unwrap();
        v["version"] = 1.into();
        let back = load_text(&v.to_string()).unwrap();
        assert!(back.residuals.band.is_empty());
        assert_eq!(back.residuals.u_theta_deg(1.0), 0.002);
        // Version 2 with a band: interpolated, ends held, the repeatability added.
        f.residuals.band = vec![
            BandPoint {
                theta_deg: 1.0,
                u_deg: 0.001,
            },
            BandPoint {
                theta_deg: 3.0,
                u_deg: 0.003,
            },
        ];
        f.residuals.repeatability_deg = Some(0.0);
        let back = load_text(&serde_json::to_string(&f).unwrap()).unwrap();
        assert!((back.residuals.u_theta_deg(2.0) - 0.002).abs() < 1e-12);
        assert_eq!(back.residuals.u_theta_deg(0.2), 0.001);
        assert_eq!(back.residuals.u_theta_deg(9.0), 0.003);
        assert!((back.residuals.u_theta_global_deg() - 5e-6f64.sqrt()).abs() < 1e-12);
        // Version 2 reads too (its band is the held-out RMS per bin).
        let mut v = serde_json::to_value(&f).unwrap();
        v["version"] = 2.into();
        assert_eq!(
            load_text(&v.to_string()).unwrap().residuals.band,
            f.residuals.band
        );
    }

    #[test]
    fn round_trips_and_tabulates() {
        let f = sample();
        let text = serde_json::to_string(&f).unwrap();
        let back = load_text(&text).unwrap();
        assert_eq!(back, f);
        let c = back.calibration();
        for u in [0.0, 5.0, 29.0, 59.9] {
            assert!((c.theta_deg(u).unwrap() - c.theta_exact_deg(u).unwrap()).abs() < 1e-6);
            assert!((c.u_of_theta_deg(c.theta_exact_deg(u).unwrap()) - u).abs() < 1e-6);
        }
        assert!(c.theta_deg(61.0).is_none() && c.theta_deg(-1.0).is_none());
    }

    #[test]
    fn the_local_error_is_the_rms_of_the_nearest_samples_and_round_trips() {
        let mut f = sample();
        assert_eq!(f.residuals.local_deg(1.0), None, "no samples recorded");
        f.residuals.local = [
            (0.2, 0.004),
            (0.4, 0.0),
            (0.6, 0.003),
            (0.8, 0.0),
            (1.0, 0.0),
        ]
        .map(|(theta_deg, u_deg)| BandPoint { theta_deg, u_deg })
        .to_vec();
        let back = load_text(&serde_json::to_string(&f).unwrap()).unwrap();
        assert_eq!(back, f);
        let rms = |v: [f64; 3]| (v.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt();
        let r = &back.residuals;
        assert!((r.local_deg(0.45).unwrap() - rms([0.004, 0.0, 0.003])).abs() < 1e-15);
        assert!((r.local_deg(0.0).unwrap() - rms([0.004, 0.0, 0.003])).abs() < 1e-15);
        assert!((r.local_deg(0.75).unwrap() - rms([0.003, 0.0, 0.0])).abs() < 1e-15);
        assert_eq!(r.local_deg(5.0), r.local_deg(0.75), "the last three");
        f.residuals.local.swap(0, 1);
        let e = load_text(&serde_json::to_string(&f).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("residuals.local point 1"), "{e}");
    }

    #[test]
    fn unknown_versions_and_non_monotone_tables_are_refused() {
        let mut v = serde_json::to_value(sample()).unwrap();
        v["version"] = 5.into();
        let e = load_text(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("schema version 5"), "{e}");
        let mut f = sample();
        f.curve.theta_deg[2] = 0.15;
        let e = load_text(&serde_json::to_string(&f).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("knot 2") && e.contains("monotonicity"), "{e}");
        let e = load_text("{\"format\": \"something-else\"}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not an oneshot-brdf fit"), "{e}");
        assert!(load_text("{not json").is_err());
    }
}
