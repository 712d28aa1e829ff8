//! The tone encoding an image file declares, and whether it agrees with how it is
//! read. A PNG may carry a `cICP` chunk (ITU-T H.273 code points: transfer 13 is
//! sRGB, 8 linear light), an `sRGB` chunk (sRGB-encoded values), an `iCCP` colour
//! profile, or a `gAMA` chunk (the encoding's gamma: 1/2.2 ≈ 0.4545 for sRGB-like,
//! 1.0 for linear light); where several are present they take precedence in that
//! order (PNG specification, third edition, §11.3.2 colour space information). The calibration's hue → θ
//! curve is made on linear light (a sweep's frames read with `--srgb` where they are
//! sRGB), so an sRGB-encoded image read as linear (or the other way round) gives a
//! wrong θ wherever the hue is off a primary: the reconstruction says so in its
//! warnings, and the calibration on screen for its first frame. TIFF files declare
//! nothing here.
//! Main types [`DeclaredTone`]; [`read_declared_tone`], [`mismatch_note`].

use crate::io::image::ImageIoError;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

/// What a file declares about its tone encoding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DeclaredTone {
    /// An `sRGB` chunk (or a `cICP` one with the sRGB transfer, 13): sRGB-encoded
    /// values.
    Srgb,
    /// A `cICP` chunk with this transfer characteristic (ITU-T H.273, table 3) other
    /// than sRGB's: 8 is linear light, the others non-linear (BT.709, PQ, HLG …).
    Transfer(u8),
    /// A `gAMA` chunk with this gamma and no chunk above it (0.4545 sRGB-like, 1.0
    /// linear).
    Gamma(f64),
    /// An `iCCP` colour profile only (most often a camera's or editor's sRGB one).
    IccProfile,
}

/// ITU-T H.273 transfer characteristics: sRGB's (IEC 61966-2-1) and linear light.
const SRGB_TRANSFER: u8 = 13;
const LINEAR_TRANSFER: u8 = 8;

/// The gAMA values read as sRGB-like (1/2.2 ± 0.05) and as linear (1 ± 0.05).
const GAMMA_TOLERANCE: f64 = 0.05;

/// The tone a PNG declares (`Ok(None)` for one that declares none, or for a file that
/// is no PNG).
pub fn read_declared_tone(path: &Path) -> Result<Option<DeclaredTone>, ImageIoError> {
    let io = |e: std::io::Error| ImageIoError::Io {
        path: path.display().to_string(),
        source: e,
    };
    let mut head = [0u8; 8];
    let n = File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(io)?;
    if n < 8 || !head.starts_with(b"\x89PNG") {
        return Ok(None);
    }
    let file = File::open(path).map_err(io)?;
    let reader = png::Decoder::new(BufReader::new(file))
        .read_info()
        .map_err(|e| ImageIoError::Format {
            path: path.display().to_string(),
            msg: e.to_string(),
        })?;
    let info = reader.info();
    Ok(if let Some(c) = info.coding_independent_code_points {
        Some(match c.transfer_function {
            SRGB_TRANSFER => DeclaredTone::Srgb,
            t => DeclaredTone::Transfer(t),
        })
    } else if info.srgb.is_some() {
        Some(DeclaredTone::Srgb)
    } else if info.icc_profile.is_some() {
        Some(DeclaredTone::IccProfile)
    } else {
        info.gama_chunk
            .map(|g| DeclaredTone::Gamma(g.into_value() as f64))
    })
}

