//! Contact lines through the real binaries (issue #13, item 6): droplets rendered by
//! `simulate` (its analytic `height_um.tiff` is the reference) and an elliptic droplet
//! written here as a CSV θ field, reconstructed from their exact angle fields. The rim
//! used to be located to a pixel (1–2 % of the peak off, edge α low); now every cap is
//! within 0.3 % of its peak and its contact angle within 0.05°, reported with its
//! method; `--no-contact-line` gives the old answer back.

mod common;

use common::{reconstruct, reconstruct_field, simulate, write_theta_csv};
use oneshot_brdf::io::image::read_f32_tiff;
use serde_json::Value;
use std::path::Path;

fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn summary(out: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

/// Max |h − truth| over the bounding box `[x0, y0, x1, y1]` grown by 3 pixels, as a
/// share of the truth's peak there.
fn box_error(h: &[f32], truth: &[f32], nx: usize, b: [usize; 4]) -> f64 {
    let (mut worst, mut peak) = (0.0f64, 0.0f64);
    let ny = h.len() / nx;
    for y in b[1].saturating_sub(3)..=(b[3] + 3).min(ny - 1) {
        for x in b[0].saturating_sub(3)..=(b[2] + 3).min(nx - 1) {
            let (a, t) = (h[y * nx + x] as f64, truth[y * nx + x] as f64);
            worst = worst.max((a - t).abs());
            peak = peak.max(t.abs());
        }
    }
    worst / peak
}

fn bbox(f: &Value) -> [usize; 4] {
    let b: Vec<usize> = f["bbox_px"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    [b[0], b[1], b[2], b[3]]
}

/// Three droplets of 0.5°, 2.5° and 2.9° in one frame, off-centre, of 53–85 pixels'
/// radius.
#[test]
fn droplets_in_one_frame_get_their_heights_and_contact_angles() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("drops.json");
    std::fs::write(
        &scene,
        r#"{"width_px": 512, "height_px": 384, "pixel_um": 4.7, "seed": 1, "features": [
            {"type": "cap", "contact_angle_deg": 2.5, "base_radius_um": 400.0, "center_um": [-560.0, -230.0]},
            {"type": "cap", "contact_angle_deg": 0.5, "base_radius_um": 300.0, "center_um": [470.0, 180.0]},
            {"type": "cap", "contact_angle_deg": 2.9, "base_radius_um": 250.0, "center_um": [-250.0, 560.0]}
        ]}"#,
    )
    .unwrap();
    let sim = dir.path().join("sim");
    simulate(scene.to_str().unwrap(), &sim, &["--noiseless"]);
    let theta = sim.join("theta_deg.tiff");
    let truth = read_f32_tiff(&sim.join("height_um.tiff")).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["--angle-field", theta.to_str().unwrap(), "-o"];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        ok(&reconstruct(&args));
        let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
        (summary(&out), h)
    };
    let (s, h) = run("fit", &[]);
    let (old, h_old) = run("old", &["--no-contact-line"]);
    let feats = s["features"].as_array().unwrap();
    assert_eq!(feats.len(), 3, "{feats:?}");
    for (f, g) in feats.iter().zip(old["features"].as_array().unwrap()) {
        // Which droplet: by its footprint (π r², r in mm).
        let area = f["footprint_mm2"].as_f64().unwrap();
        let want = [(0.4, 2.5), (0.3, 0.5), (0.25, 2.9)]
            .into_iter()
            .min_by(|a, b| {
                let d = |r: f64| (std::f64::consts::PI * r * r - area).abs();
                d(a.0).total_cmp(&d(b.0))
            })
            .unwrap();
        let e = box_error(h.data(), truth.data(), 512, bbox(f));
        let e_old = box_error(h_old.data(), truth.data(), 512, bbox(f));
        let angle = f["contact_angle_deg"].as_f64().unwrap();
        eprintln!(
            "{}°, r = {} mm: max error {:.3} % (was {:.3} %), contact angle {angle:.4}° (was {:.4}°, {})",
            want.1,
            want.0,
            e * 100.0,
            e_old * 100.0,
            g["contact_angle_deg"].as_f64().unwrap(),
            g["contact_angle_method"]
        );
        assert_eq!(f["contact_angle_method"], "contact-line-fit");
        assert_eq!(g["contact_angle_method"], "rim-mean");
        assert!(
            f["solve"]["solver"]
                .as_str()
                .unwrap()
                .ends_with("+contact-line")
        );
        assert!(e <= 0.003, "{want:?}: {:.3} % of the peak", e * 100.0);
        assert!(e_old > 0.01, "the pixel rim was 1–2 % off: {e_old}");
        assert!((angle - want.1).abs() <= 0.05, "{want:?}: {angle}°");
        let line = &f["contact_line"];
        let r_mm = (line["area_mm2"].as_f64().unwrap() / std::f64::consts::PI).sqrt();
        assert!((r_mm - want.0).abs() < 0.2 * 4.7e-3, "radius {r_mm} mm");
        assert!(g["contact_line"].is_null());
    }
}

