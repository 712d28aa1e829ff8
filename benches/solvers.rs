//! Height-solver benchmark (not a test): run time against max and RMS error of every
//! solver on the paper's analytic surface (Eq. 8, R0 = 2 mm, n×n over ±1.2 mm, exact
//! slopes), the DNN beside the numerical solvers, stress curves, and the end-to-end
//! time of a 5472×3648 frame whose features cover 5 %.
//!
//! `cargo bench --bench solvers` runs every section (about 35 minutes on 2 cores, most of
//! it the DNN's training); `-- numerical`, `-- dnn`, `-- stress`, `-- auto`, `-- e2e`
//! run one (`auto`: the smoothness policy on rough, kinked and terraced fields), and
//! `-- outputs` the whole job's cost with each `--outputs` set at 2048².
//! Writes `bench/solvers.csv` (numerical), `bench/dnn.csv` (DNN training curves),
//! `bench/stress.csv`, `bench/auto.csv`, and the plot `bench/solvers.svg` from whichever CSVs exist.
//! `DNN_ITERS=64:20000,128:5000,256:2000` sets the DNN's iterations per grid size;
//! `RUST_LOG=debug cargo bench --bench solvers -- e2e` logs the stage times.

#[path = "solvers/auto.rs"]
mod auto;
#[path = "solvers/dnn.rs"]
mod dnn;
#[path = "solvers/e2e.rs"]
mod e2e;
#[path = "solvers/outputs.rs"]
mod outputs;
#[path = "solvers/plot.rs"]
mod plot;
#[path = "solvers/stress.rs"]
mod stress;

use oneshot_brdf::solver::{by_name, cases::paper_trig};
use std::time::Instant;

/// Best wall time of `reps` runs, and the last result.
pub fn time_best<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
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
    // `RUST_LOG=debug` shows the stage times of the end-to-end section.
    env_logger::init();
    std::fs::create_dir_all("bench").ok();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let all = !["numerical", "dnn", "stress", "auto", "e2e", "outputs"]
        .iter()
        .any(|s| args.iter().any(|a| a == s));
    let want = |s: &str| all || args.iter().any(|a| a == s);
    if want("numerical") {
        numerical();
    }
    if want("dnn") {
        dnn::run();
    }
    if want("numerical") || want("dnn") {
        plot::plot();
    }
    if want("stress") {
        stress::run();
    }
    if want("auto") {
        auto::run();
    }
    if want("e2e") {
        e2e::run();
    }
    if want("outputs") {
        outputs::run();
    }
}

/// The numerical solvers at 64² … 4096² (α0 = 1°; also 10° at 256²) on one thread,
/// their observed convergence order, and `fmm2` at 4096² on every thread.
fn numerical() {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    one.install(numerical_one_core);
    let c = paper_trig(4096, 1.0);
    let p = c.problem();
    let s = by_name("fmm2").unwrap();
    let (t, sol) = time_best(3, || s.solve(&p).unwrap());
    println!(
        "\nfmm2 at 4096² on {} threads (set-up, seeding and copy-out in parallel; the march is one loop): {:.1} ms, max error {:.5} %",
        rayon::current_num_threads(),
        t * 1e3,
        c.errors(&sol.height_um).0 * 100.0
    );
}

fn numerical_one_core() {
    let solvers = [
        "fsm1", "fmm1", "fmm2", "fmm3", "msfm1", "msfm2", "msfm3", "fmm2dc1", "fmm2dc2", "fmm2dc3",
    ];
    let mut csv = String::from("solver,n,alpha0_deg,max_err_pct,rms_err_pct,time_ms\n");
    let mut rows: Vec<(String, usize, f64)> = Vec::new();
    println!("| solver | n | α0 | max error (% of peak) | RMS error (%) | time (ms, 1 core) |");
    println!("|---|---|---|---|---|---|");
    for n in [64usize, 128, 256, 512, 1024, 2048, 4096] {
        let alphas: &[f64] = if n == 256 { &[1.0, 10.0] } else { &[1.0] };
        for &a0 in alphas {
            let c = paper_trig(n, a0);
            for name in solvers {
                if n == 4096
                    && matches!(
                        name,
                        "fmm3" | "msfm1" | "msfm2" | "msfm3" | "fmm2dc2" | "fmm2dc3"
                    )
                {
                    continue;
                }
                let s = by_name(name).unwrap();
                let p = c.problem();
                let reps = if n <= 256 {
                    20
                } else if n <= 512 {
                    5
                } else {
                    1
                };
                let (t, sol) = time_best(reps, || s.solve(&p).unwrap());
                let (mx, rms) = c.errors(&sol.height_um);
                println!(
                    "| {name} | {n} | {a0}° | {:.5} | {:.5} | {:.2} |",
                    mx * 100.0,
                    rms * 100.0,
                    t * 1e3
                );
                csv.push_str(&format!(
                    "{name},{n},{a0},{:.6},{:.6},{:.4}\n",
                    mx * 100.0,
                    rms * 100.0,
                    t * 1e3
                ));
                if a0 == 1.0 {
                    rows.push((name.to_string(), n, mx * 100.0));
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
}
