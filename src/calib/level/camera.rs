//! The simulated camera of `gonio-calibrate level --simulate` ([`PlateCamera`]): a
//! part lying tilted on the two-axis stage, rendered through the optical model with
//! the camera's noise.
//!
//! The part is a scene's height map (its features, a tilted plate included: e.g.
//! `calib-data/scenes/tilted-plate.json`) laid on the stage with an extra tilt
//! (`--sim-tilt-deg X,Y`: about x, then about y). Each pixel's surface normal
//! `n = (−∂h/∂x, −∂h/∂y, 1)/|…|` is turned by the part's tilt and then by the
//! stage's true axis angles, `R_y(a₂)·R_x(a₁)` (axis 1 tilts about x, axis 2 about
//! y), and the reflected ray's angle is θ = 2·acos(n_z). It extends the sweep's
//! simulated camera ([`crate::calib::source::SimCamera`], a flat mirror at the stage's
//! angle) to two axes and a part. Angles in degrees at the API, radians inside.

use crate::calib::source::{CaptureError, FrameSource};
use crate::grid::Grid;
use crate::optics::camera::CameraConfig;
use crate::optics::render::Renderer;

/// The true angles of the stage's axes 1 and 2 now, degrees.
pub type AxesNow = Box<dyn Fn() -> [f64; 2] + Send>;

/// A part on a two-axis tilt stage under the simulated camera.
pub struct PlateCamera {
    renderer: Renderer,
    /// Surface slopes (∂h/∂x, ∂h/∂y) of the part, per pixel.
    slopes: Grid<[f64; 2]>,
    part_tilt_deg: [f64; 2],
    axes: AxesNow,
    seed: u64,
    camera: CameraConfig,
    scene: String,
}

/// `R_y(b)·R_x(a)·v`.
fn turn(v: [f64; 3], a: f64, b: f64) -> [f64; 3] {
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    let y = ca * v[1] - sa * v[2];
    let z = sa * v[1] + ca * v[2];
    [cb * v[0] + sb * z, y, -sb * v[0] + cb * z]
}

impl PlateCamera {
    /// A camera over a part with `slopes`, tilted on the stage by `part_tilt_deg`
    /// (about x, about y), seen through `renderer` (the system and camera settings);
    /// `axes` reads the stage's true angles; `scene` names the part for the metadata.
    pub fn new(
        renderer: Renderer,
        slopes: Grid<[f64; 2]>,
        part_tilt_deg: [f64; 2],
        axes: AxesNow,
        seed: u64,
        scene: &str,
    ) -> Self {
        Self {
            camera: renderer.camera().clone(),
            renderer,
            slopes,
            part_tilt_deg,
            axes,
            seed,
            scene: scene.into(),
        }
    }

    /// A flat plate of `width × height` pixels.
    pub fn flat(width: usize, height: usize, pixel_um: f64) -> Grid<[f64; 2]> {
        Grid::filled(width.max(1), height.max(1), pixel_um, [0.0; 2])
    }

    /// The ray angle θ (radians) of every pixel with the stage at `axes_deg`.
    pub fn theta_field(&self, axes_deg: [f64; 2]) -> Grid<f64> {
        let [px, py] = self.part_tilt_deg.map(f64::to_radians);
        let [a1, a2] = axes_deg.map(f64::to_radians);
        self.slopes.map_par(|g| {
            let n = [-g[0], -g[1], 1.0];
            let len = (n[0] * n[0] + n[1] * n[1] + 1.0).sqrt();
            let n = turn(turn(n.map(|v| v / len), px, py), a1, a2);
            2.0 * n[2].clamp(-1.0, 1.0).acos()
        })
    }
}

impl FrameSource for PlateCamera {
    fn capture(&mut self, _angle_deg: f64, key: u64) -> Result<Grid<[f32; 3]>, CaptureError> {
        let field = self.theta_field((self.axes)());
        let mut img = self
            .renderer
            .render(&field, self.seed ^ key.wrapping_mul(0xA24B_AED4_963E_E407));
        if self.camera.srgb {
            img = crate::hue::decoded(&img);
        }
        Ok(img)
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({
            "kind": "simulated-part",
            "width_px": self.slopes.nx(),
            "height_px": self.slopes.ny(),
            "scene": self.scene,
            "part_tilt_deg": self.part_tilt_deg,
            "seed": self.seed,
            "settings": self.camera,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::system::SystemDefinition;

    #[test]
    fn the_stage_cancels_the_part_tilt_and_small_tilts_add() {
        let renderer = Renderer::new(&SystemDefinition::default(), CameraConfig::default());
        let cam = PlateCamera::new(
            renderer,
            PlateCamera::flat(4, 3, 10.0),
            [0.8, -0.5],
            Box::new(|| [0.0; 2]),
            1,
            "flat",
        );
        let theta = |a: [f64; 2]| cam.theta_field(a).data()[0].to_degrees();
        // θ = 2α with α ≈ |tilt|.
        let t0 = theta([0.0, 0.0]);
        assert!((t0 - 2.0 * 0.8f64.hypot(0.5)).abs() < 2e-3, "{t0}");
        // Turning the stage back levels it (to second order in the angles).
        assert!(theta([-0.8, 0.5]) < 0.02, "{}", theta([-0.8, 0.5]));
        assert!((theta([0.2, 0.0]) - 2.0 * 1.0f64.hypot(0.5)).abs() < 2e-3);
    }
}
