//! Reading and writing the toolkit's image files.
//!
//! * Float fields (θ in degrees, heights in µm): single-channel float32 TIFF, with the
//!   pixel size recorded in the TIFF `ImageDescription` tag as `pixel_um=<value>` so a
//!   reader can restore the grid's spacing; float64 TIFFs are read too.
//! * Rendered images: 8-bit PNG, 16-bit PNG or 16-bit TIFF, RGB, from full-scale values
//!   in [0, 1] (rounded to the nearest code).

use crate::grid::Grid;
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;
use tiff::encoder::{TiffEncoder, colortype};
use tiff::tags::Tag;

/// Why an image could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    /// Opening or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a TIFF we can decode, or the encoder failed.
    #[error("{path}: {msg}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        msg: String,
    },
}

/// Output encodings of a rendered image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum ImageFormat {
    /// 8-bit RGB PNG.
    Png8,
    /// 16-bit RGB PNG.
    Png16,
    /// 16-bit RGB TIFF.
    Tiff16,
}

impl ImageFormat {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png8 | ImageFormat::Png16 => "png",
            ImageFormat::Tiff16 => "tiff",
        }
    }
}

fn fmt_err(path: &Path, e: impl std::fmt::Display) -> ImageIoError {
    ImageIoError::Format {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

fn io_err(path: &Path, source: std::io::Error) -> ImageIoError {
    ImageIoError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Writes a field as float32 grey TIFF, recording its pixel size.
pub fn write_f32_tiff(path: &Path, grid: &Grid<f32>) -> Result<(), ImageIoError> {
    let file = File::create(path).map_err(|e| io_err(path, e))?;
    let mut enc = TiffEncoder::new(BufWriter::new(file)).map_err(|e| fmt_err(path, e))?;
    let mut img = enc
        .new_image::<colortype::Gray32Float>(grid.nx() as u32, grid.ny() as u32)
        .map_err(|e| fmt_err(path, e))?;
    let desc = format!("pixel_um={}", grid.pixel_um());
    img.encoder()
        .write_tag(Tag::ImageDescription, desc.as_str())
        .map_err(|e| fmt_err(path, e))?;
    img.write_data(grid.data()).map_err(|e| fmt_err(path, e))
}

/// Reads a single-channel float32/float64 TIFF. The pixel size comes from a
/// `pixel_um=` description when present, else it is NaN (the caller supplies one).
pub fn read_f32_tiff(path: &Path) -> Result<Grid<f32>, ImageIoError> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let mut dec =
        tiff::decoder::Decoder::new(BufReader::new(file)).map_err(|e| fmt_err(path, e))?;
    let (w, h) = dec.dimensions().map_err(|e| fmt_err(path, e))?;
    let pixel_um = dec
        .get_tag_ascii_string(Tag::ImageDescription)
        .ok()
        .and_then(|d| {
            d.trim()
                .strip_prefix("pixel_um=")
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(f64::NAN);
    let data: Vec<f32> = match dec.read_image().map_err(|e| fmt_err(path, e))? {
        tiff::decoder::DecodingResult::F32(v) => v,
        tiff::decoder::DecodingResult::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        _ => {
            return Err(fmt_err(
                path,
                "is not a float32/float64 TIFF (expected one grey channel of floats)",
            ));
        }
    };
    Grid::from_vec(w as usize, h as usize, pixel_um, data)
        .ok_or_else(|| fmt_err(path, "is not a single-channel TIFF"))
}

fn to_u16(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// Writes a full-scale RGB image in the given format.
pub fn write_rgb(
    path: &Path,
    img: &Grid<[f32; 3]>,
    format: ImageFormat,
) -> Result<(), ImageIoError> {
    let (w, h) = (img.nx() as u32, img.ny() as u32);
    let result = match format {
        ImageFormat::Png8 => {
            let buf: Vec<u8> = img
                .data()
                .iter()
                .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
                .collect();
            image::RgbImage::from_raw(w, h, buf).map(|b| b.save(path))
        }
        ImageFormat::Png16 | ImageFormat::Tiff16 => {
            let buf: Vec<u16> = img.data().iter().flat_map(|p| p.map(to_u16)).collect();
            image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(w, h, buf).map(|b| b.save(path))
        }
    };
    match result {
        Some(Ok(())) => Ok(()),
        Some(Err(e)) => Err(fmt_err(path, e)),
        None => Err(fmt_err(path, "image buffer size mismatch")),
    }
}

/// An RGB image read from disk, as full-scale values.
#[derive(Debug, Clone)]
pub struct RgbImage {
    /// Pixels, 0–1 per channel (not linearised: apply the sRGB decoding if the camera
    /// encodes).
    pub pixels: Grid<[f32; 3]>,
    /// Bits per channel of the file (8 or 16; 32 for float).
    pub bit_depth: u8,
}

/// Largest image accepted, pixels (guards memory: 3 × f32 per pixel).
pub const MAX_IMAGE_PIXELS: u64 = 120_000_000;

/// Reads an 8/16-bit RGB (or RGBA, alpha ignored) PNG or TIFF. Grey images are refused:
/// the hue needs colour. `pixel_um` is attached to the grid.
pub fn read_rgb(path: &Path, pixel_um: f64) -> Result<RgbImage, ImageIoError> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| io_err(path, e))?
        .with_guessed_format()
        .map_err(|e| io_err(path, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| fmt_err(path, e))?;
    if w == 0 || h == 0 {
        return Err(fmt_err(path, "is an empty image (0 pixels)"));
    }
    if w as u64 * h as u64 > MAX_IMAGE_PIXELS {
        return Err(fmt_err(
            path,
            format!("is {w}×{h} pixels, above the limit of {MAX_IMAGE_PIXELS} pixels"),
        ));
    }
    let img = image::ImageReader::open(path)
        .map_err(|e| io_err(path, e))?
        .with_guessed_format()
        .map_err(|e| io_err(path, e))?
        .decode()
        .map_err(|e| fmt_err(path, e))?;
    use image::ColorType as C;
    let bit_depth = match img.color() {
        C::Rgb8 | C::Rgba8 => 8,
        C::Rgb16 | C::Rgba16 => 16,
        C::Rgb32F | C::Rgba32F => 32,
        other => {
            return Err(fmt_err(
                path,
                format!(
                    "is a {other:?} image; an RGB colour image (8 or 16 bits per channel) is needed to read the hue"
                ),
            ));
        }
    };
    let rgb = img.into_rgb32f();
    let data: Vec<[f32; 3]> = rgb.pixels().map(|p| p.0).collect();
    let pixels = Grid::from_vec(w as usize, h as usize, pixel_um, data)
        .ok_or_else(|| fmt_err(path, "pixel count mismatch"))?;
    Ok(RgbImage { pixels, bit_depth })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_tiff_round_trips_with_pixel_size() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.tiff");
        let g = Grid::from_fn_par(7, 5, 4.7, |i, j| i as f32 * 0.5 - j as f32 + f32::EPSILON);
        write_f32_tiff(&p, &g).unwrap();
        let back = read_f32_tiff(&p).unwrap();
        assert_eq!(back.data(), g.data());
        assert_eq!(back.pixel_um(), 4.7);
        assert!(read_f32_tiff(&dir.path().join("missing.tiff")).is_err());
        std::fs::write(&p, b"not a tiff").unwrap();
        assert!(read_f32_tiff(&p).is_err());
    }

    #[test]
    fn rgb_formats_write_and_decode() {
        let dir = tempfile::tempdir().unwrap();
        let g = Grid::from_fn_par(6, 4, 1.0, |i, j| [i as f32 / 5.0, j as f32 / 3.0, 0.5]);
        for f in [ImageFormat::Png8, ImageFormat::Png16, ImageFormat::Tiff16] {
            let p = dir.path().join(format!("img.{:?}.{}", f, f.extension()));
            write_rgb(&p, &g, f).unwrap();
            let back = image::open(&p).unwrap().to_rgb16();
            assert_eq!(back.dimensions(), (6, 4));
            let px = back.get_pixel(5, 3).0;
            assert_eq!(px[0], 65535);
            assert!((px[2] as f64 / 65535.0 - 0.5).abs() < 0.003);
        }
    }
}
