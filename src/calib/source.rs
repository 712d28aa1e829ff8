//! Cameras for the calibration sweep, behind one trait [`FrameSource`]:
//!
//! * [`SimCamera`] renders a flat plate at the stage's tilt through the optical model
//!   ([`crate::optics::render`]) with the camera's noise; the tilt comes from the in-process
//!   simulated stage (its *true* tilt, backlash and positioning noise included) or,
//!   for an external port, from the commanded angle.
//! * [`CommandCamera`] runs an external capture command (gphoto2, a vendor tool, a
//!   script) with `{angle}` and `{path}` substituted, after the stage has settled, and
//!   reads the image it wrote. It runs in its own process group, and the whole group
//!   (the shell and everything it started) is killed after its timeout.
//! * [`read_manifest`] reads a frames folder's `frames.csv` (`angle_deg,file`) for
//!   offline re-processing.
//!
//! Frames are returned as linear full-scale RGB ([`crate::hue`]'s input).

use crate::grid::Grid;
use crate::io::image::{ImageIoError, read_rgb};
use crate::optics::camera::CameraConfig;
use crate::optics::render::Renderer;
use crate::optics::system::SystemDefinition;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Why a frame could not be had.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The command could not start.
    #[error("camera command `{cmd}` could not start: {source}")]
    Spawn {
        /// The command line.
        cmd: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The command failed.
    #[error("camera command `{cmd}` failed with {status}: {stderr}")]
    Failed {
        /// The command line.
        cmd: String,
        /// Exit status.
        status: String,
        /// The end of its standard error.
        stderr: String,
    },
    /// The command took too long.
    #[error(
        "camera command `{cmd}` did not finish within {secs} s and was killed: is the camera connected?"
    )]
    Timeout {
        /// The command line.
        cmd: String,
        /// Timeout.
        secs: f64,
    },
    /// The image could not be read.
    #[error("camera frame: {0}")]
    Image(#[from] ImageIoError),
    /// A frame of another size.
    #[error("frame {path} is {got_w}×{got_h}, the earlier frames were {w}×{h}")]
    Size {
        /// File.
        path: String,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// Expected width.
        w: usize,
        /// Expected height.
        h: usize,
    },
    /// A manifest problem.
    #[error("{path}, line {line}: {msg}")]
    Manifest {
        /// File.
        path: String,
        /// Line.
        line: usize,
        /// What is wrong.
        msg: String,
    },
}

/// A camera that can take a frame of the calibration plate.
pub trait FrameSource {
    /// Takes one frame at the commanded tilt `angle_deg`; `key` names the capture
    /// (angle index, pass, repeat, discarded frame) so simulated noise is reproducible.
    fn capture(&mut self, angle_deg: f64, key: u64) -> Result<Grid<[f32; 3]>, CaptureError>;
    /// Settings for the sweep file's metadata.
    fn describe(&self) -> serde_json::Value;
    /// The last frame's file, where it has one (for messages).
    fn frame_name(&self) -> Option<String> {
        None
    }
}

/// The simulated camera looking at a flat plate.
pub struct SimCamera {
    renderer: Renderer,
    width: usize,
    height: usize,
    pixel_um: f64,
    seed: u64,
    tilt: Box<dyn Fn(f64) -> f64 + Send>,
    camera: CameraConfig,
}

impl SimCamera {
    /// A `width × height` simulated camera; `tilt(commanded_deg)` gives the plate's
    /// actual tilt α in degrees.
    pub fn new(
        system: &SystemDefinition,
        camera: CameraConfig,
        width: usize,
        height: usize,
        seed: u64,
        tilt: Box<dyn Fn(f64) -> f64 + Send>,
    ) -> Self {
        Self {
            renderer: Renderer::new(system, camera.clone()),
            width: width.max(1),
            height: height.max(1),
            pixel_um: system.pixel_um,
            seed,
            tilt,
            camera,
        }
    }
}

