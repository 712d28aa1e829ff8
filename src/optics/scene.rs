//! Scenes: height maps built from features, and their exact ray-angle fields.
//!
//! A scene file (JSON, documented in `calib-data/README.md`) gives the frame size, the
//! pixel size and a list of features whose heights add up: the paper's trigonometric
//! convex surface (Eq. 8–9), Gaussian bumps, spherical caps of a given contact angle,
//! elongated weld beads at any orientation, a tilted flat plate, and height maps read
//! from a float TIFF. Any bump can be turned into a dent with `"polarity": "dent"`.
//! Analytic features supply analytic gradients, so θ = 2·atan|∇h| is exact; a TIFF
//! layer is differentiated by central differences. Heights in micrometres, feature
//! positions in micrometres from the frame centre, angles in degrees in the file.

use crate::grid::Grid;
use crate::optics::camera::CameraConfig;
use crate::optics::geometry::theta_from_slope;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod eval;

use eval::add_layer;
pub use eval::eval_feature;

/// Most pixels a scene may have (limits memory to a few GiB).
pub const MAX_SCENE_PIXELS: usize = 100_000_000;

/// Why a scene is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a valid scene.
    #[error("scene file {path} is malformed: {source}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's error (names the line and column).
        #[source]
        source: serde_json::Error,
    },
    /// A field has an impossible value.
    #[error("scene: field `{field}` {msg}")]
    Invalid {
        /// The field's path.
        field: String,
        /// What is wrong.
        msg: String,
    },
    /// A height-map layer could not be read.
    #[error("scene: height map layer: {0}")]
    Layer(#[from] crate::io::image::ImageIoError),
}

/// Bump (raised, the default) or dent (sunk).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Height above the reference plane.
    #[default]
    Bump,
    /// Height below the reference plane.
    Dent,
}

impl Polarity {
    fn sign(self) -> f64 {
        match self {
            Polarity::Bump => 1.0,
            Polarity::Dent => -1.0,
        }
    }
}

/// One feature of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Feature {
    /// Paper Eq. (8): `h = α0·R0/(2π)·(cos(2πρ/R0) + 1)` for `ρ ≤ R0/2`, else 0;
    /// `tan α = α0·sin(2πρ/R0)` with α0 in radians.
    Trig {
        /// α0, degrees.
        alpha0_deg: f64,
        /// R0, millimetres.
        r0_mm: f64,
        /// Centre, µm from the frame centre.
        #[serde(default)]
        center_um: [f64; 2],
        /// Bump or dent.
        #[serde(default)]
        polarity: Polarity,
    },
    /// `h = H·exp(−ρ²/(2σ²))`.
    Gaussian {
        /// Peak height H, µm.
        height_um: f64,
        /// σ, µm.
        sigma_um: f64,
        /// Centre, µm from the frame centre.
        #[serde(default)]
        center_um: [f64; 2],
        /// Bump or dent.
        #[serde(default)]
        polarity: Polarity,
    },
    /// A flat-topped pad (solder, a coating spot): `h = H·exp(−(ρ/w)ⁿ)`, a super-
    /// Gaussian whose top flattens as the order n grows (n = 2 is a Gaussian of
    /// σ = w/√2).
    Pad {
        /// Top height H, µm.
        height_um: f64,
        /// Radius w where the height falls to H/e, µm.
        radius_um: f64,
        /// Order n, at least 2.
        #[serde(default = "default_pad_order")]
        order: f64,
        /// Centre, µm from the frame centre.
        #[serde(default)]
        center_um: [f64; 2],
        /// Bump or dent.
        #[serde(default)]
        polarity: Polarity,
    },
    /// A spherical cap (a droplet) of base radius `a` meeting the plane at the contact
    /// angle β: sphere radius `a/sinβ`, height `a(1 − cosβ)/sinβ`.
    Cap {
        /// Contact angle β, degrees, in (0, 45).
        contact_angle_deg: f64,
        /// Base radius a, µm.
        base_radius_um: f64,
        /// Centre, µm from the frame centre.
        #[serde(default)]
        center_um: [f64; 2],
        /// Bump or dent.
        #[serde(default)]
        polarity: Polarity,
    },
    /// A weld bead: Gaussian cross-section σ across, a straight crest of `length_um`
    /// with Gaussian-rounded ends, its axis at `angle_deg` from +x.
    Bead {
        /// Crest height, µm.
        height_um: f64,
        /// Cross-section σ, µm.
        sigma_um: f64,
        /// Length of the straight crest, µm.
        length_um: f64,
        /// Axis direction from +x, degrees.
        #[serde(default)]
        angle_deg: f64,
        /// Centre, µm from the frame centre.
        #[serde(default)]
        center_um: [f64; 2],
        /// Bump or dent.
        #[serde(default)]
        polarity: Polarity,
    },
    /// A flat plate tilted by α about the axis perpendicular to `azimuth_deg`:
    /// `h = tanα·(x·cosψ + y·sinψ)`.
    Tilt {
        /// Tilt α, degrees, below 45.
        alpha_deg: f64,
        /// Direction of steepest ascent ψ from +x, degrees.
        #[serde(default)]
        azimuth_deg: f64,
    },
    /// A height map (µm) from a float32/float64 grey TIFF of the frame's size.
    Tiff {
        /// Path, relative to the scene file.
        path: PathBuf,
        /// Multiplier applied to the values.
        #[serde(default = "one")]
        scale: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// A scene file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Frame width, pixels.
    pub width_px: usize,
    /// Frame height, pixels.
    pub height_px: usize,
    /// Pixel size at the object, µm; the system definition's when absent.
    #[serde(default)]
    pub pixel_um: Option<f64>,
    /// Seed of the camera noise.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Camera settings; the reference camera when absent.
    #[serde(default)]
    pub camera: Option<CameraConfig>,
    /// Features whose heights add up.
    pub features: Vec<Feature>,
}

