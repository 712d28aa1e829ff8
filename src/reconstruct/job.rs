//! The `reconstruct` pipeline: decode → θ (from the image through the calibration, or
//! given) → α = θ/2 → heights per feature → files, with the time of every stage.
//! Stages the user did not ask for are not run (`inclination_only` skips the heights).

use crate::calib::fitfile::{FitFile, FitFileError};
use crate::grid::Grid;
use crate::imageio::{ImageIoError, read_rgb};
use crate::reconstruct::height::{FeatureSummary, HeightError, HeightParams, Polarity, heights};
use crate::reconstruct::huemap::{HueMapParams, Invalid, angle_map};
use crate::reconstruct::input::{InputError, read_field};
use crate::reconstruct::output::{write_colour_map, write_field, write_ply};
use crate::solver::by_name_with_progress;
use crate::system::SystemDefinition;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// θ or α in an angle field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum AngleKind {
    /// Reflected-ray angle θ.
    Theta,
    /// Inclination α = θ/2.
    Alpha,
}

/// Unit of an angle field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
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
}

/// A validated reconstruction request.
#[derive(Debug, Clone)]
pub struct ReconstructJob {
    /// Input.
    pub source: Source,
    /// Pixel size, µm (else the system's, or the TIFF's recorded one).
    pub pixel_um: Option<f64>,
    /// A system definition the calibration must match.
    pub system: Option<SystemDefinition>,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Solver name.
    pub solver: String,
    /// Polarity of every feature not listed in `dents`.
    pub polarity: Polarity,
    /// Pixels `[x, y]` inside features that are dents.
    pub dents: Vec<[usize; 2]>,
    /// Only the inclination map.
    pub inclination_only: bool,
    /// θ at or below which an angle-field pixel is flat, degrees (images: the dead zone).
    pub flat_theta_deg: f64,
    /// Refuse inputs needing more memory than this, MiB.
    pub max_memory_mib: u64,
    /// Write the PLY mesh.
    pub mesh: bool,
    /// Write `height.gsf`.
    pub gsf: bool,
    /// Write `height.x3p`.
    pub x3p: bool,
    /// Profile line `[x0, y0, x1, y1]` in pixels; through the highest peak when `None`.
    pub profile: Option<[f64; 4]>,
    /// Training progress of an iterative solver (the DNN), e.g. for a progress bar;
    /// `None`: logged at info level.
    pub solver_progress: Option<ProgressHook>,
}

/// A training-progress callback: (iterations done, planned, loss).
#[derive(Clone)]
pub struct ProgressHook(pub crate::solver::dnn::Progress);

impl std::fmt::Debug for ProgressHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressHook")
    }
}