impl FrameSource for SimCamera {
    fn capture(&mut self, angle_deg: f64, key: u64) -> Result<Grid<[f32; 3]>, CaptureError> {
        let alpha = (self.tilt)(angle_deg).to_radians();
        let field = Grid::filled(self.width, self.height, self.pixel_um, 2.0 * alpha.abs());
        let mut img = self
            .renderer
            .render(&field, self.seed ^ key.wrapping_mul(0xA24B_AED4_963E_E407));
        if self.camera.srgb {
            img = crate::hue::decoded(&img);
        }
        Ok(img)
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({"kind": "simulated", "width_px": self.width, "height_px": self.height, "seed": self.seed, "settings": self.camera})
    }
}

/// `s` as one POSIX shell word: single-quoted, with each `'` written as `'\''`, so a
/// path with spaces or shell characters reaches the command unchanged.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The process group of the capture command now running (0: none).
static ACTIVE_GROUP: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

/// Kills the capture command now running, if any, with everything it started: for a
/// program that must quit at once (a second Ctrl-C), since the command's own process
/// group does not get the terminal's signals.
pub fn abort_capture() {
    let g = ACTIVE_GROUP.swap(0, std::sync::atomic::Ordering::SeqCst);
    if g > 0 {
        kill_group(g);
    }
}

/// Ends a capture command's whole process group (the shell and its children).
fn kill_group(group: libc::pid_t) {
    // SAFETY: killpg only sends a signal; `group` is the id of a child we spawned as
    // the leader of its own group, not yet reaped, so the id cannot have been reused.
    unsafe {
        libc::killpg(group, libc::SIGKILL);
    }
}

/// An external capture command.
pub struct CommandCamera {
    template: String,
    dir: PathBuf,
    timeout: Duration,
    srgb: bool,
    size: Option<(usize, usize)>,
    count: u64,
}

impl CommandCamera {
    /// `template` gets `{angle}` (degrees) and `{path}` (where to write the image, as
    /// one shell-quoted word: do not quote it again) substituted and runs under `sh -c`;
    /// frames go to `dir`.
    pub fn new(template: &str, dir: &Path, timeout: Duration, srgb: bool) -> Self {
        Self {
            template: template.to_string(),
            dir: dir.to_path_buf(),
            timeout,
            srgb,
            size: None,
            count: 0,
        }
    }
}

/// Loads a frame as linear RGB, checking its size against the previous frames.
pub fn load_frame(
    path: &Path,
    srgb: bool,
    size: &mut Option<(usize, usize)>,
) -> Result<Grid<[f32; 3]>, CaptureError> {
    let img = read_rgb(path, f64::NAN)?.pixels;
    let (w, h) = (img.nx(), img.ny());
    match *size {
        Some((ew, eh)) if (ew, eh) != (w, h) => {
            return Err(CaptureError::Size {
                path: path.display().to_string(),
                got_w: w,
                got_h: h,
                w: ew,
                h: eh,
            });
        }
        Some(_) => {}
        None => {
            // The first frame: a tone it declares that disagrees with the reading.
            *size = Some((w, h));
            let declared = crate::io::tone::read_declared_tone(path).ok().flatten();
            let name = path.display().to_string();
            if let Some(note) = crate::io::tone::mismatch_note(&name, declared, srgb) {
                log::warn!("{note}");
            }
        }
    }
    Ok(if srgb { crate::hue::decoded(&img) } else { img })
}