fn default_seed() -> u64 {
    1
}

fn default_pad_order() -> f64 {
    4.0
}

/// The exact fields of a scene.
#[derive(Debug, Clone)]
pub struct SceneFields {
    /// Height, micrometres.
    pub height_um: Grid<f64>,
    /// Reflected-ray angle θ, radians.
    pub theta_rad: Grid<f64>,
}

fn invalid(field: String, msg: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        field,
        msg: msg.into(),
    }
}

fn need(field: String, v: f64, ok: bool, what: &str) -> Result<(), SceneError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(invalid(field, format!("must be {what}, got {v}")))
    }
}

impl Scene {
    /// Reads and validates a scene file; TIFF layer paths become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let mut scene: Scene = serde_json::from_str(&text).map_err(|source| SceneError::Parse {
            path: path.display().to_string(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        for f in &mut scene.features {
            if let Feature::Tiff { path: p, .. } = f
                && p.is_relative()
            {
                *p = dir.join(&*p);
            }
        }
        scene.validate()?;
        Ok(scene)
    }

    /// Checks sizes and feature parameters, naming the first bad field.
    pub fn validate(&self) -> Result<(), SceneError> {
        if self.width_px == 0 || self.height_px == 0 {
            return Err(invalid(
                "width_px/height_px".into(),
                "must both be at least 1",
            ));
        }
        let px = self.width_px.saturating_mul(self.height_px);
        if px > MAX_SCENE_PIXELS {
            return Err(invalid(
                "width_px/height_px".into(),
                format!("give {px} pixels, above the limit of {MAX_SCENE_PIXELS}"),
            ));
        }
        if let Some(p) = self.pixel_um {
            need("pixel_um".into(), p, p > 0.0, "positive")?;
        }
        if let Some(c) = &self.camera {
            c.validate()
                .map_err(|e| invalid(format!("camera.{}", e.field), e.msg))?;
            self.check_pixel_samples(c.pixel_samples)?;
        }
        for (k, f) in self.features.iter().enumerate() {
            let at = |name: &str| format!("features[{k}].{name}");
            match f {
                Feature::Trig {
                    alpha0_deg, r0_mm, ..
                } => {
                    need(
                        at("alpha0_deg"),
                        *alpha0_deg,
                        *alpha0_deg > 0.0 && *alpha0_deg < 45.0,
                        "in (0, 45)",
                    )?;
                    need(at("r0_mm"), *r0_mm, *r0_mm > 0.0, "positive")?;
                }
                Feature::Gaussian {
                    height_um,
                    sigma_um,
                    ..
                } => {
                    need(
                        at("height_um"),
                        *height_um,
                        *height_um >= 0.0,
                        "non-negative",
                    )?;
                    need(at("sigma_um"), *sigma_um, *sigma_um > 0.0, "positive")?;
                }
                Feature::Pad {
                    height_um,
                    radius_um,
                    order,
                    ..
                } => {
                    need(
                        at("height_um"),
                        *height_um,
                        *height_um >= 0.0,
                        "non-negative",
                    )?;
                    need(at("radius_um"), *radius_um, *radius_um > 0.0, "positive")?;
                    need(
                        at("order"),
                        *order,
                        (2.0..=64.0).contains(order),
                        "in [2, 64]",
                    )?;
                }
                Feature::Cap {
                    contact_angle_deg,
                    base_radius_um,
                    ..
                } => {
                    need(
                        at("contact_angle_deg"),
                        *contact_angle_deg,
                        *contact_angle_deg > 0.0 && *contact_angle_deg < 45.0,
                        "in (0, 45)",
                    )?;
                    need(
                        at("base_radius_um"),
                        *base_radius_um,
                        *base_radius_um > 0.0,
                        "positive",
                    )?;
                }
                Feature::Bead {
                    height_um,
                    sigma_um,
                    length_um,
                    angle_deg,
                    ..
                } => {
                    need(
                        at("height_um"),
                        *height_um,
                        *height_um >= 0.0,
                        "non-negative",
                    )?;
                    need(at("sigma_um"), *sigma_um, *sigma_um > 0.0, "positive")?;
                    need(
                        at("length_um"),
                        *length_um,
                        *length_um >= 0.0,
                        "non-negative",
                    )?;
                    need(at("angle_deg"), *angle_deg, true, "finite")?;
                }
                Feature::Tilt {
                    alpha_deg,
                    azimuth_deg,
                } => {
                    need(
                        at("alpha_deg"),
                        *alpha_deg,
                        alpha_deg.abs() < 45.0,
                        "in (-45, 45)",
                    )?;
                    need(at("azimuth_deg"), *azimuth_deg, true, "finite")?;
                }
                Feature::Tiff { scale, .. } => need(at("scale"), *scale, true, "finite")?,
            }
            if let Feature::Trig { center_um, .. }
            | Feature::Gaussian { center_um, .. }
            | Feature::Pad { center_um, .. }
            | Feature::Cap { center_um, .. }
            | Feature::Bead { center_um, .. } = f
            {
                need(at("center_um"), center_um[0] + center_um[1], true, "finite")?;
            }
        }
        Ok(())
    }

