//! Calibration of the hue-to-angle relation on the goniometer (`gonio-calibrate`).
//!
//! * [`framehue`] – the robust hue of a uniform frame.
//! * [`source`] – cameras behind one trait: simulated, external command, frames folder.
//! * [`level`] – `gonio-calibrate level`: tilting a part on a two-axis stage until
//!   its background reads level.
//! * [`rig`] – the stage a job runs on: a real port (any backend, or probed) or a
//!   simulated one; the `--home` rule.
//! * [`sweep`] – the sweep and its crash-safe `sweep.csv`.
//! * [`unwrap`] – unwrapping the hue along the sweep, dead zone and valid range.
//! * [`isotonic`], [`whittaker`], [`pchip`] – the monotone fit's building blocks.
//! * [`fit`] – from a sweep to the fit; [`fitfile`] – the versioned `fit.json`;
//!   [`locus`] – the colour of each sweep angle, stored in it.
//! * [`band`] – the fit's uncertainty band u_cal(θ) and the repeatability.
//! * [`plot`] – SVG plot of hue against θ with the fit and residuals.

pub mod band;
pub mod fit;
pub mod fitfile;
pub mod framehue;
#[cfg(test)]
mod interrupt_tests;
pub mod isotonic;
pub mod job;
pub mod level;
pub mod locus;
pub mod pchip;
pub mod plot;
pub mod rig;
pub mod smooth;
pub mod source;
pub mod sweep;
pub mod sweepfile;
pub mod unwrap;
pub mod verify;
pub mod whittaker;