impl FrameSource for CommandCamera {
    fn capture(&mut self, angle_deg: f64, _key: u64) -> Result<Grid<[f32; 3]>, CaptureError> {
        self.count += 1;
        let path = self.dir.join(format!("frame-{:06}.png", self.count));
        let cmd = self
            .template
            .replace("{angle}", &format!("{angle_deg:.6}"))
            .replace("{path}", &shell_quote(&path.display().to_string()));
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(&cmd)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .map_err(|source| CaptureError::Spawn {
                cmd: cmd.clone(),
                source,
            })?;
        // Drain stderr on its own thread so a chatty command cannot block on a full pipe.
        let (tx, rx) = std::sync::mpsc::channel();
        if let Some(mut e) = child.stderr.take() {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = std::io::Read::read_to_string(&mut e, &mut text);
                let _ = tx.send(text);
            });
        }
        let group = child.id() as libc::pid_t;
        ACTIVE_GROUP.store(group, std::sync::atomic::Ordering::SeqCst);
        let start = Instant::now();
        let status = loop {
            match child.try_wait() {
                Ok(Some(s)) => {
                    ACTIVE_GROUP.store(0, std::sync::atomic::Ordering::SeqCst);
                    break s;
                }
                Ok(None) if start.elapsed() > self.timeout => {
                    ACTIVE_GROUP.store(0, std::sync::atomic::Ordering::SeqCst);
                    kill_group(group);
                    let _ = child.wait();
                    return Err(CaptureError::Timeout {
                        cmd,
                        secs: self.timeout.as_secs_f64(),
                    });
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                Err(source) => {
                    ACTIVE_GROUP.store(0, std::sync::atomic::Ordering::SeqCst);
                    kill_group(group);
                    return Err(CaptureError::Spawn { cmd, source });
                }
            }
        };
        // A background child still holding stderr must not hold the sweep up.
        let err = rx.recv_timeout(Duration::from_secs(1)).unwrap_or_default();
        if !status.success() {
            let tail: String = err
                .trim()
                .lines()
                .last()
                .unwrap_or("")
                .chars()
                .take(200)
                .collect();
            return Err(CaptureError::Failed {
                cmd,
                status: status.to_string(),
                stderr: tail,
            });
        }
        load_frame(&path, self.srgb, &mut self.size)
    }

    fn frame_name(&self) -> Option<String> {
        (self.count > 0).then(|| {
            self.dir
                .join(format!("frame-{:06}.png", self.count))
                .display()
                .to_string()
        })
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({"kind": "command", "template": self.template, "timeout_s": self.timeout.as_secs_f64(), "srgb": self.srgb})
    }
}

/// One entry of a frames folder's `frames.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestEntry {
    /// Stage tilt α, degrees.
    pub angle_deg: f64,
    /// Image path (resolved against the folder).
    pub file: PathBuf,
}

/// Reads `DIR/frames.csv` (`angle_deg,file`), checking that every file exists.
pub fn read_manifest(dir: &Path) -> Result<Vec<ManifestEntry>, CaptureError> {
    let path = dir.join("frames.csv");
    let p = path.display().to_string();
    let bad = |line: u64, msg: String| CaptureError::Manifest {
        path: p.clone(),
        line: line as usize,
        msg,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(&path)
        .map_err(|e| bad(0, e.to_string()))?;
    let mut out = Vec::new();
    for record in reader.records() {
        let r = record.map_err(|e| bad(0, e.to_string()))?;
        let line = r.position().map_or(0, |q| q.line());
        if r.iter().all(str::is_empty) || (out.is_empty() && r.get(0) == Some("angle_deg")) {
            continue;
        }
        let (Some(a), Some(f), None) = (r.get(0), r.get(1), r.get(2)) else {
            return Err(bad(line, "expected `angle_deg,file`".into()));
        };
        let angle_deg: f64 = a
            .parse()
            .map_err(|_| bad(line, format!("angle {a:?} is not a number")))?;
        if !angle_deg.is_finite() {
            return Err(bad(line, "angle is not finite".into()));
        }
        let file = dir.join(f);
        if !file.is_file() {
            return Err(bad(
                line,
                format!("frame {} does not exist", file.display()),
            ));
        }
        out.push(ManifestEntry { angle_deg, file });
    }
    if out.is_empty() {
        return Err(bad(0, "lists no frames".into()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_paths_reach_the_shell_unchanged() {
        for p in ["/tmp/a b/frame-1.png", "/tmp/it's/$HOME;rm x", "plain"] {
            let out = Command::new("sh")
                .arg("-c")
                .arg(format!("printf %s {}", shell_quote(p)))
                .output()
                .unwrap();
            assert_eq!(String::from_utf8_lossy(&out.stdout), p);
        }
    }
}
