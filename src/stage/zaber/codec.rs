//! The pure Zaber ASCII encoder/decoder: commands (`/device axis id command:CC`) and
//! device messages (`@` replies, `#` info, `!` alerts) with their checksum.
//!
//! Main types: [`Request`] (a command line), [`Reply`] with [`ReplyFlag`] (`OK`/`RJ`)
//! and [`AxisStatus`] (`IDLE`/`BUSY`), [`Message`], [`ZaberCodecError`]. No I/O, no
//! units (positions are native units, integers). Follows Zaber's ASCII Protocol
//! Manual, firmware 6.06 and up, as summarised in firmware-protocol/vendors/zaber-ascii.md.

use std::fmt::Write as _;

/// The checksum of a line's body (the bytes after `/` or `@`, before `:`): the two's
/// complement of their sum modulo 256.
pub fn checksum(body: &[u8]) -> u8 {
    let sum = body.iter().fold(0u8, |s, &b| s.wrapping_add(b));
    sum.wrapping_neg()
}

/// Why a line is not a valid Zaber message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ZaberCodecError {
    /// The line does not start with `/`, `@`, `#` or `!`.
    #[error("not a Zaber ASCII line (starts with {0:?}): check the baud rate and --stage")]
    Marker(String),
    /// The checksum does not match.
    #[error("checksum mismatch on {0:?}: the line is noisy, check the cable")]
    Checksum(String),
    /// A field is missing or malformed.
    #[error("malformed Zaber line {line:?} ({what}): check the device's protocol setting")]
    Malformed {
        /// The line.
        line: String,
        /// What is wrong.
        what: &'static str,
    },
}

/// A command line from the host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// Device address (0 = all).
    pub device: u8,
    /// Axis (0 = the device).
    pub axis: u8,
    /// Message id, 0–99.
    pub id: Option<u8>,
    /// The command and its data, e.g. `move abs 2000`; empty for a status query.
    pub command: String,
}

impl Request {
    /// The line to send: `/device axis [id] command:CC\n` (with a checksum when asked).
    pub fn encode(&self, with_checksum: bool) -> String {
        let mut body = format!("{} {}", self.device, self.axis);
        if let Some(id) = self.id {
            let _ = write!(body, " {id:02}");
        }
        if !self.command.is_empty() {
            let _ = write!(body, " {}", self.command);
        }
        let mut line = format!("/{body}");
        if with_checksum {
            let _ = write!(line, ":{:02X}", checksum(body.as_bytes()));
        }
        line.push('\n');
        line
    }

    /// Parses a command line (as the device does). Device, axis and id are optional;
    /// a numeric third field is an id only after both device and axis.
    pub fn decode(line: &str) -> Result<Self, ZaberCodecError> {
        let text = line.trim_end_matches(['\r', '\n']);
        let body = text
            .strip_prefix('/')
            .ok_or_else(|| ZaberCodecError::Marker(text.chars().take(8).collect()))?;
        let body = verify_checksum(body, text)?;
        let words: Vec<&str> = body.split_whitespace().collect();
        let num = |i: usize| words.get(i).and_then(|w| w.parse::<u8>().ok());
        let (device, axis, id, rest) = match (num(0), num(1), num(2)) {
            (Some(d), Some(a), Some(i)) => (d, a, Some(i), 3),
            (Some(d), Some(a), None) => (d, a, None, 2),
            (Some(d), None, _) => (d, 0, None, 1),
            (None, _, _) => (0, 0, None, 0),
        };
        if id.is_some_and(|i| i > 99) {
            return Err(malformed(text, "message id above 99"));
        }
        Ok(Self {
            device,
            axis,
            id,
            command: words[rest.min(words.len())..].join(" "),
        })
    }
}

fn malformed(line: &str, what: &'static str) -> ZaberCodecError {
    ZaberCodecError::Malformed {
        line: line.to_string(),
        what,
    }
}

/// Splits off and checks a trailing `:CC`; returns the body before it.
fn verify_checksum<'a>(body: &'a str, line: &str) -> Result<&'a str, ZaberCodecError> {
    let Some((b, cc)) = body.rsplit_once(':') else {
        return Ok(body);
    };
    let ok = cc.len() == 2 && u8::from_str_radix(cc, 16).is_ok_and(|c| c == checksum(b.as_bytes()));
    if ok {
        Ok(b)
    } else {
        Err(ZaberCodecError::Checksum(line.to_string()))
    }
}

/// `OK` or `RJ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyFlag {
    /// Accepted.
    Ok,
    /// Rejected; the data says why.
    Rejected,
}

