//! Height-solver benchmark (not a test): error and run time of every solver on the
//! paper's analytic surface (Eq. 8, R0 = 2 mm, n×n over ±1.2 mm, exact slopes), from
//! 256² to 4096², the observed convergence order, stress curves (θ noise, masked pixels)
//! and the end-to-end time of a 5472×3648 frame whose features cover 5 %.
//!
//! Run: `cargo bench --bench solvers` (about two minutes on 2 cores). Writes
//! `bench/solvers.csv` and `bench/solvers.svg`.

use oneshot_brdf::calib::fitfile::FitFile;
use oneshot_brdf::camera::CameraConfig;
use oneshot_brdf::reconstruct::height::{HeightParams, Polarity, heights};
use oneshot_brdf::reconstruct::huemap::{HueMapParams, angle_map};
use oneshot_brdf::render::Renderer;
use oneshot_brdf::scene::{Feature, Scene};
use oneshot_brdf::solver::{Cell, Problem, by_name, cases::paper_trig};
use plotters::prelude::*;
use std::time::Instant;

fn time_best<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..reps {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.expect("reps ≥ 1"))
}

fn main() {
    std::fs::create_dir_all("bench").ok();
    if std::env::args().any(|a| a == "e2e") {
        end_to_end();
        return;
    }
    let solvers = [
        "fsm1", "fmm1", "fmm2", "fmm3", "msfm2", "fmm2dc1", "fmm2dc2",
    ];
    let mut csv = String::from("solver,n,alpha0_deg,max_err_pct,rms_err_pct,time_ms\n");
    let mut rows: Vec<(String, usize, f64, f64)> = Vec::new();
    println!("| solver | n | α0 | max error (% of peak) | RMS error (%) | time (ms, 1 core) |");
    println!("|---|---|---|---|---|---|");
    for n in [256usize, 512, 1024, 2048, 4096] {
        let alphas: &[f64] = if n == 256 { &[1.0, 10.0] } else { &[1.0] };
        for &a0 in alphas {
            let c = paper_trig(n, a0);
            for name in solvers {
                if n == 4096 && matches!(name, "fmm3" | "msfm2" | "fmm2dc2") {
                    continue;
                }
                let s = by_name(name).unwrap();
                let p = c.problem();
                let reps = if n <= 512 { 5 } else { 1 };
                let (t, sol) = time_best(reps, || s.solve(&p).unwrap());
                let (mx, rms) = c.errors(&sol.height_um);
                println!(
                    "| {name} | {n} | {a0}° | {:.5} | {:.5} | {:.1} |",
                    mx * 100.0,
                    rms * 100.0,
                    t * 1e3
                );
                csv.push_str(&format!(
                    "{name},{n},{a0},{:.6},{:.6},{:.3}\n",
                    mx * 100.0,
                    rms * 100.0,
                    t * 1e3
                ));
                if a0 == 1.0 {
                    rows.push((name.to_string(), n, mx * 100.0, t * 1e3));
                }
            }
        }
    }
    println!(
        "\nObserved order of the max error, 256² → 2048² (log2 of the error ratio per doubling):"
    );
    for name in solvers {
        let e: Vec<f64> = [256, 512, 1024, 2048]
            .iter()
            .filter_map(|n| rows.iter().find(|r| r.0 == name && r.1 == *n).map(|r| r.2))
            .collect();
        if e.len() == 4 {
            let orders: Vec<String> = e
                .windows(2)
                .map(|w| format!("{:.2}", (w[0] / w[1]).log2()))
                .collect();
            println!("  {name}: {}", orders.join(", "));
        }
    }
    std::fs::write("bench/solvers.csv", &csv).unwrap();
    plot(&rows);

    println!(
        "\nStress at 256², α0 = 1° (max error % of peak): θ noise (uniform ±σ√3, seeded), background threshold 3σ"
    );
    let c = paper_trig(256, 1.0);
    for sigma in [0.0f64, 0.001, 0.01, 0.1] {
        let mut line = format!("  noise {sigma}°:");
        for name in ["fmm2", "fmm2dc1", "fsm1"] {
            let mut slope = c.slope.clone();
            let mut cells = c.cells.clone();
            for (k, v) in slope.iter_mut().enumerate() {
                let theta = 2.0 * v.atan().to_degrees();
                let u = ((k as u64).wrapping_mul(2654435761) % 10000) as f64 / 5000.0 - 1.0;
                let t = (theta + sigma * 3f64.sqrt() * u).max(0.0);
                *v = (t.to_radians() / 2.0).tan();
                cells[k] = if t <= 3.0 * sigma && c.cells[k] == Cell::Reference {
                    Cell::Reference
                } else if c.cells[k] == Cell::Reference && t > 3.0 * sigma {
                    Cell::Unknown
                } else {
                    c.cells[k]
                };
            }
            let p = Problem {
                nx: 256,
                ny: 256,
                spacing_um: c.spacing_um,
                slope: &slope,
                cells: &cells,
            };
            let sol = by_name(name).unwrap().solve(&p).unwrap();
            let (mx, _) = c.errors(&sol.height_um);
            line.push_str(&format!(" {name} {:.4}", mx * 100.0));
        }
        println!("{line}");
    }

    end_to_end();
}

