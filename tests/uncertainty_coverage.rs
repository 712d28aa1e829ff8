//! Monte Carlo check of `uncertainty.tiff` and `peak_u_um` (issue #15, small version;
//! the full table, with independent calibrations and exposures, is `cargo bench
//! --bench uncertainty` in BENCHMARKS.md): renders of the inspection scene (Gaussian
//! bump and dent, bead, droplet), of the paper's surface (Eq. 8, a linear foot) and
//! of four coverage scenes (bumps cut by the frame, low Gaussians a few pixels
//! across, flat-topped pads, a bump on a pad) and of images a lens blurs, with
//! different noise seeds, reconstructed by the real binaries; the true height
//! must lie within ±U at every feature peak and on at least 92 % of the valid feature
//! pixels, U must not be vacuous (median U ≤ 3 × the median error), and the foot
//! correction must bring every peak within 0.3 % of the truth.

mod common;

use common::{reconstruct_image, root, simulate};
use oneshot_brdf::grid::Grid;
use oneshot_brdf::io::image::read_f32_tiff;
use oneshot_brdf::reconstruct::uncertainty::Coverage;
use std::path::Path;

#[test]
fn expanded_uncertainty_covers_the_inspection_scene() {
    coverage_of("inspection-mix", &["--dent", "655,427"]);
}

#[test]
fn expanded_uncertainty_covers_the_papers_surface() {
    coverage_of("paper-trig-1deg", &[]);
}

/// Two Gaussians cut by the frame's edge (`coverage/frame-cut`): solved from inside
/// the frame only, their heights near the cut are upper bounds, and the peak of the
/// one cut near its top read 4.350 ± 0.026 µm where the truth is 3.490 µm. The
/// range to the solve with the cut pinned at the level is now in U: every peak and
/// at least 92 % of the pixels within ±U (U is wide there, by the range).
#[test]
fn expanded_uncertainty_covers_features_cut_by_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("calib-data/scenes/coverage/frame-cut.json");
    let mut cov = Coverage::default();
    for seed in ["11", "12"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene, seed, &[], &mut cov);
        let features = summary["features"].as_array().unwrap();
        assert_eq!(features.len(), 2, "{summary}");
        for f in features {
            assert_eq!(f["touches_frame"], true, "{f}");
        }
        assert_peaks_covered(&summary, &truth, seed, true);
    }
    assert_covered(&cov);
    assert_eq!(cov.unknown, 0, "pixels with a height and no U");
}

/// Low Gaussians a few pixels across (`coverage/small-gauss`: σ 15 … 50 µm on 4.7 µm
/// pixels, rims at 2.3 … 3σ): the foot's rings reached their flanks, the foot read
/// up to 66 % short within a u of 10 %, and 69 … 78 % of the pixels lay within ±U.
/// Every peak with a U and at least 92 % of the pixels are within ±U now (the two
/// bumps too steep for their pixels have no U and are left out), and so of each
/// Gaussian's own pixels: the lowest of σ 15 µm, whose rim reads as a mixed contact
/// line, lost its foot with it (34 % of its pixels within ±U, seeds 1 … 3).
#[test]
fn expanded_uncertainty_covers_small_low_gaussians() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("calib-data/scenes/coverage/small-gauss.json");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    let bumps = json["features"].as_array().unwrap();
    let mut cov = Coverage::default();
    let mut each = vec![Coverage::default(); bumps.len()];
    // The Gaussians the summary flags as aliased (no U, left out).
    let mut aliased = vec![false; bumps.len()];
    for seed in ["1", "2", "3"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene, seed, &[], &mut cov);
        assert_peaks_covered(&summary, &truth, seed, false);
        let rec = dir.path().join(format!("r{seed}"));
        let px_um = truth.pixel_um();
        let centre = |v: &serde_json::Value, i: usize, n: usize| {
            n as f64 / 2.0 + v["center_um"][i].as_f64().unwrap() / px_um
        };
        for ((c, b), a) in each.iter_mut().zip(bumps).zip(&mut aliased) {
            let (cx, cy) = (centre(b, 0, truth.nx()), centre(b, 1, truth.ny()));
            let r_px = 3.0 * b["sigma_um"].as_f64().unwrap() / px_um;
            let near = |x: f64, y: f64| (x - cx).hypot(y - cy) <= r_px;
            add_where(c, &rec, &truth, |x, y| near(x as f64, y as f64));
            *a |= summary["features"].as_array().unwrap().iter().any(|f| {
                let p = |i: usize| f["peak_px"][i].as_f64().unwrap();
                f["aliased_px"].as_u64().unwrap() > 0 && near(p(0), p(1))
            });
        }
    }
    assert_covered(&cov);
    for ((c, b), &aliased) in each.iter().zip(bumps).zip(&aliased) {
        assert!(
            aliased || c.pixels > 100,
            "{b}: {} pixels with a U",
            c.pixels
        );
        if c.pixels > 0 {
            assert!(
                c.share() >= 0.92,
                "{b}: {:.1} % of {} pixels",
                100.0 * c.share(),
                c.pixels
            );
        }
    }
}

