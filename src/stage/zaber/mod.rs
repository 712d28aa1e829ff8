//! The Zaber ASCII backend of [`crate::stage::TiltStage`] (Zaber's ASCII Protocol
//! Manual, firmware 6.06 and up; our summary in firmware-protocol/vendors/zaber-ascii.md).
//!
//! * [`codec`] – the pure encoder/decoder of command and reply lines, with checksums.
//! * [`host`] – [`ZaberStage`], the host backend over any transport.
//! * [`sim`] – [`sim::ZaberDevice`], a simulated rotary stage's state machine.
//! * [`serve`] – that device in-process (a transport) or on a pseudo-terminal.
//! * [`error`] – [`ZaberError`].
//!
//! Positions are native units (microsteps) on the wire, degrees at the trait.

pub mod codec;
pub mod error;
pub mod host;
pub mod serve;
pub mod sim;

pub use error::ZaberError;
pub use host::{ZaberConfig, ZaberStage};
