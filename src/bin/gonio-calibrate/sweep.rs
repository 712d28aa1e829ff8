//! The sweep (the default command) and `fit`: their options and how they report.

use crate::args::{PortArgs, SimArgs, load_system, parse_frame, roi, stage_setup, usage};
use clap::Args;
use oneshot_brdf::calib::job::{CameraChoice, JobError, SweepJob, fit_frames_dir, fit_sweep_file};
use oneshot_brdf::calib::sweep::SweepPlan;
use oneshot_brdf::optics::camera::CameraConfig;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

#[derive(Args, Debug)]
pub(crate) struct SweepArgs {
    #[command(flatten)]
    pub(crate) port: PortArgs,
    #[command(flatten)]
    pub(crate) sim: SimArgs,
    /// First tilt α, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) from: f64,
    /// Last tilt α, degrees.
    #[arg(long, default_value_t = 3.0)]
    pub(crate) to: f64,
    /// Tilt step, degrees.
    #[arg(long, default_value_t = 0.01)]
    pub(crate) step: f64,
    /// Frames per angle.
    #[arg(long, default_value_t = 1)]
    pub(crate) repeats: u32,
    /// Measure a return pass too (hysteresis).
    #[arg(long)]
    pub(crate) return_sweep: bool,
    /// Stage axis (1: tilt about x, 2: about y).
    #[arg(long, default_value_t = 1)]
    pub(crate) axis: u8,
    /// Stale frames discarded after each move.
    #[arg(long, default_value_t = 0)]
    pub(crate) discard: u32,
    /// External capture command; `{angle}` and `{path}` are substituted.
    #[arg(long, value_name = "TEMPLATE")]
    pub(crate) camera_cmd: Option<String>,
    /// Timeout of the capture command, seconds.
    #[arg(long, default_value_t = 30.0)]
    pub(crate) camera_timeout_s: f64,
    /// Frames are sRGB-encoded (decode before the hue).
    #[arg(long)]
    pub(crate) srgb: bool,
    /// Central fraction of the frame used for the hue.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) roi: f64,
    /// System definition (JSON); the paper's system when omitted.
    #[arg(long, value_name = "FILE")]
    pub(crate) system: Option<PathBuf>,
    /// Output folder (sweep.csv, fit.json, residuals.csv, fit.svg).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub(crate) out: Option<PathBuf>,
    /// Continue the sweep in DIR/sweep.csv.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Args, Debug)]
pub(crate) struct FitArgs {
    /// A recorded sweep.csv.
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with = "frames",
        required_unless_present = "frames"
    )]
    pub(crate) sweep: Option<PathBuf>,
    /// A frames folder with frames.csv (angle_deg,file).
    #[arg(long, value_name = "DIR")]
    pub(crate) frames: Option<PathBuf>,
    /// Frames are sRGB-encoded.
    #[arg(long)]
    pub(crate) srgb: bool,
    /// Central fraction of the frame used for the hue.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) roi: f64,
    /// System definition for a frames folder.
    #[arg(long, value_name = "FILE")]
    pub(crate) system: Option<PathBuf>,
    /// Output fit file.
    #[arg(short = 'o', long = "out", value_name = "FILE")]
    pub(crate) out: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn run_fit(a: &FitArgs) -> Result<(), JobError> {
    let (out, files) = match (&a.sweep, &a.frames) {
        (Some(s), _) => fit_sweep_file(s, &a.out)?,
        (None, Some(d)) => {
            fit_frames_dir(d, &a.out, &roi(a.roi)?, a.srgb, &load_system(&a.system)?)?
        }
        _ => return Err(usage("give --sweep FILE or --frames DIR")),
    };
    let r = &out.fit.residuals;
    if a.json {
        println!(
            "{}",
            serde_json::json!({"files": files, "residuals": r, "valid": out.fit.valid, "dead_zone": out.fit.dead_zone})
        );
    } else {
        println!(
            "fit: {} samples, smoothing: {}; held-out residual RMS {:.5}° max {:.5}° (θ, 5-fold cross-validation); valid θ {:.4}°..{:.4}°, dead zone θ < {:.4}°",
            r.n,
            out.fit.curve.smoothing_label(),
            r.heldout_rms_deg.unwrap_or(f64::NAN),
            r.heldout_max_deg.unwrap_or(f64::NAN),
            out.fit.valid.theta_min_deg,
            out.fit.valid.theta_max_deg,
            out.fit.dead_zone.theta_max_deg
        );
        for f in files {
            println!("  wrote {}", f.display());
        }
    }
    Ok(())
}

pub(crate) fn run_sweep(a: &SweepArgs, stop: &Arc<AtomicBool>) -> Result<(), JobError> {
    let out = a
        .out
        .clone()
        .ok_or_else(|| usage("give the output folder with -o DIR"))?;
    let system = load_system(&a.system)?;
    let setup = stage_setup(&a.port, &a.sim)?;
    let camera = match &a.camera_cmd {
        Some(t) => CameraChoice::Command {
            template: t.clone(),
            timeout: Duration::from_secs_f64(a.camera_timeout_s.max(0.1)),
            srgb: a.srgb,
        },
        None => {
            let (width, height) = parse_frame(&a.sim.sim_frame)?;
            if !a.port.simulate && !a.port.sim_camera {
                return Err(usage(
                    "a real --port needs a camera: give --camera-cmd TEMPLATE (or --sim-camera to sweep the real stage with the simulated camera)",
                ));
            }
            CameraChoice::Sim {
                width,
                height,
                config: CameraConfig {
                    srgb: a.srgb,
                    ..Default::default()
                },
            }
        }
    };
    let job = SweepJob {
        port: setup.port,
        camera,
        plan: SweepPlan {
            from_deg: a.from,
            to_deg: a.to,
            step_deg: a.step,
            repeats: a.repeats,
            return_pass: a.return_sweep,
            axis: a.axis,
            discard: a.discard,
        },
        out_dir: out,
        resume: a.resume,
        roi: roi(a.roi)?,
        system,
        seed: setup.seed,
        stage: setup.stage,
        backend: setup.backend,
        home: a.port.home,
        apt_scale: setup.apt_scale,
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} frames, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let report = job.run(stop, |done, total, row, unusable| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(format!("α {:.3}° hue {:.1}°", row.angle_deg, row.hue_deg));
        if let Some(u) = unusable {
            bar.suspend(|| eprintln!("warning: {} gave no hue: {}", u.name, u.diagnosis));
        }
    });
    bar.finish_and_clear();
    let report = report?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).unwrap_or_default()
        );
    } else {
        println!(
            "measured {} frames; held-out residual RMS {:.5}° max {:.5}° (θ, 5-fold cross-validation); valid θ {:.4}°..{:.4}°, dead zone θ < {:.4}°",
            report.measured,
            report.heldout_rms_deg,
            report.heldout_max_deg,
            report.valid_theta_deg[0],
            report.valid_theta_deg[1],
            report.dead_zone_theta_deg
        );
        let d = &report.driver;
        println!(
            "link: {} requests, {} retries, {} timeouts, {} corrupt lines, {} reconnects",
            d.requests, d.retries, d.timeouts, d.corrupt_lines, d.reconnects
        );
        if !report.unusable.is_empty() {
            let u = &report.unusable;
            println!(
                "{} frames gave no hue (α {}°..{}°), recorded and left out of the fit; a --resume measures them again",
                u.len(),
                u[0].angle_deg,
                u[u.len() - 1].angle_deg
            );
        }
        for f in &report.files {
            println!("  wrote {}", f.display());
        }
    }
    Ok(())
}
