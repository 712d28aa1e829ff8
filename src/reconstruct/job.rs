//! The `reconstruct` pipeline in memory: θ from the input ([`crate::reconstruct::angles`])
//! → α = θ/2 → heights per feature → ISO parameters, with the time of every stage and
//! the warnings a result needs: a [`Reconstruction`] (saved by [`crate::export`]).
//! Stages the user did not ask for are not run (`inclination_only` skips the heights).

use crate::grid::Grid;
use crate::io::image::PixelSizeSource;
use crate::io::outdir::OutDirError;
use crate::optics::system::SystemDefinition;
use crate::reconstruct::angles::{AngleInput, AngleOptions, AnglesError};
use crate::reconstruct::feature_u::{
    downstream_of_over_range, feature_uncertainty, large_filled_patches, unknown_where_aliased,
    unknown_where_bounded,
};
use crate::reconstruct::flags::{
    background_aliased, feature_flags, frame_warnings, no_level_message, over_range_px, warn_filled,
};
use crate::reconstruct::height::{
    FeatureSummary, HeightError, HeightParams, HeightResult, Pin, Polarity, heights,
};
use crate::reconstruct::stack::Stacks;
use crate::reconstruct::uncertainty::{UncertaintyBudget, UncertaintyParams};
use crate::solver::by_name_with_progress;
use std::path::PathBuf;
use std::time::Instant;

pub use crate::reconstruct::flags::AMBIGUOUS_WARN_SHARE;

pub use crate::reconstruct::angles::{AngleKind, AngleUnit, Source};

/// A mixed contact line keeps the foot the feet read where its feature's largest α is
/// over this many times the line's largest contact angle: a droplet's or weld toe's
/// steepest slope is at its line, a smooth foot's further in (a small Gaussian read as
/// a mixed line: 1.6 ×).
pub const FOOT_RISE: f64 = 1.25;