/// Flat-topped pads (`coverage/pads`: super-Gaussians of order 4 … 8): their edges
/// fall to the flat more steeply than a Gaussian's, and a quadratic through the rim's
/// slopes read the foot that the dead zone swallows short: 86.9 % of the pads'
/// pixels and 71.5 % of their lowest (true height under 0.1 µm, 5 % of the lowest
/// pad with a U; seed 1) within ±U. Read from the log of the slopes (98.7 % of the
/// lowest now): every peak with a U within it, and at least 92 % of the pixels and
/// of the lowest within ±U.
#[test]
fn expanded_uncertainty_covers_the_feet_of_pads() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("calib-data/scenes/coverage/pads.json");
    let (mut cov, mut feet) = (Coverage::default(), Coverage::default());
    for seed in ["1", "2"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene, seed, &[], &mut cov);
        assert_peaks_covered(&summary, &truth, seed, false);
        let rec = dir.path().join(format!("r{seed}"));
        add_where(&mut feet, &rec, &truth, |x, y| truth.get(x, y).abs() < 0.1);
    }
    assert_covered(&cov);
    assert!(feet.pixels > 1000, "{} foot pixels", feet.pixels);
    assert_covered(&feet);
}

/// A low bump on a pad's flat top (`coverage/pad-with-bump`) stands on the pad's
/// plateau: the pad's foot correction (0.021 µm) raised the pad and not the bump,
/// which sat below the plateau by it: 18.8 % of the bump's pixels within ±U. It
/// moves with the pad now and carries the pad's foot in its U (all of them within).
#[test]
fn a_bump_on_a_pad_moves_with_the_pads_foot() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("calib-data/scenes/coverage/pad-with-bump.json");
    let (mut cov, mut top) = (Coverage::default(), Coverage::default());
    for seed in ["1", "2"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene, seed, &[], &mut cov);
        let features = summary["features"].as_array().unwrap();
        let (pad, bump) = (&features[0], &features[1]);
        assert_eq!(bump["stands_on"], pad["label"], "{summary}");
        let foot = pad["foot_correction_um"].as_f64().unwrap();
        assert!(foot > 0.005, "{pad}");
        // The bump's base is the plateau's height, next to the pad's (raised) top.
        let base = bump["base_height_um"].as_f64().unwrap();
        let pad_top = pad["peak_height_um"].as_f64().unwrap();
        assert!(
            (pad_top - base).abs() < 0.5 * foot,
            "base {base} µm, pad top {pad_top} µm"
        );
        assert_peaks_covered(&summary, &truth, seed, true);
        let [x0, y0, x1, y1] = [0, 1, 2, 3].map(|i| bump["bbox_px"][i].as_u64().unwrap() as usize);
        let rec = dir.path().join(format!("r{seed}"));
        add_where(&mut top, &rec, &truth, |x, y| {
            (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
        });
    }
    assert_covered(&cov);
    assert!(top.pixels > 100, "{} pixels on the bump", top.pixels);
    assert_covered(&top);
}