/// An elliptic droplet (a 2.5° spherical cap on a 1 mm circle, stretched to semi-axes
/// 1.05 × 0.7 mm and turned by 30°) as a CSV θ field on 256² pixels of 9.4 µm: heights
/// within 0.3 % of the peak, and the contact angle — which varies along the line, from
/// 2.38° to 3.57° — within 0.05° of its mean along the line.
#[test]
fn an_elliptic_droplet_from_a_csv_angle_field() {
    let (n, px) = (256usize, 9.4);
    let (a, b, rot) = (1050.0, 700.0, 30f64.to_radians());
    let (r, beta) = (1000.0, 2.5f64.to_radians());
    let rs = r / beta.sin();
    let base = (rs * rs - r * r).sqrt();
    let (sn, cs) = rot.sin_cos();
    // Height and slope at (x, y) µm from the centre.
    let at = |x: f64, y: f64| -> (f64, f64) {
        let (u, v) = (cs * x + sn * y, -sn * x + cs * y);
        let rho = r * ((u / a).powi(2) + (v / b).powi(2)).sqrt();
        if rho >= r {
            return (0.0, 0.0);
        }
        let z = (rs * rs - rho * rho).sqrt();
        // ∇ρ in the turned axes, then |dH/dρ · ∇ρ|.
        let (gu, gv) = (r * r * u / (a * a * rho), r * r * v / (b * b * rho));
        (z - base, rho / z * gu.hypot(gv))
    };
    let c = (n as f64 - 1.0) / 2.0 + 0.3;
    let xy = |i: usize| (i as f64 - c) * px;
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("ellipse.csv");
    write_theta_csv(&f, n, |i, j| 2.0 * at(xy(i), xy(j)).1.atan().to_degrees());
    let out = dir.path().join("out");
    ok(&reconstruct_field(&f, "9.4um", &out, &[]));
    let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
    let peak = rs - base;
    let mut worst: f64 = 0.0;
    for j in 0..n {
        for i in 0..n {
            worst = worst.max((*h.get(i, j) as f64 - at(xy(i), xy(j)).0).abs());
        }
    }
    // The contact angle along the line: tan β = tan β₀ · r·|(u/a², v/b²)| there.
    let steps = 100_000;
    let (mut num, mut den) = (0.0, 0.0);
    for k in 0..steps {
        let t = std::f64::consts::TAU * (k as f64 + 0.5) / steps as f64;
        let (u, v) = (a * t.cos(), b * t.sin());
        let len = (a * t.sin()).hypot(b * t.cos());
        num += (beta.tan() * r * (u / (a * a)).hypot(v / (b * b))).atan() * len;
        den += len;
    }
    let mean_deg = (num / den).to_degrees();
    let s = summary(&out);
    let feat = &s["features"][0];
    let angle = feat["contact_angle_deg"].as_f64().unwrap();
    eprintln!(
        "ellipse: max error {:.3} % of the peak, contact angle {angle:.4}° for {mean_deg:.4}°",
        worst / peak * 100.0
    );
    assert_eq!(feat["contact_angle_method"], "contact-line-fit");
    assert!(
        worst <= 0.003 * peak,
        "{} % of the peak",
        worst / peak * 100.0
    );
    assert!((angle - mean_deg).abs() <= 0.05, "{angle}° for {mean_deg}°");
    let range = &feat["contact_line"]["contact_angle_range_deg"];
    assert!((range[0].as_f64().unwrap() - 2.381).abs() < 0.05, "{range}");
    assert!((range[1].as_f64().unwrap() - 3.569).abs() < 0.05, "{range}");
}

