//! `reconstruct`: from one one-shot BRDF image (or an angle field) to the inclination
//! map α = θ/2 and the height map.

use clap::Parser;
use oneshot_brdf::export::{Outputs, SaveOptions};
use oneshot_brdf::optics::system::SystemDefinition;
use oneshot_brdf::reconstruct::height::{Pin, Polarity};
use oneshot_brdf::reconstruct::input::parse_pixel_size_um;
use oneshot_brdf::reconstruct::job::{AngleKind, AngleUnit, ProgressHook, ReconstructJob, Source};
use oneshot_brdf::reconstruct::record::Outcome as Verdict;
use oneshot_brdf::station::batch::{BatchOptions, BatchReport, expand_inputs, run_batch};
use oneshot_brdf::station::limits::Limits;
use oneshot_brdf::station::watch::WatchReport;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Reconstruct the inclination map and the 3D height of a shiny surface from one image.
///
/// The image's hue gives the reflected ray's angle θ through the calibration (fit.json
/// from gonio-calibrate); the inclination is α = θ/2 and the height solves
/// |∇h| = tan α (the paper's Eq. 5) with h = 0 on the level background. Only the slope's
/// magnitude is measured, so a bump and a dent look alike: features are bumps unless
/// --polarity dent or --dent X,Y says otherwise.
///
/// Writes into DIR: height.tiff (float32 µm, NaN invalid), inclination.tiff (float32
/// α degrees), height.gsf (Gwyddion) and height.x3p (OpenGPS, ISO 25178-72) in metres,
/// height.png and inclination.png (colour maps with a colour bar, a scale bar and the
/// features' numbers), profile.csv/.svg (a side profile), surface.ply (mesh, µm),
/// report.html (one self-contained page: maps, rotatable 3D view, profile, feature
/// table, ISO parameters, warnings, verdict, provenance) and summary.json (ISO 25178-2 Sa…Sku of
/// the field and per feature; per feature: peak, volume, footprint, max inclination,
/// edge contact angle; timings). Several images or a folder: one folder each and
/// DIR/summary.csv.
///
/// Examples:
///   reconstruct --calib calib-data/calibration/fit.json calib-data/samples/convex-37um.png -o out/convex
///   reconstruct --calib fit.json --dent 655,427 part.png -o out/part
///   reconstruct --calib fit.json images/ -o out/batch
///   reconstruct --angle-field theta.tiff --angle-unit deg --pixel-size 9.41um -o out/field
///   reconstruct --watch /line/camera --calib fit.json --limits limits.toml -o out/line
///
/// The pixel size comes from --pixel-size, else the image's own tags (PNG pHYs, TIFF
/// resolution), else the calibration's system (with a warning). Results that may be
/// wrong say so: a feature cut by the frame (touches_frame), slopes beyond the
/// calibrated range (peak_is_lower_bound), many invalid pixels, a tilted background,
/// an area one image cannot decide (ambiguous_area_px, ambiguous.png: pin it with
/// --reference X,Y[,H_UM]); summary.json and summary.csv then carry status "warning".
///
/// An output folder belongs to one run: a folder that oneshot-brdf did not write is
/// refused unless --force; files of an earlier run that this one does not rewrite are
/// removed; every file appears whole or not at all. Ctrl-C in a batch finishes the
/// images under way, writes summary.csv of what finished; --resume continues.
///
/// With --limits limits.toml each feature and the image get PASS or FAIL (summary.json,
/// summary.csv, --json, report.html and the screen).
///
/// Exit codes: 0 done (read the warnings; with --limits: every image PASS), 3 an image
/// FAILs its limits (everything was written), 2 bad input or usage (also: a batch with
/// a failed image, which takes precedence over 3), 1 a failure while running (writing
/// outputs), 130 interrupted (also how a --watch stopped by Ctrl-C ends; with
/// --watch-exit-after N it ends with 0, 2 or 3 as a batch does).
#[derive(Parser, Debug)]
#[command(
    name = "reconstruct",
    version,
    about,
    long_about,
    verbatim_doc_comment,
    arg_required_else_help = true,
    allow_negative_numbers = true
)]
struct Args {
    /// RGB image(s) (8/16-bit PNG or TIFF) or folders of them. With more than one image
    /// (or a folder) the batch mode writes OUT/NNNNN-NAME/ per image and
    /// OUT/summary.csv, and continues past bad images (exit code 2 at the end).
    #[arg(
        value_name = "IMAGE",
        required_unless_present_any = ["angle_field", "watch"],
        conflicts_with_all = ["angle_field", "watch"]
    )]
    image: Vec<PathBuf>,
    /// Calibration from gonio-calibrate (needed with IMAGE).
    #[arg(long, value_name = "fit.json", required_unless_present = "angle_field")]
    calib: Option<PathBuf>,
    /// Reconstruct from an angle field instead (float TIFF, CSV grid or .npy; NaN = invalid).
    #[arg(long, value_name = "FILE")]
    angle_field: Option<PathBuf>,
    /// Whether the angle field holds θ (ray angle) or α (inclination).
    #[arg(long, value_enum, default_value = "theta")]
    angle_kind: AngleKind,
    /// Unit of the angle field.
    #[arg(long, value_enum, default_value = "deg")]
    angle_unit: AngleUnit,
    /// Pixel size at the object: 4.7um, 4.7µm, 0.0047mm (a bare number means µm).
    /// Default: the calibration's system (images), the TIFF's recorded size, or 4.7 µm.
    #[arg(long, value_name = "SIZE")]
    pixel_size: Option<String>,
    /// A system definition the calibration must match.
    #[arg(long, value_name = "FILE")]
    system: Option<PathBuf>,
    /// Output folder.
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    out: PathBuf,
    /// Height solver: auto (camera images: fmm2, the θ noise bounds the accuracy; angle
    /// fields: per feature, fmm2dc2 where the field is smooth, fmm2 where it is rough,
    /// kinked, terraced or noisy, at most 1.08× fmm2's error in the benchmark), fmm2dcN (N = 1-10 defect corrections), fmm2, fmm1,
    /// fsm1, msfm1-2, and
    /// the unstable third-order fmm3 and msfm3 (comparison only); dnn, the paper's
    /// network (20 000 Adam iterations, minutes per feature, a progress bar shows the
    /// loss) or dnn:N (N iterations); dnn-c2f or dnn-c2f:N, the same network trained 95 % of
    /// the iterations on a grid about 64 cells across first (several times faster).
    #[arg(long, default_value = oneshot_brdf::solver::DEFAULT_SOLVER)]
    solver: String,
    /// Polarity of every feature.
    #[arg(long, value_enum, default_value = "bump")]
    polarity: PolarityArg,
    /// A pixel X,Y inside a feature whose polarity is the opposite (repeatable).
    #[arg(long, value_name = "X,Y")]
    dent: Vec<String>,
    /// A pixel X,Y known to stand at H_UM µm above the level reference (default 0:
    /// e.g. a crater floor that reaches the substrate), repeatable. Decides what one
    /// image cannot: which way the surface turns where its slope vanishes inside a
    /// feature (summary.json's ambiguous_area_px, ambiguous.png). On a flat pixel it
    /// holds the whole flat patch around it.
    #[arg(long, value_name = "X,Y[,H_UM]")]
    reference: Vec<String>,
    /// Only the inclination map: skip the height solve.
    #[arg(long)]
    inclination_only: bool,
    /// Do not locate contact lines: solve features whose slope jumps at the rim (a
    /// droplet, a weld toe) from their rim pixels like any other, and report the mean
    /// edge α as their contact angle.
    #[arg(long)]
    no_contact_line: bool,
    /// Angle fields: θ at or below which a pixel is flat background, degrees.
    #[arg(long, default_value_t = 1e-6)]
    flat_theta_deg: f64,
    /// The image is sRGB-encoded (decode before reading the hue). A PNG whose sRGB,
    /// gAMA or iCCP chunk disagrees with how it is read is named in the warnings.
    #[arg(long)]
    srgb: bool,
    /// Files to write, comma-separated: height (height.tiff), inclination
    /// (inclination.tiff), png (the colour maps), x3p, gsf, ply (the mesh), profile
    /// (profile.csv/.svg), report (report.html), or all; summary.json is always written. Fewer files, a faster
    /// run: at 2048² the full set takes about as long to write as fmm2 takes to solve.
    #[arg(long, value_name = "LIST", default_value = "all")]
    outputs: String,
    /// Do not write the PLY mesh (same as leaving ply out of --outputs).
    #[arg(long)]
    no_mesh: bool,
    /// Do not write the Gwyddion Simple Field file height.gsf (same as leaving gsf out).
    #[arg(long)]
    no_gsf: bool,
    /// Do not write the OpenGPS X3P file height.x3p (same as leaving x3p out).
    #[arg(long)]
    no_x3p: bool,
    /// Profile line X0,Y0:X1,Y1 in pixels (default: horizontal through the highest peak).
    #[arg(long, value_name = "X0,Y0:X1,Y1")]
    profile: Option<String>,
    /// Refuse inputs that would need more memory than this, MiB.
    #[arg(long, default_value_t = 8192)]
    max_memory_mib: u64,
    /// Skip the expanded uncertainty of the heights (uncertainty.tiff, the ± of the
    /// peaks, volumes, contact angles and Sa/Sq): three fewer solves. Angle fields have
    /// none (no calibration).
    #[arg(long)]
    no_uncertainty: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Write into an output folder that oneshot-brdf did not write (its other files stay).
    #[arg(long)]
    force: bool,
    /// Batch: take the images already finished in OUT (complete summary.json for the
    /// same image) from there instead of redoing them.
    #[arg(long, alias = "skip-existing")]
    resume: bool,
    /// Acceptance limits (TOML: [field], [feature], [[class]]; see
    /// calib-data/limits-example.toml): each feature and the image get PASS or FAIL with
    /// the limits they broke (summary.json, summary.csv, --json, report.html, screen);
    /// exit code 3 when an image fails.
    #[arg(long, value_name = "limits.toml")]
    limits: Option<PathBuf>,
    /// Watch DIR: process each image (.png, .tif, .tiff; not names starting with '.')
    /// once it is complete, i.e. renamed into DIR or its size unchanged for
    /// --watch-stable-ms, into OUT/NAME/, appending its rows to OUT/summary.csv
    /// (synced). A bad image gets an error row; Ctrl-C finishes the images under way
    /// and stops (exit 130); a restart skips the images already done.
    #[arg(long, value_name = "DIR", conflicts_with = "angle_field")]
    watch: Option<PathBuf>,
    /// --watch: how long an image not renamed into DIR must keep its size, ms.
    #[arg(long, value_name = "MS", default_value_t = 1000)]
    watch_stable_ms: u64,
    /// --watch: how often DIR is looked at (its polling interval where no file events
    /// can be had), ms.
    #[arg(long, value_name = "MS", default_value_t = 200)]
    watch_poll_ms: u64,
    /// --watch: stop after N images (a fixed lot; tests).
    #[arg(long, value_name = "N")]
    watch_exit_after: Option<usize>,
    /// --watch: poll DIR even where file events (inotify) can be had.
    #[arg(long)]
    watch_polling: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PolarityArg {
    Bump,
    Dent,
}

