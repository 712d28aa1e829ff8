//! Batch inspection: many images through one calibration, in parallel (rayon), one
//! output folder per image (`OUT/<file stem>/`) and one `OUT/summary.csv` row per image
//! and feature. A bad image is reported and skipped; the batch goes on.

use crate::reconstruct::job::{ReconstructJob, ReconstructReport, Source};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// What a batch did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BatchReport {
    /// Images reconstructed.
    pub ok: usize,
    /// Images that failed, with the reason.
    pub failed: Vec<(PathBuf, String)>,
    /// `summary.csv`.
    pub summary_csv: PathBuf,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// Images per second.
    pub images_per_s: f64,
}

/// Expands files and folders (a folder contributes its `.png`, `.tif`, `.tiff`,
/// sorted) into the list of images.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| format!("{}: {e}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        ["png", "tif", "tiff"].contains(&e.to_ascii_lowercase().as_str())
                    })
                })
                .collect();
            v.sort();
            if v.is_empty() {
                return Err(format!(
                    "{}: folder holds no .png, .tif or .tiff image",
                    p.display()
                ));
            }
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn rows(image: &Path, r: &Result<ReconstructReport, String>) -> Vec<String> {
    let name = csv_field(&image.display().to_string());
    match r {
        Err(e) => vec![format!(
            "{name},,,,,,,,,,,{}",
            csv_field(&format!("error: {e}"))
        )],
        Ok(rep) if rep.features.is_empty() => vec![format!("{name},0,,,,,,,,,,ok")],
        Ok(rep) => rep
            .features
            .iter()
            .map(|f| {
                let iso = f.iso.as_ref();
                format!(
                    "{name},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:?},{},{},{},ok",
                    f.label,
                    f.peak_height_um,
                    f.volume_um3,
                    f.footprint_mm2,
                    f.max_inclination_deg,
                    f.edge_contact_angle_deg,
                    f.polarity,
                    iso.map_or(String::new(), |i| format!("{:.6}", i.Sa)),
                    iso.map_or(String::new(), |i| format!("{:.6}", i.Sq)),
                    iso.map_or(String::new(), |i| format!("{:.6}", i.Sz)),
                )
            })
            .collect(),
    }
}

/// Runs `template` (its `Source::Image` calibration and options) on every image.
pub fn run_batch(
    template: &ReconstructJob,
    images: &[PathBuf],
    out_root: &Path,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<BatchReport, String> {
    let Source::Image { fit, srgb, .. } = &template.source else {
        return Err("a batch needs images and --calib".into());
    };
    std::fs::create_dir_all(out_root).map_err(|e| format!("{}: {e}", out_root.display()))?;
    let t0 = Instant::now();
    let done = AtomicUsize::new(0);
    let results: Vec<(PathBuf, Result<ReconstructReport, String>)> = images
        .par_iter()
        .enumerate()
        .map(|(k, img)| {
            let stem = img.file_stem().and_then(|s| s.to_str()).unwrap_or("image");
            let job = ReconstructJob {
                source: Source::Image {
                    path: img.clone(),
                    fit: fit.clone(),
                    srgb: *srgb,
                },
                out_dir: out_root.join(format!("{k:05}-{stem}")),
                ..template.clone()
            };
            let r = job.run().map_err(|e| e.to_string());
            if let Err(e) = &r {
                log::info!("{}: {e}", img.display());
            }
            progress(done.fetch_add(1, Ordering::SeqCst) + 1, images.len());
            (img.clone(), r)
        })
        .collect();
    let mut csv = String::from(
        "image,feature,peak_height_um,volume_um3,footprint_mm2,max_inclination_deg,edge_contact_angle_deg,polarity,Sa_um,Sq_um,Sz_um,status\n",
    );
    for (img, r) in &results {
        for row in rows(img, r) {
            csv.push_str(&row);
            csv.push('\n');
        }
    }
    let summary_csv = out_root.join("summary.csv");
    std::fs::write(&summary_csv, csv).map_err(|e| format!("{}: {e}", summary_csv.display()))?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let failed: Vec<(PathBuf, String)> = results
        .into_iter()
        .filter_map(|(p, r)| r.err().map(|e| (p, e)))
        .collect();
    Ok(BatchReport {
        ok: images.len() - failed.len(),
        failed,
        summary_csv,
        elapsed_s,
        images_per_s: images.len() as f64 / elapsed_s.max(1e-9),
    })
}