/// The issue's case: a 2.5° droplet of 1 mm footprint radius on 256² pixels over
/// ±1.2 mm, from `simulate`'s exact θ. Before: 1.87 % of the peak off (pixel rim),
/// edge α low; now within 0.3 % and 0.05°.
#[test]
fn the_issue_cap_at_256_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("cap.json");
    std::fs::write(
        &scene,
        r#"{"width_px": 256, "height_px": 256, "pixel_um": 9.375, "seed": 1, "features": [
            {"type": "cap", "contact_angle_deg": 2.5, "base_radius_um": 1000.0}]}"#,
    )
    .unwrap();
    let sim = dir.path().join("sim");
    simulate(scene.to_str().unwrap(), &sim, &["--noiseless"]);
    let truth = read_f32_tiff(&sim.join("height_um.tiff")).unwrap();
    let theta = sim.join("theta_deg.tiff");
    for (name, extra) in [("old", Some("--no-contact-line")), ("new", None)] {
        let out = dir.path().join(name);
        let mut args = vec!["--angle-field", theta.to_str().unwrap(), "-o"];
        args.push(out.to_str().unwrap());
        args.extend(extra);
        ok(&reconstruct(&args));
        let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
        let e = box_error(h.data(), truth.data(), 256, [0, 0, 255, 255]);
        let f = &summary(&out)["features"][0];
        let angle = f["contact_angle_deg"].as_f64().unwrap();
        eprintln!(
            "{name}: max error {:.3} % of the peak, contact angle {angle:.4}° ({})",
            e * 100.0,
            f["contact_angle_method"]
        );
        if name == "new" {
            assert!(e <= 0.003, "{} %", e * 100.0);
            assert!((angle - 2.5).abs() <= 0.05, "{angle}");
        } else {
            assert!(e > 0.01, "{e}");
        }
    }
}

/// A 2.5° cap of 1 mm radius as a CSV θ field on n×n pixels of `px` µm, each pixel's θ
/// from the mean slope over 4×4 points of it.
fn area_averaged_cap(dir: &Path, n: usize, px: f64) -> std::path::PathBuf {
    let (r, beta) = (1000.0f64, 2.5f64.to_radians());
    let rs = r / beta.sin();
    let slope = |x: f64, y: f64| {
        let rho = x.hypot(y);
        if rho < r {
            rho / (rs * rs - rho * rho).sqrt()
        } else {
            0.0
        }
    };
    let c = (n as f64 - 1.0) / 2.0;
    let averaged = dir.join("averaged.csv");
    write_theta_csv(&averaged, n, |i, j| {
        let mut s = 0.0;
        for (a, b) in (0..16).map(|k| (k % 4, k / 4)) {
            let x = (i as f64 - c + (a as f64 - 1.5) / 4.0) * px;
            let y = (j as f64 - c + (b as f64 - 1.5) / 4.0) * px;
            s += slope(x, y) / 16.0;
        }
        2.0 * s.atan().to_degrees()
    });
    averaged
}

