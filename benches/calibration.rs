//! Calibration accuracy on the simulator (not a test): a sweep 0–3° by 0.01° with the
//! reference camera noise, fitted, then checked on held-out tilts halfway between the
//! sweep's angles, over the fit's valid range (outside the dead zone).
//!
//! Run: `cargo bench --bench calibration`.

use oneshot_brdf::calib::framehue::HueRoi;
use oneshot_brdf::calib::job::{CameraChoice, PortChoice, SweepJob};
use oneshot_brdf::calib::sweep::SweepPlan;
use oneshot_brdf::calib::verify::verify_on_simulator;
use oneshot_brdf::camera::CameraConfig;
use oneshot_brdf::sim::firmware::MotionFaults;
use oneshot_brdf::sim::server::LinkFaults;
use oneshot_brdf::stage::StageConfig;
use oneshot_brdf::system::SystemDefinition;
use std::sync::atomic::AtomicBool;

fn main() {
    let dir = std::env::temp_dir().join(format!("calib-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for (w, h) in [(96usize, 64usize)] {
        let job = SweepJob {
            port: PortChoice::Simulate {
                time_scale: 400.0,
                link: LinkFaults::default(),
                motion: MotionFaults::default(),
                params: Box::default(),
            },
            camera: CameraChoice::Sim {
                width: w,
                height: h,
                config: CameraConfig::default(),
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
            out_dir: dir.join(format!("{w}x{h}")),
            resume: false,
            roi: HueRoi::default(),
            system: SystemDefinition::default(),
            seed: 1,
            stage: StageConfig::default(),
            backend: Default::default(),
        };
        let t = std::time::Instant::now();
        job.run(&AtomicBool::new(false), |_, _, _, _| {})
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
        let mut bands = [(0.0f64, 0usize); 6];
        for s in &r.samples {
            let b = (s.theta_true_deg as usize).min(5);
            bands[b].0 += (s.theta_est_deg - s.theta_true_deg).powi(2);
            bands[b].1 += 1;
        }
        for (b, (sum, n)) in bands.iter().enumerate() {
            if *n > 0 {
                println!(
                    "  θ in [{b}, {}): RMS {:.5}° over {n}",
                    b + 1,
                    (sum / *n as f64).sqrt()
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
