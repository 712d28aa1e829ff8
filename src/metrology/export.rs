//! Height-map files for Gwyddion, MountainsMap and other surface-analysis tools.
//!
//! **GSF** (Gwyddion Simple Field 1.0): the ASCII header `Gwyddion Simple Field 1.0\n`
//! followed by `Key = value\n` lines (`XRes`, `YRes`, `XReal`, `YReal` in metres,
//! `XYUnits = m`, `ZUnits = m`, `Title`), then 1–4 NUL bytes so that the header's length
//! is a multiple of 4, then `XRes·YRes` little-endian float32 values, row by row.
//!
//! **X3P** (ISO 25178-72 / ISO 5436-2): a zip holding `main.xml` (record 1: a `SUR`
//! feature with incremental X and Y axes of the pixel size in metres and an absolute
//! float Z axis; record 2: date, creator, instrument; record 3: matrix size and the
//! point-data link with its MD5; record 4: the checksum file), `bindata/data.bin`
//! (little-endian float32 Z in metres, X fastest; NaN marks invalid points) and
//! `md5checksum.hex` (the MD5 of `main.xml`).

use crate::grid::Grid;
use md5::{Digest, Md5};
use std::io::{Read, Write};
use std::path::Path;

/// Why an export or import failed.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {msg}")]
pub struct ExportError {
    /// File.
    pub path: String,
    /// What went wrong.
    pub msg: String,
}

fn err(path: &Path, msg: impl std::fmt::Display) -> ExportError {
    ExportError {
        path: path.display().to_string(),
        msg: msg.to_string(),
    }
}

/// Writes a GSF file of heights in µm (stored in metres).
pub fn write_gsf(path: &Path, h_um: &Grid<f64>, title: &str) -> Result<(), ExportError> {
    let (nx, ny, px_m) = (h_um.nx(), h_um.ny(), h_um.pixel_um() * 1e-6);
    let title: String = title.chars().filter(|c| *c != '\n' && *c != '\0').collect();
    let mut head = format!(
        "Gwyddion Simple Field 1.0\nXRes = {nx}\nYRes = {ny}\nXReal = {:e}\nYReal = {:e}\nXYUnits = m\nZUnits = m\nTitle = {title}\n",
        nx as f64 * px_m,
        ny as f64 * px_m
    )
    .into_bytes();
    let pad = 4 - head.len() % 4;
    head.extend(std::iter::repeat_n(0u8, pad));
    let mut out = head;
    out.reserve(nx * ny * 4);
    for v in h_um.data() {
        out.extend(((v * 1e-6) as f32).to_le_bytes());
    }
    std::fs::write(path, out).map_err(|e| err(path, e))
}

/// Reads a GSF file back: heights in µm and the pixel size in µm.
pub fn read_gsf(path: &Path) -> Result<Grid<f64>, ExportError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, e))?;
    let magic = b"Gwyddion Simple Field 1.0\n";
    if !bytes.starts_with(magic) {
        return Err(err(path, "not a Gwyddion Simple Field file"));
    }
    let nul = bytes
        .iter()
        .position(|&b| b == 0)
        .ok_or_else(|| err(path, "header has no NUL padding"))?;
    let text = std::str::from_utf8(&bytes[..nul]).map_err(|e| err(path, e))?;
    // 1–4 NULs end the header at the next multiple of 4.
    let data_start = (nul / 4 + 1) * 4;
    let key = |k: &str| {
        text.lines().find_map(|l| {
            l.split_once(" = ")
                .filter(|(a, _)| a.trim() == k)
                .map(|(_, b)| b.trim().to_string())
        })
    };
    let nx: usize = key("XRes")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| err(path, "XRes missing"))?;
    let ny: usize = key("YRes")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| err(path, "YRes missing"))?;
    let xreal: f64 = key("XReal")
        .and_then(|v| v.parse().ok())
        .unwrap_or(nx as f64);
    let body = bytes
        .get(data_start..data_start + nx * ny * 4)
        .ok_or_else(|| err(path, "data shorter than XRes·YRes"))?;
    let data = body
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4")) as f64 * 1e6)
        .collect();
    Grid::from_vec(nx, ny, xreal / nx as f64 * 1e6, data).ok_or_else(|| err(path, "size"))
}

