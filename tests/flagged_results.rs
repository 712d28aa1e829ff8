//! Results that used to be wrong with exit code 0 and no warning (issue: never silently
//! wrong). Each case runs the real binaries on scenes rendered by `simulate`, and checks
//! the image path against the angle-field path on the simulator's exact θ, and the
//! flags: `touches_frame`, `peak_is_lower_bound`, `status`, `pixel_size_source`.

mod common;

use common::{reconstruct, reconstruct_field, reconstruct_image, root, simulate, write_theta_csv};
use oneshot_brdf::io::image::read_f32_tiff;
use oneshot_brdf::solver::Cell;
use oneshot_brdf::solver::fields::refined_reference;
use serde_json::Value;
use std::path::Path;

fn scene(dir: &Path, name: &str, json: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, json).unwrap();
    p.display().to_string()
}

fn summary(out: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

/// Max |a − b| over pixels finite in both, relative to b's peak.
fn diff(a: &Path, b: &Path) -> f64 {
    let (a, b) = (read_f32_tiff(a).unwrap(), read_f32_tiff(b).unwrap());
    let peak = b.data().iter().fold(0.0f64, |m, v| m.max(v.abs() as f64));
    let mut max: f64 = 0.0;
    for (x, y) in a.data().iter().zip(b.data()) {
        if x.is_finite() && y.is_finite() {
            max = max.max((*x as f64 - *y as f64).abs());
        }
    }
    max / peak
}

/// Renders the scene `json` as `name` in `dir` and reconstructs it (heights and U):
/// the warnings, the summary, the heights and their U.
fn render_and_solve(
    dir: &Path,
    name: &str,
    json: &str,
) -> (
    String,
    Value,
    oneshot_brdf::grid::Grid<f32>,
    oneshot_brdf::grid::Grid<f32>,
) {
    let sim = dir.join(format!("sim-{name}"));
    simulate(&scene(dir, &format!("{name}.json"), json), &sim, &[]);
    let out = dir.join(format!("out-{name}"));
    let e = ok(&reconstruct_image(
        &sim.join("image.png"),
        &out,
        &["--outputs", "height,uncertainty"],
    ));
    (
        e,
        summary(&out),
        read_f32_tiff(&out.join("height.tiff")).unwrap(),
        read_f32_tiff(&out.join("uncertainty.tiff")).unwrap(),
    )
}

fn ok(o: &std::process::Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{e}");
    e
}

/// A feature cut by the frame: a weld bead across the whole frame, and the convex
/// sample's feature cropped to 400×320 (it fills the frame but for its corners). The
/// image path used to unwrap the hue from the wrap lines that reach the border (0.57 µm
/// for 6 µm, 0.1 µm for 37 µm); now it agrees with the angle-field path within 1 % of
/// the peak and flags the feature.
#[test]
fn features_cut_by_the_frame_are_right_and_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let scenes = [
        (
            "bead",
            r#"{"width_px": 600, "height_px": 400, "seed": 3, "features": [{"type": "bead", "height_um": 6.0, "sigma_um": 100.0, "length_um": 6000.0, "angle_deg": 0.0, "center_um": [0.0, 0.0]}]}"#,
            6.0,
        ),
        (
            "crop",
            r#"{"width_px": 400, "height_px": 320, "seed": 7, "features": [{"type": "trig", "alpha0_deg": 2.9, "r0_mm": 2.3}]}"#,
            37.0,
        ),
    ];
    for (name, json, peak) in scenes {
        let sim = dir.path().join(format!("sim-{name}"));
        simulate(&scene(dir.path(), &format!("{name}.json"), json), &sim, &[]);
        let img_out = dir.path().join(format!("img-{name}"));
        let e = ok(&reconstruct_image(&sim.join("image.png"), &img_out, &[]));
        let field_out = dir.path().join(format!("field-{name}"));
        let theta = sim.join("theta_deg.tiff");
        ok(&reconstruct(&[
            "--angle-field",
            theta.to_str().unwrap(),
            "--solver",
            "fmm2",
            "-o",
            field_out.to_str().unwrap(),
        ]));
        let d = diff(&img_out.join("height.tiff"), &field_out.join("height.tiff"));
        assert!(
            d < 0.01,
            "{name}: image vs angle field {:.3} % of the peak",
            d * 100.0
        );
        let s = summary(&img_out);
        let f = s["features"].as_array().unwrap();
        assert_eq!(f.len(), 1, "{name}: {f:?}");
        assert_eq!(f[0]["touches_frame"], true);
        let h = f[0]["peak_height_um"].as_f64().unwrap();
        assert!((h - peak).abs() < 0.02 * peak, "{name}: peak {h}");
        assert_eq!(s["status"], "warning");
        assert!(
            e.contains("feature 1") && e.contains("touches the frame border"),
            "{e}"
        );
    }
}

