//! The first stage of a reconstruction: the input (a camera image with its
//! calibration, or an angle field; from a file or already in memory) becomes θ in
//! degrees on a grid of known pixel size, with every pixel that has no valid angle
//! counted by its reason and, for images, the pixels beyond the calibrated range.
//!
//! The pixel size is, in this order: the caller's (`--pixel-size`), the one the file
//! records (PNG `pHYs`, TIFF resolution or our TIFF description, inside
//! [`crate::reconstruct::input::PIXEL_UM_RANGE`]), the calibration's system (images),
//! the `--system` definition (angle fields), else the paper's 4.7 µm. In-memory inputs
//! record none.

use crate::calib::fitfile::{FitFile, FitFileError};
use crate::grid::Grid;
use crate::io::image::{ImageIoError, PixelSizeSource, read_pixel_size, read_rgb};
use crate::optics::system::SystemDefinition;
use crate::reconstruct::huemap::{HueMapParams, Invalid, angle_map};
use crate::reconstruct::input::{InputError, read_field};
use crate::reconstruct::validity::over_range;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// θ or α in an angle field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum AngleKind {
    /// Reflected-ray angle θ.
    Theta,
    /// Inclination α = θ/2.
    Alpha,
}

/// Unit of an angle field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum AngleUnit {
    /// Degrees.
    Deg,
    /// Radians.
    Rad,
}

/// What to reconstruct from.
#[derive(Debug, Clone)]
pub enum Source {
    /// A camera image and its calibration.
    Image {
        /// Image file.
        path: PathBuf,
        /// `fit.json`.
        fit: PathBuf,
        /// The image is sRGB-encoded.
        srgb: bool,
    },
    /// An angle field.
    AngleField {
        /// Field file.
        path: PathBuf,
        /// θ or α.
        kind: AngleKind,
        /// Unit.
        unit: AngleUnit,
    },
    /// A camera image already in memory (channels 0–1, as [`crate::io::image::read_rgb`]
    /// gives them) and its calibration; the pixel size is the job's, else the
    /// calibration's.
    ImageData {
        /// What to call it in messages and the report.
        name: String,
        /// The pixels (the grid's own spacing is replaced by the job's pixel size).
        pixels: std::sync::Arc<Grid<[f32; 3]>>,
        /// The calibration.
        calibration: std::sync::Arc<FitFile>,
        /// The image is sRGB-encoded.
        srgb: bool,
    },
    /// An angle field already in memory; the pixel size is the job's, else the
    /// system's, else 4.7 µm.
    AngleData {
        /// What to call it in messages and the report.
        name: String,
        /// The field (the grid's own spacing is replaced by the job's pixel size).
        field: std::sync::Arc<Grid<f64>>,
        /// θ or α.
        kind: AngleKind,
        /// Unit.
        unit: AngleUnit,
    },
}

/// What the angle stage needs of the job.
#[derive(Debug, Clone, Copy)]
pub struct AngleOptions<'a> {
    /// The caller's pixel size, µm.
    pub pixel_um: Option<f64>,
    /// A system definition the calibration must match (and the angle fields' pixel
    /// size when nothing else gives one).
    pub system: Option<&'a SystemDefinition>,
    /// θ at or below which an angle-field pixel is flat, degrees.
    pub flat_theta_deg: f64,
    /// Refuse images needing more memory than this, MiB.
    pub max_memory_mib: u64,
    /// Read the lens's blur from an image's colours ([`crate::reconstruct::blur`]).
    pub check_blur: bool,
    /// Where the blur is significant, keep the image blurred once more, for the
    /// heights' U.
    pub reblur: bool,
}

/// Why the input gives no angles.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnglesError {
    /// Bad image.
    #[error(transparent)]
    Image(#[from] ImageIoError),
    /// Bad calibration.
    #[error(transparent)]
    Fit(#[from] FitFileError),
    /// Bad angle field.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The calibration belongs to another system than the one given.
    #[error(
        "the calibration was measured on another system ({fit:?}) than --system gives ({given:?}): recalibrate or pass the matching system"
    )]
    OtherSystem {
        /// The calibration's system.
        fit: String,
        /// The given system.
        given: String,
    },
    /// Decoding the image would need more memory than allowed.
    #[error(
        "{}: a {width}×{height} image needs about {need_mib} MiB, above --max-memory-mib {max_mib}; crop it or raise the limit",
        path.display()
    )]
    TooLarge {
        /// The image.
        path: PathBuf,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Memory needed, MiB.
        need_mib: u64,
        /// The limit, MiB.
        max_mib: u64,
    },
}

