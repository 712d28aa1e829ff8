//! `sweep.csv`: the crash-safe record of a calibration sweep.
//!
//! The file opens with `#`-comment metadata lines (`# key: value`, values JSON where
//! structured: stage identity, system definition, camera, plan, date), then a CSV
//! header and one row per measured frame. Each row is written with one `write` and
//! flushed and synced to disk before the stage moves again, so a crash or SIGKILL loses
//! nothing; a torn last line (no newline) is dropped on resume. Angles in degrees.

use crate::calib::framehue::FrameHue;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// The CSV header line.
pub const COLUMNS: &str =
    "index,pass,repeat,angle_deg,stage_deg,hue_deg,spread_deg,chroma,brightness,n_pixels";

/// Forward (increasing angle) or return pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pass {
    /// Increasing angle.
    Up,
    /// Decreasing angle (hysteresis).
    Down,
}

/// One measured frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// Index of the angle in the plan.
    pub index: usize,
    /// Pass.
    pub pass: Pass,
    /// Repeat number at this angle, from 0.
    pub repeat: u32,
    /// Commanded tilt α, degrees.
    pub angle_deg: f64,
    /// Stage-reported tilt α, degrees.
    pub stage_deg: f64,
    /// Frame hue, degrees (NaN when no pixel qualified).
    pub hue_deg: f64,
    /// Circular spread, degrees.
    pub spread_deg: f64,
    /// Mean chroma.
    pub chroma: f64,
    /// Mean brightness.
    pub brightness: f64,
    /// Pixels used.
    pub n_pixels: usize,
}

impl SweepRow {
    /// Builds a row from a frame's hue.
    pub fn new(
        index: usize,
        pass: Pass,
        repeat: u32,
        angle_deg: f64,
        stage_deg: f64,
        h: &FrameHue,
    ) -> Self {
        Self {
            index,
            pass,
            repeat,
            angle_deg,
            stage_deg,
            hue_deg: h.hue_deg,
            spread_deg: h.spread_deg,
            chroma: h.chroma,
            brightness: h.brightness,
            n_pixels: h.n_pixels,
        }
    }

    /// The row as one CSV line (six decimals), written by the `csv` crate.
    fn to_line(&self) -> String {
        let pass = match self.pass {
            Pass::Up => "up",
            Pass::Down => "down",
        };
        let f = |v: f64| format!("{v:.6}");
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        let record = [
            self.index.to_string(),
            pass.to_string(),
            self.repeat.to_string(),
            f(self.angle_deg),
            f(self.stage_deg),
            f(self.hue_deg),
            f(self.spread_deg),
            f(self.chroma),
            f(self.brightness),
            self.n_pixels.to_string(),
        ];
        // Writing strings into memory cannot fail.
        let _ = w.write_record(&record);
        String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
    }

    /// The frame hue of the row.
    pub fn frame_hue(&self) -> FrameHue {
        FrameHue {
            hue_deg: self.hue_deg,
            spread_deg: self.spread_deg,
            chroma: self.chroma,
            brightness: self.brightness,
            n_pixels: self.n_pixels,
        }
    }
}

/// Why a sweep file is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SweepFileError {
    /// I/O.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A broken row.
    #[error("{path}, line {line}: broken row ({msg}); fix or delete that line")]
    Row {
        /// File.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// Missing header.
    #[error("{path}: not a sweep file (missing `{what}`)")]
    Header {
        /// File.
        path: String,
        /// What is missing.
        what: String,
    },
}

/// A sweep file's content.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepFile {
    /// Metadata (`# key: value`).
    pub meta: BTreeMap<String, String>,
    /// Rows in file order.
    pub rows: Vec<SweepRow>,
}

impl SweepFile {
    /// Reads a sweep file. With `drop_torn_tail`, an unterminated last line is ignored
    /// (the trace of a crash mid-write) instead of being an error.
    pub fn read(path: &Path, drop_torn_tail: bool) -> Result<Self, SweepFileError> {
        let p = path.display().to_string();
        let mut text = std::fs::read_to_string(path).map_err(|source| SweepFileError::Io {
            path: p.clone(),
            source,
        })?;
        if drop_torn_tail && !text.ends_with('\n') {
            let cut = text.rfind('\n').map_or(0, |k| k + 1);
            text.truncate(cut);
        }
        let meta: BTreeMap<String, String> = text
            .lines()
            .filter_map(|l| l.strip_prefix("# ")?.split_once(": "))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        let mut reader = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let header_ok = reader
            .headers()
            .is_ok_and(|h| h.iter().eq(COLUMNS.split(',')));
        if !header_ok {
            return Err(SweepFileError::Header {
                path: p,
                what: format!("column header {COLUMNS}"),
            });
        }
        let mut rows = Vec::new();
        for record in reader.records() {
            let r = record.map_err(|e| SweepFileError::Row {
                path: p.clone(),
                line: e.position().map_or(0, |q| q.line() as usize),
                msg: e.to_string(),
            })?;
            if r.iter().all(str::is_empty) {
                continue;
            }
            let line = r.position().map_or(0, |q| q.line() as usize);
            rows.push(parse_row(&r).map_err(|msg| SweepFileError::Row {
                path: p.clone(),
                line,
                msg,
            })?);
        }
        Ok(Self { meta, rows })
    }