/// The paper's 10° surface as an image: most slopes lie beyond the filter. The result
/// used to be 1.3 µm for 111 µm with no warning; now the feature is flagged, its peak
/// reported as a lower bound (and is one), and the field warns about invalid pixels.
#[test]
fn slopes_beyond_the_range_give_a_flagged_lower_bound() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let sc = root().join("calib-data/scenes/paper-trig-10deg.json");
    simulate(sc.to_str().unwrap(), &sim, &[]);
    let out = dir.path().join("out");
    let e = ok(&reconstruct_image(&sim.join("image.png"), &out, &[]));
    let s = summary(&out);
    assert_eq!(s["status"], "warning");
    assert!(s["over_range_px"].as_u64().unwrap() > 10_000);
    assert!(s["invalid_share"].as_f64().unwrap() > 0.3);
    let f = &s["features"][0];
    assert_eq!(f["peak_is_lower_bound"], true);
    let truth: Value =
        serde_json::from_slice(&std::fs::read(sim.join("truth.json")).unwrap()).unwrap();
    let true_peak = truth["report"]["max_abs_height_um"].as_f64().unwrap();
    let peak = f["peak_height_um"].as_f64().unwrap();
    assert!(
        peak <= true_peak && peak > 0.2 * true_peak,
        "{peak} vs {true_peak}"
    );
    assert!(
        e.contains("lower bounds") && e.contains("no valid angle"),
        "{e}"
    );
}

/// A Gaussian bump 4 µm high, σ = 50 µm, at 4.7 µm pixels: its slopes stay inside the
/// calibrated range, but around its apex the hue turns by more than half a turn from
/// one pixel to the next, too fast to unwrap. Its peak read 4.30 µm for 3.99 µm,
/// ± 0.01, with exit 0 and no warning; now the feature is flagged, its uncertainty is
/// unknown (NaN in uncertainty.tiff, no peak_u_um) and a limit cannot pass it. The
/// same bump four times wider is not flagged.
#[test]
fn a_hue_that_turns_too_fast_to_unwrap_is_flagged() {
    let dir = tempfile::tempdir().unwrap();
    for (name, sigma_um, height_um, aliased) in
        [("sharp", 50.0, 4.0, true), ("wide", 200.0, 9.0, false)]
    {
        let json = format!(
            r#"{{"width_px": 240, "height_px": 240, "seed": 5, "features": [{{"type": "gaussian", "height_um": {height_um}, "sigma_um": {sigma_um}, "center_um": [0.0, 0.0]}}]}}"#
        );
        let (e, s, h, u) = render_and_solve(dir.path(), name, &json);
        let f = &s["features"][0];
        let on_feature = |k: usize| h.data()[k].is_finite() && h.data()[k].abs() > 0.5;
        let u_known = (0..u.data().len())
            .filter(|&k| on_feature(k) && u.data()[k].is_finite())
            .count();
        assert_eq!(
            f["aliased_px"].as_u64().unwrap() > 0,
            aliased,
            "{name}: {e}"
        );
        assert_eq!(e.contains("too fast to unwrap"), aliased, "{name}: {e}");
        assert_eq!(f.get("peak_u_um").is_none(), aliased, "{name}");
        assert_eq!(
            u_known == 0,
            aliased,
            "{name}: {u_known} pixels with a known U"
        );
        assert_eq!(s["iso_u"].is_null(), aliased, "{name}");
        if aliased {
            assert_eq!(s["status"], "warning");
        } else {
            // The control is right within its U.
            let truth: Value = serde_json::from_slice(
                &std::fs::read(dir.path().join(format!("sim-{name}/truth.json"))).unwrap(),
            )
            .unwrap();
            let t = truth["report"]["max_abs_height_um"].as_f64().unwrap();
            let (p, pu) = (
                f["peak_height_um"].as_f64().unwrap(),
                f["peak_u_um"].as_f64().unwrap(),
            );
            assert!((p - t).abs() <= pu, "{name}: {p} ± {pu} vs {t}");
        }
    }
}