fn parse_xy(s: &str) -> Result<[usize; 2], String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("--dent {s:?}: expected X,Y in pixels"))?;
    match (x.trim().parse(), y.trim().parse()) {
        (Ok(x), Ok(y)) => Ok([x, y]),
        _ => Err(format!("--dent {s:?}: expected X,Y in whole pixels")),
    }
}

fn parse_reference(s: &str) -> Result<Pin, String> {
    let bad = || format!("--reference {s:?}: expected X,Y or X,Y,H_UM (pixels, µm)");
    let f: Vec<&str> = s.split(',').map(str::trim).collect();
    if !(2..=3).contains(&f.len()) {
        return Err(bad());
    }
    let (x, y) = (
        f[0].parse().map_err(|_| bad())?,
        f[1].parse().map_err(|_| bad())?,
    );
    let height_um: f64 = match f.get(2) {
        Some(h) => h
            .trim_end_matches("um")
            .trim_end_matches("µm")
            .parse()
            .map_err(|_| bad())?,
        None => 0.0,
    };
    if !height_um.is_finite() {
        return Err(bad());
    }
    Ok(Pin { x, y, height_um })
}

fn parse_line(s: &str) -> Result<[f64; 4], String> {
    let bad = || format!("--profile {s:?}: expected X0,Y0:X1,Y1 in pixels");
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let p = |t: &str| -> Result<(f64, f64), String> {
        let (x, y) = t.split_once(',').ok_or_else(bad)?;
        Ok((
            x.trim().parse().map_err(|_| bad())?,
            y.trim().parse().map_err(|_| bad())?,
        ))
    };
    let ((x0, y0), (x1, y1)) = (p(a)?, p(b)?);
    Ok([x0, y0, x1, y1])
}

