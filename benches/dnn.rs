//! OneShot3DNet (the paper's DNN solver) on the paper's surface (not a test): error
//! against iterations and wall time, α0 = 1° and 10°.
//!
//! `cargo bench --bench dnn -- 64 20000` (grid size, iterations) trains the native
//! backend and prints the max error every tenth of the run. `DNN_LR`, `DNN_BC`
//! (reference-term weight), `DNN_LR_FINAL` (final learning-rate fraction),
//! `DNN_COARSE=4:18000` (coarse-to-fine: factor, coarse iterations) and `DNN_ALPHAS`
//! (e.g. `1` or `1,10`) tune a run.
//! `cargo bench --features candle --bench dnn -- backends 64 200` times the native and
//! the candle backends side by side on the same problem and seed.

use oneshot_brdf::solver::HeightSolver;
use oneshot_brdf::solver::cases::paper_trig;
use oneshot_brdf::solver::dnn::{Backend, Dnn};
use std::sync::{Arc, Mutex};

fn env(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

fn backends(n: usize, iters: usize) {
    let c = paper_trig(n, 1.0);
    let p = c.problem();
    #[allow(unused_mut)]
    let mut list = vec![("native", Backend::Native)];
    #[cfg(feature = "candle")]
    list.push(("candle", Backend::Candle));
    let mut first = None;
    for (name, b) in list {
        let d = Dnn {
            iterations: iters,
            backend: b,
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let sol = d.solve(&p).unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3 / iters as f64;
        let base = *first.get_or_insert(ms);
        println!(
            "{name}: {n}², {iters} iterations, {ms:.1} ms/iteration ({:.2}× native), max error {:.2}%",
            ms / base,
            c.errors(&sol.height_um).0 * 100.0
        );
    }
}

fn main() {
    let a: Vec<String> = std::env::args()
        .skip(1)
        .filter(|s| !s.starts_with('-'))
        .collect();
    let compare = a.first().is_some_and(|s| s == "backends");
    let a = if compare { &a[1..] } else { &a[..] };
    let n: usize = a.first().and_then(|s| s.parse().ok()).unwrap_or(64);
    let iters: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    if compare {
        return backends(n, iters);
    }
    let (lr, bc) = (env("DNN_LR", 3e-3), env("DNN_BC", 0.1));
    let alphas: Vec<f64> = std::env::var("DNN_ALPHAS")
        .unwrap_or_else(|_| "1,10".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    println!("learning rate {lr}, reference weight {bc}");
    for a0 in alphas {
        let c = paper_trig(n, a0);
        let p = c.problem();
        let store = Arc::new(Mutex::new(Vec::new()));
        let d = Dnn {
            iterations: iters,
            learning_rate: lr,
            final_lr_fraction: env("DNN_LR_FINAL", 0.1),
            coarse: std::env::var("DNN_COARSE").ok().and_then(|v| {
                let (f, i) = v.split_once(':')?;
                Some(oneshot_brdf::solver::dnn::Coarse {
                    factor: f.parse().ok()?,
                    iterations: i.parse().ok()?,
                })
            }),
            bc_weight: bc,
            checkpoint_every: (iters / 10).max(1),
            checkpoints: Some(store.clone()),
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let sol = d.solve(&p).unwrap();
        let secs = t.elapsed().as_secs_f64();
        let curve: Vec<String> = store
            .lock()
            .unwrap()
            .iter()
            .map(|cp| {
                let hv: Vec<f64> = cp
                    .height_um
                    .iter()
                    .zip(&c.cells)
                    .map(|(v, cell)| {
                        if *cell == oneshot_brdf::solver::Cell::Reference {
                            0.0
                        } else {
                            *v as f64
                        }
                    })
                    .collect();
                format!("{}: {:.2}%", cp.iteration, c.errors(&hv).0 * 100.0)
            })
            .collect();
        let (mx, rms) = c.errors(&sol.height_um);
        println!(
            "dnn {n}² α0 = {a0}°: {} iterations in {secs:.1} s ({:.1} ms/iteration): max error {:.2}% RMS {:.2}% (loss {:.2e})",
            sol.report.iterations,
            secs * 1e3 / sol.report.iterations.max(1) as f64,
            mx * 100.0,
            rms * 100.0,
            sol.report.residual_um
        );
        println!("  max error by iteration: {}", curve.join(", "));
    }
}
