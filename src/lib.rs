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
//!
//! The goniometer calibration:
//! * [`protocol`] – the stage's line protocol (firmware-protocol/PROTOCOL.md), pure.
//! * [`stage`] – the host driver behind a byte transport.
//! * [`sim`] – the simulated stage (firmware state machine on a pseudo-terminal).
//! * [`calib`] – sweep, frame hues, hue unwrapping and the monotone fit `fit.json`.
//!
//! The measurement:
//! * [`reconstruct`] – image or angle field → θ → inclination and height, per feature.
//! * [`solver`] – eikonal solvers behind one trait (fast marching, defect correction,
//!   fast sweeping, the paper's DNN) and the `auto` choice between them.
//! * [`metrology`] – ISO 25178 parameters, profiles, exports (GSF, X3P).
//!
//! The command-line tools in `src/bin` are thin layers over these (feature `cli`, on by
//! default); [`restore_default_sigpipe`] is the one piece of process set-up they share.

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

/// Restores the default action of SIGPIPE, so that a closed standard output (`tool |
/// head -1`) ends the process quietly with status 141, as Unix tools do, instead of a
/// panic on the next write. Call first thing in `main`, before any thread starts.
pub fn restore_default_sigpipe() {
    // SAFETY: resetting a signal's disposition to the default is async-signal-safe and
    // touches no memory; called before other threads exist.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
