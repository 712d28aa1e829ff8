//! End-to-end section of the solver benchmark: a 5472×3648 frame whose features cover
//! 5 %, rendered with the default camera, then hue → θ and heights (decoding excluded).

use super::time_best;
use oneshot_brdf::calib::fitfile::FitFile;
use oneshot_brdf::optics::camera::CameraConfig;
use oneshot_brdf::optics::render::Renderer;
use oneshot_brdf::optics::scene::{Feature, Scene};
use oneshot_brdf::reconstruct::height::{HeightParams, Polarity, heights};
use oneshot_brdf::reconstruct::huemap::{HueMapParams, angle_map};
use oneshot_brdf::solver::by_name;

pub fn run() {
    println!(
        "\nEnd to end, 5472×3648 frame, features covering 5 % (hue → θ → heights, decoding excluded), 2 threads:"
    );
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
    let cover =
        fields.theta_rad.data().iter().filter(|t| **t > 0.0).count() as f64 / (5472.0 * 3648.0);
    let sys = oneshot_brdf::optics::system::SystemDefinition::default();
    let img = Renderer::new(&sys, CameraConfig::default()).render(&fields.theta_rad, 1);
    let fit = FitFile::load(std::path::Path::new("calib-data/calibration/fit.json")).unwrap();
    let cal = fit.calibration();
    let (t_angle, am) = time_best(3, || angle_map(&img, &cal, &HueMapParams::default()));
    let pol = |_: usize, _: &[usize]| Polarity::Bump;
    println!(
        "  coverage {:.1} %, hue→θ {:.0} ms",
        cover * 100.0,
        t_angle * 1e3
    );
    // The job reads the lens's blur on every image too (outside the 300 ms target).
    let locus = fit
        .colour_locus
        .as_ref()
        .expect("the shipped fit records its locus");
    let (t_blur, est) = time_best(3, || {
        oneshot_brdf::reconstruct::blur::estimate(&img, &am.theta_deg, fit.hue.origin_deg, locus)
    });
    let (t_off, off) = time_best(3, || {
        oneshot_brdf::reconstruct::blur::mixed_pixels(
            &img,
            &am.theta_deg,
            (fit.hue.origin_deg, false),
            locus,
        )
    });
    println!(
        "  lens blur read (every image job, not in the totals): {:.0} ms, σ² {:.4} px² on {} pixels; colours off the locus {:.0} ms ({} pixels)",
        t_blur * 1e3,
        est.map_or(f64::NAN, |e| e.variance_px2),
        est.map_or(0, |e| e.pixels),
        t_off * 1e3,
        off.len()
    );
    let mut first = None;
    for name in [oneshot_brdf::solver::IMAGE_SOLVER, "fmm2dc2"] {
        let solver = by_name(name).unwrap();
        let (t_height, hr) = time_best(3, || {
            heights(
                &am.theta_deg,
                &HeightParams {
                    flat_theta_deg: 0.0,
                    dead_zone_theta_deg: 0.0,
                    solver: solver.as_ref(),
                    polarity: &pol,
                    margin_px: 2,
                    pins: &[],
                    contact_line: true,
                },
            )
            .unwrap()
        });
        let total = t_angle + t_height;
        let ratio = first.map_or(String::new(), |f: f64| {
            format!(", {:.2}× the default's total", total / f)
        });
        first.get_or_insert(total);
        println!(
            "  {name}: {} features, heights {:.0} ms, total {:.0} ms{ratio}",
            hr.features.len(),
            t_height * 1e3,
            total * 1e3
        );
    }
}
