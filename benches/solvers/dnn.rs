//! DNN section of the solver benchmark: OneShot3DNet (native backend, 2 threads) on
//! Eq. 8 at 64², 128² and 256², α0 = 1° and 10°, with its error every 5 % of the run
//! (the training curve), into `bench/dnn.csv`; and coarse-to-fine training (most
//! iterations on a subsampled grid, then the full grid) at 256².
//! `DNN_C2F=256:4:19000:20000` sets its runs (size:factor:coarse iterations:total).

use oneshot_brdf::solver::cases::paper_trig;
use oneshot_brdf::solver::dnn::{Coarse, Dnn};
use oneshot_brdf::solver::{Cell, HeightSolver};
use std::sync::{Arc, Mutex};

fn iterations() -> Vec<(usize, usize)> {
    std::env::var("DNN_ITERS")
        .unwrap_or_else(|_| "64:20000,128:5000,256:2000".into())
        .split(',')
        .filter_map(|p| {
            let (n, it) = p.split_once(':')?;
            Some((n.trim().parse().ok()?, it.trim().parse().ok()?))
        })
        .collect()
}

/// (n, coarse-to-fine (factor, coarse iterations) or none, total iterations).
type Run = (usize, Option<(usize, usize)>, usize);

fn c2f() -> Vec<Run> {
    std::env::var("DNN_C2F")
        .unwrap_or_else(|_| "256:4:19000:20000".into())
        .split(',')
        .filter_map(|p| {
            let v: Vec<usize> = p.split(':').filter_map(|x| x.trim().parse().ok()).collect();
            (v.len() == 4).then(|| (v[0], Some((v[1], v[2])), v[3]))
        })
        .collect()
}

pub fn run() {
    let mut csv = String::from("n,alpha0_deg,iteration,time_s,max_err_pct,rms_err_pct,final\n");
    println!(
        "\n| DNN (3×100 tanh, native, 2 threads) | n | α0 | iterations | max error (%) | RMS error (%) | time (s) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut curves = Vec::new();
    let runs: Vec<Run> = iterations()
        .into_iter()
        .map(|(n, it)| (n, None, it))
        .chain(c2f())
        .collect();
    for (n, coarse, iters) in runs {
        let label = match coarse {
            None => "dnn".to_string(),
            Some((f, c)) => format!("dnn c2f /{f} {c}"),
        };
        for a0 in [1.0, 10.0] {
            let c = paper_trig(n, a0);
            let p = c.problem();
            let store = Arc::new(Mutex::new(Vec::new()));
            let d = Dnn {
                iterations: iters,
                checkpoint_every: (iters / 20).max(1),
                checkpoints: Some(store.clone()),
                coarse: coarse.map(|(factor, iterations)| Coarse { factor, iterations }),
                ..Default::default()
            };
            let t = std::time::Instant::now();
            let sol = d.solve(&p).unwrap();
            let secs = t.elapsed().as_secs_f64();
            let mut curve = Vec::new();
            for cp in store.lock().unwrap().iter() {
                let (it, h) = (&cp.iteration, &cp.height_um);
                let hv: Vec<f64> = h
                    .iter()
                    .zip(&c.cells)
                    .map(|(v, cell)| {
                        if *cell == Cell::Reference {
                            0.0
                        } else {
                            *v as f64
                        }
                    })
                    .collect();
                let (mx, rms) = c.errors(&hv);
                // Fine-grid checkpoints only, with their wall time.
                csv.push_str(&format!(
                    "{label},{n},{a0},{it},{:.3},{:.5},{:.5},0\n",
                    cp.elapsed_s,
                    mx * 100.0,
                    rms * 100.0
                ));
                curve.push(format!("{it}: {:.2}", mx * 100.0));
            }
            let (mx, rms) = c.errors(&sol.height_um);
            csv.push_str(&format!(
                "{label},{n},{a0},{},{secs:.3},{:.5},{:.5},1\n",
                sol.report.iterations,
                mx * 100.0,
                rms * 100.0
            ));
            println!(
                "| {label} | {n} | {a0}° | {} | {:.3} | {:.3} | {secs:.1} |",
                sol.report.iterations,
                mx * 100.0,
                rms * 100.0
            );
            curves.push(format!(
                "  {n}² α0 = {a0}°, max error (%) by iteration: {}",
                curve.join(", ")
            ));
            // Keep what is done if a later, longer run is interrupted.
            std::fs::write("bench/dnn.csv", &csv).unwrap();
        }
    }
    println!("\nDNN training curves:");
    for c in curves {
        println!("{c}");
    }
}