/// Seconds spent reading the input and making angles of it.
#[derive(Default)]
struct Times {
    decode_s: f64,
    angle_s: f64,
}

/// θ (degrees) and what the input says about it.
pub(crate) struct AngleInput {
    /// Reading the input, s.
    pub decode_s: f64,
    /// Hue → θ or unit conversion, s.
    pub angle_s: f64,
    pub theta_deg: Grid<f64>,
    pub input: String,
    pub flat_deg: f64,
    pub pixel_source: PixelSizeSource,
    pub invalid_px: BTreeMap<String, usize>,
    /// Over-range pixels (images only) and θ to solve them at.
    pub over_range: Option<(Vec<bool>, f64)>,
    /// Pixels where the hue changes too fast to unwrap (images only; ascending
    /// indices, [`crate::reconstruct::huemap::ALIAS_STEP_DEG`]).
    pub aliased_px: Vec<usize>,
    /// The calibration's standard uncertainty of θ and its dead zone, degrees (images
    /// only).
    pub calibration_u: Option<CalibrationU>,
    /// Where the image file declares a tone encoding other than the one it is read
    /// with, the warning that says so ([`crate::io::tone`]).
    pub tone_note: Option<String>,
    /// How the image's noise spreads over neighbouring pixels (images with enough
    /// level background only).
    pub noise_shape: Option<crate::reconstruct::noise_shape::NoiseShape>,
    /// The lens's blur read from the image's colours (images whose calibration
    /// records its colour locus, with enough sloped pixels).
    pub blur: Option<crate::reconstruct::blur::BlurEstimate>,
    /// Where the blur is significant: the image blurred once more by it, with its
    /// calibration, for the heights' U.
    pub reblurred: Option<Source>,
}

impl AngleInput {
    /// θ under which slopes read as flat, degrees: the calibration's dead zone for an
    /// image, the flat threshold for an angle field.
    pub(crate) fn dead_zone_deg(&self) -> f64 {
        self.calibration_u
            .as_ref()
            .map_or(self.flat_deg, |c| c.dead_zone_theta_deg)
    }

    /// How the noise spreads over neighbouring pixels: as measured, else independent.
    pub(crate) fn noise_shape(&self) -> crate::reconstruct::noise_shape::NoiseShape {
        self.noise_shape
            .unwrap_or(crate::reconstruct::noise_shape::NoiseShape::INDEPENDENT)
    }
}

/// What a calibration says about the θ it gives.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationU {
    /// Standard uncertainty of θ over the whole range, degrees
    /// ([`crate::calib::fitfile::Residuals::u_theta_global_deg`]).
    pub theta_u_deg: f64,
    /// The fit's residual statistics, with its band u_cal(θ)
    /// ([`crate::calib::fitfile::Residuals::u_theta_deg`]).
    pub residuals: crate::calib::fitfile::Residuals,
    /// θ at or below which pixels read flat, degrees.
    pub dead_zone_theta_deg: f64,
}

/// A pixel size a file records is used only inside the range `--pixel-size` accepts.
fn in_range(pixel_um: f64) -> bool {
    let (lo, hi) = crate::reconstruct::input::PIXEL_UM_RANGE;
    (lo..=hi).contains(&pixel_um)
}

/// θ from `source`.
pub(crate) fn angles(source: &Source, o: &AngleOptions) -> Result<AngleInput, AnglesError> {
    o.angles(source)
}

