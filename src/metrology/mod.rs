//! Metrology outputs that inspection tools open, and the numbers inspectors quote.
//!
//! * [`export`] – Gwyddion Simple Field (`.gsf`) and OpenGPS X3P (ISO 25178-72) height
//!   files, in metres, NaN for invalid points, with readers for round-trip checks.
//! * [`iso`] – ISO 25178-2 areal height parameters after least-squares plane levelling.
//! * [`profile`] – a height profile along a line, as CSV and SVG.

pub mod export;
pub mod iso;
pub mod profile;