#[path = "reconstruct_cli/station.rs"]
mod station;

use station::{print_report, run_watch};

enum Outcome {
    Single(Box<oneshot_brdf::reconstruct::job::ReconstructReport>),
    Batch(BatchReport),
    Watch(WatchReport),
}

/// A failure and its exit code.
struct Failure(String, u8);

impl From<String> for Failure {
    fn from(s: String) -> Self {
        Failure(s, 2)
    }
}

impl From<&str> for Failure {
    fn from(s: &str) -> Self {
        Failure(s.into(), 2)
    }
}

fn run(a: &Args, cancel: &AtomicBool) -> Result<Outcome, Failure> {
    let pixel_um = a
        .pixel_size
        .as_deref()
        .map(parse_pixel_size_um)
        .transpose()
        .map_err(|e| e.to_string())?;
    let system = a
        .system
        .as_deref()
        .map(SystemDefinition::load)
        .transpose()
        .map_err(|e| e.to_string())?;
    let dents = a
        .dent
        .iter()
        .map(|s| parse_xy(s))
        .collect::<Result<Vec<_>, _>>()?;
    if !(a.flat_theta_deg.is_finite() && a.flat_theta_deg >= 0.0) {
        return Err(format!("--flat-theta-deg must be ≥ 0, got {}", a.flat_theta_deg).into());
    }
    let source = match (a.image.first().or(a.watch.as_ref()), &a.angle_field) {
        (Some(img), None) => Source::Image {
            path: img.clone(),
            fit: a.calib.clone().ok_or("IMAGE needs --calib fit.json")?,
            srgb: a.srgb,
        },
        (None, Some(f)) => Source::AngleField {
            path: f.clone(),
            kind: a.angle_kind,
            unit: a.angle_unit,
        },
        _ => return Err("give an IMAGE with --calib, or --angle-field FILE".into()),
    };
    let job = ReconstructJob {
        source,
        pixel_um,
        system,
        solver: oneshot_brdf::solver::SolverSpec::parse(&a.solver).map_err(|e| e.to_string())?,
        polarity: match a.polarity {
            PolarityArg::Bump => Polarity::Bump,
            PolarityArg::Dent => Polarity::Dent,
        },
        dents,
        references: a
            .reference
            .iter()
            .map(|s| parse_reference(s))
            .collect::<Result<Vec<_>, _>>()?,
        inclination_only: a.inclination_only,
        contact_line: !a.no_contact_line,
        flat_theta_deg: a.flat_theta_deg,
        max_memory_mib: a.max_memory_mib,
        uncertainty: !a.no_uncertainty,
        solver_progress: None,
    };
    let limits = a
        .limits
        .as_deref()
        .map(Limits::load)
        .transpose()
        .map_err(|e| e.to_string())?;
    let save = SaveOptions {
        out_dir: a.out.clone(),
        outputs: {
            let mut o = Outputs::parse(&a.outputs).map_err(|e| e.to_string())?;
            o.set(Outputs::PLY, o.contains(Outputs::PLY) && !a.no_mesh);
            o.set(Outputs::GSF, o.contains(Outputs::GSF) && !a.no_gsf);
            o.set(Outputs::X3P, o.contains(Outputs::X3P) && !a.no_x3p);
            o
        },
        profile: a.profile.as_deref().map(parse_line).transpose()?,
        force: a.force,
    };
    if let Some(dir) = &a.watch {
        return run_watch(a, &job, save, limits.as_ref(), dir, cancel);
    }
    if a.image.len() > 1 || a.image.first().is_some_and(|p| p.is_dir()) {
        let images = expand_inputs(&a.image).map_err(|e| e.to_string())?;
        let bar = indicatif::ProgressBar::new(images.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} images, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        let opts = BatchOptions {
            save,
            resume: a.resume,
            cancel: Some(cancel),
            limits: limits.as_ref(),
        };
        let r = run_batch(&job, &images, &opts, |d, _| bar.set_position(d as u64));
        bar.finish_and_clear();
        return r.map(Outcome::Batch).map_err(|e| Failure(e.to_string(), 1));
    }
    let mut job = job;
    let bar = a.solver.starts_with("dnn").then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} iterations, {msg}, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        let b = bar.clone();
        job.solver_progress = Some(ProgressHook(std::sync::Arc::new(move |it, n, loss| {
            b.set_length(n as u64);
            b.set_position(it as u64);
            b.set_message(format!("loss {loss:.3e}"));
        })));
        bar
    });
    let r = oneshot_brdf::station::inspect(&job, &save, limits.as_ref())
        .map(|r| Outcome::Single(Box::new(r)))
        .map_err(|e| Failure(e.to_string(), e.exit_code()));
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    r
}

