//! The host side of the goniometer: a narrow [`transport::Transport`] in front of
//! `serialport`, the protocol-neutral [`tilt::TiltStage`] that calibration uses, and
//! its `oneshot` backend, the [`driver::Stage`] driver on top of the pure protocol codec.

pub mod driver;
#[cfg(test)]
mod driver_tests;
pub mod error;
pub mod tilt;
pub mod transport;

pub use driver::{Stage, StageConfig};
pub use error::StageError;
pub use tilt::{StageIdentity, TiltStage};
pub use transport::{SerialTransport, Transport};