/// A droplet too small for the pixel size (base radius 40 µm, contact angle 2.5°, at
/// 4.7 µm pixels: the hue turns about half a turn per pixel everywhere on it) read as
/// about 20 specks of 0.003–0.018 µm for its 0.87 µm, with status ok and no warning.
/// Now the frame warns, the specks (which hold or touch its undersampled pixels), or
/// the one feature its apex seeds, have no U, and the field's U is absent.
#[test]
fn a_droplet_too_small_to_sample_is_not_reported_as_flat() {
    let dir = tempfile::tempdir().unwrap();
    let json = r#"{"width_px": 120, "height_px": 120, "seed": 5, "features": [{"type": "cap", "contact_angle_deg": 2.5, "base_radius_um": 40.0, "center_um": [0.0, 0.0]}]}"#;
    let sim = dir.path().join("sim");
    simulate(&scene(dir.path(), "drop.json", json), &sim, &[]);
    let out = dir.path().join("out");
    let e = ok(&reconstruct_image(
        &sim.join("image.png"),
        &out,
        &["--outputs", "height,uncertainty"],
    ));
    let s = summary(&out);
    assert_eq!(s["status"], "warning", "{e}");
    // Read as flat specks beside undersampled background, or as one feature whose
    // branch inside its rim is unknown: either way undersampled, and said so.
    assert!(
        e.contains("read as level background") || e.contains("too fast to unwrap"),
        "{e}"
    );
    assert!(s["iso_u"].is_null());
    let features = s["features"].as_array().unwrap();
    assert!(!features.is_empty());
    for f in features {
        assert!(f["aliased_px"].as_u64().unwrap() > 0, "{f}");
        assert!(f.get("peak_u_um").is_none(), "{f}");
    }
}

/// The pixel size travels with the image: simulate records it (PNG pHYs, TIFF
/// resolution), reconstruct reads it and says where it came from; an image without one
/// gets the calibration's with a warning. Clean input carries no flag.
#[test]
fn the_pixel_size_comes_from_the_file_and_clean_input_is_not_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let json = r#"{"width_px": 300, "height_px": 260, "pixel_um": 9.41, "seed": 2, "features": [{"type": "gaussian", "height_um": 8.0, "sigma_um": 300.0, "center_um": [0.0, 0.0]}]}"#;
    let sc = scene(dir.path(), "s.json", json);
    for (fmt, file, source) in [
        ("png16", "image.png", "png-phys"),
        ("tiff16", "image.tiff", "tiff-resolution"),
    ] {
        let sim = dir.path().join(format!("sim-{fmt}"));
        simulate(&sc, &sim, &["--format", fmt]);
        let out = dir.path().join(format!("out-{fmt}"));
        let e = ok(&reconstruct_image(&sim.join(file), &out, &[]));
        let s = summary(&out);
        assert_eq!(s["pixel_size_source"], source, "{fmt}");
        assert!(
            (s["pixel_um"].as_f64().unwrap() - 9.41).abs() < 1e-4,
            "{fmt}"
        );
        // Within 5 %: the dead zone (slopes under 0.065° read flat) trims the tails;
        // the calibration's 4.7 µm would give half the height.
        let peak = s["features"][0]["peak_height_um"].as_f64().unwrap();
        assert!((peak - 8.0).abs() < 0.4, "{fmt}: {peak}");
        assert_eq!(s["status"], "ok", "{fmt}: {e}");
        assert!(e.is_empty(), "{fmt}: {e}");
        assert_eq!(s["features"][0]["touches_frame"], false);
        assert_eq!(s["features"][0]["peak_is_lower_bound"], false);
    }
    // The same pixels in a PNG that records no size (written by the image crate).
    let plain = dir.path().join("plain.png");
    image::open(dir.path().join("sim-png16/image.png"))
        .unwrap()
        .save(&plain)
        .unwrap();
    let out = dir.path().join("out-plain");
    let e = ok(&reconstruct_image(&plain, &out, &[]));
    let s = summary(&out);
    assert_eq!(s["pixel_size_source"], "calibration");
    assert_eq!(s["status"], "warning");
    assert!(e.contains("records no pixel size"), "{e}");
    // --pixel-size wins.
    let out = dir.path().join("out-flag");
    ok(&reconstruct_image(
        &plain,
        &out,
        &["--pixel-size", "9.41um"],
    ));
    assert_eq!(summary(&out)["pixel_size_source"], "flag");
}

