//! Reading and writing the toolkit's image files.
//!
//! * Float fields (θ in degrees, heights in µm): single-channel float32 TIFF, with the
//!   pixel size recorded in the TIFF `ImageDescription` tag as `pixel_um=<value>` so a
//!   reader can restore the grid's spacing; float64 TIFFs are read too.
//! * Rendered images: 8-bit PNG, 16-bit PNG or 16-bit TIFF, RGB, from full-scale values
//!   in [0, 1] (rounded to the nearest code).
//! * The pixel size at the object is recorded in the standard tags every image tool
//!   reads: PNG `pHYs` (pixels per metre) and TIFF `XResolution`/`YResolution` with
//!   `ResolutionUnit` = centimetre; [`read_pixel_size`] reads them back, from files of
//!   other tools too, and says which tag it came from. A TIFF in inches at a screen or
//!   print default (72, 96, 150, 300, 600 dpi: 42–353 µm "pixels") is not an object
//!   pixel size and is ignored with a note.

use crate::grid::Grid;
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;
use tiff::encoder::{TiffEncoder, colortype};
use tiff::tags::Tag;

/// Why an image could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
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

/// Where a pixel size came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum PixelSizeSource {
    /// Given on the command line (`--pixel-size`).
    Flag,
    /// The PNG's `pHYs` chunk.
    PngPhys,
    /// The TIFF's `XResolution`/`ResolutionUnit` tags.
    TiffResolution,
    /// The toolkit's own `pixel_um=` TIFF description.
    TiffDescription,
    /// The calibration's system definition (the file records none).
    Calibration,
    /// The `--system` definition.
    System,
    /// The paper's 4.7 µm (nothing else known).
    Default,
}

/// TIFF resolution of a pixel size: pixels per centimetre as a rational `n/d` with
/// `n = 10⁹`, `d = pixel_um·10⁵` (exact to 10⁻⁵ µm, pixels up to 42 mm).
fn tiff_resolution(pixel_um: f64) -> Option<tiff::encoder::Rational> {
    let d = (pixel_um * 1e5).round();
    (pixel_um.is_finite() && d >= 1.0 && d <= u32::MAX as f64).then_some(tiff::encoder::Rational {
        n: 1_000_000_000,
        d: d as u32,
    })
}

fn write_tiff_resolution<W: std::io::Write + std::io::Seek, K: tiff::encoder::TiffKind>(
    enc: &mut tiff::encoder::DirectoryEncoder<'_, W, K>,
    pixel_um: f64,
) -> tiff::TiffResult<()> {
    if let Some(r) = tiff_resolution(pixel_um) {
        enc.write_tag(
            Tag::ResolutionUnit,
            tiff::tags::ResolutionUnit::Centimeter.to_u16(),
        )?;
        enc.write_tag(Tag::XResolution, r.clone())?;
        enc.write_tag(Tag::YResolution, r)?;
    }
    Ok(())
}

/// Writes a field as float32 grey TIFF, recording its pixel size (resolution tags and
/// the `pixel_um=` description).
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
    write_tiff_resolution(img.encoder(), grid.pixel_um()).map_err(|e| fmt_err(path, e))?;
    img.write_data(grid.data()).map_err(|e| fmt_err(path, e))
}

/// The pixel size of a `pHYs` count of pixels per metre: the shortest decimal (in µm)
/// that encodes to the same count, so 4.7 µm written as 212 766 px/m reads back as 4.7.
fn phys_pixel_um(ppm: u32) -> f64 {
    let x = 1e6 / ppm as f64;
    (0..10)
        .map(|d| {
            let s = 10f64.powi(d);
            (x * s).round() / s
        })
        .find(|&p| p > 0.0 && (1e6 / p).round() == ppm as f64)
        .unwrap_or(x)
}

