//! # oneshot-brdf
//!
//! One-shot BRDF surface metrology: from one image taken through a coaxial multicolour
//! ring filter, the inclination map α = θ/2 of a shiny surface and its height map
//! (after Optica 2023, "One-shot color mapping of a ray direction field … integrating
//! deep neural networks").
//!
//! Modules, in the order light travels:
//! * [`system`] – the optical system as data (lenses, filter rings, colours, pixels).
//! * [`geometry`] – exact ray geometry, Eq. (1)–(6).
//! * [`spot`] – the pinhole's blur spot on the filter, exact ring weights.
//! * [`camera`] – exposure, vignetting, noise.
//! * [`render`] – θ field → RGB image.
//! * [`hue`] – the one hue definition shared by calibration and reconstruction.
//! * [`scene`] – height maps from features and their exact θ fields.
//! * [`grid`] – the 2D field type with physical spacing.
//! * [`imageio`] – TIFF/PNG input and output.
//! * [`simulate`] – the scene simulator job.
//! * [`outdir`] – output folders a run owns; files written whole or not at all.

pub mod calib;
pub mod camera;
pub mod geometry;
pub mod grid;
pub mod hue;
pub mod imageio;
pub mod metrology;
pub mod outdir;
pub mod protocol;
pub mod reconstruct;
pub mod render;
pub mod scene;
pub mod sim;
pub mod simulate;
pub mod solver;
pub mod spot;
pub mod stage;
pub mod system;