/// A camera that correlates its neighbouring pixels' noise (demosaicing, compression;
/// here a Gaussian of σ 2 px, each pixel keeping its variance) on the paper's
/// surface: the local spread inside the features sees a small part of that noise,
/// and a height's path sums it with a correlation τ ≈ 7. Read as independent noise,
/// 90.7 % of the pixels were within ±U over these seeds; the noise shape read on the
/// surface's flat patches restores the coverage.
#[test]
fn expanded_uncertainty_covers_correlated_noise() {
    let dir = tempfile::tempdir().unwrap();
    let camera = serde_json::json!({ "noise_correlation_px": 2.0 });
    let scene_file = scene_through(dir.path(), "paper-trig-1deg", camera);
    let mut cov = Coverage::default();
    for seed in ["11", "12", "13"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene_file, seed, &[], &mut cov);
        let shape = &summary["uncertainty"]["noise_shape"];
        let tau = shape["path_factor"].as_f64().unwrap();
        // A Gaussian correlation of σ 2 px: τ = 1 + 2·Σ exp(−j²/16) over j ≤ 6 = 6.9
        // (each tile's own mean takes a few per cent).
        assert!((6.0..7.5).contains(&tau), "seed {seed}: {shape}");
        assert_peaks_covered(&summary, &truth, seed, true);
    }
    assert_covered(&cov);
}

/// Droplets of 1.8° and 2.9° through a camera whose pixels integrate the light over
/// their area (4 × 4 samples per pixel): a pixel that the contact line crosses reads
/// as droplet for a small share of its area on it, so the line is found about half a
/// pixel outside the truth and every height inside is high by that × tan β. With the
/// line's position known to its rim scatter (0.04 px), 68.7 % of the pixels were within ±U and two of
/// the three peaks missed theirs (3.908 ± 0.019 µm for the true 3.794); rims that
/// read off the interior's model now give the line a pixel's width.
#[test]
fn expanded_uncertainty_covers_droplets_seen_by_integrating_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let scene = serde_json::json!({
        "width_px": 400, "height_px": 220,
        "camera": { "pixel_samples": 4 },
        "features": [
            { "type": "cap", "contact_angle_deg": 1.8, "base_radius_um": 300.0,
              "center_um": [-400.0, 0.0] },
            { "type": "cap", "contact_angle_deg": 2.9, "base_radius_um": 150.0,
              "center_um": [450.0, 0.0] }
        ]
    });
    let scene_file = dir.path().join("integrating.json");
    std::fs::write(&scene_file, scene.to_string()).unwrap();
    let mut cov = Coverage::default();
    for seed in ["11", "12"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene_file, seed, &[], &mut cov);
        assert_peaks_covered(&summary, &truth, seed, true);
        for f in summary["features"].as_array().unwrap() {
            // The 1.8° droplet is on the left half of the frame.
            let beta = if f["peak_px"][0].as_u64().unwrap() < 200 {
                1.8
            } else {
                2.9
            };
            let (a, u) = (
                f["contact_angle_deg"].as_f64().unwrap(),
                f["contact_angle_u_deg"].as_f64().unwrap(),
            );
            assert!((a - beta).abs() <= u, "seed {seed}: {a} ± {u}° vs {beta}°");
        }
    }
    assert_covered(&cov);
}