fn end_to_end() {
    println!(
        "\nEnd to end, 5472×3648 frame, features covering 5 % (hue → θ → heights, decoding excluded), 2 threads:"
    );
    let features: Vec<Feature> = (0..6)
        .map(|k| Feature::Trig {
            alpha0_deg: 2.5,
            r0_mm: 2.0,
            center_um: [
                -9000.0 + 3600.0 * k as f64,
                if k % 2 == 0 { -3000.0 } else { 3000.0 },
            ],
            polarity: Polarity::Bump,
        })
        .collect();
    let scene = Scene {
        width_px: 5472,
        height_px: 3648,
        pixel_um: Some(4.7),
        seed: 1,
        camera: None,
        features,
    };
    let fields = scene.fields(4.7).unwrap();
    let cover =
        fields.theta_rad.data().iter().filter(|t| **t > 0.0).count() as f64 / (5472.0 * 3648.0);
    let sys = oneshot_brdf::system::SystemDefinition::default();
    let img = Renderer::new(&sys, CameraConfig::default()).render(&fields.theta_rad, 1);
    let fit = FitFile::load(std::path::Path::new("calib-data/calibration/fit.json")).unwrap();
    let cal = fit.calibration();
    let solver = by_name(oneshot_brdf::solver::IMAGE_SOLVER).unwrap();
    let (t_angle, am) = time_best(3, || angle_map(&img, &cal, &HueMapParams::default()));
    let pol = |_: usize, _: &[usize]| Polarity::Bump;
    let (t_height, hr) = time_best(3, || {
        heights(
            &am.theta_deg,
            &HeightParams {
                flat_theta_deg: 0.0,
                solver: solver.as_ref(),
                polarity: &pol,
                margin_px: 2,
            },
        )
        .unwrap()
    });
    println!(
        "  coverage {:.1} %, {} features: hue→θ {:.0} ms, heights {:.0} ms, total {:.0} ms",
        cover * 100.0,
        hr.features.len(),
        t_angle * 1e3,
        t_height * 1e3,
        (t_angle + t_height) * 1e3
    );
}

fn plot(rows: &[(String, usize, f64, f64)]) {
    let root = SVGBackend::new("bench/solvers.svg", (900, 600)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let mut c = ChartBuilder::on(&root)
        .caption(
            "Run time against max height error (Eq. 8, α0 = 1°, 256² … 4096²)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (0.5f64..100_000f64).log_scale(),
            (1e-5f64..2.0f64).log_scale(),
        )
        .unwrap();
    c.configure_mesh()
        .x_desc("time (ms, one core)")
        .y_desc("max error (% of peak)")
        .draw()
        .unwrap();
    let colours = [
        RED,
        BLUE,
        GREEN,
        MAGENTA,
        CYAN,
        BLACK,
        RGBColor(200, 120, 0),
    ];
    let mut names: Vec<&String> = rows.iter().map(|r| &r.0).collect();
    names.dedup();
    let mut seen = Vec::new();
    for r in rows {
        if !seen.contains(&&r.0) {
            seen.push(&r.0);
        }
    }
    for (i, name) in seen.iter().enumerate() {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| &&r.0 == name)
            .map(|r| (r.3.max(0.5), r.2.max(1e-5)))
            .collect();
        let col = colours[i % colours.len()];
        c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))
            .unwrap()
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
        c.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, col.filled())))
            .unwrap();
    }
    c.configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()
        .unwrap();
    root.present().unwrap();
}
