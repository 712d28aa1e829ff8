//! The tone encoding an image file declares, and whether it agrees with how it is
//! read. A PNG may carry an `sRGB` chunk (sRGB-encoded values), a `gAMA` chunk (the
//! encoding's gamma: 1/2.2 ≈ 0.4545 for sRGB-like, 1.0 for linear light) or an
//! `iCCP` colour profile (PNG specification, §11.3.2). The calibration's hue → θ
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
    /// An `sRGB` chunk: sRGB-encoded values.
    Srgb,
    /// A `gAMA` chunk with this gamma and no `sRGB` chunk (0.4545 sRGB-like, 1.0
    /// linear).
    Gamma(f64),
    /// An `iCCP` colour profile only (most often a camera's or editor's sRGB one).
    IccProfile,
}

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
    Ok(if info.srgb.is_some() {
        Some(DeclaredTone::Srgb)
    } else if let Some(g) = info.gama_chunk {
        Some(DeclaredTone::Gamma(g.into_value() as f64))
    } else {
        info.icc_profile.as_ref().map(|_| DeclaredTone::IccProfile)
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
        (DeclaredTone::Gamma(g), true) if linear(g) => {
            return Some(format!(
                "{input} declares linear light (gAMA 1.0) but is read as sRGB (--srgb): unless its values really are sRGB-encoded, θ is wrong wherever the hue is off a primary; leave out --srgb to read it as linear"
            ));
        }
        _ => return None,
    };
    Some(format!(
        "{input} {what} but is read as linear light: unless the camera really wrote linear values (or the calibration's sweep was read the same way), θ is wrong wherever the hue is off a primary; pass --srgb to read it as sRGB"
    ))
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
    }
}
