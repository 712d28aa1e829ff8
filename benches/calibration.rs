//! Calibration accuracy on the simulator (not a test): a sweep 0–3° by 0.01° with the
//! reference camera noise, fitted, then checked on held-out tilts halfway between the
//! sweep's angles, over the fit's valid range (outside the dead zone).
//!
//! Run: `cargo bench --bench calibration`.

use oneshot_brdf::calib::framehue::HueRoi;
use oneshot_brdf::calib::job::{CameraChoice, PortChoice, SweepJob};
use oneshot_brdf::calib::sweep::SweepPlan;
use oneshot_brdf::calib::verify::verify_on_simulator;
use oneshot_brdf::optics::camera::CameraConfig;
use oneshot_brdf::optics::system::SystemDefinition;
use oneshot_brdf::stage::StageConfig;
use oneshot_brdf::stage::oneshot::firmware::MotionFaults;
use oneshot_brdf::stage::oneshot::server::LinkFaults;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// A sweep of α 0–3° by 0.01° on the in-process simulated stage into `out`.
fn sweep_job(
    out: std::path::PathBuf,
    (width, height): (usize, usize),
    config: CameraConfig,
    seed: u64,
) -> SweepJob {
    SweepJob {
        port: PortChoice::Simulate {
            time_scale: 400.0,
            link: LinkFaults::default(),
            motion: MotionFaults::default(),
            params: Box::default(),
        },
        camera: CameraChoice::Sim {
            width,
            height,
            config,
        },
        plan: SweepPlan {
            from_deg: 0.0,
            to_deg: 3.0,
            step_deg: 0.01,
            repeats: 1,
            return_pass: false,
            axis: 1,
            discard: 0,
        },
        out_dir: out,
        resume: false,
        roi: HueRoi::default(),
        system: SystemDefinition::default(),
        seed,
        stage: StageConfig::default(),
        backend: Default::default(),
        home: true,
        apt_scale: Default::default(),
    }
}

