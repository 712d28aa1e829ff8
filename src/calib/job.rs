//! The `gonio-calibrate` jobs: a sweep on a real or simulated stage followed by the
//! fit, and the offline fits from a recorded sweep or a frames folder. Each writes
//! `fit.json`, `residuals.csv` and `fit.svg` next to its output.

use crate::calib::fit::{FitContext, FitError, FitOutcome, fit_sweep};
use crate::calib::framehue::{HueRoi, frame_hue};
use crate::calib::plot::plot_fit;
pub use crate::calib::rig::{PortChoice, StageBackend};
use crate::calib::rig::{Sim, StageSetup};
use crate::calib::source::{
    CaptureError, CommandCamera, FrameSource, SimCamera, load_frame, read_manifest,
};
use crate::calib::sweep::{SweepError, SweepPlan, UnusableFrame, check_plan, run_sweep};
use crate::calib::sweepfile::{Pass, SweepFile, SweepFileError, SweepRow};
use crate::optics::camera::CameraConfig;
use crate::optics::system::SystemDefinition;
use crate::stage::StageConfig;
use crate::stage::oneshot::driver::DriverStats;
use crate::stage::oneshot::server::LinkStats;
use crate::stage::thorlabs_apt::ScaleChoice;
use crate::stage::tilt::CancelFlag;
use crate::stage::{StageError, TiltStage};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Why a calibration job failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JobError {
    /// The sweep failed.
    #[error(transparent)]
    Sweep(#[from] SweepError),
    /// The fit failed.
    #[error("{path}: {source}")]
    Fit {
        /// Input.
        path: String,
        /// Cause.
        source: FitError,
    },
    /// A file problem.
    #[error(transparent)]
    File(#[from] SweepFileError),
    /// A frame problem.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// Output could not be written.
    #[error("cannot write {path}: {msg}")]
    Output {
        /// File.
        path: String,
        /// Cause.
        msg: String,
    },
    /// A bad option.
    #[error("{0}")]
    Usage(String),
    /// Levelling failed.
    #[error(transparent)]
    Level(Box<crate::calib::level::LevelError>),
    /// The axis is not known to be homed and `--home` was not given.
    #[error(
        "axis {axis} of {stage} {state}: its position is not known, so nothing was moved; pass --home to let gonio-calibrate drive it to its reference switch first (make sure the part and cables are clear)"
    )]
    NotHomed {
        /// Axis.
        axis: u8,
        /// Who the stage is (backend, model, serial).
        stage: String,
        /// "is not homed" or "cannot tell whether it is homed".
        state: &'static str,
    },
    /// No stage answered in any protocol.
    #[error(
        "no stage on {path} answered in the oneshot, zaber, newport-smc100 or thorlabs-apt protocol (identification only, nothing moved): check --port, --baud and the power, or name the protocol with --stage"
    )]
    NoStage {
        /// Port.
        path: String,
    },
    /// The stage's port could not be opened.
    #[error(
        "cannot open {path}: {source}: check --port, the cable and permissions (dialout group)"
    )]
    Open {
        /// Port.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
}

impl From<crate::calib::level::LevelError> for JobError {
    fn from(e: crate::calib::level::LevelError) -> Self {
        JobError::Level(Box::new(e))
    }
}

impl JobError {
    /// Exit code: 130 for an interruption; 2 for usage and bad input (options, plan,
    /// files, a resume that does not match); 1 for a runtime failure (stage, camera,
    /// unusable frames, output).
    pub fn exit_code(&self) -> u8 {
        match self {
            JobError::Sweep(
                SweepError::Interrupted { .. } | SweepError::Stage(StageError::Interrupted { .. }),
            ) => 130,
            JobError::Level(e) => e.exit_code(),
            JobError::Usage(_)
            | JobError::File(_)
            | JobError::Fit { .. }
            | JobError::NotHomed { .. } => 2,
            JobError::Sweep(
                SweepError::Plan(_)
                | SweepError::ResumeMismatch { .. }
                | SweepError::Exists(_)
                | SweepError::TooCoarse { .. }
                | SweepError::Travel { .. }
                | SweepError::File(_),
            ) => 2,
            JobError::Capture(
                CaptureError::Manifest { .. } | CaptureError::Image(_) | CaptureError::Size { .. },
            ) => 2,
            _ => 1,
        }
    }
}