/// The warning where the declared tone disagrees with reading the image as sRGB
/// (`read_as_srgb`, `--srgb`) or as linear light; None where they agree or nothing
/// is declared.
pub fn mismatch_note(
    input: &str,
    declared: Option<DeclaredTone>,
    read_as_srgb: bool,
) -> Option<String> {
    let srgb_like = |g: f64| (g - 1.0 / 2.2).abs() < GAMMA_TOLERANCE;
    let linear = |g: f64| (g - 1.0).abs() < GAMMA_TOLERANCE;
    let what = match (declared?, read_as_srgb) {
        (DeclaredTone::Srgb, false) => "declares sRGB encoding (its sRGB chunk)",
        (DeclaredTone::Gamma(g), false) if srgb_like(g) => {
            "declares sRGB-like encoding (its gAMA chunk)"
        }
        (DeclaredTone::IccProfile, false) => {
            "carries a colour profile (its iCCP chunk), most often an sRGB one,"
        }
        (DeclaredTone::Transfer(t), false) if t != LINEAR_TRANSFER => {
            "declares a non-linear transfer (its cICP chunk)"
        }
        (DeclaredTone::Gamma(g), true) if linear(g) => {
            return Some(linear_read_as_srgb(input, "gAMA 1.0"));
        }
        (DeclaredTone::Transfer(LINEAR_TRANSFER), true) => {
            return Some(linear_read_as_srgb(input, "cICP transfer 8"));
        }
        _ => return None,
    };
    Some(format!(
        "{input} {what} but is read as linear light: unless the camera really wrote linear values (or the calibration's sweep was read the same way), θ is wrong wherever the hue is off a primary; pass --srgb to read it as sRGB"
    ))
}

fn linear_read_as_srgb(input: &str, chunk: &str) -> String {
    format!(
        "{input} declares linear light ({chunk}) but is read as sRGB (--srgb): unless its values really are sRGB-encoded, θ is wrong wherever the hue is off a primary; leave out --srgb to read it as linear"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::io::image::{ImageFormat, write_rgb, write_rgb_tone};

    #[test]
    fn a_png_written_as_srgb_declares_it_and_a_linear_one_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let img = Grid::from_fn_par(4, 3, 4.7, |x, y| [x as f32 / 4.0, y as f32 / 3.0, 0.5]);
        let (srgb, linear) = (dir.path().join("s.png"), dir.path().join("l.png"));
        write_rgb_tone(&srgb, &img, ImageFormat::Png16, true).unwrap();
        write_rgb(&linear, &img, ImageFormat::Png8).unwrap();
        assert_eq!(read_declared_tone(&srgb).unwrap(), Some(DeclaredTone::Srgb));
        assert_eq!(read_declared_tone(&linear).unwrap(), None);
        let tiff = dir.path().join("t.tiff");
        write_rgb_tone(&tiff, &img, ImageFormat::Tiff16, true).unwrap();
        assert_eq!(read_declared_tone(&tiff).unwrap(), None);
    }

    #[test]
    fn a_declared_tone_that_disagrees_with_the_reading_is_named() {
        let srgb = Some(DeclaredTone::Srgb);
        assert!(
            mismatch_note("a.png", srgb, false)
                .unwrap()
                .contains("--srgb")
        );
        assert_eq!(mismatch_note("a.png", srgb, true), None);
        let g = |v| Some(DeclaredTone::Gamma(v));
        assert!(mismatch_note("a.png", g(0.45455), false).is_some());
        assert_eq!(mismatch_note("a.png", g(0.45455), true), None);
        assert!(
            mismatch_note("a.png", g(1.0), true)
                .unwrap()
                .contains("leave out --srgb")
        );
        assert_eq!(mismatch_note("a.png", g(1.0), false), None);
        assert!(mismatch_note("a.png", Some(DeclaredTone::IccProfile), false).is_some());
        assert_eq!(mismatch_note("a.png", None, false), None);
        let t = |v| Some(DeclaredTone::Transfer(v));
        assert!(mismatch_note("a.png", t(1), false).is_some(), "BT.709");
        assert_eq!(mismatch_note("a.png", t(8), false), None);
        assert!(
            mismatch_note("a.png", t(8), true)
                .unwrap()
                .contains("cICP transfer 8")
        );
    }

    #[test]
    fn a_colour_profile_outranks_the_gamma_beside_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let mut info = png::Info::with_size(2, 2);
        info.color_type = png::ColorType::Rgb;
        info.bit_depth = png::BitDepth::Eight;
        info.source_gamma = Some(png::ScaledFloat::new(1.0 / 1.8));
        info.icc_profile = Some(std::borrow::Cow::Borrowed(&[0u8; 64][..]));
        let file = std::io::BufWriter::new(File::create(&path).unwrap());
        let mut w = png::Encoder::with_info(file, info)
            .unwrap()
            .write_header()
            .unwrap();
        w.write_image_data(&[128u8; 12]).unwrap();
        w.finish().unwrap();
        assert_eq!(
            read_declared_tone(&path).unwrap(),
            Some(DeclaredTone::IccProfile)
        );
    }
}