/// A bump standing on a mesa's enclosed flat top used to exit 2 ("no flat reference
/// cell"); it now stands on the plateau, at the plateau's height.
#[test]
fn a_bump_on_a_plateau_is_solved_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let (n, px) = (120usize, 5.0);
    let f = dir.path().join("mesa.csv");
    write_theta_csv(&f, n, |i, j| {
        let r = ((i as f64 - 59.5).powi(2) + (j as f64 - 59.5).powi(2)).sqrt();
        if (30.0..45.0).contains(&r) || r < 12.0 {
            1.0
        } else {
            0.0
        }
    });
    let out = dir.path().join("out");
    ok(&reconstruct_field(&f, "5um", &out, &[]));
    let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
    // The reference: the same samples as one eikonal problem (ring, plateau and cone
    // all unknown, the plateau at slope 0), solved on a 4× finer grid; the pipeline
    // solves the plateau and the cone on it as nested features.
    let t = (0.5f64.to_radians()).tan();
    let r = |i: usize, j: usize| ((i as f64 - 59.5).powi(2) + (j as f64 - 59.5).powi(2)).sqrt();
    let slope: Vec<f64> = (0..n * n)
        .map(|k| {
            let d = r(k % n, k / n);
            if (30.0..45.0).contains(&d) || d < 12.0 {
                t
            } else {
                0.0
            }
        })
        .collect();
    let cells: Vec<Cell> = (0..n * n)
        .map(|k| {
            if r(k % n, k / n) < 45.0 {
                Cell::Unknown
            } else {
                Cell::Reference
            }
        })
        .collect();
    let reference = refined_reference(n, n, px, &slope, &cells);
    for (what, (i, j)) in [("apex", (60, 60)), ("plateau", (60, 40))] {
        let (got, want) = (*h.get(i, j) as f64, reference[j * n + i]);
        assert!((got - want).abs() < 0.01 * want, "{what} {got} vs {want}");
    }
}

/// A frame with nothing level says what it saw.
#[test]
fn a_tilted_plate_says_what_it_saw() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let sc = root().join("calib-data/scenes/tilted-plate.json");
    simulate(sc.to_str().unwrap(), &sim, &[]);
    let out = dir.path().join("out");
    let o = reconstruct_image(&sim.join("image.png"), &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("dead zone") && e.contains("level"), "{e}");
}

/// A crater whose floor reaches the substrate, as an exact angle field: the eikonal
/// answer cannot know the floor is low (it raises it), so the area inside the rim is
/// flagged ambiguous; `--reference` at the floor decides it and the crater comes out.
#[test]
fn a_crater_is_flagged_ambiguous_until_its_floor_is_pinned() {
    let dir = tempfile::tempdir().unwrap();
    let (n, px, height) = (90usize, 5.0, 4.0);
    let c = 44.5;
    // h(r) = H (1 − u²)², u = (r − 20)/14 (pixels), between r = 6 and 34; 0 elsewhere.
    let h = |r: f64| {
        let u = (r - 20.0) / 14.0;
        if u.abs() < 1.0 {
            height * (1.0 - u * u).powi(2)
        } else {
            0.0
        }
    };
    let dh = |r: f64| {
        let u = (r - 20.0) / 14.0;
        if u.abs() < 1.0 {
            height * 4.0 * u * (1.0 - u * u) / (14.0 * px)
        } else {
            0.0
        }
    };
    let f = dir.path().join("crater.csv");
    write_theta_csv(&f, n, |i, j| {
        let r = (i as f64 - c).hypot(j as f64 - c);
        2.0 * dh(r).abs().atan().to_degrees()
    });
    let run = |out: &Path, extra: &[&str]| {
        ok(&reconstruct_field(&f, "5um", out, extra));
        summary(out)
    };
    let out = dir.path().join("free");
    let s = run(&out, &[]);
    let feat = &s["features"][0];
    assert!(feat["ambiguous_area_px"].as_u64().unwrap() > 100, "{feat}");
    assert!(s["ambiguous_px"].as_u64().unwrap() > 100);
    let w = s["warnings"].to_string();
    assert!(
        w.contains("--reference") && w.contains("ambiguous.png"),
        "{w}"
    );
    assert!(out.join("ambiguous.png").exists());

    let out = dir.path().join("pinned");
    let s = run(&out, &["--reference", "44,44"]);
    let feat = &s["features"][0];
    assert_eq!(feat["ambiguous_area_px"].as_u64(), Some(0), "{feat}");
    assert!(
        feat["pinned_px"].as_u64().unwrap() > 20,
        "the flat floor is held"
    );
    assert!(
        !s["warnings"].to_string().contains("ambiguous"),
        "{}",
        s["warnings"]
    );
    assert!(!out.join("ambiguous.png").exists());
    let hm = read_f32_tiff(&out.join("height.tiff")).unwrap();
    let mut worst: f64 = 0.0;
    for j in 0..n {
        for i in 0..n {
            let r = (i as f64 - c).hypot(j as f64 - c);
            worst = worst.max((*hm.get(i, j) as f64 - h(r)).abs());
        }
    }
    assert!(
        worst < 0.03 * height,
        "pinned crater off by {worst} µm of {height}"
    );
}