fn main() -> ExitCode {
    oneshot_brdf::restore_default_sigpipe();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let a = Args::parse();
    let cancel = Arc::new(AtomicBool::new(false));
    let c2 = cancel.clone();
    let _ = ctrlc::set_handler(move || {
        if c2.swap(true, Ordering::SeqCst) {
            // A second Ctrl-C: stop now (every file already written is whole).
            std::process::exit(130);
        }
        eprintln!("interrupted: finishing the images under way (Ctrl-C again to stop now)");
    });
    match run(&a, &cancel) {
        Ok(Outcome::Single(r)) => {
            for w in &r.warnings {
                eprintln!("warning: {w}");
            }
            if a.json {
                println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            } else {
                print_report(&r);
            }
            match &r.verdict {
                Some(v) if v.result == Verdict::Fail => ExitCode::from(3),
                _ => ExitCode::SUCCESS,
            }
        }
        Ok(Outcome::Batch(r)) => {
            if a.json {
                println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            } else {
                println!(
                    "batch: {} ok ({} with warnings, {} FAIL the limits), {} failed, {} not run in {:.1} s ({:.2} images/s); summary in {}",
                    r.ok,
                    r.warnings,
                    r.rejected,
                    r.failed,
                    r.not_run,
                    r.elapsed_s,
                    r.images_per_s,
                    r.summary_csv.display()
                );
            }
            for i in &r.images {
                if let Some(e) = &i.error {
                    eprintln!("error: {e}");
                }
                if i.rejected() && !a.json {
                    println!("FAIL: {}", station::failed_limits(i));
                }
            }
            if r.not_run > 0 {
                eprintln!(
                    "interrupted: {} image(s) not run; run the same command with --resume to continue without redoing the finished ones",
                    r.not_run
                );
                ExitCode::from(130)
            } else if r.failed > 0 {
                ExitCode::from(2)
            } else if r.rejected > 0 {
                ExitCode::from(3)
            } else {
                ExitCode::SUCCESS
            }
        }
        Ok(Outcome::Watch(r)) => {
            eprintln!(
                "watch ({}): {} done ({} FAIL the limits), {} failed, {} already done before, in {:.1} s; summary in {}",
                r.mode,
                r.ok,
                r.rejected,
                r.failed,
                r.skipped,
                r.elapsed_s,
                r.summary_csv.display()
            );
            if cancel.load(Ordering::SeqCst) {
                ExitCode::from(130)
            } else if r.failed > 0 {
                ExitCode::from(2)
            } else if r.rejected > 0 {
                ExitCode::from(3)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(Failure(e, code)) => {
            eprintln!("error: {e}");
            ExitCode::from(code)
        }
    }
}