    /// Writes a new file with its metadata and header (synced).
    pub fn create(
        path: &Path,
        meta: &BTreeMap<String, String>,
    ) -> Result<SweepWriter, SweepFileError> {
        let p = path.display().to_string();
        let io = |source| SweepFileError::Io {
            path: p.clone(),
            source,
        };
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(io)?;
        let mut head = String::from("# oneshot-brdf sweep v1\n");
        for (k, v) in meta {
            head.push_str(&format!("# {k}: {v}\n"));
        }
        head.push_str(COLUMNS);
        head.push('\n');
        f.write_all(head.as_bytes()).map_err(io)?;
        f.sync_all().map_err(io)?;
        Ok(SweepWriter { file: f, path: p })
    }

    /// Opens an existing file to append (after truncating a torn last line).
    pub fn append(path: &Path) -> Result<SweepWriter, SweepFileError> {
        let p = path.display().to_string();
        let io = |source| SweepFileError::Io {
            path: p.clone(),
            source,
        };
        let text = std::fs::read(path).map_err(io)?;
        if !text.ends_with(b"\n") {
            let cut = text.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1);
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(io)?;
            f.set_len(cut as u64).map_err(io)?;
        }
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io)?;
        Ok(SweepWriter { file, path: p })
    }
}

fn parse_row(r: &csv::StringRecord) -> Result<SweepRow, String> {
    let f: Vec<&str> = r.iter().collect();
    if f.len() != 10 {
        return Err(format!("{} fields, expected 10", f.len()));
    }
    let num = |k: usize, name: &str| {
        f[k].parse::<f64>()
            .map_err(|_| format!("{name} {:?} is not a number", f[k]))
    };
    let int = |k: usize, name: &str| {
        f[k].parse::<usize>()
            .map_err(|_| format!("{name} {:?} is not a whole number", f[k]))
    };
    let pass = match f[1] {
        "up" => Pass::Up,
        "down" => Pass::Down,
        other => return Err(format!("pass {other:?} is neither up nor down")),
    };
    let row = SweepRow {
        index: int(0, "index")?,
        pass,
        repeat: int(2, "repeat")? as u32,
        angle_deg: num(3, "angle_deg")?,
        stage_deg: num(4, "stage_deg")?,
        hue_deg: num(5, "hue_deg")?,
        spread_deg: num(6, "spread_deg")?,
        chroma: num(7, "chroma")?,
        brightness: num(8, "brightness")?,
        n_pixels: int(9, "n_pixels")?,
    };
    if !row.angle_deg.is_finite() || !row.stage_deg.is_finite() {
        return Err("angle is not finite".into());
    }
    Ok(row)
}

/// Appends rows durably.
pub struct SweepWriter {
    file: std::fs::File,
    path: String,
}

impl SweepWriter {
    /// Appends one row in a single write, then flushes it to disk.
    pub fn push(&mut self, row: &SweepRow) -> Result<(), SweepFileError> {
        let io = |source| SweepFileError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(row.to_line().as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize) -> SweepRow {
        SweepRow {
            index: i,
            pass: Pass::Up,
            repeat: 0,
            angle_deg: i as f64 * 0.01,
            stage_deg: i as f64 * 0.01,
            hue_deg: 3.5,
            spread_deg: 0.4,
            chroma: 0.7,
            brightness: 0.72,
            n_pixels: 1500,
        }
    }

    #[test]
    fn rows_round_trip_and_a_torn_tail_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sweep.csv");
        let meta: BTreeMap<String, String> =
            [("plan".to_string(), "{\"from\":0}".to_string())].into();
        let mut w = SweepFile::create(&p, &meta).unwrap();
        w.push(&row(0)).unwrap();
        w.push(&row(1)).unwrap();
        drop(w);
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"2,up,0,0.02").unwrap();
        assert!(SweepFile::read(&p, false).is_err());
        let s = SweepFile::read(&p, true).unwrap();
        assert_eq!(s.rows.len(), 2);
        assert_eq!(s.meta["plan"], "{\"from\":0}");
        let mut w = SweepFile::append(&p).unwrap();
        w.push(&row(2)).unwrap();
        assert_eq!(
            SweepFile::read(&p, false).unwrap().rows,
            vec![row(0), row(1), row(2)]
        );
    }

    #[test]
    fn a_broken_row_names_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.csv");
        std::fs::write(
            &p,
            format!("# a: b\n{COLUMNS}\n0,up,0,0,0,1,1,1,1,5\n1,up,0,abc,0,1,1,1,1,5\n"),
        )
        .unwrap();
        let e = SweepFile::read(&p, false).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("angle_deg"), "{e}");
    }
}
