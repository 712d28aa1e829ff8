//! `reconstruct`: one image (or an angle field) in, the inclination map α = θ/2 and the
//! height map out.
//!
//! * [`input`] – angle fields (TIFF, CSV, `.npy`) and pixel sizes with units.
//! * [`huemap`] – image → θ through the calibration, with spatial hue unwrapping.
//! * [`height`] – θ → height, per feature, on the flat reference.
//! * [`output`] – float TIFFs, colour maps with a scale bar, PLY mesh, `summary.json`.
//! * [`job`] – the whole pipeline with per-stage timings.

pub mod batch;
pub mod height;
pub mod huemap;
pub mod input;
pub mod job;
pub mod output;
pub mod regions;

/// Logs (debug level) the time since `t` for one stage of the pipeline and restarts
/// `t`; `RUST_LOG=debug` shows them.
pub(crate) fn lap(t: &mut std::time::Instant, stage: &str) {
    log::debug!("{stage}: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    *t = std::time::Instant::now();
}
