//! Writes a [`Reconstruction`] into its output folder, one writer per format, each file
//! whole or not at all ([`crate::outdir`]): `inclination.tiff/.png`, and with heights
//! `height.gsf`, `height.x3p`, `profile.csv/.svg`, `height.tiff/.png`, `surface.ply`,
//! and `ambiguous.png` where some heights one image cannot decide;
//! `summary.json` last, so a folder with a summary holds a complete result. The folder
//! is claimed first: a folder of somebody else's is refused unless `force`, and files
//! of an earlier run that this one does not rewrite are removed.

use crate::metrology::{export, profile};
use crate::outdir::OutDir;
use crate::reconstruct::job::{ReconstructError, ReconstructJob, Reconstruction};
use crate::reconstruct::output::{write_colour_map, write_field, write_mask, write_ply};
use std::time::Instant;

/// The tool name recorded in the folder's manifest.
pub const TOOL: &str = "oneshot-brdf reconstruct";

/// Writes every output the job asks for and fills `rec.report.files` and the write time.
pub fn save(job: &ReconstructJob, rec: &mut Reconstruction) -> Result<(), ReconstructError> {
    let t = Instant::now();
    let mut out = OutDir::claim(&job.out_dir, TOOL, job.force)?;
    let mut files = Vec::new();
    files.push(out.commit("inclination.tiff", |p| write_field(p, &rec.alpha_deg))?);
    files.push(out.commit("inclination.png", |p| write_colour_map(p, &rec.alpha_deg))?);
    if let Some(h) = &rec.height_um {
        let nx = h.nx();
        if job.gsf {
            let r = out.commit("height.gsf", |p| {
                export::write_gsf(p, h, "oneshot-brdf height")
            });
            files.push(r?);
        }
        if job.x3p {
            let date = crate::outdir::record_date();
            let r = out.commit("height.x3p", |p| {
                export::write_x3p(p, h, &date, "oneshot-brdf height map")
            });
            files.push(r?);
        }
        let line = job.profile.or_else(|| {
            rec.report
                .features
                .iter()
                .max_by(|a, b| a.peak_height_um.total_cmp(&b.peak_height_um))
                .map(|f| {
                    let y = f.peak_px[1] as f64;
                    [0.0, y, (nx - 1) as f64, y]
                })
        });
        if let Some(l) = line {
            let samples = profile::sample_line(h, [l[0], l[1]], [l[2], l[3]]);
            let label = format!("({:.0},{:.0}) to ({:.0},{:.0}) px", l[0], l[1], l[2], l[3]);
            let r = out.commit("profile.csv", |p| profile::write_profile_csv(p, &samples));
            files.push(r?);
            let r = out.commit("profile.svg", |p| {
                profile::write_profile_svg(p, &samples, &label)
            });
            files.push(r?);
        }
        if !rec.ambiguous.is_empty() {
            let r = out.commit("ambiguous.png", |p| write_mask(p, h, &rec.ambiguous));
            files.push(r?);
        }
        files.push(out.commit("height.tiff", |p| write_field(p, h))?);
        files.push(out.commit("height.png", |p| write_colour_map(p, h))?);
        if job.mesh {
            let r = out.commit("surface.ply", |p| write_ply(p, h, 1_000_000));
            files.push(r?);
        }
    }
    let summary = job.out_dir.join("summary.json");
    files.push(summary);
    rec.report.files = files;
    rec.report.timings.write_s = t.elapsed().as_secs_f64();
    let text = serde_json::to_string_pretty(&rec.report).unwrap_or_default();
    out.commit("summary.json", |p| std::fs::write(p, &text))?;
    out.finish()?;
    log::info!(
        "{}: wrote {} files into {} in {:.3} s",
        rec.report.input,
        rec.report.files.len(),
        job.out_dir.display(),
        rec.report.timings.write_s
    );
    Ok(())
}
