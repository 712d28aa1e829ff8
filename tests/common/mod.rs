//! Helpers shared by the integration tests that run the real binaries: the crate root,
//! the `reconstruct` and `simulate` runners, `reconstruct` on an image with the
//! shipped calibration and on an angle field, and angle fields written as CSV.
#![allow(dead_code)] // each test crate uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The crate root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `reconstruct` with `args`.
pub fn reconstruct(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reconstruct"))
        .args(args)
        .output()
        .expect("runs")
}

/// `reconstruct --calib calib-data/calibration/fit.json IMAGE -o OUT EXTRA…`.
pub fn reconstruct_image(image: &Path, out: &Path, extra: &[&str]) -> Output {
    let fit = root().join("calib-data/calibration/fit.json");
    let mut args = vec![
        "--calib",
        fit.to_str().unwrap(),
        image.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    reconstruct(&args)
}

/// `reconstruct --angle-field FIELD --pixel-size PIXEL -o OUT EXTRA…`.
pub fn reconstruct_field(field: &Path, pixel: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "--angle-field",
        field.to_str().unwrap(),
        "--pixel-size",
        pixel,
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    reconstruct(&args)
}

/// Renders `scene` with the `simulate` binary into `out`; panics with its stderr on
/// failure.
pub fn simulate(scene: &str, out: &Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_simulate"))
        .args(["--scene", scene, "-o", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Writes an n×n angle field (θ degrees at column i, row j, 12 decimals) as CSV.
pub fn write_theta_csv(path: &Path, n: usize, theta_deg: impl Fn(usize, usize) -> f64) {
    let mut text = String::new();
    for j in 0..n {
        let row: Vec<String> = (0..n).map(|i| format!("{:.12}", theta_deg(i, j))).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    std::fs::write(path, text).expect("the field is written");
}