/// A calibration file from before `residuals.local` (the sweep's in-fit residuals
/// the feet read): the feet's U falls back to the band, wider than the sweep shows
/// (3 × on the inspection sample), and nothing said so. Now a warning names the
/// file's gap and the refit;
/// the shipped file, which records them, gets none.
#[test]
fn a_calibration_without_local_residuals_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let fit = root().join("calib-data/calibration/fit.json");
    let mut old: Value = serde_json::from_slice(&std::fs::read(&fit).unwrap()).unwrap();
    old["residuals"]
        .as_object_mut()
        .unwrap()
        .remove("local")
        .expect("the shipped file records residuals.local");
    let old_fit = dir.path().join("old-fit.json");
    std::fs::write(&old_fit, serde_json::to_vec(&old).unwrap()).unwrap();
    let image = root().join("calib-data/samples/inspection-mix.png");
    let (a, b) = (dir.path().join("old"), dir.path().join("new"));
    let run = |fit: &Path, out: &Path| {
        ok(&reconstruct(&[
            "--calib",
            fit.to_str().unwrap(),
            image.to_str().unwrap(),
            "--outputs",
            "height",
            "-o",
            out.to_str().unwrap(),
        ]))
    };
    let (stderr_old, _) = (run(&old_fit, &a), run(&fit, &b));
    let said = |out: &Path| {
        summary(out)["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("residuals.local"))
    };
    assert!(said(&a), "{}", summary(&a)["warnings"]);
    assert!(stderr_old.contains("residuals.local"), "{stderr_old}");
    assert!(!said(&b), "{}", summary(&b)["warnings"]);
}

/// An angle field whose background is not exactly flat (θ = 1e-4° off the bump,
/// as a surface's long tail or a model's residual leaves it) was refused with "the
/// frame border reads θ ≈ 0.000° … where a level background reads θ ≤ 0.0000°": two
/// angles that print alike, and a hint about sRGB images. The message now prints
/// them apart and names --flat-theta-deg, which solves it.
#[test]
fn an_angle_field_without_an_exact_flat_names_the_flat_threshold() {
    let dir = tempfile::tempdir().unwrap();
    let n = 80usize;
    let f = dir.path().join("tails.csv");
    write_theta_csv(&f, n, |i, j| {
        let r2 = (i as f64 - 39.5).powi(2) + (j as f64 - 39.5).powi(2);
        1e-4 + 0.8 * (-r2 / 50.0).exp()
    });
    let run = |extra: &[&str]| {
        let out = dir.path().join(format!("out{}", extra.len()));
        reconstruct_field(&f, "5um", &out, extra)
    };
    let refused = run(&[]);
    let e = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{e}");
    assert!(e.contains("--flat-theta-deg"), "{e}");
    assert!(e.contains("1.00e-4°") && e.contains("1.00e-6°"), "{e}");
    ok(&run(&["--flat-theta-deg", "0.001"]));
}

/// The paper's surface over-exposed (1.3 × full scale at the filter's brightest): half
/// the frame clips and its angles are filled from their neighbours before solving.
/// Its peak read 4.41 ± 0.51 µm for the true 9.72 µm, with 34 % of the pixels within
/// ±U: the filled patches were solved as if measured. Heights that may rest on a
/// patch of more than nine filled pixels now have no U, and the warning says so;
/// the same surface at its normal exposure keeps its U everywhere.
#[test]
fn heights_resting_on_large_filled_patches_have_no_u() {
    let dir = tempfile::tempdir().unwrap();
    let mut json: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("calib-data/scenes/paper-trig-1deg.json")).unwrap(),
    )
    .unwrap();
    for (exposure, name) in [(1.3, "over"), (0.9, "normal")] {
        json["camera"] = serde_json::json!({ "exposure": exposure });
        let (e, s, h, u) = render_and_solve(dir.path(), name, &json.to_string());
        let unknown = h
            .data()
            .iter()
            .zip(u.data())
            .filter(|(h, u)| h.is_finite() && u.is_nan())
            .count();
        let peak_u: Vec<&Value> = s["features"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| &f["peak_u_um"])
            .collect();
        if name == "over" {
            assert!(e.contains("no known uncertainty"), "{e}");
            assert!(unknown > 10_000, "{unknown} heights without a U");
            assert!(peak_u.iter().all(|p| p.is_null()), "{peak_u:?}");
        } else {
            assert!(!e.contains("no known uncertainty"), "{e}");
            assert_eq!(unknown, 0);
            assert!(peak_u.iter().all(|p| p.is_number()), "{peak_u:?}");
        }
    }
}