/// Which camera.
#[derive(Debug, Clone)]
pub enum CameraChoice {
    /// The simulated camera.
    Sim {
        /// Frame width.
        width: usize,
        /// Frame height.
        height: usize,
        /// Settings.
        config: CameraConfig,
    },
    /// An external command.
    Command {
        /// Template with `{angle}` and `{path}`.
        template: String,
        /// Timeout.
        timeout: Duration,
        /// Frames are sRGB-encoded.
        srgb: bool,
    },
}

/// A validated sweep request.
#[derive(Debug, Clone)]
pub struct SweepJob {
    /// Stage.
    pub port: PortChoice,
    /// Camera.
    pub camera: CameraChoice,
    /// Plan.
    pub plan: SweepPlan,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Continue an existing sweep.
    pub resume: bool,
    /// Pixel selection.
    pub roi: HueRoi,
    /// Optical system.
    pub system: SystemDefinition,
    /// Seed of the simulation.
    pub seed: u64,
    /// Driver settings (the reply timeout and backlash overshoot apply to every backend).
    pub stage: StageConfig,
    /// Which protocol the stage speaks.
    pub backend: StageBackend,
    /// Home the sweep's axis first (`--home`). Without it, an axis the stage reports
    /// not homed, or whose state it cannot tell, is refused before anything moves; an
    /// axis already homed is swept as it is. A simulated stage is always homed.
    pub home: bool,
    /// The Thorlabs APT stage's scale (`--stage-model`, `--counts-per-deg`,
    /// `--travel-deg`); the default leaves it to the controller.
    pub apt_scale: ScaleChoice,
}

/// What a sweep job did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SweepReport {
    /// Frames measured in this run.
    pub measured: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Fit residual RMS, θ degrees.
    pub residual_rms_deg: f64,
    /// Fit residual max, θ degrees.
    pub residual_max_deg: f64,
    /// Held-out (cross-validated) residual RMS, θ degrees.
    pub heldout_rms_deg: f64,
    /// Held-out residual max, θ degrees.
    pub heldout_max_deg: f64,
    /// Valid θ range, degrees.
    pub valid_theta_deg: [f64; 2],
    /// Dead zone, θ degrees.
    pub dead_zone_theta_deg: f64,
    /// Driver counters.
    pub driver: DriverStats,
    /// Simulated link counters.
    pub link: Option<LinkStats>,
    /// Frames of this run that gave no hue (recorded; measured again on resume).
    pub unusable: Vec<UnusableFrame>,
}

pub use crate::io::outdir::record_date;

fn sha256_hex(path: &Path) -> Result<String, JobError> {
    let bytes = std::fs::read(path).map_err(|e| JobError::Output {
        path: path.display().to_string(),
        msg: e.to_string(),
    })?;
    Ok(Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

fn write_outputs(out: &FitOutcome, fit_path: &Path) -> Result<Vec<PathBuf>, JobError> {
    let err = |p: &Path, e: String| JobError::Output {
        path: p.display().to_string(),
        msg: e,
    };
    // Each file whole or not at all: a full disk or a kill leaves the old one.
    let commit = |p: &Path, bytes: &[u8]| {
        crate::io::outdir::commit_bytes(p, bytes).map_err(|e| match e {
            crate::io::outdir::OutDirError::Write { msg, .. } => err(p, msg),
            e => err(p, e.to_string()),
        })
    };
    if let Some(parent) = fit_path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| err(parent, format!("cannot create the folder: {e}")))?;
    }
    commit(
        fit_path,
        (serde_json::to_string_pretty(&out.fit).unwrap_or_default() + "\n").as_bytes(),
    )?;
    let dir = fit_path.parent().unwrap_or(Path::new("."));
    let res = dir.join("residuals.csv");
    let mut w = csv::Writer::from_writer(Vec::new());
    let csv_err = |e: csv::Error| err(&res, e.to_string());
    w.write_record([
        "theta_deg",
        "u_deg",
        "residual_deg",
        "heldout_residual_deg",
        "sigma_theta_deg",
        "live",
        "heldout_wide_residual_deg",
    ])
    .map_err(csv_err)?;
    for s in &out.samples {
        w.write_record([
            format!("{:.6}", s.theta_deg),
            format!("{:.6}", s.u_deg),
            format!("{:.6e}", s.residual_deg),
            format!("{:.6e}", s.heldout_deg),
            format!("{:.6e}", s.sigma_theta_deg),
            s.live.to_string(),
            format!("{:.6e}", s.heldout_wide_deg),
        ])
        .map_err(csv_err)?;
    }
    let text = w.into_inner().map_err(|e| err(&res, e.to_string()))?;
    commit(&res, &text)?;
    let svg = dir.join("fit.svg");
    crate::io::outdir::commit_file(&svg, |t| plot_fit(t, &out.fit, &out.samples))
        .map_err(|e| err(&svg, e.to_string()))?;
    Ok(vec![fit_path.to_path_buf(), res, svg])
}

