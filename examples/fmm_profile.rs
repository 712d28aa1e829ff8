//! Repeats one solve for profiling: `cargo run --release --example fmm_profile -- fmm2 256 200`.
use oneshot_brdf::solver::{by_name, cases::paper_trig};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let name = a.get(1).map_or("fmm2", |s| s.as_str());
    let n: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(256);
    let reps: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(100);
    let c = paper_trig(n, 1.0);
    let s = by_name(name).unwrap();
    let p = c.problem();
    let t = std::time::Instant::now();
    let mut acc = 0.0;
    for _ in 0..reps {
        acc += s.solve(&p).unwrap().height_um[n * n / 2 + n / 2];
    }
    println!(
        "{name} {n}²: {:.3} ms per solve ({acc:.3})",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
}