impl AngleOptions<'_> {
    fn angles(&self, source: &Source) -> Result<AngleInput, AnglesError> {
        let t = &mut Times::default();
        let mut a = match source {
            Source::Image { path, fit, srgb } => self.image_file_angles(path, fit, *srgb, t),
            Source::AngleField { path, kind, unit } => {
                self.field_file_angles(path, *kind, *unit, t)
            }
            Source::ImageData {
                name,
                pixels,
                calibration,
                srgb,
            } => {
                self.check_system(calibration)?;
                let (pixel, source) = match self.pixel_um {
                    Some(p) => (p, PixelSizeSource::Flag),
                    None => (calibration.system.pixel_um, PixelSizeSource::Calibration),
                };
                let mut a = image_angles(name, pixels, calibration, *srgb, (pixel, source), t)?;
                if self.check_blur {
                    read_blur(&mut a, pixels, calibration, (*srgb, self.reblur), t);
                }
                Ok(a)
            }
            Source::AngleData {
                name,
                field,
                kind,
                unit,
            } => {
                let (pixel, source) = self.field_pixel(None);
                Ok(self.field_angles(name, field, *kind, *unit, pixel, source, t))
            }
        }?;
        (a.decode_s, a.angle_s) = (t.decode_s, t.angle_s);
        Ok(a)
    }

    /// Refuses a calibration of another system than `--system`.
    fn check_system(&self, fit: &FitFile) -> Result<(), AnglesError> {
        match self.system {
            Some(sys) if sys != &fit.system => Err(AnglesError::OtherSystem {
                fit: fit.system.name.clone(),
                given: sys.name.clone(),
            }),
            _ => Ok(()),
        }
    }

    fn image_file_angles(
        &self,
        path: &Path,
        fit: &Path,
        srgb: bool,
        t: &mut Times,
    ) -> Result<AngleInput, AnglesError> {
        let t0 = Instant::now();
        let fit = FitFile::load(fit)?;
        self.check_system(&fit)?;
        let (pixel, pixel_source) = match self.pixel_um {
            Some(p) => (p, PixelSizeSource::Flag),
            None => read_pixel_size(path)?
                .filter(|(p, _)| in_range(*p))
                .unwrap_or((fit.system.pixel_um, PixelSizeSource::Calibration)),
        };
        self.check_memory(path)?;
        let img = read_rgb(path, pixel)?;
        t.decode_s = t0.elapsed().as_secs_f64();
        let name = path.display().to_string();
        // Advisory: a file whose chunks the tone check cannot read was decoded
        // already; it only goes unchecked.
        let declared = crate::io::tone::read_declared_tone(path).ok().flatten();
        let mut a = image_angles(&name, &img.pixels, &fit, srgb, (pixel, pixel_source), t)?;
        a.tone_note = crate::io::tone::mismatch_note(&name, declared, srgb);
        if self.check_blur {
            read_blur(&mut a, &img.pixels, &fit, (srgb, self.reblur), t);
        }
        Ok(a)
    }

    /// The pixel size of an angle field that records `recorded`.
    fn field_pixel(&self, recorded: Option<(f64, PixelSizeSource)>) -> (f64, PixelSizeSource) {
        match (self.pixel_um, recorded, self.system) {
            (Some(p), _, _) => (p, PixelSizeSource::Flag),
            (None, Some(r), _) => r,
            (None, None, Some(s)) => (s.pixel_um, PixelSizeSource::System),
            (None, None, None) => (4.7, PixelSizeSource::Default),
        }
    }

    fn field_file_angles(
        &self,
        path: &Path,
        kind: AngleKind,
        unit: AngleUnit,
        t: &mut Times,
    ) -> Result<AngleInput, AnglesError> {
        let t0 = Instant::now();
        let g = read_field(path)?;
        t.decode_s = t0.elapsed().as_secs_f64();
        let recorded = match self.pixel_um {
            Some(_) => None,
            None => read_pixel_size(path)
                .ok()
                .flatten()
                .filter(|(p, _)| in_range(*p)),
        };
        let (pixel, source) = self.field_pixel(recorded);
        let name = path.display().to_string();
        Ok(self.field_angles(&name, &g, kind, unit, pixel, source, t))
    }

    /// θ in degrees from a θ or α field in degrees or radians; values that are not a
    /// finite 0 ≤ θ < 90° are invalid (a slope of 45° sends the ray sideways).
    #[allow(clippy::too_many_arguments)]
    fn field_angles(
        &self,
        name: &str,
        g: &Grid<f64>,
        kind: AngleKind,
        unit: AngleUnit,
        pixel_um: f64,
        pixel_source: PixelSizeSource,
        t: &mut Times,
    ) -> AngleInput {
        let t1 = Instant::now();
        let to_theta_deg = |v: f64| {
            let d = if unit == AngleUnit::Rad {
                v.to_degrees()
            } else {
                v
            };
            if kind == AngleKind::Alpha { 2.0 * d } else { d }
        };
        let mut bad = 0;
        let data: Vec<f64> = g
            .data()
            .iter()
            .map(|&v| {
                let th = to_theta_deg(v);
                if th.is_finite() && (0.0..90.0).contains(&th) {
                    th
                } else {
                    bad += 1;
                    f64::NAN
                }
            })
            .collect();
        let mut invalid_px = BTreeMap::new();
        if bad > 0 {
            invalid_px.insert("NaNOrOutOfRange".into(), bad);
        }
        let theta_deg = Grid::from_vec(g.nx(), g.ny(), pixel_um, data).expect("sized");
        t.angle_s = t1.elapsed().as_secs_f64();
        AngleInput {
            decode_s: 0.0,
            angle_s: 0.0,
            theta_deg,
            input: name.to_string(),
            flat_deg: self.flat_theta_deg,
            pixel_source,
            invalid_px,
            over_range: None,
            aliased_px: Vec::new(),
            noise_shape: None,
            calibration_u: None,
            tone_note: None,
            blur: None,
            reblurred: None,
        }
    }

    /// Refuses an image whose decoding would need more than `max_memory_mib`.
    fn check_memory(&self, path: &Path) -> Result<(), AnglesError> {
        if let Ok((width, height)) = image::image_dimensions(path) {
            let need_mib = width as u64 * height as u64 * 96 / (1 << 20);
            if need_mib > self.max_memory_mib {
                return Err(AnglesError::TooLarge {
                    path: path.to_path_buf(),
                    width,
                    height,
                    need_mib,
                    max_mib: self.max_memory_mib,
                });
            }
        }
        Ok(())
    }
}