/// Fits a recorded sweep file in memory (what `gonio-calibrate fit` writes).
pub fn fit_sweep_path(sweep: &Path) -> Result<FitOutcome, JobError> {
    let file = SweepFile::read(sweep, false)?;
    let system = match file.meta.get("system") {
        Some(s) => serde_json::from_str::<SystemDefinition>(s).map_err(|e| {
            JobError::Usage(format!(
                "{}: the `system` header is not a valid system definition: {e}",
                sweep.display()
            ))
        })?,
        None => SystemDefinition::default(),
    };
    let json = |k: &str| {
        file.meta
            .get(k)
            .and_then(|s| serde_json::from_str(s).ok())
            .unwrap_or(serde_json::Value::Null)
    };
    let ctx = FitContext {
        system,
        camera: json("camera"),
        stage: json("stage"),
        date: file.meta.get("date").cloned().unwrap_or_else(record_date),
        sweep_sha256: sha256_hex(sweep)?,
        smoothing: Default::default(),
    };
    fit_sweep(&file.rows, &ctx).map_err(|source| JobError::Fit {
        path: sweep.display().to_string(),
        source,
    })
}

/// Fits a recorded sweep file into `fit_path` (with `residuals.csv` and `fit.svg`).
pub fn fit_sweep_file(
    sweep: &Path,
    fit_path: &Path,
) -> Result<(FitOutcome, Vec<PathBuf>), JobError> {
    let out = fit_sweep_path(sweep)?;
    let files = write_outputs(&out, fit_path)?;
    Ok((out, files))
}

/// Fits a frames folder (`frames.csv` + images) into `fit_path`.
pub fn fit_frames_dir(
    dir: &Path,
    fit_path: &Path,
    roi: &HueRoi,
    srgb: bool,
    system: &SystemDefinition,
) -> Result<(FitOutcome, Vec<PathBuf>), JobError> {
    let entries = read_manifest(dir)?;
    let mut size = None;
    let mut index_of: BTreeMap<i64, usize> = BTreeMap::new();
    let mut repeats: BTreeMap<usize, u32> = BTreeMap::new();
    let mut rows = Vec::new();
    for e in &entries {
        let frame = load_frame(&e.file, srgb, &mut size)?;
        let key = (e.angle_deg * 1e9).round() as i64;
        let n = index_of.len();
        let index = *index_of.entry(key).or_insert(n);
        let rep = repeats.entry(index).or_insert(0);
        rows.push(SweepRow::new(
            index,
            Pass::Up,
            *rep,
            e.angle_deg,
            e.angle_deg,
            &frame_hue(&frame, roi),
        ));
        *rep += 1;
    }
    let ctx = FitContext {
        system: system.clone(),
        camera: serde_json::json!({"kind": "frames", "dir": dir.display().to_string(), "srgb": srgb}),
        stage: serde_json::Value::Null,
        date: record_date(),
        sweep_sha256: sha256_hex(&dir.join("frames.csv"))?,
        smoothing: Default::default(),
    };
    let out = fit_sweep(&rows, &ctx).map_err(|source| JobError::Fit {
        path: dir.join("frames.csv").display().to_string(),
        source,
    })?;
    let files = write_outputs(&out, fit_path)?;
    Ok((out, files))
}

impl SweepJob {
    /// The stage part of the job.
    pub fn setup(&self) -> StageSetup {
        StageSetup {
            port: self.port.clone(),
            backend: self.backend,
            stage: self.stage.clone(),
            apt_scale: self.apt_scale.clone(),
            seed: self.seed,
        }
    }