/// Why a reconstruction failed; `exit_code` is 2 for bad input.
#[derive(Debug, thiserror::Error)]
pub enum ReconstructError {
    /// Bad image.
    #[error(transparent)]
    Image(#[from] ImageIoError),
    /// Bad calibration.
    #[error(transparent)]
    Fit(#[from] FitFileError),
    /// Bad angle field.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The height stage failed.
    #[error(transparent)]
    Height(#[from] HeightError),
    /// Something else the user must fix.
    #[error("{0}")]
    Usage(String),
    /// Output failed.
    #[error("cannot write {path}: {msg}")]
    Output {
        /// File.
        path: String,
        /// Cause.
        msg: String,
    },
}

/// Seconds per stage.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Timings {
    /// Reading the input.
    pub decode_s: f64,
    /// Hue → θ (images) or unit conversion.
    pub angle_s: f64,
    /// Heights.
    pub height_s: f64,
    /// Writing files.
    pub write_s: f64,
}

/// What a reconstruction produced (also `summary.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReconstructReport {
    /// Input file.
    pub input: String,
    /// `[width, height]`, pixels.
    pub size_px: [usize; 2],
    /// Pixel size, µm.
    pub pixel_um: f64,
    /// Solver used (none when only the inclination was asked).
    pub solver: Option<String>,
    /// Per-stage times.
    pub timings: Timings,
    /// Features.
    pub features: Vec<FeatureSummary>,
    /// ISO 25178-2 height parameters of the whole field (after plane levelling).
    pub iso: Option<crate::metrology::iso::IsoHeight>,
    /// Largest inclination over the frame, degrees.
    pub max_inclination_deg: f64,
    /// Invalid pixels by reason.
    pub invalid_px: std::collections::BTreeMap<String, usize>,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

fn out_err(p: &Path, e: impl std::fmt::Display) -> ReconstructError {
    ReconstructError::Output {
        path: p.display().to_string(),
        msg: e.to_string(),
    }
}

impl ReconstructJob {
    /// Runs the pipeline.
    pub fn run(&self) -> Result<ReconstructReport, ReconstructError> {
        let name = match (self.solver.as_str(), &self.source) {
            ("auto", Source::Image { .. }) => crate::solver::IMAGE_SOLVER,
            ("auto", Source::AngleField { .. }) => crate::solver::EXACT_INPUT_SOLVER,
            (n, _) => n,
        };
        let hook = self.solver_progress.as_ref().map(|h| h.0.clone());
        let solver = by_name_with_progress(name, hook).ok_or_else(|| {
            ReconstructError::Usage(format!(
                "unknown solver {:?}; choose auto, {}, dnn, dnn:N or dnn-c2f[:N] (N iterations > 0)",
                self.solver,
                crate::solver::SOLVER_NAMES.join(", ")
            ))
        })?;
        let mut t = Timings::default();
        let t0 = Instant::now();
        let mut warnings = Vec::new();
        let mut invalid_px = std::collections::BTreeMap::new();
        let (theta_deg, input, flat) = match &self.source {
            Source::Image { path, fit, srgb } => {
                let fit = FitFile::load(fit)?;
                if let Some(sys) = &self.system
                    && sys != &fit.system
                {
                    return Err(ReconstructError::Usage(format!(
                        "the calibration was measured on another system ({:?}) than --system gives ({:?}): recalibrate or pass the matching system",
                        fit.system.name, sys.name
                    )));
                }
                let pixel = self.pixel_um.unwrap_or(fit.system.pixel_um);
                self.check_memory(path)?;
                let img = read_rgb(path, pixel)?;
                t.decode_s = t0.elapsed().as_secs_f64();
                let t1 = Instant::now();
                let cal = fit.calibration();
                let am = angle_map(
                    &img.pixels,
                    &cal,
                    &HueMapParams {
                        srgb: *srgb,
                        ..Default::default()
                    },
                );
                for r in am.invalid.data() {
                    if *r != Invalid::None {
                        *invalid_px.entry(format!("{r:?}")).or_insert(0) += 1;
                    }
                }
                t.angle_s = t1.elapsed().as_secs_f64();
                (am.theta_deg, path.display().to_string(), 0.0)
            }
            Source::AngleField { path, kind, unit } => {
                let mut g = read_field(path)?;
                t.decode_s = t0.elapsed().as_secs_f64();
                let t1 = Instant::now();
                let recorded = g.pixel_um();
                let pixel = self
                    .pixel_um
                    .or(recorded.is_finite().then_some(recorded))
                    .unwrap_or_else(|| self.system.as_ref().map_or(4.7, |s| s.pixel_um));
                let to_theta_deg = |v: f64| {
                    let d = if *unit == AngleUnit::Rad {
                        v.to_degrees()
                    } else {
                        v
                    };
                    if *kind == AngleKind::Alpha {
                        2.0 * d
                    } else {
                        d
                    }
                };
                let mut bad = 0;
                let data: Vec<f64> = g
                    .data()
                    .iter()
                    .map(|&v| {
                        let th = to_theta_deg(v);
                        if th.is_finite() && (0.0..180.0).contains(&th) {
                            th
                        } else {
                            bad += 1;
                            f64::NAN
                        }
                    })
                    .collect();
                if bad > 0 {
                    invalid_px.insert("NaNOrOutOfRange".into(), bad);
                }
                g = Grid::from_vec(g.nx(), g.ny(), pixel, data).expect("sized");
                t.angle_s = t1.elapsed().as_secs_f64();
                (g, path.display().to_string(), self.flat_theta_deg)
            }
        };
        let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
        let alpha_deg = theta_deg.map_par(|t| t / 2.0);
        let max_alpha = alpha_deg
            .data()
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, &b| a.max(b));
        std::fs::create_dir_all(&self.out_dir).map_err(|e| out_err(&self.out_dir, e))?;
        let mut files = Vec::new();
        let mut features = Vec::new();
        let mut height = None;
        if !self.inclination_only {
            let t2 = Instant::now();
            let dents = self.dents.clone();
            let base = self.polarity;
            let polarity = move |_: usize, pix: &[usize]| {
                if dents.iter().any(|d| {
                    pix.binary_search(&(d[1] * nx + d[0])).is_ok()
                        || pix.contains(&(d[1] * nx + d[0]))
                }) {
                    if base == Polarity::Dent {
                        Polarity::Bump
                    } else {
                        Polarity::Dent
                    }
                } else {
                    base
                }
            };
            let r = heights(
                &theta_deg,
                &HeightParams {
                    flat_theta_deg: flat,
                    solver: solver.as_ref(),
                    polarity: &polarity,
                    margin_px: 2,
                },
            )?;
            t.height_s = t2.elapsed().as_secs_f64();
            if let Some(tilt) = r.background_tilt_deg {
                warnings.push(format!("the background does not look level: most of the frame border has α ≈ {tilt:.4}° (Eq. 5 assumes a level reference plane with h = 0); level the part or crop to a flat margin"));
            }
            for d in &self.dents {
                if d[0] >= nx || d[1] >= ny {
                    warnings.push(format!(
                        "--dent {},{} lies outside the {nx}×{ny} frame",
                        d[0], d[1]
                    ));
                }
            }
            features = r.features;
            height = Some(r.height_um);
        }
        let t3 = Instant::now();
        let w =
            |name: &str, g: &Grid<f64>, files: &mut Vec<PathBuf>| -> Result<(), ReconstructError> {
                let p = self.out_dir.join(name);
                write_field(&p, g).map_err(|e| out_err(&p, e))?;
                files.push(p);
                Ok(())
            };
        w("inclination.tiff", &alpha_deg, &mut files)?;
        let p = self.out_dir.join("inclination.png");
        write_colour_map(&p, &alpha_deg).map_err(|e| out_err(&p, e))?;
        files.push(p);
        let mut iso = None;
        if let Some(h) = &height {
            use crate::metrology::{export, iso::iso_height, profile};
            iso = iso_height(h, 0, 0, nx - 1, ny - 1);
            for f in &mut features {
                let b = f.bbox_px;
                f.iso = iso_height(h, b[0], b[1], b[2], b[3]);
            }
            let date = crate::calib::job::record_date();
            if self.gsf {
                let p = self.out_dir.join("height.gsf");
                export::write_gsf(&p, h, "oneshot-brdf height").map_err(|e| out_err(&p, e))?;
                files.push(p);
            }
            if self.x3p {
                let p = self.out_dir.join("height.x3p");
                export::write_x3p(&p, h, &date, "oneshot-brdf height map")
                    .map_err(|e| out_err(&p, e))?;
                files.push(p);
            }
            let line = self.profile.or_else(|| {
                features
                    .iter()
                    .max_by(|a, b| a.peak_height_um.total_cmp(&b.peak_height_um))
                    .map(|f| {
                        let y = f.peak_px[1] as f64;
                        [0.0, y, (nx - 1) as f64, y]
                    })
            });
            if let Some(l) = line {
                let samples = profile::sample_line(h, [l[0], l[1]], [l[2], l[3]]);
                let label = format!("({:.0},{:.0}) to ({:.0},{:.0}) px", l[0], l[1], l[2], l[3]);
                files.extend(
                    profile::write_profile(&self.out_dir, &samples, &label).map_err(|e| {
                        ReconstructError::Output {
                            path: self.out_dir.display().to_string(),
                            msg: e,
                        }
                    })?,
                );
            }
            w("height.tiff", h, &mut files)?;
            let p = self.out_dir.join("height.png");
            write_colour_map(&p, h).map_err(|e| out_err(&p, e))?;
            files.push(p);
            if self.mesh {
                let p = self.out_dir.join("surface.ply");
                write_ply(&p, h, 1_000_000).map_err(|e| out_err(&p, e))?;
                files.push(p);
            }
        }
        t.write_s = t3.elapsed().as_secs_f64();
        let summary = self.out_dir.join("summary.json");
        files.push(summary.clone());
        let report = ReconstructReport {
            input,
            size_px: [nx, ny],
            pixel_um: theta_deg.pixel_um(),
            solver: (!self.inclination_only).then(|| solver.name()),
            timings: t,
            features,
            iso,
            max_inclination_deg: max_alpha,
            invalid_px,
            warnings,
            files,
        };
        std::fs::write(
            &summary,
            serde_json::to_string_pretty(&report).unwrap_or_default(),
        )
        .map_err(|e| out_err(&summary, e))?;
        Ok(report)
    }

    fn check_memory(&self, path: &Path) -> Result<(), ReconstructError> {
        if let Ok((w, h)) = image::image_dimensions(path) {
            let need_mib = w as u64 * h as u64 * 96 / (1 << 20);
            if need_mib > self.max_memory_mib {
                return Err(ReconstructError::Usage(format!(
                    "{}: a {w}×{h} image needs about {need_mib} MiB, above --max-memory-mib {}; crop it or raise the limit",
                    path.display(),
                    self.max_memory_mib
                )));
            }
        }
        Ok(())
    }
}
