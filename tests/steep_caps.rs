//! Droplets (spherical caps with a contact line) in camera images that used to come out
//! wrong, each rendered by `simulate` and reconstructed by `reconstruct` with the
//! shipped calibration, at 4.7 µm pixels, checked against the cap's own geometry
//! (h = a·tan(ca/2) for base radius a and contact angle ca), not against our renderer:
//! * 2.9°, a = 150 µm: the top is too small to read flat (θ under the dead zone on
//!   under one pixel), so nothing seeded the hue's branch inside the contact line and
//!   the flat's branch came in: it read 0.18 µm for 3.80 with exit 0 and no warning.
//! * 1.8°, a = 300 µm: the contact line's mixed pixels step by anything in hue, and
//!   read as an undersampled surface (U unknown, "image it at a finer pixel size").
//! * 1.0°, a = 500 µm: its flat top (the dead zone) hides the summit 0.02 µm above the
//!   highest pixel read, and the peak's U (0.007 µm) did not cover it.

mod common;

use common::{reconstruct_image, simulate};
use serde_json::Value;

#[test]
fn steep_small_and_flat_topped_droplets_are_read_within_their_u() {
    let dir = tempfile::tempdir().unwrap();
    let caps = [
        (2.9, 150.0, [900.0, -500.0]),
        (1.8, 300.0, [0.0, 600.0]),
        (1.0, 500.0, [-900.0, -500.0]),
    ];
    let features: Vec<String> = caps
        .iter()
        .map(|(ca, a, c)| {
            format!(
                r#"{{"type": "cap", "contact_angle_deg": {ca}, "base_radius_um": {a}, "center_um": [{}, {}]}}"#,
                c[0], c[1]
            )
        })
        .collect();
    let json = format!(
        r#"{{"width_px": 800, "height_px": 600, "seed": 3, "features": [{}]}}"#,
        features.join(", ")
    );
    let scene = dir.path().join("caps.json");
    std::fs::write(&scene, json).unwrap();
    let sim = dir.path().join("sim");
    simulate(scene.to_str().unwrap(), &sim, &[]);
    let out = dir.path().join("out");
    let o = reconstruct_image(
        &sim.join("image.png"),
        &out,
        &["--outputs", "height,uncertainty"],
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(e.is_empty(), "no warning: {e}");
    let s: Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "ok");
    let found = s["features"].as_array().unwrap();
    assert_eq!(found.len(), caps.len());
    for (ca, a, c) in caps {
        // The feature whose footprint's centre is nearest the cap's (pixel (400, 300)
        // is the frame's centre).
        let (cx, cy) = (400.0 + c[0] / 4.7, 300.0 + c[1] / 4.7);
        let f = found
            .iter()
            .min_by(|p, q| {
                let d = |f: &Value| {
                    let b = &f["bbox_px"];
                    let x = (b[0].as_f64().unwrap() + b[2].as_f64().unwrap()) / 2.0;
                    let y = (b[1].as_f64().unwrap() + b[3].as_f64().unwrap()) / 2.0;
                    (x - cx).hypot(y - cy)
                };
                d(p).total_cmp(&d(q))
            })
            .unwrap();
        let truth = a * (f64::to_radians(ca) / 2.0).tan();
        let p = f["peak_height_um"].as_f64().unwrap();
        let u = f["peak_u_um"].as_f64().expect("a U");
        assert_eq!(f["aliased_px"], 0, "{ca}°: {f}");
        assert!((p - truth).abs() <= u, "{ca}°: {p} ± {u} µm, truth {truth}");
        assert!(u < 0.02 * truth, "{ca}°: U {u} µm is not vacuous");
        let angle = f["contact_angle_deg"].as_f64().unwrap();
        assert!((angle - ca).abs() < 0.01, "{ca}°: contact angle {angle}");
    }
}
