//! The uncertainty on a system other than the paper's (`calib-data/system-f150-18rings.json`:
//! f = 150 mm, rings of 0.7 mm wider than the 0.45 mm blur spot, 3.45 µm pixels),
//! calibrated on its own simulated sweep by the real `gonio-calibrate`. On it the old
//! feet read a 4 µm Gaussian's foot 0.3 µm high with a U of 0.1 µm (24 % of the
//! pixels covered), a low bump's at twice the truth (80 %), and a frame-cut dome with
//! 40 % of its slopes over the range kept a finite U on heights that were lower bounds
//! (76 %). Every scene: at least 92 % of the valid feature pixels within ±U, every
//! peak with a U within it, a feature over the range without a peak U, and the
//! pixels with an unknown U no more than the scene calls for (the coverage leaves
//! them out: it must not be bought with NaN).

mod common;

use common::{reconstruct, root, simulate};
use oneshot_brdf::io::image::read_f32_tiff;
use oneshot_brdf::reconstruct::uncertainty::Coverage;
use std::process::Command;

#[test]
fn uncertainty_covers_the_truth_on_another_system() {
    let dir = tempfile::tempdir().unwrap();
    let system = root().join("calib-data/system-f150-18rings.json");
    let system = system.to_str().unwrap();
    let calib = dir.path().join("calib");
    let o = Command::new(env!("CARGO_BIN_EXE_gonio-calibrate"))
        .args(["--simulate", "--system", system, "--seed", "7", "-o"])
        .arg(&calib)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fit = calib.join("fit.json");
    // A 1° droplet through a camera whose pixels integrate over their area: its rim
    // pixels read as droplet for a small share of their area on it, so its line lies
    // half a pixel out, and their readings are off the interior's by 2.8 × the noise
    // (56 % of its pixels within ±U while the line's place was its rim scatter).
    let droplet = dir.path().join("integrating-droplet.json");
    let scene = serde_json::json!({
        "width_px": 400, "height_px": 400, "camera": { "pixel_samples": 4 },
        "features": [{ "type": "cap", "contact_angle_deg": 1.0, "base_radius_um": 500.0 }]
    });
    std::fs::write(&droplet, scene.to_string()).unwrap();
    // The most pixels whose U may be unknown: none on the Gaussians and the droplet;
    // on the dome, its top above the ring of slopes over the range (18.5–19.2 %
    // measured on 3 seeds).
    for (scene, unknown_max) in [
        ("coverage/fine-2um", 0.0),
        ("coverage/low-bumps", 0.0),
        ("convex-37um", 0.25),
        ("integrating-droplet", 0.0),
    ] {
        let file = match scene {
            "integrating-droplet" => droplet.clone(),
            _ => root().join(format!("calib-data/scenes/{scene}.json")),
        };
        let (sim, rec) = (dir.path().join("s"), dir.path().join("r"));
        simulate(
            file.to_str().unwrap(),
            &sim,
            &["--system", system, "--seed", "21"],
        );
        let img = sim.join("image.png");
        let o = reconstruct(&[
            "--calib",
            fit.to_str().unwrap(),
            img.to_str().unwrap(),
            "--outputs",
            "height,uncertainty",
            "-o",
            rec.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let truth = read_f32_tiff(&sim.join("height_um.tiff")).unwrap();
        let h = read_f32_tiff(&rec.join("height.tiff")).unwrap();
        let u = read_f32_tiff(&rec.join("uncertainty.tiff")).unwrap();
        let mut cov = Coverage::default();
        cov.add(&truth, &h, &u);
        assert!(
            cov.share() >= 0.92,
            "{scene}: {:.1} % of {} pixels within ±U",
            100.0 * cov.share(),
            cov.pixels
        );
        assert!(
            cov.unknown_share() <= unknown_max,
            "{scene}: {:.1} % of the pixels with a height have no U",
            100.0 * cov.unknown_share()
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(rec.join("summary.json")).unwrap())
                .unwrap();
        for f in summary["features"].as_array().unwrap() {
            let [x, y] = [0, 1].map(|i| f["peak_px"][i].as_u64().unwrap() as usize);
            let (t, peak) = (
                truth.get(x, y).abs() as f64,
                f["peak_height_um"].as_f64().unwrap(),
            );
            if f["over_range_px"].as_u64().unwrap() > 0 {
                assert!(f["peak_u_um"].is_null(), "{scene}: {f}");
                assert_eq!(f["peak_is_lower_bound"], true, "{scene}: {f}");
                assert!(
                    u.get(x, y).is_nan(),
                    "{scene}: U at the peak {}",
                    u.get(x, y)
                );
                continue;
            }
            let Some(pu) = f["peak_u_um"].as_f64() else {
                // A speck too small to read its foot (the warning names it).
                let area_mm2 = f["footprint_mm2"].as_f64().unwrap();
                assert!(area_mm2 < 10.0 * 3.45e-3 * 3.45e-3, "{scene}: no U on {f}");
                continue;
            };
            assert!(
                (peak - t).abs() <= pu,
                "{scene}: peak {peak} ± {pu} µm misses the true {t} µm"
            );
            if scene == "integrating-droplet" {
                // Its rim reads off the interior, which reads 1.03° on this system's
                // calibration, the rim 1.055°: the angle's U holds the two readings'
                // range.
                let (a, au) = (
                    f["contact_angle_deg"].as_f64().unwrap(),
                    f["contact_angle_u_deg"].as_f64().unwrap(),
                );
                assert!((a - 1.0).abs() <= au, "{scene}: angle {a} ± {au}° vs 1°");
            }
        }
    }
}
