//! Why the Zaber backend failed ([`ZaberError`]); each message says what to check.
//! Positions are native units (microsteps), angles degrees.

/// A Zaber stage could not do what was asked.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ZaberError {
    /// Nothing (valid) came back.
    #[error(
        "no valid Zaber reply in {ms} ms on {port} (last line {last:?}): is the stage powered, the baud rate {baud}, the device address right and its protocol ASCII?"
    )]
    NoReply {
        /// Port.
        port: String,
        /// Timeout per attempt.
        ms: u128,
        /// Baud rate.
        baud: u32,
        /// The last line received, if any.
        last: String,
    },
    /// The device rejected a command.
    #[error("the Zaber stage rejected `{command}` on axis {axis}: {reason} ({hint})")]
    Rejected {
        /// Command.
        command: String,
        /// Axis.
        axis: u8,
        /// The reason word (`BADDATA`, …).
        reason: String,
        /// What to check.
        hint: &'static str,
    },
    /// A fault warning is up.
    #[error("Zaber axis {axis} reports fault {warning}: {hint}")]
    Fault {
        /// Axis.
        axis: u8,
        /// The warning flag.
        warning: String,
        /// What to check.
        hint: &'static str,
    },
    /// The axis has no reference position.
    #[error("Zaber axis {axis} has no reference position (WR): home it first")]
    NoReference {
        /// Axis.
        axis: u8,
    },
    /// The identity answers were not understood.
    #[error(
        "the Zaber stage on {port} answered `{what}` with {got:?}: check the device address and firmware"
    )]
    Identity {
        /// Port.
        port: String,
        /// The query.
        what: &'static str,
        /// Its data.
        got: String,
    },
    /// No such axis.
    #[error("the Zaber stage has {axes} axes, not axis {axis}: check --axis")]
    BadAxis {
        /// Requested axis.
        axis: u8,
        /// Axes the stage has.
        axes: u8,
    },
    /// A target beyond the travel.
    #[error("{deg}° on Zaber axis {axis} is outside its travel {lo}°..{hi}°")]
    OutOfRange {
        /// Axis.
        axis: u8,
        /// Requested angle.
        deg: f64,
        /// Lower limit.
        lo: f64,
        /// Upper limit.
        hi: f64,
    },
    /// A move or homing did not end in time.
    #[error(
        "Zaber axis {axis} still busy after {secs:.1} s (last position {pos}): check for an obstruction or raise the move timeout"
    )]
    MoveTimeout {
        /// Axis.
        axis: u8,
        /// Last position, native units.
        pos: i64,
        /// Seconds waited.
        secs: f64,
    },
    /// The axis came to rest elsewhere.
    #[error("Zaber axis {axis} stopped at {pos} instead of {target}: was it stopped by hand?")]
    Misplaced {
        /// Axis.
        axis: u8,
        /// Position.
        pos: i64,
        /// Target.
        target: i64,
    },
    /// The port failed.
    #[error("cannot talk to {port}: {source}: check the cable and --port")]
    Io {
        /// Port.
        port: String,
        /// Cause.
        source: std::io::Error,
    },
}

/// What to check for a rejection reason (manual, "Reply flags and reasons").
pub(crate) fn reason_hint(reason: &str) -> &'static str {
    match reason {
        "BADCOMMAND" => "the device does not know this command: check its firmware version",
        "BADDATA" => "a value is out of range or the axis is not homed",
        "BADAXIS" => "the device has fewer axes: check --axis",
        "DEVICEONLY" => "this setting belongs to the device: send it to axis 0",
        "AGAIN" | "STATUSBUSY" => "the axis is busy: retry when it is idle",
        _ => "see the Zaber ASCII manual's list of reasons",
    }
}

/// What to check for a fault flag (manual, "Warning flags").
pub(crate) fn fault_hint(warning: &str) -> &'static str {
    match warning {
        "FS" => "the motor stalled and stopped: check for an obstruction, then re-home",
        "FF" => "critical system error: power-cycle the device and contact Zaber support",
        "FD" => "the driver is disabled: check the supply voltage and temperature",
        "FZ" => "the peripheral is inactive: check that the stage is plugged in and detected",
        _ => "a fault stopped the axis: clear its cause (`warnings clear`) and re-home",
    }
}
