//! The host side of the goniometer: a narrow [`transport::Transport`] in front of
//! `serialport`, the protocol-neutral [`tilt::TiltStage`] that calibration uses, and
//! its backends: the [`driver::Stage`] driver on top of the pure `oneshot` protocol
//! codec, and the Zaber ASCII backend in [`zaber`].

pub mod driver;
#[cfg(test)]
mod driver_tests;
pub mod error;
pub mod tilt;
pub mod transport;
pub mod zaber;

pub use driver::{Stage, StageConfig};
pub use error::StageError;
pub use tilt::{StageIdentity, TiltStage};
pub use transport::{SerialTransport, Transport};
