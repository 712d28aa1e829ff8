//! OneShot3DNet (the paper's DNN solver) on the paper's surface (not a test): error
//! against iterations and wall time, α0 = 1° and 10°, at 64² (20 000 iterations) and
//! 128²/256² (as many as the argument allows). Needs the `dnn` feature:
//! `cargo bench --features dnn --bench dnn -- 64 20000` (size, iterations); `DNN_LR`,
//! `DNN_BC` (reference-term weight) and `DNN_ONLY_1DEG` tune a run.

#[cfg(feature = "dnn")]
fn main() {
    use oneshot_brdf::solver::HeightSolver;
    use oneshot_brdf::solver::cases::paper_trig;
    use oneshot_brdf::solver::dnn::Dnn;
    use std::sync::{Arc, Mutex};
    let a: Vec<String> = std::env::args()
        .skip(1)
        .filter(|s| !s.starts_with('-'))
        .collect();
    let n: usize = a.first().and_then(|s| s.parse().ok()).unwrap_or(64);
    let iters: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let (lr, bc) = (env("DNN_LR", 3e-3), env("DNN_BC", 0.1));
    let alphas: Vec<f64> = if std::env::var_os("DNN_ONLY_1DEG").is_some() {
        vec![1.0]
    } else {
        vec![1.0, 10.0]
    };
    println!("learning rate {lr}, reference weight {bc}");
    for a0 in alphas {
        let c = paper_trig(n, a0);
        let p = c.problem();
        let store = Arc::new(Mutex::new(Vec::new()));
        let d = Dnn {
            iterations: iters,
            learning_rate: lr,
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
            .map(|(it, h)| {
                let hv: Vec<f64> = h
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
                format!("{it}: {:.2}%", c.errors(&hv).0 * 100.0)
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

#[cfg(not(feature = "dnn"))]
fn main() {
    eprintln!("the DNN benchmark needs the dnn feature: cargo bench --features dnn --bench dnn");
}