/// The paper's surface through a lens that blurs the image by σ = 1 px at the sensor
/// (`camera.blur_px`): each pixel mixes its neighbours' colours, the hue reads a
/// blurred θ, and 36 % of the pixels were within ±U, with no word. The blur is now
/// read from the colours' saturation, said, and the change a second blur gives is in
/// U. Droplets through the same lens read their contact lines outward by a few σ:
/// they have no U then (a 1.8° droplet's peak read 4.93 ± 0.12 µm for the true
/// 4.69).
#[test]
fn expanded_uncertainty_covers_images_a_lens_blurs() {
    let dir = tempfile::tempdir().unwrap();
    let scene_file = scene_through(
        dir.path(),
        "paper-trig-1deg",
        serde_json::json!({ "blur_px": 1.0 }),
    );
    let mut cov = Coverage::default();
    for seed in ["11", "12"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene_file, seed, &[], &mut cov);
        let blur = &summary["uncertainty"]["blur"];
        assert_eq!(blur["significant"], true, "seed {seed}: {blur}");
        let sigma = blur["sigma_px"].as_f64().unwrap();
        assert!((0.8..1.1).contains(&sigma), "seed {seed}: {blur}");
        let said = summary["warnings"].as_array().unwrap().iter();
        assert!(
            said.clone()
                .any(|w| w.as_str().unwrap().contains("blurred")),
            "{summary}"
        );
        assert_peaks_covered(&summary, &truth, seed, true);
    }
    assert_covered(&cov);
    let droplet = serde_json::json!({
        "width_px": 300, "height_px": 300, "camera": { "blur_px": 1.0 },
        "features": [{ "type": "cap", "contact_angle_deg": 1.8, "base_radius_um": 300.0,
                       "center_um": [0.0, 0.0] }]
    });
    let scene_file = dir.path().join("droplet.json");
    std::fs::write(&scene_file, droplet.to_string()).unwrap();
    let (truth, summary) =
        render_and_solve(dir.path(), &scene_file, "13", &[], &mut Coverage::default());
    for f in summary["features"].as_array().unwrap() {
        assert!(f["peak_u_um"].is_null(), "{f}");
        assert!(f["contact_angle_u_deg"].is_null(), "{f}");
    }
    assert_peaks_covered(&summary, &truth, "13", false);
}

/// Droplets through a lens with lateral chromatic aberration (`camera.
/// chromatic_shift_px` 0.3: red and blue shifted apart by 0.6 px): the rim pixels of
/// the 2.9° droplet mix colours that no angle gives, 17–25 % off the colour locus,
/// and its peak read 3.896 ± 0.023 µm for the true 3.659. Pixels that far off the
/// locus now count as aliased: the droplet has no U, every other peak is covered.
#[test]
fn droplets_through_a_lens_with_chromatic_aberration_keep_their_peaks_covered() {
    let dir = tempfile::tempdir().unwrap();
    let camera = serde_json::json!({ "chromatic_shift_px": 0.3 });
    let scene_file = scene_through(dir.path(), "coverage/caps", camera);
    let (truth, summary) =
        render_and_solve(dir.path(), &scene_file, "1", &[], &mut Coverage::default());
    assert!(
        summary["features"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f["peak_u_um"].is_null()),
        "{summary}"
    );
    assert_peaks_covered(&summary, &truth, "1", false);
}

/// Renders `scene` with three noise seeds, reconstructs each (with `extra` options)
/// and checks the coverage (module doc).
fn coverage_of(scene: &str, extra: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let scene_file = root().join(format!("calib-data/scenes/{scene}.json"));
    let mut cov = Coverage::default();
    for seed in ["11", "12", "13"] {
        let (truth, summary) = render_and_solve(dir.path(), &scene_file, seed, extra, &mut cov);
        // A sharp image reads its lens as sharp.
        let blur = &summary["uncertainty"]["blur"];
        assert_eq!(blur["significant"], false, "{scene} seed {seed}: {blur}");
        for f in summary["features"].as_array().unwrap() {
            let [x, y] = [0, 1].map(|i| f["peak_px"][i].as_u64().unwrap() as usize);
            let t = truth.get(x, y).abs() as f64;
            assert_eq!(
                f["aliased_px"], 0,
                "{scene} seed {seed}: a shipped scene reads as aliased (no U): {f}"
            );
            let (peak, pu) = (
                f["peak_height_um"].as_f64().unwrap(),
                f["peak_u_um"]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{scene} seed {seed}: no U on {f}")),
            );
            assert!(
                (peak - t).abs() <= pu,
                "{scene} seed {seed}: peak {peak} ± {pu} µm misses the true {t} µm"
            );
            assert!(
                (peak - t).abs() <= 0.003 * t,
                "{scene} seed {seed}: peak {peak} vs {t} µm"
            );
        }
    }
    assert_eq!(cov.unknown, 0, "{scene}: pixels with a height and no U");
    let (coverage, n) = (cov.share(), cov.pixels);
    let (e_med, u_med) = cov.medians_um();
    assert!(
        coverage >= 0.92,
        "{scene}: coverage {:.1} % of {n} pixels",
        coverage * 100.0
    );
    assert!(
        u_med <= 3.0 * e_med,
        "{scene}: median U {u_med:.4} µm is more than 3 × the median error {e_med:.4} µm"
    );
}