    /// Evaluates height and exact θ on the frame, with `default_pixel_um` when the
    /// scene gives none.
    pub fn fields(&self, default_pixel_um: f64) -> Result<SceneFields, SceneError> {
        let hg = self.height_and_slope(default_pixel_um)?;
        Ok(SceneFields {
            height_um: hg.map_par(|v| v[0]),
            theta_rad: hg.map_par(|v| theta_from_slope(v[1].hypot(v[2]))),
        })
    }

    /// Exact θ (radians) at `n` × `n` points of every pixel, centred in the pixel's
    /// `n` × `n` sub-cells: a grid of `n·width` × `n·height` at `pixel/n`, whose cells
    /// `(n·i + a, n·j + b)` lie in pixel `(i, j)`. `n = 1` is [`Scene::fields`]'s θ.
    pub fn theta_sampled_rad(
        &self,
        default_pixel_um: f64,
        n: usize,
    ) -> Result<Grid<f64>, SceneError> {
        self.check_pixel_samples(n)?;
        let fine = Scene {
            width_px: self.width_px * n,
            height_px: self.height_px * n,
            pixel_um: Some(self.pixel_um.unwrap_or(default_pixel_um) / n as f64),
            ..self.clone()
        };
        Ok(fine.fields(default_pixel_um)?.theta_rad)
    }

    /// A pixel integrated over `n` × `n` points needs analytic features (a height-map
    /// layer is known at its pixels only) and a sampled frame within the memory limit.
    fn check_pixel_samples(&self, n: usize) -> Result<(), SceneError> {
        if n == 0 {
            return Err(invalid(
                "camera.pixel_samples".into(),
                "is 0; give 1 (point-sampled) or more",
            ));
        }
        if n == 1 {
            return Ok(());
        }
        if self
            .features
            .iter()
            .any(|f| matches!(f, Feature::Tiff { .. }))
        {
            return Err(invalid(
                "camera.pixel_samples".into(),
                format!(
                    "is {n}, but a height-map (tiff) layer is known at its own pixels only; \
                     give 1 for a scene with a tiff layer"
                ),
            ));
        }
        let samples = self
            .width_px
            .saturating_mul(self.height_px)
            .saturating_mul(n * n);
        if samples > MAX_SCENE_PIXELS {
            return Err(invalid(
                "camera.pixel_samples".into(),
                format!("gives {samples} samples, above the limit of {MAX_SCENE_PIXELS}"),
            ));
        }
        Ok(())
    }

