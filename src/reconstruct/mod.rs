//! `reconstruct`: one image (or an angle field) in, the inclination map α = θ/2 and the
//! height map out.
//!
//! * [`input`] – angle fields (TIFF, CSV, `.npy`) and pixel sizes with units.
//! * [`angles`] – the input (file or in memory) → θ with its pixel size and invalid pixels.
//! * [`huemap`] – image → θ through the calibration, with spatial hue unwrapping.
//! * [`noise_shape`] – how the image's noise spreads over neighbouring pixels, read
//!   on its level background.
//! * [`blur`] – the lens's blur at the sensor, read from the image's colours, and
//!   the bias it gives the heights.
//! * [`branch`] – where the unwrapped hue's branch may be wrong (aliasing, contact
//!   lines with no flat top).
//! * [`validity`] – over-range and invalid pixels, and what they mean for heights.
//! * [`ambiguity`] – where one image cannot decide the surface, and how much depends
//!   on it.
//! * [`height`] – θ → height, per feature, on the flat reference.
//! * [`contact`] – a feature's contact angle and fitted contact line.
//! * [`rim_rings`] – the slope rings inside a feature's rim, whole and by sector.
//! * [`tail_fit`] – a rim's tail shape from its rings, and the height beyond the rim.
//! * [`feet`] – the foot of a feature that the flat reference swallowed, corrected.
//! * [`stack`] – features on another's plateau: they move with the foot under it.
//! * [`uncertainty`] – the expanded uncertainty of every height (GUM), propagated
//!   through the solve.
//! * [`feature_u`] – the U of each feature's peak, volume and contact angle, and
//!   where it is unknown.
//! * [`pins`] – heights the user knows, applied to a feature.
//! * [`flags`] – the warnings and per-feature flags a result needs.
//! * [`record`] – a report's provenance and its verdict under acceptance limits.
//! * [`job`] – the whole pipeline in memory ([`job::Reconstruction`]), with per-stage
//!   timings and the warnings a result needs.
//!
//! Saving a reconstruction is [`crate::export`]'s; many images, [`crate::station`]'s.

pub mod ambiguity;
pub mod angles;
pub mod blur;
pub mod branch;
pub mod contact;
pub mod feature_u;
pub mod feet;
pub mod flags;
pub mod height;
pub mod huemap;
pub mod input;
pub mod job;
pub mod noise_shape;
pub mod pins;
pub mod record;
pub mod regions;
pub mod rim_rings;
pub mod stack;
pub mod tail_fit;
pub mod uncertainty;
pub mod validity;

/// Logs (debug level) the time since `t` for one stage of the pipeline and restarts
/// `t`; `RUST_LOG=debug` shows them.
pub(crate) fn lap(t: &mut std::time::Instant, stage: &str) {
    log::debug!("{stage}: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    *t = std::time::Instant::now();
}
