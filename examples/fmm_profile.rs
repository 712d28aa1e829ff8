//! Repeats one solve for profiling and prints the best, median and mean time per solve:
//! `cargo run --release --example fmm_profile -- fmm2 256 200` (solver, n, repetitions).
use oneshot_brdf::solver::{by_name, cases::paper_trig};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let name = a.get(1).map_or("fmm2", |s| s.as_str());
    let n: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(256);
    let reps: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(100);
    let c = paper_trig(n, 1.0);
    let s = by_name(name).unwrap();
    let p = c.problem();
    let mut ms: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = std::time::Instant::now();
            std::hint::black_box(s.solve(&p).unwrap());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    println!(
        "{name} {n}²: best {:.3} ms, median {:.3} ms, mean {mean:.3} ms per solve ({} solves)",
        ms[0],
        ms[ms.len() / 2],
        ms.len()
    );
}