/// The pixel size a PNG or TIFF records, µm, and the tag it came from; `Ok(None)` when
/// it records none (or only a screen/print default, see the module doc).
pub fn read_pixel_size(path: &Path) -> Result<Option<(f64, PixelSizeSource)>, ImageIoError> {
    let mut head = [0u8; 8];
    {
        use std::io::Read;
        let mut f = File::open(path).map_err(|e| io_err(path, e))?;
        let n = f.read(&mut head).map_err(|e| io_err(path, e))?;
        if n < 8 {
            return Ok(None);
        }
    }
    if head.starts_with(b"\x89PNG") {
        let file = File::open(path).map_err(|e| io_err(path, e))?;
        let reader = png::Decoder::new(BufReader::new(file))
            .read_info()
            .map_err(|e| fmt_err(path, e))?;
        return Ok(reader.info().pixel_dims.and_then(|d| {
            (d.unit == png::Unit::Meter && d.xppu > 0)
                .then(|| (phys_pixel_um(d.xppu), PixelSizeSource::PngPhys))
        }));
    }
    if !(head.starts_with(b"II") || head.starts_with(b"MM")) {
        return Ok(None);
    }
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let mut dec =
        tiff::decoder::Decoder::new(BufReader::new(file)).map_err(|e| fmt_err(path, e))?;
    if let Ok(d) = dec.get_tag_ascii_string(Tag::ImageDescription)
        && let Some(v) = d.trim().strip_prefix("pixel_um=")
        && let Ok(um) = v.parse::<f64>()
        && um.is_finite()
        && um > 0.0
    {
        return Ok(Some((um, PixelSizeSource::TiffDescription)));
    }
    let unit = dec
        .find_tag_unsigned::<u16>(Tag::ResolutionUnit)
        .ok()
        .flatten()
        .unwrap_or(2);
    let um_per_unit = match unit {
        2 => 25_400.0,
        3 => 10_000.0,
        _ => return Ok(None),
    };
    let Ok(Some(tiff::decoder::ifd::Value::Rational(n, d))) = dec.find_tag(Tag::XResolution) else {
        return Ok(None);
    };
    if n == 0 || d == 0 {
        return Ok(None);
    }
    let per_unit = n as f64 / d as f64;
    if unit == 2 && [72.0, 96.0, 150.0, 300.0, 600.0].contains(&per_unit) {
        log::info!(
            "{}: records {per_unit} dpi, a screen or print default, not an object pixel size",
            path.display()
        );
        return Ok(None);
    }
    Ok(Some((
        um_per_unit / per_unit,
        PixelSizeSource::TiffResolution,
    )))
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

/// Writes a full-scale RGB image in the given format, recording the grid's pixel size
/// (PNG `pHYs`, TIFF resolution tags).
pub fn write_rgb(
    path: &Path,
    img: &Grid<[f32; 3]>,
    format: ImageFormat,
) -> Result<(), ImageIoError> {
    write_rgb_tone(path, img, format, false)
}

/// [`write_rgb`] of values that are sRGB-encoded where `srgb` (a PNG then says so in
/// its `sRGB` chunk, [`crate::io::tone`]).
pub fn write_rgb_tone(
    path: &Path,
    img: &Grid<[f32; 3]>,
    format: ImageFormat,
    srgb: bool,
) -> Result<(), ImageIoError> {
    let (w, h) = (img.nx() as u32, img.ny() as u32);
    let file = File::create(path).map_err(|e| io_err(path, e))?;
    let out = BufWriter::new(file);
    match format {
        ImageFormat::Png8 | ImageFormat::Png16 => {
            let mut enc = png::Encoder::new(out, w, h);
            enc.set_color(png::ColorType::Rgb);
            if srgb {
                enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
            }
            let ppm = (1e6 / img.pixel_um()).round();
            if img.pixel_um().is_finite() && ppm >= 1.0 && ppm <= u32::MAX as f64 {
                enc.set_pixel_dims(Some(png::PixelDimensions {
                    xppu: ppm as u32,
                    yppu: ppm as u32,
                    unit: png::Unit::Meter,
                }));
            }
            let buf: Vec<u8> = if format == ImageFormat::Png8 {
                enc.set_depth(png::BitDepth::Eight);
                img.data()
                    .iter()
                    .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
                    .collect()
            } else {
                enc.set_depth(png::BitDepth::Sixteen);
                img.data()
                    .iter()
                    .flat_map(|p| p.map(|v| to_u16(v).to_be_bytes()))
                    .flatten()
                    .collect()
            };
            let mut wr = enc.write_header().map_err(|e| fmt_err(path, e))?;
            wr.write_image_data(&buf).map_err(|e| fmt_err(path, e))?;
            wr.finish().map_err(|e| fmt_err(path, e))
        }
        ImageFormat::Tiff16 => {
            let buf: Vec<u16> = img.data().iter().flat_map(|p| p.map(to_u16)).collect();
            let mut enc = TiffEncoder::new(out).map_err(|e| fmt_err(path, e))?;
            let mut im = enc
                .new_image::<colortype::RGB16>(w, h)
                .map_err(|e| fmt_err(path, e))?;
            write_tiff_resolution(im.encoder(), img.pixel_um()).map_err(|e| fmt_err(path, e))?;
            im.write_data(&buf).map_err(|e| fmt_err(path, e))
        }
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

/// Channels 0–1 of integer RGB samples already in memory (row-major, three per pixel,
/// e.g. a numpy array), scaled exactly as [`read_rgb`] scales a file's: `v / max` in
/// f32 (`max` 255 for 8 bits, 65535 for 16); `None` when the count is not `3·nx·ny`.
pub fn rgb_from_samples<T: Copy + Into<f32>>(
    nx: usize,
    ny: usize,
    pixel_um: f64,
    samples: &[T],
    max: f32,
) -> Option<Grid<[f32; 3]>> {
    if samples.len() != 3 * nx * ny {
        return None;
    }
    let unit = |v: T| (v.into() / max).clamp(0.0, 1.0);
    let data = samples
        .chunks_exact(3)
        .map(|p| [unit(p[0]), unit(p[1]), unit(p[2])])
        .collect();
    Grid::from_vec(nx, ny, pixel_um, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_in_memory_scale_as_the_files_they_came_from() {
        let dir = tempfile::tempdir().unwrap();
        let (nx, ny) = (9, 4);
        let codes16: Vec<u16> = (0..3 * nx * ny)
            .map(|k| (k * 2039 % 65536) as u16)
            .collect();
        let codes8: Vec<u8> = codes16.iter().map(|c| (c >> 8) as u8).collect();
        for (bits, format) in [(8, ImageFormat::Png8), (16, ImageFormat::Png16)] {
            let mem = if bits == 8 {
                rgb_from_samples(nx, ny, 1.0, &codes8, 255.0)
            } else {
                rgb_from_samples(nx, ny, 1.0, &codes16, 65535.0)
            }
            .unwrap();
            let p = dir.path().join(format!("c{bits}.png"));
            write_rgb(&p, &mem, format).unwrap();
            let back = read_rgb(&p, 1.0).unwrap();
            assert_eq!(back.bit_depth, bits);
            assert_eq!(back.pixels.data(), mem.data(), "{bits} bits");
        }
        assert!(rgb_from_samples(nx, ny, 1.0, &codes8[1..], 255.0).is_none());
    }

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
    fn pixel_sizes_round_trip_through_png_and_tiff_tags() {
        let dir = tempfile::tempdir().unwrap();
        for um in [4.7, 9.41, 0.35, 12.5, 3.45] {
            let g = Grid::from_fn_par(4, 3, um, |i, _| [i as f32 / 4.0, 0.2, 0.6]);
            for (f, src) in [
                (ImageFormat::Png8, PixelSizeSource::PngPhys),
                (ImageFormat::Png16, PixelSizeSource::PngPhys),
                (ImageFormat::Tiff16, PixelSizeSource::TiffResolution),
            ] {
                let p = dir.path().join(format!("i.{}", f.extension()));
                write_rgb(&p, &g, f).unwrap();
                assert_eq!(read_pixel_size(&p).unwrap(), Some((um, src)), "{um} {f:?}");
            }
        }
        // A file without tags, and one at a print default of 300 dpi, record none.
        let p = dir.path().join("plain.png");
        image::RgbImage::new(3, 2).save(&p).unwrap();
        assert_eq!(read_pixel_size(&p).unwrap(), None);
        let inch_tiff = |name: &str, dpi: u32| {
            let p = dir.path().join(name);
            let mut enc = TiffEncoder::new(File::create(&p).unwrap()).unwrap();
            let mut im = enc.new_image::<colortype::RGB8>(2, 2).unwrap();
            im.resolution(
                tiff::tags::ResolutionUnit::Inch,
                tiff::encoder::Rational { n: dpi, d: 1 },
            );
            im.write_data(&[0u8; 12]).unwrap();
            p
        };
        assert_eq!(read_pixel_size(&inch_tiff("dpi.tiff", 300)).unwrap(), None);
        // An inch-based resolution from another tool: 5080 dpi is 5 µm.
        assert_eq!(
            read_pixel_size(&inch_tiff("other.tiff", 5080)).unwrap(),
            Some((5.0, PixelSizeSource::TiffResolution))
        );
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
