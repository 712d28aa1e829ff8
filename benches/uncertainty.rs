//! Monte Carlo coverage of the expanded uncertainty (issue #15), the full table for
//! BENCHMARKS.md: `cargo build --release && cargo bench --bench uncertainty`. Each
//! shipped scene (and those of `calib-data/scenes/coverage/`: fine and coarse pixels,
//! low bumps, droplets, beads, merged bumps, features cut by the frame, low Gaussians
//! a few pixels across, flat-topped pads, a bump on a pad's flat top, the paper's
//! surface through a camera that correlates its noise, droplets through a camera
//! whose pixels integrate over their area, merged bumps and a droplet through a lens
//! that blurs the image by σ = 1 px) is rendered by
//! the real `simulate` binary five times, each with its
//! own noise seed and exposure ([`EXPOSURES`]), and reconstructed by the real
//! `reconstruct` with a calibration of its own (an independent simulated sweep,
//! `gonio-calibrate --simulate --seed 100+i`); per scene: the share of valid feature
//! pixels whose true height lies within ±U (and the share with a height but no U,
//! which coverage leaves out), the peaks within their ±U, and the median
//! U against the median actual error (targets: 95 % ± 3 % of pixels and of peaks,
//! median U ≤ 3 × median error). The peaks outside their ±U are listed; features
//! flagged as undersampled or over the slope range (no U) are counted apart. A second
//! table does the same on another system (`calib-data/system-f150-18rings.json`:
//! other focal lengths, ring widths, pinhole and pixel), calibrated on itself.

use oneshot_brdf::io::image::read_f32_tiff;
use oneshot_brdf::reconstruct::uncertainty::Coverage;
use std::process::Command;

/// The camera's exposure (share of full well at peak) of each render.
const EXPOSURES: [f64; 5] = [0.9, 0.6, 0.75, 0.95, 0.5];