fn main() {
    let dir = std::env::temp_dir().join(format!("calib-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for (w, h) in [(96usize, 64usize)] {
        let job = sweep_job(
            dir.join(format!("{w}x{h}")),
            (w, h),
            CameraConfig::default(),
            1,
        );
        let t = std::time::Instant::now();
        job.run(&Arc::new(AtomicBool::new(false)), |_, _, _, _| {})
            .expect("sweep");
        let sweep_s = t.elapsed().as_secs_f64();
        let fit =
            oneshot_brdf::calib::fitfile::FitFile::load(&job.out_dir.join("fit.json")).unwrap();
        let (lo, hi) = (fit.valid.theta_min_deg / 2.0, fit.valid.theta_max_deg / 2.0);
        let alphas: Vec<f64> = (0..300)
            .map(|k| 0.005 + 0.01 * k as f64)
            .filter(|a| *a > lo + 0.0051 && *a < hi - 0.0051)
            .collect();
        let r = verify_on_simulator(&fit, &alphas, 7, CameraConfig::default(), w, h).unwrap();
        let worst = r
            .samples
            .iter()
            .max_by(|a, b| {
                (a.theta_est_deg - a.theta_true_deg)
                    .abs()
                    .total_cmp(&(b.theta_est_deg - b.theta_true_deg).abs())
            })
            .unwrap();
        println!(
            "frame {w}x{h}: sweep {:.1} s; {} held-out angles, θ {:.4}°..{:.4}°: RMS {:.5}°, max {:.5}° (at θ {:.4}°)",
            sweep_s,
            alphas.len(),
            2.0 * alphas[0],
            2.0 * alphas[alphas.len() - 1],
            r.rms_deg,
            r.max_deg,
            worst.theta_true_deg
        );
        // Per 1° band: the check's RMS error against the RMS of the band u_cal(θ) that
        // fit.json claims (schema 3: the curve's own standard uncertainty).
        let mut bands = [(0.0f64, 0.0f64, 0usize); 6];
        for s in &r.samples {
            let b = (s.theta_true_deg as usize).min(5);
            bands[b].0 += (s.theta_est_deg - s.theta_true_deg).powi(2);
            bands[b].1 += fit.residuals.u_theta_deg(s.theta_true_deg).powi(2);
            bands[b].2 += 1;
        }
        println!("| θ band | angles | check RMS | u_cal RMS (fit.json) | u_cal / check |");
        println!("|---|---|---|---|---|");
        for (b, (sum, u2, n)) in bands.iter().enumerate() {
            if *n > 0 {
                let (e, u) = ((sum / *n as f64).sqrt(), (u2 / *n as f64).sqrt());
                println!(
                    "| {b}–{}° | {n} | {e:.5}° | {u:.5}° | {:.2} |",
                    b + 1,
                    u / e
                );
            }
        }
    }
    noisy_camera(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// With 4× the reference camera's noise (full well / 16, read noise × 4), the same
/// sweep on frames of three sizes (fewer pixels per frame: more noise per sample),
/// fitted by the interpolant (one sample per knot) and by the cross-validated
/// smoothing fit, both checked on held-out tilts through the same noisy camera.
fn noisy_camera(dir: &std::path::Path) {
    let base = CameraConfig::default();
    let noisy = CameraConfig {
        full_well_e: base.full_well_e / 16.0,
        read_noise_e: base.read_noise_e * 4.0,
        ..base
    };
    println!("\n4x camera noise, sweep 0-3° by 0.01°:");
    println!(
        "| frame | fit | smoothing | held-out (CV) RMS | u_cal RMS (fit.json) | check RMS | check max |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (w, h) in [(96usize, 64usize), (16, 12), (6, 4)] {
        let job = sweep_job(dir.join(format!("noisy-{w}x{h}")), (w, h), noisy.clone(), 3);
        job.run(&Arc::new(AtomicBool::new(false)), |_, _, _, _| {})
            .expect("sweep");
        let rows =
            oneshot_brdf::calib::sweepfile::SweepFile::read(&job.out_dir.join("sweep.csv"), false)
                .unwrap()
                .rows;
        let mut check = Vec::new();
        for (name, smoothing) in [
            ("interpolant", Smoothing::Block(1)),
            ("cross-validated smoothing", Smoothing::CrossValidated),
        ] {
            let row = fit_and_check(&rows, smoothing, &noisy, (w, h));
            println!("| {w}×{h} px | {name} | {row}");
            check.push(row.check_rms_deg);
        }
        println!(
            "| {w}×{h} px | smoothing / interpolant | | | | {:.2} | |",
            check[1] / check[0]
        );
    }
}

use oneshot_brdf::calib::fit::Smoothing;

/// One row of the noisy-camera table.
struct Row {
    smoothing: String,
    heldout_deg: f64,
    u_cal_deg: f64,
    check_rms_deg: f64,
    check_max_deg: f64,
}

impl std::fmt::Display for Row {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} | {:.5}° | {:.5}° | {:.5}° | {:.5}° |",
            self.smoothing,
            self.heldout_deg,
            self.u_cal_deg,
            self.check_rms_deg,
            self.check_max_deg
        )
    }
}

/// Fits the rows with `smoothing` and checks the fit on tilts halfway between the
/// sweep's angles through `camera` on a `w`×`h` frame.
fn fit_and_check(
    rows: &[oneshot_brdf::calib::sweepfile::SweepRow],
    smoothing: Smoothing,
    camera: &CameraConfig,
    (w, h): (usize, usize),
) -> Row {
    let ctx = oneshot_brdf::calib::fit::FitContext {
        system: SystemDefinition::default(),
        camera: serde_json::Value::Null,
        stage: serde_json::Value::Null,
        date: "bench".into(),
        sweep_sha256: String::new(),
        smoothing,
    };
    let fit = oneshot_brdf::calib::fit::fit_sweep(rows, &ctx)
        .expect("fit")
        .fit;
    let (lo, hi) = (fit.valid.theta_min_deg / 2.0, fit.valid.theta_max_deg / 2.0);
    let alphas: Vec<f64> = (0..300)
        .map(|k| 0.005 + 0.01 * k as f64)
        .filter(|a| *a > lo + 0.0051 && *a < hi - 0.0051)
        .collect();
    let r = verify_on_simulator(&fit, &alphas, 7, camera.clone(), w, h).unwrap();
    let u_cal = (r
        .samples
        .iter()
        .map(|s| fit.residuals.u_theta_deg(s.theta_true_deg).powi(2))
        .sum::<f64>()
        / r.samples.len() as f64)
        .sqrt();
    Row {
        smoothing: fit.curve.smoothing_label(),
        heldout_deg: fit.residuals.heldout_rms_deg.unwrap_or(f64::NAN),
        u_cal_deg: u_cal,
        check_rms_deg: r.rms_deg,
        check_max_deg: r.max_deg,
    }
}