/// Rims that mix the two sides: θ from central differences of the sampled heights
/// (`simulate`'s own height-map layer, as `np.gradient` would give) and θ averaged over
/// each pixel's area (4×4 samples, a renderer that integrates over the pixel). The rim
/// pixels read far less than the contact angle (their mean α is 0.6°–1.6° for 2.5°);
/// the line is still fitted and the angle extrapolated from the pixels further in
/// (within 0.05°), and the heights are no worse than without the contact line.
#[test]
fn mixed_rims_still_give_the_contact_angle() {
    let dir = tempfile::tempdir().unwrap();
    let (n, px) = (256usize, 9.375);
    // The analytic cap (2.5°, 1 mm) as a height layer, and its exact θ.
    let sim = dir.path().join("sim");
    let scene = dir.path().join("cap.json");
    std::fs::write(
        &scene,
        r#"{"width_px": 256, "height_px": 256, "pixel_um": 9.375, "seed": 1, "features": [
            {"type": "cap", "contact_angle_deg": 2.5, "base_radius_um": 1000.0}]}"#,
    )
    .unwrap();
    simulate(scene.to_str().unwrap(), &sim, &["--noiseless"]);
    let truth = sim.join("height_um.tiff");
    let layered = dir.path().join("layer.json");
    std::fs::write(
        &layered,
        format!(
            r#"{{"width_px": 256, "height_px": 256, "pixel_um": 9.375, "seed": 1, "features": [
            {{"type": "tiff", "path": "{}"}}]}}"#,
            truth.display()
        ),
    )
    .unwrap();
    let sim_cd = dir.path().join("sim-cd");
    simulate(layered.to_str().unwrap(), &sim_cd, &["--noiseless"]);
    let averaged = area_averaged_cap(dir.path(), n, px);
    let truth_h = read_f32_tiff(&truth).unwrap();
    for (what, field) in [
        ("central differences", sim_cd.join("theta_deg.tiff")),
        ("area-averaged", averaged),
    ] {
        let mut errs = Vec::new();
        let mut feats = Vec::new();
        for (name, extra) in [("old", Some("--no-contact-line")), ("new", None)] {
            let out = dir.path().join(format!("{what}-{name}"));
            let mut args = vec!["--angle-field", field.to_str().unwrap(), "--pixel-size"];
            args.extend(["9.375um", "-o", out.to_str().unwrap()]);
            args.extend(extra);
            ok(&reconstruct(&args));
            let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
            errs.push(box_error(h.data(), truth_h.data(), n, [0, 0, n - 1, n - 1]));
            feats.push(summary(&out)["features"][0].clone());
        }
        let (old, new) = (&feats[0], &feats[1]);
        let angle = new["contact_angle_deg"].as_f64().unwrap();
        eprintln!(
            "{what}: max error {:.3} % (was {:.3} %), contact angle {angle:.4}° (rim mean {:.4}°), rim {}",
            errs[1] * 100.0,
            errs[0] * 100.0,
            old["contact_angle_deg"].as_f64().unwrap(),
            new["contact_line"]["rim"]
        );
        assert_eq!(new["contact_angle_method"], "contact-line-fit", "{what}");
        assert!((angle - 2.5).abs() <= 0.05, "{what}: {angle}°");
        assert!(old["contact_angle_deg"].as_f64().unwrap() < 2.0, "{what}");
        assert!(errs[1] <= errs[0] * 1.001, "{what}: {errs:?}");
    }
}