/// θ of a camera image (channels 0–1) through the calibration, on a grid of the given
/// pixel size.
fn image_angles(
    name: &str,
    pixels: &Grid<[f32; 3]>,
    fit: &FitFile,
    srgb: bool,
    (pixel_um, pixel_source): (f64, PixelSizeSource),
    t: &mut Times,
) -> Result<AngleInput, AnglesError> {
    let t1 = Instant::now();
    let cal = fit.calibration();
    let am = angle_map(
        pixels,
        &cal,
        &HueMapParams {
            srgb,
            ..Default::default()
        },
    );
    let mut invalid_px = BTreeMap::new();
    for r in am.invalid.data() {
        if *r != Invalid::None {
            *invalid_px.entry(format!("{r:?}")).or_insert(0) += 1;
        }
    }
    let theta_max = fit.valid.theta_max_deg;
    // Over-range pixels are OutOfRange or dark: a frame with neither has none.
    let over = ["Dark", "OutOfRange"]
        .iter()
        .any(|k| invalid_px.contains_key(*k))
        .then(|| (over_range(&am.theta_deg, &am.invalid, theta_max), theta_max));
    t.angle_s = t1.elapsed().as_secs_f64();
    Ok(AngleInput {
        decode_s: 0.0,
        angle_s: 0.0,
        theta_deg: am.theta_deg.with_pixel_um(pixel_um),
        input: name.to_string(),
        flat_deg: 0.0,
        pixel_source,
        invalid_px,
        over_range: over,
        aliased_px: am.aliased_px,
        noise_shape: am.noise_shape,
        calibration_u: Some(CalibrationU {
            theta_u_deg: fit.residuals.u_theta_global_deg(),
            dead_zone_theta_deg: fit.dead_zone.theta_max_deg,
            residuals: fit.residuals.clone(),
        }),
        tone_note: None,
        blur: None,
        reblurred: None,
    })
}

/// Reads the lens's blur ([`crate::reconstruct::blur`]) where the calibration records
/// its colour locus, counts the pixels whose colour no angle gives as aliased, and
/// where the blur is significant (`reblur`) keeps the image blurred once more.
fn read_blur(
    a: &mut AngleInput,
    pixels: &Grid<[f32; 3]>,
    fit: &FitFile,
    (srgb, reblur): (bool, bool),
    times: &mut Times,
) {
    use crate::reconstruct::blur;
    let Some(locus) = &fit.colour_locus else {
        return;
    };
    let t = Instant::now();
    // Every reading below is of linear light: an sRGB frame is decoded once.
    let decoded = srgb.then(|| crate::hue::decoded(pixels));
    let pixels = decoded.as_ref().unwrap_or(pixels);
    a.blur = blur::estimate(pixels, &a.theta_deg, fit.hue.origin_deg, locus);
    let blurred = a.blur.filter(|b| b.significant);
    let origin = (fit.hue.origin_deg, blurred.is_some());
    let mixed = blur::mixed_pixels(pixels, &a.theta_deg, origin, locus);
    if let Some(b) = a.blur.as_mut() {
        b.mixed_px = mixed.len();
    }
    if !mixed.is_empty() {
        a.aliased_px.extend(mixed);
        a.aliased_px.sort_unstable();
        a.aliased_px.dedup();
    }
    if let Some(b) = blurred {
        a.reblurred = reblur.then(|| Source::ImageData {
            name: format!("{} blurred by σ {:.2} px", a.input, b.sigma_px),
            pixels: std::sync::Arc::new(blur::reblurred(pixels, b.sigma_px)),
            calibration: std::sync::Arc::new(fit.clone()),
            srgb: false,
        });
    }
    times.angle_s += t.elapsed().as_secs_f64();
}