/// A validated reconstruction request.
#[derive(Debug, Clone)]
pub struct ReconstructJob {
    /// Input.
    pub source: Source,
    /// Pixel size, µm (else the system's, or the TIFF's recorded one).
    pub pixel_um: Option<f64>,
    /// A system definition the calibration must match.
    pub system: Option<SystemDefinition>,
    /// The height solver (checked where the name came in).
    pub solver: crate::solver::SolverSpec,
    /// Polarity of every feature not listed in `dents`.
    pub polarity: Polarity,
    /// Pixels `[x, y]` inside features that are dents.
    pub dents: Vec<[usize; 2]>,
    /// Heights the user knows (`--reference X,Y[,H_UM]`), deciding what one image
    /// cannot (a crater floor on the substrate).
    pub references: Vec<Pin>,
    /// Only the inclination map.
    pub inclination_only: bool,
    /// Locate contact lines and solve such features from them
    /// ([`crate::solver::contact`]).
    pub contact_line: bool,
    /// θ at or below which an angle-field pixel is flat, degrees (images: the dead zone).
    pub flat_theta_deg: f64,
    /// Refuse inputs needing more memory than this, MiB.
    pub max_memory_mib: u64,
    /// Compute the expanded uncertainty of the heights (images only: an angle field
    /// brings no calibration); two more solves ([`crate::reconstruct::uncertainty`]).
    pub uncertainty: bool,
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
#[non_exhaustive]
pub enum ReconstructError {
    /// The input gives no angles (bad image, calibration or field).
    #[error(transparent)]
    Angles(#[from] AnglesError),
    /// The height stage failed.
    #[error(transparent)]
    Height(#[from] HeightError),
    /// The solver name is not one the library knows.
    #[error(transparent)]
    Solver(#[from] crate::solver::UnknownSolver),
    /// Something else the user must fix.
    #[error("{0}")]
    Usage(String),
    /// Output failed.
    #[error(transparent)]
    Output(#[from] OutDirError),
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

/// Whether a result may be taken as it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Status {
    /// Nothing to report.
    Ok,
    /// Read the warnings before using the numbers.
    Warning,
}

/// What a reconstruction produced (also `summary.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReconstructReport {
    /// Input file.
    pub input: String,
    /// `ok`, or `warning` when `warnings` is not empty.
    pub status: Status,
    /// `[width, height]`, pixels.
    pub size_px: [usize; 2],
    /// Pixel size, µm.
    pub pixel_um: f64,
    /// Where the pixel size came from.
    pub pixel_size_source: PixelSizeSource,
    /// Solver used (none when only the inclination was asked).
    pub solver: Option<String>,
    /// Per-stage times.
    pub timings: Timings,
    /// Features.
    pub features: Vec<FeatureSummary>,
    /// ISO 25178-2 height parameters of the whole field (after plane levelling).
    pub iso: Option<crate::metrology::iso::IsoHeight>,
    /// Expanded uncertainties (k = 2) of the field's Sa and Sq; absent when not computed
    /// or when a feature's uncertainty is unknown (`aliased_px`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iso_u: Option<IsoU>,
    /// The uncertainty model's inputs as measured on this image.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyBudget>,
    /// Largest inclination over the frame, degrees.
    pub max_inclination_deg: f64,
    /// Invalid pixels by reason.
    pub invalid_px: std::collections::BTreeMap<String, usize>,
    /// Share of the frame's pixels without a valid angle.
    pub invalid_share: f64,
    /// Of the invalid pixels, those whose slope is beyond the calibrated range.
    pub over_range_px: usize,
    /// Pixels whose height one image cannot decide (see `ambiguous.png`).
    pub ambiguous_px: usize,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The tool, calibration and system the result came from.
    pub provenance: crate::reconstruct::record::Provenance,
    /// PASS/FAIL under the acceptance limits (`--limits`), when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub verdict: Option<crate::reconstruct::record::Verdict>,
}

/// A reconstruction in memory: the maps and the report (its `files` empty until saved).
#[derive(Debug, Clone)]
pub struct Reconstruction {
    /// Inclination α, degrees (NaN invalid).
    pub alpha_deg: Grid<f64>,
    /// Height, µm (NaN invalid); `None` when only the inclination was asked.
    pub height_um: Option<Grid<f64>>,
    /// Expanded uncertainty (k = 2) of every height, µm (NaN invalid and on features
    /// with `aliased_px`); `None` when not computed.
    pub height_u_um: Option<Grid<f64>>,
    /// Frame indices (row-major) of the pixels whose height one image cannot decide.
    pub ambiguous: Vec<usize>,
    /// The report.
    pub report: ReconstructReport,
}

impl ReconstructJob {
    /// Runs the pipeline in memory.
    pub fn reconstruct(&self) -> Result<Reconstruction, ReconstructError> {
        self.run_pipeline(true)
    }

    /// The pipeline, reading the lens's blur from an image or not (the second solve
    /// of an image blurred once more does not).
    fn run_pipeline(&self, check_blur: bool) -> Result<Reconstruction, ReconstructError> {
        // On camera images the θ noise bounds the accuracy where the defect correction
        // no longer helps, and the end-to-end time needs the plain march: `auto` is fmm2.
        let name = match (self.solver.as_str(), &self.source) {
            ("auto", Source::Image { .. } | Source::ImageData { .. }) => {
                crate::solver::IMAGE_SOLVER
            }
            (n, _) => n,
        };
        let hook = self.solver_progress.as_ref().map(|h| h.0.clone());
        let solver = by_name_with_progress(name, hook)
            .ok_or_else(|| crate::solver::UnknownSolver(name.into()))?;
        let mut t = Timings::default();
        let a = crate::reconstruct::angles::angles(
            &self.source,
            &AngleOptions {
                pixel_um: self.pixel_um,
                system: self.system.as_ref(),
                flat_theta_deg: self.flat_theta_deg,
                max_memory_mib: self.max_memory_mib,
                check_blur,
                reblur: self.uncertainty && !self.inclination_only,
            },
        )?;
        (t.decode_s, t.angle_s) = (a.decode_s, a.angle_s);
        let (nx, ny) = (a.theta_deg.nx(), a.theta_deg.ny());
        log::info!(
            "{}: {nx}×{ny} px at {} µm ({:?}); decode {:.3} s, angles {:.3} s",
            a.input,
            a.theta_deg.pixel_um(),
            a.pixel_source,
            t.decode_s,
            t.angle_s
        );
        let mut warnings = frame_warnings(&a);
        warnings.extend(crate::reconstruct::flags::blur_warning(&a));
        let alpha_deg = a.theta_deg.map_par(|t| t / 2.0);
        let (mut features, mut height, mut ambiguous) = (Vec::new(), None, Vec::new());
        let mut unc: Option<(Grid<f64>, UncertaintyBudget)> = None;
        if !self.inclination_only {
            let t2 = Instant::now();
            let (f, h, amb, u) = self.height_stage(&a, solver.as_ref(), &mut warnings)?;
            t.height_s = t2.elapsed().as_secs_f64();
            (features, height, ambiguous, unc) = (f, Some(h), amb, u);
        }
        let mut iso = None;
        if let Some(h) = &height {
            use crate::metrology::iso::iso_height;
            iso = iso_height(h, 0, 0, nx - 1, ny - 1);
            for f in &mut features {
                let b = f.bbox_px;
                f.iso = iso_height(h, b[0], b[1], b[2], b[3]);
            }
        }
        let n_invalid: usize = a.invalid_px.values().sum();
        // Unknown where any height's U is (aliased hue): never the U of the others.
        let iso_u = unc
            .as_ref()
            .filter(|(u, _)| {
                height.as_ref().is_some_and(|h| {
                    h.data()
                        .iter()
                        .zip(u.data())
                        .all(|(h, u)| !h.is_finite() || u.is_finite())
                })
            })
            .map(|(u, _)| IsoU::of(u));
        let report = ReconstructReport {
            input: a.input.clone(),
            status: if warnings.is_empty() {
                Status::Ok
            } else {
                Status::Warning
            },
            size_px: [nx, ny],
            pixel_um: a.theta_deg.pixel_um(),
            pixel_size_source: a.pixel_source,
            solver: (!self.inclination_only).then(|| solver.name()),
            timings: t,
            features,
            iso,
            iso_u,
            uncertainty: unc.as_ref().map(|(_, b)| *b),
            max_inclination_deg: max_finite(&alpha_deg),
            invalid_share: n_invalid as f64 / (nx * ny) as f64,
            over_range_px: over_range_px(&a),
            invalid_px: a.invalid_px,
            ambiguous_px: ambiguous.len(),
            warnings,
            files: Vec::new(),
            provenance: crate::reconstruct::record::provenance(&self.source),
            verdict: None,
        };
        Ok(Reconstruction {
            alpha_deg,
            height_um: height,
            height_u_um: unc.map(|(u, _)| u),
            ambiguous,
            report,
        })
    }

    /// Feature summaries, heights and the ambiguous pixels, with the warnings the
    /// height stage gives (a tilted background, a `--dent` or `--reference` that
    /// does not apply).
    fn height_stage(
        &self,
        a: &AngleInput,
        solver: &dyn crate::solver::HeightSolver,
        warnings: &mut Vec<String>,
    ) -> Result<HeightStage, ReconstructError> {
        let (nx, ny) = (a.theta_deg.nx(), a.theta_deg.ny());
        self.check_references(&a.theta_deg)?;
        let t2 = Instant::now();
        let r = self.solve_heights(a, &a.theta_deg, solver)?;
        log::info!(
            "{}: {} feature(s) solved by {} in {:.3} s",
            a.input,
            r.features.len(),
            solver.name(),
            t2.elapsed().as_secs_f64()
        );
        warnings.extend(a.tone_note.clone());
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
        for p in &self.references {
            if r.label[p.y * nx + p.x] == 0 {
                warnings.push(format!(
                    "--reference {},{} lies on the level background, which is h = 0 by definition: not used",
                    p.x, p.y
                ));
            }
        }
        let (feet, noise_deg) = self.feet_stage(a, &r, warnings);
        let mut u = self.uncertainty_stage(a, solver, &r, &feet, noise_deg)?;
        let over = a.over_range.as_ref().map(|(m, _)| m.as_slice());
        let mut bounded = downstream_of_over_range(over, &r.features, &r.label, &r.height_um);
        // Heights that may rest on a large filled patch have no known U either.
        let filled = large_filled_patches(&a.theta_deg, &r.label, over);
        if filled.iter().any(|b| *b) {
            let rest = downstream_of_over_range(Some(&filled), &r.features, &r.label, &r.height_um);
            bounded.resize(rest.len(), false);
            // The patches themselves too (their heights are NaN in the map).
            bounded
                .iter_mut()
                .zip(rest)
                .zip(&filled)
                .for_each(|((b, r), f)| *b |= r || *f);
            warn_filled(&r.features, &r.label, &filled, warnings);
        }
        let blurred_rims = self.blurred_rims(a, &r, &mut bounded, warnings);
        let mut features = r.features;
        let mut h = r.height_um;
        crate::reconstruct::stack::apply_feet(&mut features, &r.label, &feet, &mut h);
        feature_flags(&mut features, &r.label, a, &mut h, warnings);
        if let Some((u_um, budget)) = &mut u {
            let cal = a.calibration_u.as_ref();
            let global = budget.calibration_u_theta_deg;
            let u_cal = |t: f64| cal.map_or(global, |c| c.residuals.u_theta_deg(t));
            match self.reblurred_heights(a) {
                Ok(Some(h2)) => crate::reconstruct::blur::widen(u_um, &h, &h2),
                Ok(None) => {}
                Err(e) => {
                    warnings.push(format!("the image blurred once more could not be solved ({e}): the lens blur's bias is not bounded, so no height has a U"));
                    u_um.data_mut()
                        .iter_mut()
                        .filter(|u| **u != 0.0)
                        .for_each(|u| *u = f64::NAN);
                }
            }
            feature_uncertainty(&mut features, &r.label, &h, budget, &u_cal, u_um);
            unknown_where_aliased(
                &mut features,
                &r.label,
                &background_aliased(a, &r.label),
                u_um,
            );
            unknown_where_bounded(&mut features, &r.label, &h, &bounded, &feet, u_um);
            for f in features
                .iter_mut()
                .filter(|f| blurred_rims.contains(&f.label))
            {
                f.contact_angle_u_deg = None;
            }
        }
        Ok((features, h, r.ambiguous, u))
    }

    /// Every feature's foot ([`crate::reconstruct::feet`]), none for one solved from
    /// its contact line or a droplet's mixed rim ([`FOOT_RISE`]), and a warning naming
    /// those too small to read; with the
    /// image's θ noise the feet read, which the uncertainty stage reads too.
    fn feet_stage(
        &self,
        a: &AngleInput,
        r: &HeightResult,
        warnings: &mut Vec<String>,
    ) -> (Vec<crate::reconstruct::feet::Foot>, Grid<f64>) {
        // The feet read slopes ring by ring: what moves one ring against the next is
        // the curve's local error (the band where the file does not record it).
        let u_cal = |t: f64| {
            a.calibration_u.as_ref().map_or(0.0, |c| {
                c.residuals
                    .local_deg(t)
                    .unwrap_or_else(|| c.residuals.u_theta_deg(t))
            })
        };
        let (theta, dead_deg) = (&a.theta_deg, a.dead_zone_deg());
        let mut t = Instant::now();
        let shape = a.noise_shape();
        let noise = crate::reconstruct::uncertainty::theta_noise_deg(
            theta,
            &r.label,
            dead_deg,
            shape.variance_factor,
        );
        // The feet average slopes over rings and sectors of neighbouring pixels, whose
        // mean's variance the noise's correlation along them multiplies by τ.
        let tau = shape.path_factor;
        let scaled;
        let ring_noise = if tau > 1.0 {
            scaled = noise.map_par(|v| v * tau.sqrt());
            &scaled
        } else {
            &noise
        };
        let mut feet = crate::reconstruct::feet::feet(
            theta,
            &r.height_um,
            &r.label,
            dead_deg,
            ring_noise,
            &u_cal,
        );
        crate::reconstruct::lap(&mut t, "feet");
        // A feature solved from its contact line has no swallowed foot (the two stages
        // judge a rim's steepness from different pixels; the line's fit decides), nor
        // has a droplet's mixed rim (its steepest slope is at the line). A mixed rim
        // whose slope still rises well inside the line is a smooth foot's, read as a
        // line (a small Gaussian whose rim lies inside 2.5σ): its heights are solved
        // from its pixels as they are, and the foot the feet read stays.
        let line_has_no_foot = |f: &&FeatureSummary| {
            f.contact_line.as_ref().is_some_and(|l| {
                l.rim == crate::solver::contact::Rim::Sharp
                    || f.max_inclination_deg <= FOOT_RISE * l.contact_angle_range_deg[1]
            })
        };
        for f in r.features.iter().filter(line_has_no_foot) {
            if let Some(foot) = feet.get_mut(f.label) {
                *foot = crate::reconstruct::feet::Foot::default();
            }
        }
        let specks: Vec<String> = r
            .features
            .iter()
            .filter(|f| feet.get(f.label).is_some_and(|ft| ft.u_um.is_nan()))
            .map(|f| f.label.to_string())
            .collect();
        if !specks.is_empty() && self.uncertainty && a.calibration_u.is_some() {
            let listed = if specks.len() > 10 {
                format!("{}, …", specks[..10].join(", "))
            } else {
                specks.join(", ")
            };
            warnings.push(format!(
                "{} feature(s) ({listed}) too small to read the foot the dead zone hides (under 3 pixels a ring inside the rim: a speck of noise over the threshold, or a piece of another feature's foot): their U is unknown (NaN); a finer pixel or less noise reads them",
                specks.len()
            ));
        }
        let unrecorded = a
            .calibration_u
            .as_ref()
            .is_some_and(|c| c.residuals.local.len() < crate::calib::fitfile::LOCAL_SAMPLES);
        if unrecorded && self.uncertainty && feet.iter().any(|f| f.u_um > 0.0) {
            warnings.push("the calibration file records no in-fit residuals (residuals.local, which newer gonio-calibrate writes): the feet are read with the calibration's band instead, safe but with a U wider than the sweep shows; fit the sweep again (`gonio-calibrate fit --sweep SWEEP.csv -o fit.json`) to record them".into());
        }
        (feet, noise)
    }

    /// Heights of every feature, with over-range pixels solved at the top of the range;
    /// a frame with no level reference gets an error that says what was seen.
    fn solve_heights(
        &self,
        a: &AngleInput,
        theta_deg: &Grid<f64>,
        solver: &dyn crate::solver::HeightSolver,
    ) -> Result<HeightResult, ReconstructError> {
        self.solve_pinned(a, theta_deg, solver, &self.references)
    }

    /// [`Self::solve_heights`] with these pins in place of the references.
    fn solve_pinned(
        &self,
        a: &AngleInput,
        theta_deg: &Grid<f64>,
        solver: &dyn crate::solver::HeightSolver,
        pins: &[Pin],
    ) -> Result<HeightResult, ReconstructError> {
        let nx = a.theta_deg.nx();
        let dents = self.dents.clone();
        let base = self.polarity;
        let polarity = move |_: usize, pix: &[usize]| {
            if dents.iter().any(|d| pix.contains(&(d[1] * nx + d[0]))) {
                if base == Polarity::Dent {
                    Polarity::Bump
                } else {
                    Polarity::Dent
                }
            } else {
                base
            }
        };
        let theta = match &a.over_range {
            Some((m, top)) if m.iter().any(|b| *b) => {
                let mut g = theta_deg.clone();
                for (t, o) in g.data_mut().iter_mut().zip(m) {
                    if *o {
                        *t = *top;
                    }
                }
                std::borrow::Cow::Owned(g)
            }
            _ => std::borrow::Cow::Borrowed(theta_deg),
        };
        heights(
            &theta,
            &HeightParams {
                flat_theta_deg: a.flat_deg,
                dead_zone_theta_deg: a.dead_zone_deg(),
                solver,
                polarity: &polarity,
                margin_px: 2,
                pins,
                contact_line: self.contact_line,
            },
        )
        .map_err(|e| match e {
            HeightError::NoBackground { .. } => ReconstructError::Usage(no_level_message(a)),
            e => e.into(),
        })
    }

    /// The expanded uncertainty of the heights (images, when asked): the two perturbed
    /// solves of [`crate::reconstruct::uncertainty`] and the feet of the features.
    /// Where the image is blurred ([`crate::reconstruct::blur`]): the features whose
    /// heights start at a contact line or a steep rim, which the blur moves outward
    /// by more than a second blur shows, marked in `bounded` (no U) and named in a
    /// warning; their labels.
    fn blurred_rims(
        &self,
        a: &AngleInput,
        r: &HeightResult,
        bounded: &mut Vec<bool>,
        warnings: &mut Vec<String>,
    ) -> Vec<usize> {
        let Some(b) = a.blur.filter(|b| b.significant) else {
            return Vec::new();
        };
        let steep_deg = crate::reconstruct::contact::steep_rim_deg(a.dead_zone_deg());
        let rims: Vec<usize> = r
            .features
            .iter()
            .filter(|f| f.contact_line.is_some() || f.contact_angle_deg >= steep_deg)
            .map(|f| f.label)
            .collect();
        if rims.is_empty() {
            return rims;
        }
        warnings.push(format!(
            "feature(s) {}: their contact lines or rims (α ≥ {steep_deg:.2}° at the edge) read outward by about 2σ of the lens's blur ({:.1} µm), so their heights and contact angles are biased and have no U",
            rims.iter().map(|l| l.to_string()).collect::<Vec<_>>().join(", "),
            2.0 * b.sigma_px * a.theta_deg.pixel_um()
        ));
        bounded.resize(r.label.len(), false);
        for (m, &l) in bounded.iter_mut().zip(&r.label) {
            *m |= l > 0 && rims.contains(&(l as usize));
        }
        rims
    }

    /// The heights of the image blurred once more by the blur read from it, where
    /// that blur is significant (the same job, without its uncertainty).
    fn reblurred_heights(&self, a: &AngleInput) -> Result<Option<Grid<f64>>, ReconstructError> {
        let Some(source) = a.reblurred.clone() else {
            return Ok(None);
        };
        let job = ReconstructJob {
            source,
            pixel_um: Some(a.theta_deg.pixel_um()),
            uncertainty: false,
            solver_progress: None,
            ..self.clone()
        };
        Ok(job.run_pipeline(false)?.height_um)
    }

    fn uncertainty_stage(
        &self,
        a: &AngleInput,
        solver: &dyn crate::solver::HeightSolver,
        r: &HeightResult,
        feet: &[crate::reconstruct::feet::Foot],
        noise_deg: Grid<f64>,
    ) -> Result<Option<(Grid<f64>, UncertaintyBudget)>, ReconstructError> {
        use crate::reconstruct::uncertainty as unc;
        let Some(cal) = a.calibration_u.as_ref().filter(|_| self.uncertainty) else {
            return Ok(None);
        };
        let t = Instant::now();
        let p = UncertaintyParams {
            calibration_u_theta_deg: cal.theta_u_deg,
            dead_zone_theta_deg: cal.dead_zone_theta_deg,
            pixel_u_rel: 0.0,
            noise_shape: a.noise_shape(),
        };
        // The feet's noise map: read with the same dead zone (the calibration's).
        let pert = unc::perturbations(
            &a.theta_deg,
            &r.label,
            &p,
            &|t| cal.residuals.u_theta_deg(t),
            noise_deg,
        );
        let h_rand = self.solve_heights(a, &pert.random_theta_deg, solver)?;
        let h_sys = self.solve_heights(a, &pert.systematic_theta_deg, solver)?;
        // The solve's own truncation error, bounded: the same angles through the
        // defect correction of fmm2 (on noisy angles it also moves with the noise).
        let reference = if solver.name() == "fmm2dc1" {
            "fmm2dc2"
        } else {
            "fmm2dc1"
        };
        let reference = crate::solver::by_name(reference)
            .ok_or_else(|| crate::solver::UnknownSolver(reference.into()))?;
        let h_ref = self.solve_heights(a, &a.theta_deg, reference.as_ref())?;
        let own_u: Vec<f64> = feet.iter().map(|f| f.u_um).collect();
        let foot = Stacks::of(&r.features, feet.len()).foot_u_um(&own_u);
        let mut u = unc::expanded_um(
            &r.height_um,
            &h_rand.height_um,
            &h_sys.height_um,
            &h_ref.height_um,
            &r.label,
            &foot,
            p.pixel_u_rel,
        );
        self.frame_cut_u(a, solver, r, &mut u)?;
        let mut noise: Vec<f64> = pert
            .noise_deg
            .data()
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        noise.sort_by(f64::total_cmp);
        crate::reconstruct::lap(&mut { t }, "uncertainty");
        let budget = UncertaintyBudget {
            k: unc::K,
            theta_noise_median_deg: noise.get(noise.len() / 2).copied().unwrap_or(0.0),
            calibration_u_theta_deg: p.calibration_u_theta_deg,
            dead_zone_theta_deg: p.dead_zone_theta_deg,
            pixel_u_rel: p.pixel_u_rel,
            noise_shape: p.noise_shape,
            blur: a.blur,
        };
        Ok(Some((u, budget)))
    }

    /// Where a feature runs out of the frame its solve can only start inside it: the
    /// heights are the least over paths within the frame, an upper bound (of the
    /// magnitude) where the true path comes from beyond the edge. The same solve with
    /// the feature's edge pixels pinned at the level is the lower bound; U grows by
    /// the range between the two, so the truth stays inside (features standing on
    /// the level background; the others' edges are left as they are).
    fn frame_cut_u(
        &self,
        a: &AngleInput,
        solver: &dyn crate::solver::HeightSolver,
        r: &HeightResult,
        u_um: &mut Grid<f64>,
    ) -> Result<(), ReconstructError> {
        let (nx, ny) = (r.height_um.nx(), r.height_um.ny());
        let n_labels = r.features.iter().map(|f| f.label + 1).max().unwrap_or(0);
        let mut cut = vec![false; n_labels];
        for f in r.features.iter() {
            cut[f.label] = f.touches_frame && f.stands_on.is_none();
        }
        let mut pins = self.references.clone();
        let mut seen: std::collections::HashSet<(usize, usize)> =
            pins.iter().map(|p| (p.x, p.y)).collect();
        let border = (0..nx)
            .flat_map(|x| [(x, 0), (x, ny - 1)])
            .chain((0..ny).flat_map(|y| [(0, y), (nx - 1, y)]));
        for (x, y) in border {
            let l = r.label[y * nx + x] as usize;
            if cut.get(l).copied().unwrap_or(false) && seen.insert((x, y)) {
                pins.push(Pin {
                    x,
                    y,
                    height_um: 0.0,
                });
            }
        }
        if pins.len() == self.references.len() {
            return Ok(());
        }
        let Ok(lo) = self.solve_pinned(a, &a.theta_deg, solver, &pins) else {
            // No lower bound to be had (a pin the cut makes unreachable): unknown.
            for (u, &l) in u_um.data_mut().iter_mut().zip(&r.label) {
                if cut.get(l as usize).copied().unwrap_or(false) {
                    *u = f64::NAN;
                }
            }
            return Ok(());
        };
        for (k, u) in u_um.data_mut().iter_mut().enumerate() {
            let range = (r.height_um.data()[k] - lo.height_um.data()[k]).abs();
            if r.label[k] > 0 && range.is_nan() {
                *u = f64::NAN;
            } else if r.label[k] > 0 && range > 0.0 {
                *u += range;
            }
        }
        Ok(())
    }

    /// Refuses a `--reference` outside the frame or with a height that is not finite.
    fn check_references(&self, theta: &Grid<f64>) -> Result<(), ReconstructError> {
        let (nx, ny) = (theta.nx(), theta.ny());
        for r in &self.references {
            let at = format!("--reference {},{},{}", r.x, r.y, r.height_um);
            if r.x >= nx || r.y >= ny || !r.height_um.is_finite() {
                return Err(ReconstructError::Usage(format!(
                    "{at}: outside the {nx}×{ny} frame, or not a finite height"
                )));
            }
        }
        Ok(())
    }
}

/// What the height stage gives: feature summaries, the height map (µm), the frame
/// indices of the pixels one image cannot decide, and the expanded uncertainty of the
/// heights (µm) with its budget.
type HeightStage = (
    Vec<FeatureSummary>,
    Grid<f64>,
    Vec<usize>,
    Option<(Grid<f64>, UncertaintyBudget)>,
);

/// Expanded uncertainties (k = 2) of the field's ISO 25178-2 Sa and Sq, µm: the mean
/// and the RMS of the heights' U (the errors are mostly systematic, so they do not
/// average out; levelling removes at most a plane of them).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct IsoU {
    /// U of Sa, µm.
    pub sa_u_um: f64,
    /// U of Sq, µm.
    pub sq_u_um: f64,
}

impl IsoU {
    fn of(u: &Grid<f64>) -> Self {
        let v: Vec<f64> = u.data().iter().copied().filter(|x| x.is_finite()).collect();
        let n = v.len().max(1) as f64;
        Self {
            sa_u_um: v.iter().sum::<f64>() / n,
            sq_u_um: (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        }
    }
}

/// The largest finite value of a field (0 when none).
fn max_finite(g: &Grid<f64>) -> f64 {
    g.data()
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |a, &b| a.max(b))
}

impl ReconstructError {
    /// The process exit code: 2 for bad input or usage (the user must change
    /// something), 1 for a failure while running (writing the outputs, the solver).
    pub fn exit_code(&self) -> u8 {
        match self {
            ReconstructError::Output(OutDirError::Foreign { .. }) => 2,
            ReconstructError::Output(_) | ReconstructError::Height(HeightError::Solver(_)) => 1,
            _ => 2,
        }
    }
}