/// Droplets as camera images (`simulate`'s renderer and camera noise, the shipped
/// calibration). The hue turns several times over a 2.5° droplet's slope (θ = 5° at
/// its rim is about 4.6 turns), so at the contact line the flat's hue and the rim's
/// are unrelated: the unwrapping used to take the rim pixels' branch from the flat
/// beside them (a 2.5° droplet read 0.59° at its edge and 3.7 % low at its peak; a 1°
/// one lost its outer five pixels to the flat). Now the branch follows the neighbours
/// the pixel was reached through, the rim reads right, and the contact line is fitted.
#[test]
fn droplets_in_camera_images() {
    let dir = tempfile::tempdir().unwrap();
    for (deg, r_um, px) in [
        (2.5, 1000.0, 9.375),
        (1.0, 1000.0, 9.375),
        (2.5, 350.0, 4.7),
    ] {
        let scene = dir.path().join(format!("cap-{deg}-{r_um}.json"));
        std::fs::write(
            &scene,
            format!(
                r#"{{"width_px": 256, "height_px": 256, "pixel_um": {px}, "seed": 4, "features": [
                {{"type": "cap", "contact_angle_deg": {deg}, "base_radius_um": {r_um}, "center_um": [30.0, -20.0]}}]}}"#
            ),
        )
        .unwrap();
        let sim = dir.path().join(format!("sim-{deg}-{r_um}"));
        simulate(scene.to_str().unwrap(), &sim, &[]);
        let out = dir.path().join(format!("out-{deg}-{r_um}"));
        ok(&common::reconstruct_image(
            &sim.join("image.png"),
            &out,
            &[],
        ));
        let truth = read_f32_tiff(&sim.join("height_um.tiff")).unwrap();
        let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
        let e = box_error(h.data(), truth.data(), 256, [0, 0, 255, 255]);
        let f = &summary(&out)["features"][0];
        let angle = f["contact_angle_deg"].as_f64().unwrap();
        eprintln!(
            "image, {deg}° r = {r_um} µm: max error {:.3} % of the peak, contact angle {angle:.4}° ({}, rim {})",
            e * 100.0,
            f["contact_angle_method"],
            f["contact_line"]["rim"]
        );
        assert_eq!(f["contact_angle_method"], "contact-line-fit");
        assert!((angle - deg).abs() <= 0.05, "{deg}°: {angle}°");
        // The dead zone (α under 0.06° reads flat) trims the top: a few tenths of a %.
        assert!(e <= 0.01, "{deg}°: {:.3} %", e * 100.0);
    }
}

/// A camera image of a `deg`° cap of 1 mm radius whose rim pixels mix the two sides'
/// colours (each pixel the mean of 4×4 rays' colours, noiseless), on n×n pixels of
/// `px` µm, written to `png`: its centre (pixels) and the true height at (x, y) µm
/// from it.
fn anti_aliased_cap(png: &Path, n: usize, px: f64, deg: f64) -> (f64, impl Fn(f64, f64) -> f64) {
    use oneshot_brdf::grid::Grid;
    use oneshot_brdf::io::image::{ImageFormat, write_rgb};
    use oneshot_brdf::optics::camera::CameraConfig;
    use oneshot_brdf::optics::render::Renderer;
    use oneshot_brdf::optics::system::SystemDefinition;
    let cam = CameraConfig {
        noise: false,
        vignetting: 0.0,
        ..Default::default()
    };
    let renderer = Renderer::new(&SystemDefinition::default(), cam.clone());
    let (r, beta) = (1000.0f64, deg.to_radians());
    let rs = r / beta.sin();
    let base = (rs * rs - r * r).sqrt();
    let slope = |x: f64, y: f64| {
        let rho = x.hypot(y);
        if rho < r {
            rho / (rs * rs - rho * rho).sqrt()
        } else {
            0.0
        }
    };
    let c = (n as f64 - 1.0) / 2.0 + 0.3;
    let img = Grid::from_fn_par(n, n, px, |i, j| {
        let mut acc = [0.0f64; 3];
        for k in 0..16 {
            let (a, b) = ((k % 4) as f64 - 1.5, (k / 4) as f64 - 1.5);
            let (x, y) = ((i as f64 - c + a / 4.0) * px, (j as f64 - c + b / 4.0) * px);
            let col = renderer.transmitted(2.0 * slope(x, y).atan());
            acc.iter_mut()
                .zip(col)
                .for_each(|(s, v)| *s += v as f64 / 16.0);
        }
        acc.map(|v| (v * cam.exposure).clamp(0.0, 1.0) as f32)
    });
    write_rgb(png, &img, ImageFormat::Png16).unwrap();
    let height = move |x: f64, y: f64| {
        let rho = x.hypot(y);
        if rho < r {
            (rs * rs - rho * rho).sqrt() - base
        } else {
            0.0
        }
    };
    (c, height)
}

