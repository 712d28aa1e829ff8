//! The goniometer stage's wire protocol, version 1 (`firmware-protocol/PROTOCOL.md`).
//!
//! [`codec`] is pure (no I/O): [`codec::Request::encode`], [`codec::decode_request`]
//! for the device side, [`codec::decode_device`] for the host side. [`grammar`] holds
//! the strict checks a host applies to every device line after its LRC
//! ([`grammar::decode_device_strict`], [`codec::Reply::check_grammar`]). The transcripts
//! in `firmware-protocol/transcripts/` are replayed against the codec and the simulator
//! by `tests/protocol_transcripts.rs`. [`motion`] is the stage's motion law, shared by
//! the host driver and the simulated firmware.

pub mod codec;
#[cfg(test)]
mod codec_tests;
pub mod grammar;
#[cfg(test)]
mod grammar_tests;
pub mod motion;

pub use codec::{
    Activity, Alert, Command, DecodeError, DeviceMessage, Flags, PROTOCOL_VERSION, Reason, Reply,
    Request, decode_device, decode_request,
};
pub use grammar::decode_device_strict;
