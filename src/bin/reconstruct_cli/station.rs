//! `reconstruct`'s screen output for one image (the report and its verdict) and the
//! `--watch` mode, one line per image as it is done.

use super::{Args, Failure, Outcome};
use oneshot_brdf::export::SaveOptions;
use oneshot_brdf::reconstruct::job::ReconstructJob;
use oneshot_brdf::station::limits::Limits;
use oneshot_brdf::station::watch::{WatchOptions, watch};
use std::sync::atomic::AtomicBool;

/// `--watch DIR`: one line per image as it is done.
pub(super) fn run_watch(
    a: &Args,
    job: &ReconstructJob,
    save: SaveOptions,
    limits: Option<&Limits>,
    dir: &std::path::Path,
    cancel: &AtomicBool,
) -> Result<Outcome, Failure> {
    if !dir.is_dir() {
        return Err(format!("--watch {}: not a folder", dir.display()).into());
    }
    let opts = WatchOptions {
        dir: dir.to_path_buf(),
        save,
        limits,
        stable: std::time::Duration::from_millis(a.watch_stable_ms),
        poll: std::time::Duration::from_millis(a.watch_poll_ms.max(10)),
        cancel: Some(cancel),
        exit_after: a.watch_exit_after,
        polling_only: a.watch_polling,
    };
    let json = a.json;
    eprintln!(
        "watching {} (Ctrl-C to stop); results in {}",
        dir.display(),
        opts.save.out_dir.join("summary.csv").display()
    );
    let r = watch(job, &opts, move |r| {
        if json {
            println!("{}", serde_json::to_string(r).unwrap_or_default());
            return;
        }
        let verdict = r
            .summary
            .as_ref()
            .and_then(|s| s.pointer("/verdict/result"))
            .and_then(|v| v.as_str())
            .map(|v| format!(" {v}"))
            .unwrap_or_default();
        match &r.error {
            Some(e) => println!("{}: error: {e}", r.image.display()),
            None => println!("{}: {}{verdict}", r.image.display(), r.status),
        }
    });
    r.map(Outcome::Watch).map_err(|e| Failure(e.to_string(), 1))
}

/// `image: limit; limit…` for a batch image that FAILs (field limits first, then each
/// failing feature's).
pub(super) fn failed_limits(i: &oneshot_brdf::station::batch::ImageResult) -> String {
    let v = i.summary.as_ref().and_then(|s| s.get("verdict"));
    let strs = |x: Option<&serde_json::Value>| -> Vec<String> {
        x.and_then(|a| a.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|s| s.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default()
    };
    let mut why = strs(v.and_then(|v| v.get("failed")));
    for f in v
        .and_then(|v| v["features"].as_array())
        .into_iter()
        .flatten()
    {
        for w in strs(f.get("failed")) {
            why.push(format!("feature {}: {w}", f["label"]));
        }
    }
    format!("{}: {}", i.image.display(), why.join("; "))
}

/// Prints one image's report, its feature table, ISO parameters and verdict.
pub(super) fn print_report(r: &oneshot_brdf::reconstruct::job::ReconstructReport) {
    let t = &r.timings;
    println!(
        "{}: {}×{} px at {:.3} µm ({:?}), max inclination {:.3}°, {} feature(s); decode {:.3} s, angle {:.3} s, height {:.3} s, write {:.3} s",
        r.input,
        r.size_px[0],
        r.size_px[1],
        r.pixel_um,
        r.pixel_size_source,
        r.max_inclination_deg,
        r.features.len(),
        t.decode_s,
        t.angle_s,
        t.height_s,
        t.write_s
    );
    if !r.features.is_empty() {
        println!(
            "  #  peak µm    ± U µm     volume mm³   footprint mm²  max α°   contact α°  polarity  flags"
        );
        for f in &r.features {
            let mut flags = Vec::new();
            if f.peak_is_lower_bound {
                flags.push("lower bound (over range)");
            }
            if f.touches_frame {
                flags.push("touches frame");
            }
            if f.aliased_px > 0 {
                flags.push("hue aliased");
            }
            if f.contact_line.is_some() {
                flags.push("contact line fitted");
            }
            let u = f
                .peak_u_um
                .map_or_else(|| "   -   ".to_string(), |u| format!("± {u:<6.3}"));
            println!(
                "  {:<2} {}{:>8.3} {u:>9} {:>12.6} {:>14.4} {:>7.3} {:>11.3}  {:<8?}  {}",
                f.label,
                if f.peak_is_lower_bound { "≥" } else { " " },
                f.peak_height_um,
                f.volume_um3 * 1e-9,
                f.footprint_mm2,
                f.max_inclination_deg,
                f.contact_angle_deg,
                f.polarity,
                flags.join(", ")
            );
        }
    }
    if let Some(i) = &r.iso {
        println!(
            "  ISO 25178-2 (field, plane-levelled): Sa {:.4} µm  Sq {:.4} µm  Sp {:.4} µm  Sv {:.4} µm  Sz {:.4} µm  Ssk {:.3}  Sku {:.3}",
            i.Sa, i.Sq, i.Sp, i.Sv, i.Sz, i.Ssk, i.Sku
        );
    }
    if let (Some(u), Some(b)) = (&r.iso_u, &r.uncertainty) {
        println!(
            "  uncertainty (k = {}): Sa ± {:.4} µm  Sq ± {:.4} µm; θ noise {:.4}° ({}), calibration {:.4}°, dead zone {:.3}°, {} (uncertainty.tiff: U of every height)",
            b.k,
            u.sa_u_um,
            u.sq_u_um,
            b.theta_noise_median_deg,
            b.noise_shape.describe(),
            b.calibration_u_theta_deg,
            b.dead_zone_theta_deg,
            match b.blur {
                Some(e) if e.significant => format!("lens blur σ {:.2} px", e.sigma_px),
                Some(_) => "lens sharp".to_string(),
                None => "lens blur not read".to_string(),
            }
        );
    }
    for (k, v) in &r.invalid_px {
        println!("  invalid pixels ({k}): {v}");
    }
    for f in &r.files {
        println!("  wrote {}", f.display());
    }
    if let Some(v) = &r.verdict {
        println!("verdict: {} (limits {})", v.result.as_str(), v.limits);
        for why in &v.failed {
            println!("  image: {why}");
        }
        for f in &v.features {
            let class = f
                .class
                .as_deref()
                .map(|c| format!(" ({c})"))
                .unwrap_or_default();
            println!(
                "  feature {}{class}: {}{}",
                f.label,
                f.result.as_str(),
                if f.failed.is_empty() {
                    String::new()
                } else {
                    format!(": {}", f.failed.join("; "))
                }
            );
        }
    }
}