/// A camera image whose rim pixels mix the two sides' colours ([`anti_aliased_cap`],
/// 2.5°): the mixed hues read anything between the flat and the
/// rim slope (up to 2.56° here, for 2.5°). The angle fit leaves those pixels out, and
/// the heights are no worse than from the rim pixels as read.
#[test]
fn an_anti_aliased_image_of_a_droplet() {
    let (n, px) = (256usize, 9.375);
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("aa.png");
    let (c, truth) = anti_aliased_cap(&png, n, px, 2.5);
    let peak = truth(0.0, 0.0);
    let mut errs = Vec::new();
    for (name, extra) in [("old", Some("--no-contact-line")), ("new", None)] {
        let out = dir.path().join(name);
        let mut args = vec!["--pixel-size", "9.375um"];
        args.extend(extra);
        ok(&common::reconstruct_image(&png, &out, &args));
        let h = read_f32_tiff(&out.join("height.tiff")).unwrap();
        let mut worst: f64 = 0.0;
        for j in 0..n {
            for i in 0..n {
                let t = truth((i as f64 - c) * px, (j as f64 - c) * px);
                worst = worst.max((*h.get(i, j) as f64 - t).abs());
            }
        }
        errs.push(worst / peak);
        let f = &summary(&out)["features"][0];
        let angle = f["contact_angle_deg"].as_f64().unwrap();
        eprintln!(
            "anti-aliased, {name}: max error {:.3} %, contact angle {angle:.4}° ({}, rim {})",
            worst / peak * 100.0,
            f["contact_angle_method"],
            f["contact_line"]["rim"]
        );
        if name == "new" {
            assert_eq!(f["contact_angle_method"], "contact-line-fit");
            assert!((angle - 2.5).abs() <= 0.05, "{angle}°");
        }
    }
    assert!(errs[1] <= errs[0], "{errs:?}");
}

/// A 1° droplet whose rim pixels mix the two sides ([`anti_aliased_cap`]): most rim
/// cells still see a jump, so its heights start at the line, but they read the slope
/// low; the angle fitted through them read 0.73° ± 0.0004° for 1°. Its angle comes
/// from the cells further in now (within 0.05°), and its peak lies within its U.
#[test]
fn an_anti_aliased_low_droplet_reads_its_contact_angle() {
    let (n, px) = (256usize, 9.375);
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("low.png");
    let (_, truth) = anti_aliased_cap(&png, n, px, 1.0);
    let out = dir.path().join("out");
    ok(&common::reconstruct_image(
        &png,
        &out,
        &["--pixel-size", "9.375um"],
    ));
    let f = &summary(&out)["features"][0];
    let angle = f["contact_angle_deg"].as_f64().unwrap();
    assert_eq!(f["contact_angle_method"], "contact-line-fit", "{f}");
    assert!((angle - 1.0).abs() <= 0.05, "{angle}°");
    // Its line lies 0.3 px outside the truth (which side a mixed rim pixel falls is
    // known to a pixel), which moves the extrapolated angle by 0.003°: the angle's U
    // holds it (it was 0.0004° without the line's position).
    let angle_u = f["contact_angle_u_deg"].as_f64().unwrap();
    assert!(
        (angle - 1.0).abs() <= angle_u,
        "{angle} ± {angle_u}° misses 1°"
    );
    let (peak, u) = (
        f["peak_height_um"].as_f64().unwrap(),
        f["peak_u_um"].as_f64().unwrap(),
    );
    let t = truth(0.0, 0.0);
    assert!((peak - t).abs() <= u, "peak {peak} ± {u} µm vs {t}");
}
