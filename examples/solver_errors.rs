//! Quick look at solver errors on the paper's surface: `cargo run --release --example solver_errors`.
use oneshot_brdf::solver::{by_name, cases::paper_trig};
fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![256, 512, 1024]
    } else {
        sizes
    };
    for n in sizes {
        let c = paper_trig(n, 1.0);
        for name in ["fmm1", "fmm2", "fmm3", "fmm2dc1"] {
            let s = by_name(name).unwrap();
            let p = c.problem();
            let sol = s.solve(&p).unwrap();
            let (mx, rms) = c.errors(&sol.height_um);
            println!(
                "n={n} {name}: max {:.5}% rms {:.5}% time {:.2} ms",
                mx * 100.0,
                rms * 100.0,
                sol.report.elapsed.as_secs_f64() * 1e3
            );
        }
    }
}