    /// Height (µm) and surface slope (∂h/∂x, ∂h/∂y) per pixel, with
    /// `default_pixel_um` when the scene gives none.
    pub fn height_and_slope(&self, default_pixel_um: f64) -> Result<Grid<[f64; 3]>, SceneError> {
        let pixel = self.pixel_um.unwrap_or(default_pixel_um);
        let (nx, ny) = (self.width_px, self.height_px);
        let analytic: Vec<&Feature> = self
            .features
            .iter()
            .filter(|f| !matches!(f, Feature::Tiff { .. }))
            .collect();
        let mut hg = Grid::from_fn_par(nx, ny, pixel, |i, j| {
            let (x, y) = (
                crate::grid::centred(i, nx, pixel),
                crate::grid::centred(j, ny, pixel),
            );
            let mut acc = [0.0; 3];
            for f in &analytic {
                let v = eval_feature(f, x, y);
                acc.iter_mut().zip(v).for_each(|(a, b)| *a += b);
            }
            acc
        });
        for f in &self.features {
            if let Feature::Tiff { path, scale } = f {
                let layer = crate::io::image::read_f32_tiff(path)?;
                if layer.nx() != nx || layer.ny() != ny {
                    return Err(invalid(
                        format!("features.tiff {}", path.display()),
                        format!("is {}×{}, the scene is {nx}×{ny}", layer.nx(), layer.ny()),
                    ));
                }
                add_layer(&mut hg, &layer, *scale, pixel);
            }
        }
        Ok(hg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn features() -> Vec<Feature> {
        vec![
            Feature::Trig {
                alpha0_deg: 10.0,
                r0_mm: 2.0,
                center_um: [30.0, -20.0],
                polarity: Polarity::Bump,
            },
            Feature::Gaussian {
                height_um: 12.0,
                sigma_um: 80.0,
                center_um: [5.0, 9.0],
                polarity: Polarity::Dent,
            },
            Feature::Cap {
                contact_angle_deg: 20.0,
                base_radius_um: 300.0,
                center_um: [0.0, 0.0],
                polarity: Polarity::Bump,
            },
            Feature::Pad {
                height_um: 3.0,
                radius_um: 200.0,
                order: 5.5,
                center_um: [-40.0, 25.0],
                polarity: Polarity::Dent,
            },
            Feature::Bead {
                height_um: 20.0,
                sigma_um: 60.0,
                length_um: 400.0,
                angle_deg: 33.0,
                center_um: [10.0, 0.0],
                polarity: Polarity::Bump,
            },
            Feature::Tilt {
                alpha_deg: 1.5,
                azimuth_deg: 60.0,
            },
        ]
    }

    proptest! {
        /// Analytic gradients agree with central finite differences of the heights.
        #[test]
        fn analytic_gradients_match_finite_differences(x in -900.0f64..900.0, y in -900.0f64..900.0, k in 0usize..6) {
            let f = &features()[k];
            let e = 1e-4;
            let v = eval_feature(f, x, y);
            let gx = (eval_feature(f, x + e, y)[0] - eval_feature(f, x - e, y)[0]) / (2.0 * e);
            let gy = (eval_feature(f, x, y + e)[0] - eval_feature(f, x, y - e)[0]) / (2.0 * e);
            // The cap's rim and the trig edge are kinks; skip points within e of them.
            let near_kink = match f {
                Feature::Cap { .. } => ((x).hypot(y) - 300.0).abs() < 1e-2,
                Feature::Trig { .. } => ((x - 30.0).hypot(y + 20.0) - 1000.0).abs() < 1e-2,
                _ => false,
            };
            prop_assume!(!near_kink);
            prop_assert!((v[1] - gx).abs() < 1e-6 && (v[2] - gy).abs() < 1e-6, "{:?} vs {gx},{gy}", v);
        }
    }

    #[test]
    fn paper_surface_peak_and_slopes() {
        let f = Feature::Trig {
            alpha0_deg: 1.0,
            r0_mm: 2.0,
            center_um: [0.0; 2],
            polarity: Polarity::Bump,
        };
        let peak = eval_feature(&f, 0.0, 0.0)[0];
        assert!((peak - 1f64.to_radians() * 2000.0 / std::f64::consts::PI).abs() < 1e-9);
        assert!((peak - 11.1).abs() < 0.05, "paper: 11 µm at 1°");
        let g = eval_feature(&f, 500.0, 0.0);
        assert!(
            (g[1].abs() - 1f64.to_radians()).abs() < 1e-12,
            "max slope α0 at R0/4"
        );
        let cap = Feature::Cap {
            contact_angle_deg: 20.0,
            base_radius_um: 300.0,
            center_um: [0.0; 2],
            polarity: Polarity::Bump,
        };
        let rim = eval_feature(&cap, 299.999999, 0.0);
        assert!((rim[1].abs().atan().to_degrees() - 20.0).abs() < 1e-3);
    }

    #[test]
    fn bad_scenes_name_the_field() {
        let s = Scene {
            width_px: 8,
            height_px: 8,
            pixel_um: Some(-1.0),
            seed: 1,
            camera: None,
            features: vec![],
        };
        assert!(s.validate().unwrap_err().to_string().contains("pixel_um"));
        let s = Scene {
            pixel_um: None,
            features: vec![Feature::Gaussian {
                height_um: 1.0,
                sigma_um: 0.0,
                center_um: [0.0; 2],
                polarity: Polarity::Bump,
            }],
            ..s
        };
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("features[0].sigma_um")
        );
        let e: Result<Scene, _> =
            serde_json::from_str(r#"{"width_px":4,"height_px":4,"features":[{"type":"blob"}]}"#);
        assert!(e.is_err());
        // An integrating pixel needs analytic features and a sample count in range.
        let with_samples = |n: usize, features: Vec<Feature>| Scene {
            width_px: 8,
            height_px: 8,
            pixel_um: None,
            seed: 1,
            camera: Some(CameraConfig {
                pixel_samples: n,
                ..Default::default()
            }),
            features,
        };
        let tiff = Feature::Tiff {
            path: "h.tiff".into(),
            scale: 1.0,
        };
        for (n, f) in [(0, vec![]), (9, vec![]), (2, vec![tiff.clone()])] {
            let e = with_samples(n, f).validate().unwrap_err().to_string();
            assert!(e.contains("camera.pixel_samples"), "{e}");
        }
        with_samples(1, vec![tiff]).validate().unwrap();
    }

    /// θ sampled n × n per pixel puts the samples of pixel (i, j) in the cells
    /// (n·i + a, n·j + b), centred on the pixel's centre: their mean is θ there to
    /// second order, and n = 1 is the point-sampled θ.
    #[test]
    fn sampled_theta_is_centred_in_each_pixel() {
        let s = Scene {
            width_px: 9,
            height_px: 7,
            pixel_um: Some(20.0),
            seed: 1,
            camera: None,
            features: vec![
                Feature::Tilt {
                    alpha_deg: 1.0,
                    azimuth_deg: 0.0,
                },
                features()[1].clone(),
            ],
        };
        let point = s.fields(4.7).unwrap().theta_rad;
        assert_eq!(s.theta_sampled_rad(4.7, 1).unwrap().data(), point.data());
        let fine = s.theta_sampled_rad(4.7, 3).unwrap();
        assert_eq!(
            (fine.nx(), fine.ny(), fine.pixel_um()),
            (27, 21, 20.0 / 3.0)
        );
        assert_eq!(fine.get(3 * 4 + 1, 3 * 3 + 1), point.get(4, 3));
        assert!((fine.get(3 + 1, 3 * 2 + 1) - point.get(1, 2)).abs() < 1e-12);
    }

    #[test]
    fn dent_mirrors_bump() {
        let s = Scene {
            width_px: 21,
            height_px: 21,
            pixel_um: Some(10.0),
            seed: 1,
            camera: None,
            features: vec![features()[1].clone()],
        };
        let f = s.fields(4.7).unwrap();
        assert!(f.height_um.get(10, 10) < &-11.0);
        assert!(
            f.theta_rad
                .data()
                .iter()
                .all(|t| t.is_finite() && *t >= 0.0)
        );
    }
}
