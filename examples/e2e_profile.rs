//! Stage times of the end-to-end benchmark frame (5472×3648, features covering 5 %):
//! `RUST_LOG=debug cargo run --release --example e2e_profile`.

use oneshot_brdf::calib::fitfile::FitFile;
use oneshot_brdf::camera::CameraConfig;
use oneshot_brdf::reconstruct::height::{HeightParams, Polarity, heights};
use oneshot_brdf::reconstruct::huemap::{HueMapParams, angle_map};
use oneshot_brdf::render::Renderer;
use oneshot_brdf::scene::{Feature, Scene};
use oneshot_brdf::solver::by_name;
use std::time::Instant;

fn main() {
    env_logger::init();
    let features: Vec<Feature> = (0..6)
        .map(|k| Feature::Trig {
            alpha0_deg: 2.5,
            r0_mm: 2.0,
            center_um: [
                -9000.0 + 3600.0 * k as f64,
                if k % 2 == 0 { -3000.0 } else { 3000.0 },
            ],
            polarity: Polarity::Bump,
        })
        .collect();
    let scene = Scene {
        width_px: 5472,
        height_px: 3648,
        pixel_um: Some(4.7),
        seed: 1,
        camera: None,
        features,
    };
    let fields = scene.fields(4.7).unwrap();
    let sys = oneshot_brdf::system::SystemDefinition::default();
    let img = Renderer::new(&sys, CameraConfig::default()).render(&fields.theta_rad, 1);
    let fit = FitFile::load(std::path::Path::new("calib-data/calibration/fit.json")).unwrap();
    let cal = fit.calibration();
    let solver = by_name(oneshot_brdf::solver::IMAGE_SOLVER).unwrap();
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    for _ in 0..reps {
        let t = Instant::now();
        let am = angle_map(&img, &cal, &HueMapParams::default());
        let ta = t.elapsed();
        let pol = |_: usize, _: &[usize]| Polarity::Bump;
        let t = Instant::now();
        let hr = heights(
            &am.theta_deg,
            &HeightParams {
                flat_theta_deg: 0.0,
                solver: solver.as_ref(),
                polarity: &pol,
                margin_px: 2,
            },
        )
        .unwrap();
        println!(
            "hue→θ {:.0} ms, heights {:.0} ms ({} features)",
            ta.as_secs_f64() * 1e3,
            t.elapsed().as_secs_f64() * 1e3,
            hr.features.len()
        );
    }
}