/// `IDLE` or `BUSY`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisStatus {
    /// At rest.
    Idle,
    /// Moving or homing.
    Busy,
}

/// A reply (`@…`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// Device address.
    pub device: u8,
    /// Axis.
    pub axis: u8,
    /// The request's message id, if it had one.
    pub id: Option<u8>,
    /// Accepted or rejected.
    pub flag: ReplyFlag,
    /// Idle or busy.
    pub status: AxisStatus,
    /// The top warning, two characters, `--` for none.
    pub warning: String,
    /// The data (`0` for none; the reason when rejected).
    pub data: String,
}

impl Reply {
    /// Whether the warning is a fault (`F…`): motion stopped or refused.
    pub fn is_fault(&self) -> bool {
        self.warning.starts_with('F')
    }
}

/// A line from a device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Message {
    /// `@`: the reply to a command.
    Reply(Reply),
    /// `#`: informational text (not a reply).
    Info(String),
    /// `!`: an unsolicited alert (not a reply).
    Alert(String),
}

fn status_word(s: AxisStatus) -> &'static str {
    match s {
        AxisStatus::Idle => "IDLE",
        AxisStatus::Busy => "BUSY",
    }
}

/// Encodes a reply line as a device sends it (`@01 1 05 OK IDLE -- 0:CC\r\n`).
pub fn encode_reply(r: &Reply, with_checksum: bool) -> String {
    let mut body = format!("{:02} {}", r.device, r.axis);
    if let Some(id) = r.id {
        let _ = write!(body, " {id:02}");
    }
    let flag = if r.flag == ReplyFlag::Ok { "OK" } else { "RJ" };
    let _ = write!(
        body,
        " {flag} {} {} {}",
        status_word(r.status),
        r.warning,
        r.data
    );
    finish('@', &body, with_checksum)
}

/// Encodes an alert line (`!01 1 IDLE --\r\n`).
pub fn encode_alert(device: u8, axis: u8, status: AxisStatus, warning: &str) -> String {
    let body = format!("{device:02} {axis} {} {warning}", status_word(status));
    finish('!', &body, true)
}

fn finish(marker: char, body: &str, with_checksum: bool) -> String {
    let mut line = format!("{marker}{body}");
    if with_checksum {
        let _ = write!(line, ":{:02X}", checksum(body.as_bytes()));
    }
    line.push_str("\r\n");
    line
}

/// Decodes one device line (with or without its CR LF).
pub fn decode_message(line: &str) -> Result<Message, ZaberCodecError> {
    let text = line.trim_end_matches(['\r', '\n']);
    let mut chars = text.chars();
    let marker = chars.next();
    let body = chars.as_str();
    match marker {
        Some('#') => Ok(Message::Info(body.to_string())),
        Some('!') => Ok(Message::Alert(verify_checksum(body, text)?.to_string())),
        Some('@') => decode_reply(verify_checksum(body, text)?, text).map(Message::Reply),
        _ => Err(ZaberCodecError::Marker(text.chars().take(8).collect())),
    }
}

fn decode_reply(body: &str, text: &str) -> Result<Reply, ZaberCodecError> {
    let w: Vec<&str> = body.split_whitespace().collect();
    let n = |i: usize, what| {
        w.get(i)
            .and_then(|s| s.parse::<u8>().ok())
            .ok_or_else(|| malformed(text, what))
    };
    let device = n(0, "device address")?;
    let axis = n(1, "axis")?;
    let (id, k) = match w.get(2).and_then(|s| s.parse::<u8>().ok()) {
        Some(id) => (Some(id), 3),
        None => (None, 2),
    };
    let flag = match w.get(k) {
        Some(&"OK") => ReplyFlag::Ok,
        Some(&"RJ") => ReplyFlag::Rejected,
        _ => return Err(malformed(text, "reply flag OK/RJ")),
    };
    let status = match w.get(k + 1) {
        Some(&"IDLE") => AxisStatus::Idle,
        Some(&"BUSY") => AxisStatus::Busy,
        _ => return Err(malformed(text, "status IDLE/BUSY")),
    };
    let warning = match w.get(k + 2) {
        Some(s) if s.len() == 2 => s.to_string(),
        _ => return Err(malformed(text, "two-character warning flag")),
    };
    let data = w.get(k + 3..).map(|d| d.join(" ")).unwrap_or_default();
    if data.is_empty() {
        return Err(malformed(text, "data field"));
    }
    Ok(Reply {
        device,
        axis,
        id,
        flag,
        status,
        warning,
        data,
    })
}

#[cfg(test)]
#[path = "codec_tests.rs"]
mod tests;