/// A shipped scene (`name` under `calib-data/scenes/`) seen by a camera of the given
/// settings: the scene file written into `dir`.
fn scene_through(dir: &Path, name: &str, camera: serde_json::Value) -> std::path::PathBuf {
    let file = root().join(format!("calib-data/scenes/{name}.json"));
    let mut scene: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    scene["camera"] = camera;
    let scene_file = dir.join("scene-camera.json");
    std::fs::write(&scene_file, scene.to_string()).unwrap();
    scene_file
}

/// Renders `scene` with noise `seed` into `dir`, reconstructs it with the shipped
/// calibration (and `extra` options), adds its pixels to `cov`, and returns the true
/// heights and the summary.
fn render_and_solve(
    dir: &Path,
    scene: &Path,
    seed: &str,
    extra: &[&str],
    cov: &mut Coverage,
) -> (Grid<f32>, serde_json::Value) {
    let (sim, rec) = (dir.join(format!("s{seed}")), dir.join(format!("r{seed}")));
    simulate(scene.to_str().unwrap(), &sim, &["--seed", seed]);
    let mut args = vec!["--outputs", "height,uncertainty"];
    args.extend_from_slice(extra);
    let o = reconstruct_image(&sim.join("image.png"), &rec, &args);
    assert!(
        o.status.success(),
        "reconstruct: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let truth = read_f32_tiff(&sim.join("height_um.tiff")).unwrap();
    cov.add(
        &truth,
        &read_f32_tiff(&rec.join("height.tiff")).unwrap(),
        &read_f32_tiff(&rec.join("uncertainty.tiff")).unwrap(),
    );
    let summary = std::fs::read_to_string(rec.join("summary.json")).unwrap();
    (truth, serde_json::from_str(&summary).unwrap())
}

/// Every feature's peak within its ±U: one without a U fails where `need_u`, else is
/// left out.
fn assert_peaks_covered(summary: &serde_json::Value, truth: &Grid<f32>, seed: &str, need_u: bool) {
    for f in summary["features"].as_array().unwrap() {
        let (peak, t, pu) = peak_of(f, truth);
        let Some(pu) = pu else {
            assert!(!need_u, "seed {seed}: no U on {f}");
            continue;
        };
        assert!(
            (peak - t).abs() <= pu,
            "seed {seed}: peak {peak} ± {pu} µm vs {t} µm"
        );
    }
}

/// Adds to `cov` the pixels of the reconstruction in `rec` where `keep` holds
/// (Coverage skips a NaN height).
fn add_where(
    cov: &mut Coverage,
    rec: &Path,
    truth: &Grid<f32>,
    keep: impl Fn(usize, usize) -> bool + Sync,
) {
    let h = read_f32_tiff(&rec.join("height.tiff")).unwrap();
    let kept = Grid::from_fn_par(h.nx(), h.ny(), h.pixel_um(), |x, y| {
        if keep(x, y) { *h.get(x, y) } else { f32::NAN }
    });
    cov.add(
        truth,
        &kept,
        &read_f32_tiff(&rec.join("uncertainty.tiff")).unwrap(),
    );
}

/// A feature's peak height (above the level: a feature on another's plateau adds its
/// base), the true height at its pixel, and its U (µm).
fn peak_of(f: &serde_json::Value, truth: &Grid<f32>) -> (f64, f64, Option<f64>) {
    let [x, y] = [0, 1].map(|i| f["peak_px"][i].as_u64().unwrap() as usize);
    let base = f["base_height_um"].as_f64().unwrap_or(0.0);
    let peak = f["peak_height_um"].as_f64().unwrap();
    let peak = (base + if f["polarity"] == "dent" { -peak } else { peak }).abs();
    (peak, truth.get(x, y).abs() as f64, f["peak_u_um"].as_f64())
}

/// At least 92 % of the pixels with a U hold the truth within ±U.
fn assert_covered(cov: &Coverage) {
    assert!(
        cov.share() >= 0.92,
        "{:.1} % of {} pixels",
        100.0 * cov.share(),
        cov.pixels
    );
}
