//! The simulated goniometer stage, public so that `gonio-sim`, `gonio-calibrate
//! --simulate` and the tests all use the same device.
//!
//! * [`firmware`] – the protocol state machine with motion, backlash, noise, faults.
//! * [`motion`] – trapezoidal motion profiles.
//! * [`clock`] – injectable clocks (real, fast-forward, manual).
//! * [`link`] – the port's published path, owned by one process.
//! * [`server`] – serves the firmware on a real pseudo-terminal, with link faults
//!   (dropped bytes, corrupted checksums, delays, duplicates, spurious alerts,
//!   disconnects).

pub mod clock;
pub mod firmware;
pub mod link;
pub mod motion;
pub mod server;