fn md5_hex(bytes: &[u8]) -> String {
    Md5::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Writes an X3P file of heights in µm (stored in metres).
pub fn write_x3p(
    path: &Path,
    h_um: &Grid<f64>,
    date: &str,
    comment: &str,
) -> Result<(), ExportError> {
    let (nx, ny, px_m) = (h_um.nx(), h_um.ny(), h_um.pixel_um() * 1e-6);
    let mut data = Vec::with_capacity(nx * ny * 4);
    for v in h_um.data() {
        data.extend(((v * 1e-6) as f32).to_le_bytes());
    }
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let xml = format!(
        r#"<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<p:ISO5436_2 xmlns:p="http://www.opengps.eu/2008/ISO5436_2" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:schemaLocation="http://www.opengps.eu/2008/ISO5436_2 http://www.opengps.eu/2008/ISO5436_2/ISO5436_2.xsd">
  <Record1>
    <Revision>ISO5436 - 2000</Revision>
    <FeatureType>SUR</FeatureType>
    <Axes>
      <CX><AxisType>I</AxisType><DataType>D</DataType><Increment>{px_m:e}</Increment><Offset>0</Offset></CX>
      <CY><AxisType>I</AxisType><DataType>D</DataType><Increment>{px_m:e}</Increment><Offset>0</Offset></CY>
      <CZ><AxisType>A</AxisType><DataType>F</DataType><Increment>1</Increment><Offset>0</Offset></CZ>
    </Axes>
  </Record1>
  <Record2>
    <Date>{date}</Date>
    <Creator>oneshot-brdf {ver}</Creator>
    <Instrument>
      <Manufacturer>oneshot-brdf</Manufacturer>
      <Model>one-shot BRDF imaging system</Model>
      <Serial>not available</Serial>
      <Version>{ver}</Version>
    </Instrument>
    <CalibrationDate>{date}</CalibrationDate>
    <ProbingSystem>
      <Type>NonContacting</Type>
      <Identification>coaxial multicolour ring filter, hue to ray angle</Identification>
    </ProbingSystem>
    <Comment>{comment}</Comment>
  </Record2>
  <Record3>
    <MatrixDimension>
      <SizeX>{nx}</SizeX>
      <SizeY>{ny}</SizeY>
      <SizeZ>1</SizeZ>
    </MatrixDimension>
    <DataLink>
      <PointDataLink>bindata/data.bin</PointDataLink>
      <MD5ChecksumPointData>{md5}</MD5ChecksumPointData>
    </DataLink>
  </Record3>
  <Record4>
    <ChecksumFile>md5checksum.hex</ChecksumFile>
  </Record4>
</p:ISO5436_2>
"#,
        ver = env!("CARGO_PKG_VERSION"),
        md5 = md5_hex(&data),
        comment = esc(comment),
        date = esc(date),
    );
    let file = std::fs::File::create(path).map_err(|e| err(path, e))?;
    let mut z = zip::ZipWriter::new(std::io::BufWriter::new(file));
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut put = |name: &str, bytes: &[u8]| -> Result<(), ExportError> {
        z.start_file(name, opts).map_err(|e| err(path, e))?;
        z.write_all(bytes).map_err(|e| err(path, e))
    };
    put("main.xml", xml.as_bytes())?;
    put("bindata/data.bin", &data)?;
    put(
        "md5checksum.hex",
        format!("{} *main.xml\n", md5_hex(xml.as_bytes())).as_bytes(),
    )?;
    z.finish().map_err(|e| err(path, e))?;
    Ok(())
}

/// Reads an X3P of incremental X and Y axes (as [`write_x3p`] and other tools write
/// them) with Z stored as int16, int32, float32 or float64 (`DataType` I, L, F, D) and
/// scaled by the Z axis' `Increment` and `Offset`, checking both MD5 checksums (in
/// either case): heights in µm.
pub fn read_x3p(path: &Path) -> Result<Grid<f64>, ExportError> {
    let file = std::fs::File::open(path).map_err(|e| err(path, e))?;
    let mut z = zip::ZipArchive::new(file).map_err(|e| err(path, e))?;
    let mut read = |name: &str| -> Result<Vec<u8>, ExportError> {
        let mut f = z
            .by_name(name)
            .map_err(|e| err(path, format!("{name}: {e}")))?;
        let mut v = Vec::new();
        f.read_to_end(&mut v).map_err(|e| err(path, e))?;
        Ok(v)
    };
    let xml = String::from_utf8(read("main.xml")?).map_err(|e| err(path, e))?;
    let sum = String::from_utf8(read("md5checksum.hex")?).map_err(|e| err(path, e))?;
    let same_md5 = |a: &str, b: &str| a.trim().eq_ignore_ascii_case(b.trim());
    let listed = sum.split_whitespace().next().unwrap_or("");
    if !same_md5(listed, &md5_hex(xml.as_bytes())) {
        return Err(err(path, "md5checksum.hex does not match main.xml"));
    }
    let tag_in = |within: &str, t: &str| -> Option<String> {
        let a = within.find(&format!("<{t}>"))? + t.len() + 2;
        let b = within[a..].find(&format!("</{t}>"))? + a;
        Some(within[a..b].trim().to_string())
    };
    let tag = |t: &str| tag_in(&xml, t);
    let num = |within: &str, t: &str| tag_in(within, t).and_then(|v| v.parse::<f64>().ok());
    let nx: usize = tag("SizeX")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| err(path, "SizeX missing"))?;
    let ny: usize = tag("SizeY")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| err(path, "SizeY missing"))?;
    let cx = tag("CX").ok_or_else(|| err(path, "CX axis missing"))?;
    let cz = tag("CZ").ok_or_else(|| err(path, "CZ axis missing"))?;
    let inc = num(&cx, "Increment").ok_or_else(|| err(path, "CX Increment missing"))?;
    // Heights: z = Offset + Increment · stored value, in metres (ISO 5436-2).
    let (z_inc, z_off) = (
        num(&cz, "Increment").unwrap_or(1.0),
        num(&cz, "Offset").unwrap_or(0.0),
    );
    let data = read("bindata/data.bin")?;
    let md5 = tag("MD5ChecksumPointData").unwrap_or_default();
    if !same_md5(&md5, &md5_hex(&data)) {
        return Err(err(path, "point data MD5 mismatch"));
    }
    let kind = tag_in(&cz, "DataType").unwrap_or_else(|| "F".into());
    let width = match kind.as_str() {
        "I" => 2,
        "L" | "F" => 4,
        "D" => 8,
        other => {
            return Err(err(
                path,
                format!("CZ DataType {other:?} is not I, L, F or D"),
            ));
        }
    };
    if data.len() != nx * ny * width {
        return Err(err(path, "data.bin size does not match SizeX·SizeY values"));
    }
    let value = |c: &[u8]| -> f64 {
        match kind.as_str() {
            "I" => i16::from_le_bytes([c[0], c[1]]) as f64,
            "L" => i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            "F" => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            _ => f64::from_le_bytes(c.try_into().expect("8 bytes")),
        }
    };
    let vals = data
        .chunks_exact(width)
        .map(|c| (z_off + z_inc * value(c)) * 1e6)
        .collect();
    Grid::from_vec(nx, ny, inc * 1e6, vals).ok_or_else(|| err(path, "size"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> Grid<f64> {
        let mut g = Grid::from_fn_par(7, 5, 4.7, |i, j| i as f64 * 0.5 - j as f64 * 1.25 + 0.001);
        *g.get_mut(3, 2) = f64::NAN;
        g
    }

    #[test]
    fn gsf_round_trips_with_padding_units_and_nan() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h.gsf");
        write_gsf(&p, &field(), "test").unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let nul = bytes.iter().position(|&b| b == 0).unwrap();
        let data_start = bytes.len() - 7 * 5 * 4;
        assert_eq!(data_start % 4, 0, "header padded to a multiple of 4");
        assert!(
            data_start > nul
                && data_start - nul <= 4
                && bytes[nul..data_start].iter().all(|&b| b == 0)
        );
        let text = std::str::from_utf8(&bytes[..nul]).unwrap();
        assert!(
            text.contains("XYUnits = m")
                && text.contains("ZUnits = m")
                && text.contains("XReal = 3.29e-5")
        );
        let back = read_gsf(&p).unwrap();
        assert!((back.pixel_um() - 4.7).abs() < 1e-9);
        for (a, b) in field().data().iter().zip(back.data()) {
            assert!((a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-6 * a.abs().max(1e-3));
        }
    }

    #[test]
    fn x3p_round_trips_with_checksums() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h.x3p");
        write_x3p(&p, &field(), "2026-12-12T00:00:00Z", "a & b").unwrap();
        let back = read_x3p(&p).unwrap();
        assert_eq!((back.nx(), back.ny()), (7, 5));
        assert!((back.pixel_um() - 4.7).abs() < 1e-9);
        assert!(back.get(3, 2).is_nan());
        assert!((back.get(6, 4) - field().get(6, 4)).abs() < 1e-6);
    }
}
