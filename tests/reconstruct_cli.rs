//! Runs the real `reconstruct` binary: the paper's analytic verification from exact θ
//! fields, the full image pipeline through the shipped calibration, stress cases and bad
//! input. Fixtures are rendered by the `simulate` binary or written by the tests.

mod common;

use common::{reconstruct, reconstruct_image, root, simulate};
use oneshot_brdf::grid::Grid;
use oneshot_brdf::io::image::{read_f32_tiff, write_f32_tiff};
use std::path::Path;

fn scene_file(dir: &Path, name: &str, json: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, json).unwrap();
    p.display().to_string()
}

/// Max |h − truth| relative to the truth's peak, and the count of non-finite heights.
fn error(truth: &Path, recon: &Path) -> (f64, usize) {
    let t = read_f32_tiff(truth).unwrap();
    let r = read_f32_tiff(recon).unwrap();
    let peak = t.data().iter().fold(0.0f64, |m, v| m.max(v.abs() as f64));
    let mut max: f64 = 0.0;
    let mut nan = 0;
    for (a, b) in t.data().iter().zip(r.data()) {
        if b.is_finite() {
            max = max.max((*a as f64 - *b as f64).abs());
        } else {
            nan += 1;
        }
    }
    (max / peak, nan)
}

#[test]
fn paper_analytic_verification_is_accurate_and_scale_free() {
    let dir = tempfile::tempdir().unwrap();
    let mut errs = Vec::new();
    for deg in ["1", "10"] {
        let sim = dir.path().join(format!("s{deg}"));
        simulate(
            root()
                .join(format!("calib-data/scenes/paper-trig-{deg}deg.json"))
                .to_str()
                .unwrap(),
            &sim,
            &["--noiseless"],
        );
        let out = dir.path().join(format!("r{deg}"));
        let o = reconstruct(&[
            "--angle-field",
            sim.join("theta_deg.tiff").to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (e, nan) = error(&sim.join("height_um.tiff"), &out.join("height.tiff"));
        eprintln!("alpha0 = {deg}°: max error {:.5}% of the peak", e * 100.0);
        assert_eq!(nan, 0);
        errs.push(e);
    }
    // The paper's DNN: 2.3 % / 1.0 %; scikit-fmm (second order): 0.028 %; the issue's
    // target 0.005 %. Measured here through the CLI (float32 TIFFs in and out, the
    // default solver for angle fields, fmm2dc2): 0.0047 % (BENCHMARKS.md).
    assert!(errs[0] <= 5e-5, "{}", errs[0]);
    // The equation scales with α0: the relative error must not depend on it (float32
    // input rounding aside).
    assert!((errs[0] - errs[1]).abs() < 2e-6, "{errs:?}");
}

#[test]
fn full_pipeline_on_a_37um_convex_feature_is_within_one_percent() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("s");
    simulate(
        root()
            .join("calib-data/scenes/convex-37um.json")
            .to_str()
            .unwrap(),
        &sim,
        &[],
    );
    let out = dir.path().join("r");
    let o = reconstruct_image(&sim.join("image.png"), &out, &["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (e, nan) = error(&sim.join("height_um.tiff"), &out.join("height.tiff"));
    eprintln!(
        "37 µm convex, full pipeline: max error {:.4}% of the peak",
        e * 100.0
    );
    assert!(e <= 0.01, "{e}");
    assert_eq!(nan, 0);
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["features"].as_array().unwrap().len(), 1);
    let peak = s["features"][0]["peak_height_um"].as_f64().unwrap();
    assert!((peak - 37.05).abs() < 0.4, "{peak}");
    for f in [
        "height.tiff",
        "inclination.tiff",
        "height.png",
        "inclination.png",
        "surface.ply",
        "summary.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
}

#[test]
fn several_features_and_a_dent() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("s");
    simulate(
        root()
            .join("calib-data/scenes/inspection-mix.json")
            .to_str()
            .unwrap(),
        &sim,
        &[],
    );
    let out = dir.path().join("r");
    // The dent is centred at (1200, 600) µm from the centre of an 800×600 frame of 4.7 µm.
    let o = reconstruct_image(
        &sim.join("image.png"),
        &out,
        &["--dent", "655,427", "--json"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["features"].as_array().unwrap().len(), 4);
    let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
    let t = read_f32_tiff(&sim.join("height_um.tiff")).unwrap();
    assert!(
        *h.get(655, 427) < -4.5 && *t.get(655, 427) < -4.5,
        "dent is negative"
    );
    assert!(h.data().iter().all(|v| v.is_finite()));
    // Heights match the truth to 6 % of the tallest feature everywhere, the droplet's
    // rim (a slope discontinuity) and the camera noise included.
    let (e, _) = error(&sim.join("height_um.tiff"), &out.join("height.tiff"));
    eprintln!(
        "inspection mix: max error {:.3}% of the tallest peak",
        e * 100.0
    );
    assert!(e < 0.06, "{e}");
}

#[test]
fn a_flat_image_gives_a_zero_height_map() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(
        dir.path(),
        "flat.json",
        r#"{"width_px":300,"height_px":200,"features":[]}"#,
    );
    let sim = dir.path().join("s");
    simulate(&scene, &sim, &[]);
    let out = dir.path().join("r");
    let o = reconstruct_image(&sim.join("image.png"), &out, &["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["features"].as_array().unwrap().len(), 0);
    assert!(
        read_f32_tiff(&out.join("height.tiff"))
            .unwrap()
            .data()
            .iter()
            .all(|v| *v == 0.0)
    );
}

#[test]
fn inclination_only_skips_the_height() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let img = root().join("calib-data/samples/convex-37um.png");
    let o = reconstruct_image(&img, &out, &["--inclination-only", "--json"]);
    assert!(o.status.success());
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(s["solver"].is_null() && s["timings"]["height_s"].as_f64().unwrap() == 0.0);
    assert!(out.join("inclination.tiff").exists() && !out.join("height.tiff").exists());
    let a = read_f32_tiff(&out.join("inclination.tiff")).unwrap();
    let max = a.data().iter().fold(0.0f32, |m, v| m.max(*v));
    assert!((max - 2.9).abs() < 0.02, "{max}");
}

fn angle_field(dir: &Path, name: &str, g: &Grid<f32>) -> String {
    let p = dir.join(name);
    write_f32_tiff(&p, g).unwrap();
    p.display().to_string()
}

#[test]
fn noise_masked_pixels_and_angles_beyond_the_filter_never_give_nan_in_valid_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("s");
    simulate(
        root()
            .join("calib-data/scenes/paper-trig-1deg.json")
            .to_str()
            .unwrap(),
        &sim,
        &["--noiseless"],
    );
    let theta = read_f32_tiff(&sim.join("theta_deg.tiff")).unwrap();
    // 2 % of the feature's pixels masked (NaN), in a deterministic pattern.
    let mut masked = theta.clone();
    let mut holes = Vec::new();
    for (k, v) in masked.data_mut().iter_mut().enumerate() {
        if *v > 0.0 && (k * 7919) % 50 == 0 {
            *v = f32::NAN;
            holes.push(k);
        }
    }
    let f = angle_field(dir.path(), "masked.tiff", &masked);
    let out = dir.path().join("m");
    let o = reconstruct(&["--angle-field", &f, "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
    let (e, nan) = error(&sim.join("height_um.tiff"), &out.join("height.tiff"));
    assert_eq!(nan, holes.len(), "NaN exactly at the masked pixels");
    assert!(holes.iter().all(|&k| h.data()[k].is_nan()));
    assert!(e < 0.002, "masked pixels filled smoothly: {e}");
    // θ noise of 0.01° (deterministic), and a background threshold above it.
    let noisy = theta.map_par(|t| *t);
    let mut noisy = noisy;
    for (k, v) in noisy.data_mut().iter_mut().enumerate() {
        *v = (*v + 0.01 * (((k * 2654435761) % 1000) as f32 / 500.0 - 1.0)).max(0.0);
    }
    let f = angle_field(dir.path(), "noisy.tiff", &noisy);
    let out = dir.path().join("n");
    let o = reconstruct(&[
        "--angle-field",
        &f,
        "--flat-theta-deg",
        "0.011",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (e, nan) = error(&sim.join("height_um.tiff"), &out.join("height.tiff"));
    assert_eq!(nan, 0);
    assert!(e < 0.02, "noise 0.01°: {e}");
    // A steeper surface whose θ runs beyond the filter's 5.98°: through an image, those
    // pixels are out of the calibrated range, filled, and reported invalid.
    let scene = scene_file(
        dir.path(),
        "steep.json",
        r#"{"width_px":400,"height_px":400,"features":[{"type":"trig","alpha0_deg":3.3,"r0_mm":1.5}]}"#,
    );
    let sim2 = dir.path().join("steep");
    simulate(&scene, &sim2, &[]);
    let out = dir.path().join("steep-r");
    let o = reconstruct_image(&sim2.join("image.png"), &out, &["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let invalid: u64 = s["invalid_px"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert!(invalid > 0, "θ beyond the filter is reported invalid");
    let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
    let nan = h.data().iter().filter(|v| !v.is_finite()).count() as u64;
    assert_eq!(
        nan, invalid,
        "NaN heights exactly where the angle was invalid"
    );
    // The apex, beyond the invalid band, is still solved (through the filled band).
    assert!(h.get(200, 200).is_finite() && *h.get(200, 200) > 10.0);
}

#[test]
fn bad_input_is_refused_with_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let fit = root().join("calib-data/calibration/fit.json");
    let fit = fit.to_str().unwrap();
    let img = root().join("calib-data/samples/convex-37um.png");
    let img = img.to_str().unwrap();
    let grey = dir.path().join("grey.png");
    image::GrayImage::from_pixel(20, 20, image::Luma([100]))
        .save(&grey)
        .unwrap();
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit).unwrap()).unwrap();
    v["version"] = 9.into();
    let future = dir.path().join("future.json");
    std::fs::write(&future, v.to_string()).unwrap();
    let mut other = oneshot_brdf::optics::system::SystemDefinition {
        name: "another lab".into(),
        ..Default::default()
    };
    other.imaging_focal_length_mm = 200.0;
    let other_sys = dir.path().join("other.json");
    std::fs::write(&other_sys, other.to_json()).unwrap();
    let black = dir.path().join("black.png");
    image::RgbImage::new(64, 48).save(&black).unwrap();
    let out = dir.path().join("o");
    let o_s = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--calib", fit, grey.to_str().unwrap(), "-o", o_s],
            "colour image",
        ),
        (
            vec!["--calib", fit, empty.to_str().unwrap(), "-o", o_s],
            "empty.png",
        ),
        (
            vec!["--calib", future.to_str().unwrap(), img, "-o", o_s],
            "schema version 9",
        ),
        (
            vec![
                "--calib",
                fit,
                img,
                "--system",
                other_sys.to_str().unwrap(),
                "-o",
                o_s,
            ],
            "another system",
        ),
        (
            vec!["--calib", fit, img, "--max-memory-mib", "1", "-o", o_s],
            "MiB",
        ),
        (
            vec!["--calib", fit, black.to_str().unwrap(), "-o", o_s],
            "100 % of the pixels are dark",
        ),
        (
            vec!["--calib", fit, img, "--pixel-size", "1e-9", "-o", o_s],
            "pixel size",
        ),
        (
            vec!["--calib", fit, img, "--solver", "magic", "-o", o_s],
            "unknown solver",
        ),
        (
            vec!["--calib", fit, img, "--pixel-size=-3um", "-o", o_s],
            "pixel size",
        ),
        (
            vec!["--angle-field", "missing.tiff", "-o", o_s],
            "missing.tiff",
        ),
    ];
    for (args, needle) in cases {
        let o = reconstruct(&args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(!e.contains("panicked"));
    }
}

#[test]
fn features_with_overlapping_boxes_unwrap_and_solve_independently() {
    // Regression (found by the batch benchmark): neighbours whose bounding boxes overlap
    // once leaked a wrong dead-zone seed from one box into the other's hue rings.
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(
        dir.path(),
        "close.json",
        r#"{"width_px":1024,"height_px":1024,"seed":10,"features":[
            {"type":"gaussian","height_um":10,"sigma_um":230,"center_um":[-1300,-100]},
            {"type":"gaussian","height_um":9,"sigma_um":240,"center_um":[0,0]},
            {"type":"gaussian","height_um":7,"sigma_um":170,"center_um":[-800,700]},
            {"type":"gaussian","height_um":8,"sigma_um":220,"center_um":[1300,-50]}]}"#,
    );
    let sim = dir.path().join("s");
    simulate(&scene, &sim, &[]);
    let out = dir.path().join("r");
    let o = reconstruct_image(&sim.join("image.png"), &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The inclination map must follow the truth everywhere (the old bug showed a whole
    // hue ring wrong by one wrap, i.e. ~0.5°). Heights are not compared: between these
    // merged Gaussians the saddle's slope falls into the dead zone, so the saddle joins
    // the flat reference at h = 0 while its true height is ~0.4 µm (a limitation of
    // Eq. 5 with a dead zone, see the README).
    let a = read_f32_tiff(&out.join("inclination.tiff")).unwrap();
    let t = read_f32_tiff(&sim.join("theta_deg.tiff")).unwrap();
    let worst = a
        .data()
        .iter()
        .zip(t.data())
        .filter(|(x, _)| x.is_finite())
        .map(|(x, y)| (*x as f64 - *y as f64 / 2.0).abs())
        .fold(0.0, f64::max);
    eprintln!("close features: worst |α − α_true| = {worst:.4}°");
    assert!(
        worst < 0.08,
        "dead-zone pixels may be off by up to half its θ (0.065° in α): {worst}"
    );
    let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
    assert!(h.data().iter().all(|v| v.is_finite()));
}

/// `reconstruct --solver dnn:N` runs the paper's network through the same pipeline.
#[test]
fn the_dnn_solver_plugs_into_reconstruct() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(
        dir.path(),
        "small.json",
        r#"{"width_px":32,"height_px":32,"pixel_um":75,"features":[{"type":"trig","alpha0_deg":1.0,"r0_mm":2.0}]}"#,
    );
    let sim = dir.path().join("s");
    simulate(&scene, &sim, &["--noiseless"]);
    let out = dir.path().join("r");
    let o = reconstruct(&[
        "--angle-field",
        sim.join("theta_deg.tiff").to_str().unwrap(),
        "--solver",
        "dnn:1500",
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["solver"], "dnn");
    assert_eq!(s["features"][0]["solve"]["iterations"], 1500);
    let (e, nan) = error(&sim.join("height_um.tiff"), &out.join("height.tiff"));
    eprintln!(
        "dnn through reconstruct, 32², 1500 iterations: max error {:.2}%",
        e * 100.0
    );
    assert_eq!(nan, 0);
    assert!(e < 0.25, "{e}");
}

/// An sRGB-encoded image (its PNG says so in an sRGB chunk) read as linear light gives
/// a wrong θ: the inspection scene's largest inclination read 0.456° for 2.607°, ten
/// features for four, with only warnings that blamed the pixel size. The reconstruction now names the
/// tone in its warnings (on screen and in summary.json); with `--srgb` it is read
/// right and says nothing of it.
#[test]
fn an_srgb_png_read_as_linear_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("calib-data/scenes/inspection-mix.json")).unwrap(),
    )
    .unwrap();
    scene["camera"] = serde_json::json!({ "srgb": true });
    let file = scene_file(dir.path(), "srgb.json", &scene.to_string());
    let sim = dir.path().join("sim");
    simulate(&file, &sim, &[]);
    let image = sim.join("image.png");
    let warned = |out: &Path, extra: &[&str]| {
        let o = reconstruct_image(&image, out, extra);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stderr = String::from_utf8_lossy(&o.stderr).contains("declares sRGB encoding");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let recorded = summary["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("pass --srgb"));
        assert_eq!(stderr, recorded, "screen and summary.json disagree");
        recorded
    };
    assert!(
        warned(&dir.path().join("linear"), &[]),
        "no word of the sRGB chunk"
    );
    assert!(
        !warned(&dir.path().join("srgb"), &["--srgb"]),
        "a warning where --srgb reads it right"
    );
}
