//! The calibration sweep: tilt the plate step by step, take a frame at each angle,
//! measure its hue, and append it durably to `sweep.csv` before the next move.
//!
//! A [`SweepPlan`] lists the angles (α in degrees, `from..=to` by `step`), the repeats
//! per angle and an optional return pass (for hysteresis). [`run_sweep`] skips every
//! (pass, angle, repeat) already in the file when resuming, so no angle is measured
//! twice and none is lost; it stops cleanly between angles when `stop` is raised.

use crate::calib::framehue::{HueRoi, frame_hue};
use crate::calib::source::{CaptureError, FrameSource};
use crate::calib::sweepfile::{Pass, SweepFile, SweepFileError, SweepRow};
use crate::stage::{Stage, StageError, Transport};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// What to measure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPlan {
    /// First tilt α, degrees.
    pub from_deg: f64,
    /// Last tilt α, degrees.
    pub to_deg: f64,
    /// Step, degrees.
    pub step_deg: f64,
    /// Frames per angle.
    pub repeats: u32,
    /// Measure a return pass too.
    pub return_pass: bool,
    /// Stage axis.
    pub axis: u8,
    /// Stale frames discarded after each move.
    pub discard: u32,
}

/// Why a sweep stopped.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// Bad plan.
    #[error("sweep plan: {0}")]
    Plan(String),
    /// The stage failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// The camera failed.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// The file failed.
    #[error(transparent)]
    File(#[from] SweepFileError),
    /// The existing file belongs to another plan.
    #[error(
        "{path} was recorded with another plan ({found}); resume with the same flags or choose another output folder"
    )]
    PlanMismatch {
        /// File.
        path: String,
        /// The recorded plan.
        found: String,
    },
    /// The file exists and --resume was not given.
    #[error("{0} already exists: add --resume to continue it, or choose another output folder")]
    Exists(String),
    /// Interrupted by the user.
    #[error(
        "interrupted after {done} of {total} frames; everything measured is in {path}: rerun with --resume to continue"
    )]
    Interrupted {
        /// Frames recorded.
        done: usize,
        /// Frames planned.
        total: usize,
        /// File.
        path: String,
    },
}

impl SweepPlan {
    /// Checks the plan.
    pub fn validate(&self) -> Result<(), SweepError> {
        let ok = self.from_deg.is_finite() && self.to_deg.is_finite() && self.step_deg.is_finite();
        if !ok || self.step_deg <= 0.0 || self.to_deg < self.from_deg {
            return Err(SweepError::Plan(format!(
                "need --from ≤ --to and a positive --step (got {} to {} by {})",
                self.from_deg, self.to_deg, self.step_deg
            )));
        }
        if (self.to_deg - self.from_deg) / self.step_deg > 1e6 {
            return Err(SweepError::Plan(
                "more than a million angles: use a larger --step".into(),
            ));
        }
        if self.repeats == 0 {
            return Err(SweepError::Plan("--repeats must be at least 1".into()));
        }
        Ok(())
    }

    /// The angles, degrees, increasing.
    pub fn angles(&self) -> Vec<f64> {
        let n = ((self.to_deg - self.from_deg) / self.step_deg + 1e-9).floor() as usize;
        (0..=n)
            .map(|k| ((self.from_deg + k as f64 * self.step_deg) * 1e9).round() / 1e9)
            .collect()
    }

    /// Every (pass, index, repeat) in measuring order.
    pub fn frames(&self) -> Vec<(Pass, usize, u32)> {
        let n = self.angles().len();
        let mut v: Vec<(Pass, usize, u32)> = (0..n)
            .flat_map(|i| (0..self.repeats).map(move |r| (Pass::Up, i, r)))
            .collect();
        if self.return_pass {
            v.extend(
                (0..n)
                    .rev()
                    .flat_map(|i| (0..self.repeats).map(move |r| (Pass::Down, i, r))),
            );
        }
        v
    }

    /// The plan as one JSON line (stored in the sweep file).
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// Capture key of a frame: unique per (pass, index, repeat, discarded frame).
pub fn capture_key(pass: Pass, index: usize, repeat: u32, stale: u32) -> u64 {
    let p = if pass == Pass::Up { 0u64 } else { 1 };
    (index as u64) << 24 | (repeat as u64) << 8 | (stale as u64) << 1 | p
}

/// Runs (or resumes) a sweep into `path`; `meta` goes in a new file's header.
#[allow(clippy::too_many_arguments)]
pub fn run_sweep<T: Transport>(
    stage: &mut Stage<T>,
    camera: &mut dyn FrameSource,
    plan: &SweepPlan,
    roi: &HueRoi,
    path: &Path,
    meta: &BTreeMap<String, String>,
    resume: bool,
    stop: &AtomicBool,
    mut progress: impl FnMut(usize, usize, &SweepRow),
) -> Result<usize, SweepError> {
    plan.validate()?;
    let p = path.display().to_string();
    let frames = plan.frames();
    let (mut writer, done): (_, BTreeSet<(Pass, usize, u32)>) = if path.exists() {
        if !resume {
            return Err(SweepError::Exists(p));
        }
        let existing = SweepFile::read(path, true)?;
        let found = existing.meta.get("plan").cloned().unwrap_or_default();
        let same = serde_json::from_str::<SweepPlan>(&found).ok().as_ref() == Some(plan);
        if !same {
            return Err(SweepError::PlanMismatch { path: p, found });
        }
        let done = existing
            .rows
            .iter()
            .map(|r| (r.pass, r.index, r.repeat))
            .collect();
        (SweepFile::append(path)?, done)
    } else {
        let mut m = meta.clone();
        m.insert("plan".into(), plan.to_json_line());
        (SweepFile::create(path, &m)?, BTreeSet::new())
    };
    let angles = plan.angles();
    let total = frames.len();
    let mut count = done.len();
    let mut measured = 0;
    for &(pass, index, repeat) in &frames {
        if done.contains(&(pass, index, repeat)) {
            continue;
        }
        if stop.load(Ordering::SeqCst) {
            return Err(SweepError::Interrupted {
                done: count,
                total,
                path: p,
            });
        }
        let angle = angles[index];
        let stage_deg = stage.move_to_deg(plan.axis, angle)?;
        for stale in 0..plan.discard {
            camera.capture(angle, capture_key(pass, index, repeat, stale + 1))?;
        }
        let frame = camera.capture(angle, capture_key(pass, index, repeat, 0))?;
        let row = SweepRow::new(
            index,
            pass,
            repeat,
            angle,
            stage_deg,
            &frame_hue(&frame, roi),
        );
        writer.push(&row)?;
        count += 1;
        measured += 1;
        progress(count, total, &row);
    }
    Ok(measured)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_lists_angles_and_frames() {
        let p = SweepPlan {
            from_deg: 0.0,
            to_deg: 0.3,
            step_deg: 0.1,
            repeats: 2,
            return_pass: true,
            axis: 1,
            discard: 0,
        };
        assert_eq!(p.angles(), vec![0.0, 0.1, 0.2, 0.3]);
        let f = p.frames();
        assert_eq!(f.len(), 16);
        assert_eq!(f[8], (Pass::Down, 3, 0));
        assert!(
            SweepPlan {
                step_deg: 0.0,
                ..p.clone()
            }
            .validate()
            .is_err()
        );
        assert!(SweepPlan { repeats: 0, ..p }.validate().is_err());
    }
}