    /// Runs the sweep (resuming if asked) and fits it. Raising `stop` (Ctrl-C) stops
    /// the stage at once, even mid-move, and ends the run with
    /// [`SweepError::Interrupted`] (exit 130; everything recorded is kept).
    pub fn run(
        &self,
        stop: &CancelFlag,
        progress: impl FnMut(usize, usize, &SweepRow, Option<&UnusableFrame>),
    ) -> Result<SweepReport, JobError> {
        check_plan(&self.plan, &self.system)?;
        let setup = self.setup();
        setup.validate()?;
        std::fs::create_dir_all(&self.out_dir).map_err(|e| JobError::Output {
            path: self.out_dir.display().to_string(),
            msg: e.to_string(),
        })?;
        let sim = setup.start_sim(1)?;
        let mut stage = setup.connect(sim.as_ref())?;
        stage.set_cancel(stop.clone());
        self.check_travel(stage.as_ref())?;
        setup.ensure_homed(stage.as_mut(), self.plan.axis, self.home)?;
        let mut camera = self.camera(sim.as_ref())?;
        let mut meta = BTreeMap::new();
        meta.insert(
            "stage".into(),
            serde_json::to_string(&stage.metadata()).unwrap_or_default(),
        );
        meta.insert(
            "system".into(),
            serde_json::to_string(&self.system).unwrap_or_default(),
        );
        meta.insert("camera".into(), camera.describe().to_string());
        meta.insert(
            "roi".into(),
            serde_json::to_string(&self.roi).unwrap_or_default(),
        );
        meta.insert("date".into(), record_date());
        let sweep_path = self.out_dir.join("sweep.csv");
        let outcome = run_sweep(
            stage.as_mut(),
            camera.as_mut(),
            &self.plan,
            &self.roi,
            &sweep_path,
            &meta,
            self.resume,
            stop,
            progress,
        )?;
        let (out, mut files) = fit_sweep_file(&sweep_path, &self.out_dir.join("fit.json"))?;
        files.insert(0, sweep_path);
        Ok(SweepReport {
            measured: outcome.measured,
            files,
            residual_rms_deg: out.fit.residuals.rms_deg,
            residual_max_deg: out.fit.residuals.max_abs_deg,
            heldout_rms_deg: out.fit.residuals.heldout_rms_deg.unwrap_or(f64::NAN),
            heldout_max_deg: out.fit.residuals.heldout_max_deg.unwrap_or(f64::NAN),
            valid_theta_deg: [out.fit.valid.theta_min_deg, out.fit.valid.theta_max_deg],
            dead_zone_theta_deg: out.fit.dead_zone.theta_max_deg,
            driver: stage.stats(),
            link: sim.as_ref().and_then(Sim::link_stats),
            unusable: outcome.unusable,
        })
    }

    fn camera(&self, sim: Option<&Sim>) -> Result<Box<dyn FrameSource>, JobError> {
        Ok(match &self.camera {
            CameraChoice::Sim {
                width,
                height,
                config,
            } => {
                let tilt: Box<dyn Fn(f64) -> f64 + Send> = match sim {
                    Some(s) => s.tilt(self.plan.axis),
                    None => Box::new(|commanded| commanded),
                };
                Box::new(SimCamera::new(
                    &self.system,
                    config.clone(),
                    *width,
                    *height,
                    self.seed,
                    tilt,
                ))
            }
            CameraChoice::Command {
                template,
                timeout,
                srgb,
            } => {
                let frames = self.out_dir.join("frames");
                std::fs::create_dir_all(&frames).map_err(|e| JobError::Output {
                    path: frames.display().to_string(),
                    msg: e.to_string(),
                })?;
                Box::new(CommandCamera::new(template, &frames, *timeout, *srgb))
            }
        })
    }

    /// Refuses a plan outside the stage's travel before the first move.
    fn check_travel(&self, stage: &dyn TiltStage) -> Result<(), JobError> {
        let axis = self.plan.axis;
        let Some((lo, hi)) = stage.identity().travel(axis) else {
            return Err(JobError::Usage(format!(
                "--axis {axis}: the stage has {} axes",
                stage.identity().axes
            )));
        };
        if self.plan.from_deg < lo || self.plan.to_deg > hi {
            return Err(JobError::Sweep(SweepError::Travel {
                axis,
                from_deg: self.plan.from_deg,
                to_deg: self.plan.to_deg,
                lo_deg: lo,
                hi_deg: hi,
            }));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_fitted_in_memory_is_the_fit_the_file_job_writes() {
        let sweep = Path::new("calib-data/calibration/sweep.csv");
        let mem = fit_sweep_path(sweep).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (out, files) = fit_sweep_file(sweep, &dir.path().join("fit.json")).unwrap();
        assert_eq!(mem.fit, out.fit);
        assert_eq!(files.len(), 3);
        // The file holds the same curve (to JSON's decimal rounding).
        let back = crate::calib::fitfile::FitFile::load(&files[0]).unwrap();
        assert_eq!(back.curve.u_deg.len(), mem.fit.curve.u_deg.len());
        for (a, b) in back.curve.u_deg.iter().zip(&mem.fit.curve.u_deg) {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{a} vs {b}");
        }
        let e = fit_sweep_path(&dir.path().join("missing.csv")).unwrap_err();
        assert!(e.to_string().contains("missing.csv"), "{e}");
    }
}
