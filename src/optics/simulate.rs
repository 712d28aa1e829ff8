//! The scene simulator job behind the `simulate` binary: scene file in, rendered image
//! and exact ground truth out.
//!
//! Writes into the output folder: `image.<png|tiff>` (the camera image),
//! `theta_deg.tiff` (exact reflected-ray angle θ, float32, degrees),
//! `height_um.tiff` (exact height, float32, micrometres) and `truth.json` (the scene,
//! the system definition, the camera, seed and the dead zone, for provenance).
//! [`SimulateConfig::render`] gives the same image and fields in memory, without files.

use crate::grid::Grid;
use crate::io::image::{ImageFormat, ImageIoError, write_f32_tiff, write_rgb_tone};
use crate::optics::render::Renderer;
use crate::optics::scene::{Scene, SceneError};
use crate::optics::system::{SystemDefinition, SystemError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a simulation failed; every variant is a problem with the user's input or output
/// location (exit code 2).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimulateError {
    /// The system definition is unusable.
    #[error(transparent)]
    System(#[from] SystemError),
    /// The scene is unusable.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// An output could not be written.
    #[error("cannot write output: {0}")]
    Output(#[from] ImageIoError),
    /// The output folder is not ours, or a file could not be written whole.
    #[error(transparent)]
    OutDir(#[from] crate::io::outdir::OutDirError),
}

/// A validated simulation request.
#[derive(Debug, Clone)]
pub struct SimulateConfig {
    /// The scene.
    pub scene: Scene,
    /// The optical system.
    pub system: SystemDefinition,
    /// Output folder (created if missing).
    pub out_dir: PathBuf,
    /// Encoding of the rendered image.
    pub format: ImageFormat,
    /// Noise seed overriding the scene's.
    pub seed: Option<u64>,
    /// Force the noiseless expected image.
    pub noiseless: bool,
    /// Write into an output folder that oneshot-brdf did not write.
    pub force: bool,
}

/// What a simulation produced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimulateReport {
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Frame width and height, pixels.
    pub size_px: [usize; 2],
    /// Peak |height|, µm.
    pub max_abs_height_um: f64,
    /// Largest θ, degrees.
    pub max_theta_deg: f64,
    /// θ below which the colour cannot change (central dead zone), degrees.
    pub dead_zone_theta_deg: f64,
    /// Seconds spent rendering (excluding file output).
    pub render_s: f64,
}

/// A rendered scene in memory: the camera image and the exact fields it was made from.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The camera image, channels 0–1 (before a file's quantisation).
    pub image: Grid<[f32; 3]>,
    /// The exact fields (height µm, θ radians).
    pub fields: crate::optics::scene::SceneFields,
    /// The camera that took it (noise off when `noiseless`).
    pub camera: crate::optics::camera::CameraConfig,
    /// The noise seed used.
    pub seed: u64,
    /// θ below which the colour cannot change (central dead zone), degrees.
    pub dead_zone_theta_deg: f64,
    /// Seconds spent rendering.
    pub render_s: f64,
}

impl SimulateConfig {
    /// Loads the scene and (optionally) a system definition from files.
    pub fn from_files(
        scene: &Path,
        system: Option<&Path>,
        out_dir: PathBuf,
        format: ImageFormat,
    ) -> Result<Self, SimulateError> {
        let system = match system {
            Some(p) => SystemDefinition::load(p)?,
            None => SystemDefinition::default(),
        };
        Ok(Self {
            scene: Scene::load(scene)?,
            system,
            out_dir,
            format,
            seed: None,
            noiseless: false,
            force: false,
        })
    }

    /// Renders the scene in memory (no file is written, `out_dir` is not used).
    pub fn render(&self) -> Result<Rendered, SimulateError> {
        let t0 = Instant::now();
        let fields = self.scene.fields(self.system.pixel_um)?;
        let mut camera = self.scene.camera.clone().unwrap_or_default();
        if self.noiseless {
            camera.noise = false;
        }
        let seed = self.seed.unwrap_or(self.scene.seed);
        let renderer = Renderer::new(&self.system, camera.clone());
        let image = match camera.pixel_samples {
            0 | 1 => renderer.render(&fields.theta_rad, seed),
            n => {
                let sampled = self.scene.theta_sampled_rad(self.system.pixel_um, n)?;
                // The frame's own pixel size, not pixel/n·n.
                renderer
                    .render_integrated(&sampled, n, seed)
                    .with_pixel_um(fields.theta_rad.pixel_um())
            }
        };
        let (lo, _) = renderer.filter().informative_range_mm();
        Ok(Rendered {
            image,
            fields,
            camera,
            seed,
            dead_zone_theta_deg: (lo / self.system.imaging_focal_length_mm)
                .atan()
                .to_degrees(),
            render_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// Renders the scene and writes every output.
    pub fn run(&self) -> Result<SimulateReport, SimulateError> {
        let mut out =
            crate::io::outdir::OutDir::claim(&self.out_dir, "oneshot-brdf simulate", self.force)?;
        let Rendered {
            image,
            fields,
            camera,
            seed,
            dead_zone_theta_deg,
            render_s,
        } = self.render()?;

        let mut files = Vec::new();
        let img_name = format!("image.{}", self.format.extension());
        files.push(out.commit(&img_name, |p| {
            write_rgb_tone(p, &image, self.format, camera.srgb)
        })?);
        let theta_deg: Grid<f32> = fields.theta_rad.map_par(|t| t.to_degrees() as f32);
        let height: Grid<f32> = fields.height_um.map_par(|h| *h as f32);
        for (name, g) in [("theta_deg.tiff", &theta_deg), ("height_um.tiff", &height)] {
            files.push(out.commit(name, |p| write_f32_tiff(p, g))?);
        }
        let report = SimulateReport {
            files: files.clone(),
            size_px: [fields.theta_rad.nx(), fields.theta_rad.ny()],
            max_abs_height_um: fields
                .height_um
                .data()
                .iter()
                .fold(0.0, |m, h| m.max(h.abs())),
            max_theta_deg: theta_deg.data().iter().fold(0.0, |m, &t| m.max(t as f64)),
            dead_zone_theta_deg,
            render_s,
        };
        let truth = serde_json::json!({
            "scene": self.scene,
            "system": self.system,
            "camera": camera,
            "seed": seed,
            "report": report,
        });
        let text = serde_json::to_string_pretty(&truth).unwrap_or_default();
        let truth_path = out.commit("truth.json", |p| std::fs::write(p, &text))?;
        out.finish()?;
        let mut report = report;
        report.files.push(truth_path);
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::image::read_rgb;

    #[test]
    fn render_gives_in_memory_what_run_writes() {
        let scene: Scene = serde_json::from_str(
            r#"{"width_px": 48, "height_px": 40, "seed": 5,
                "features": [{"type": "gaussian", "height_um": 3.0, "sigma_um": 40.0}]}"#,
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cfg = SimulateConfig {
            scene,
            system: SystemDefinition::default(),
            out_dir: dir.path().join("sim"),
            format: ImageFormat::Png16,
            seed: None,
            noiseless: false,
            force: false,
        };
        let r = cfg.render().unwrap();
        assert_eq!((r.image.nx(), r.image.ny()), (48, 40));
        assert_eq!(r.seed, 5);
        // The peak lies between the four centre pixels, 3.3 µm from each.
        let peak = r
            .fields
            .height_um
            .data()
            .iter()
            .fold(0.0f64, |m, h| m.max(*h));
        let expected = 3.0 * (-(2.0 * 2.35f64.powi(2)) / (2.0 * 40.0f64.powi(2))).exp();
        assert!((peak - expected).abs() < 1e-6, "{peak} vs {expected}");
        cfg.run().unwrap();
        let back = read_rgb(&dir.path().join("sim/image.png"), 1.0)
            .unwrap()
            .pixels;
        for (a, b) in r.image.data().iter().zip(back.data()) {
            for c in 0..3 {
                assert!(
                    (a[c].clamp(0.0, 1.0) - b[c]).abs() <= 0.5 / 65535.0 + 1e-7,
                    "{a:?} {b:?}"
                );
            }
        }
    }
}