fn run(bin: &str, args: &[&str]) {
    let o = Command::new(format!("target/release/{bin}"))
        .args(args)
        .output()
        .expect("run `cargo build --release` first");
    assert!(
        o.status.success(),
        "{bin}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A feature's peak height above (bump) or below (dent) the level, µm: its peak
/// from its base, which is another feature's plateau where it stands on one.
fn peak_above_level(f: &serde_json::Value) -> f64 {
    let base = f["base_height_um"].as_f64().unwrap_or(0.0);
    let peak = f["peak_height_um"].as_f64().unwrap();
    (base + if f["polarity"] == "dent" { -peak } else { peak }).abs()
}

/// The scenes of each system's table: the scene and the options `reconstruct` gets.
type Scenes<'a> = &'a [(&'a str, &'a [&'a str])];

fn main() {
    let dir = std::env::temp_dir().join(format!("unc-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut missed = Vec::new();
    println!("### The paper's system (default)\n");
    table(
        &dir,
        None,
        &[
            ("inspection-mix", &["--dent", "655,427"]),
            ("convex-37um", &[]),
            ("paper-trig-1deg", &[]),
            ("coverage/fine-2um", &[]),
            ("coverage/low-bumps", &[]),
            ("coverage/merged", &[]),
            ("coverage/beads", &[]),
            ("coverage/caps", &[]),
            ("coverage/coarse-9um", &[]),
            ("coverage/coarse-caps", &[]),
            ("coverage/frame-cut", &[]),
            ("coverage/small-gauss", &[]),
            ("coverage/pads", &[]),
            ("coverage/pad-with-bump", &[]),
            ("coverage/correlated-noise", &[]),
            ("coverage/integrating-caps", &[]),
            ("coverage/lens-blur", &[]),
        ],
        &mut missed,
    );
    println!("\n### Another system (`calib-data/system-f150-18rings.json`)\n");
    table(
        &dir,
        Some("calib-data/system-f150-18rings.json"),
        &[
            ("inspection-mix", &["--dent", "747,473"]),
            ("convex-37um", &[]),
            ("coverage/fine-2um", &[]),
            ("coverage/low-bumps", &[]),
            ("coverage/caps", &[]),
            ("coverage/frame-cut", &[]),
            ("coverage/small-gauss", &[]),
            ("coverage/pads", &[]),
            ("coverage/integrating-caps", &[]),
            ("coverage/lens-blur", &[]),
        ],
        &mut missed,
    );
    for m in &missed {
        println!("\npeak not covered: {m}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// One system's table (the paper's where `system` is None): its own calibrations,
/// then every scene rendered and reconstructed [`EXPOSURES`]`.len()` times.
fn table(dir: &std::path::Path, system: Option<&str>, scenes: Scenes, missed: &mut Vec<String>) {
    let tag = system.map_or("default", |s| s.trim_end_matches(".json"));
    let tag = tag.rsplit('/').next().unwrap().to_string();
    let sys: Vec<&str> = system.map_or(vec![], |s| vec!["--system", s]);
    println!(
        "| scene | pixels | pixel coverage % | no U % | peaks covered | flagged (no U) | median abs error µm | median U µm | U / error |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let calibs: Vec<String> = (1..=EXPOSURES.len())
        .map(|i| {
            let c = dir.join(format!("{tag}-calib{i}"));
            let seed = (100 + i).to_string();
            let mut args = vec!["--simulate", "--seed", &seed, "-o", c.to_str().unwrap()];
            args.extend_from_slice(&sys);
            run("gonio-calibrate", &args);
            c.join("fit.json").to_str().unwrap().to_string()
        })
        .collect();
    for &(scene, extra) in scenes {
        let tag = format!("{tag}-{}", scene.replace('/', "-"));
        let mut cov = Coverage::default();
        let (mut peaks, mut peaks_ok, mut flagged) = (0usize, 0usize, 0usize);
        for (i, (exposure, calib)) in EXPOSURES.iter().zip(&calibs).enumerate() {
            let seed = i + 1;
            let (s, r) = (
                dir.join(format!("{tag}-s{seed}")),
                dir.join(format!("{tag}-r{seed}")),
            );
            let mut json: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(format!("calib-data/scenes/{scene}.json")).unwrap(),
            )
            .unwrap();
            // The scene's own camera settings stay (a correlated noise), the exposure
            // is this render's.
            if json["camera"].is_null() {
                json["camera"] = serde_json::json!({});
            }
            json["camera"]["exposure"] = serde_json::json!(exposure);
            let file = dir.join(format!("{tag}-{seed}.json"));
            std::fs::write(&file, json.to_string()).unwrap();
            let seed = seed.to_string();
            let mut args = vec![
                "--scene",
                file.to_str().unwrap(),
                "--seed",
                &seed,
                "-o",
                s.to_str().unwrap(),
            ];
            args.extend_from_slice(&sys);
            run("simulate", &args);
            let img = s.join("image.png");
            let mut args = vec!["--calib", calib.as_str(), img.to_str().unwrap()];
            args.extend_from_slice(extra);
            args.extend_from_slice(&["--outputs", "height,uncertainty", "-o", r.to_str().unwrap()]);
            run("reconstruct", &args);
            let truth = read_f32_tiff(&s.join("height_um.tiff")).unwrap();
            let h = read_f32_tiff(&r.join("height.tiff")).unwrap();
            let u = read_f32_tiff(&r.join("uncertainty.tiff")).unwrap();
            cov.add(&truth, &h, &u);
            let sum: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(r.join("summary.json")).unwrap())
                    .unwrap();
            for f in sum["features"].as_array().unwrap() {
                let [x, y] = [0, 1].map(|i| f["peak_px"][i].as_u64().unwrap() as usize);
                let t = truth.get(x, y).abs() as f64;
                // Undersampled or over the slope range: no U.
                // A feature on another's plateau: its peak is from its base.
                let (p, Some(pu)) = (peak_above_level(f), f["peak_u_um"].as_f64()) else {
                    flagged += 1;
                    continue;
                };
                peaks += 1;
                peaks_ok += usize::from((p - t).abs() <= pu);
                if (p - t).abs() > pu {
                    missed.push(format!(
                        "{tag} seed {seed} feature {}: peak {p:.4} µm, truth {t:.4}, U {pu:.4}",
                        f["label"]
                    ));
                }
            }
        }
        let (e, u) = cov.medians_um();
        let n = cov.pixels;
        println!(
            "| {scene} | {n} | {:.1} | {:.1} | {peaks_ok}/{peaks} | {flagged} | {e:.4} | {u:.4} | {:.2} |",
            100.0 * cov.share(),
            100.0 * cov.unknown_share(),
            u / e
        );
    }
}
