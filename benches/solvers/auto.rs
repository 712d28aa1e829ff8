//! `auto` section of the solver benchmark: `fmm2`, `fmm2dc2` and `auto` on smooth,
//! rough, terraced, creased, capped, conical and noisy fields at 128², 256² and 512²,
//! each against the fine-grid reference of its own samples (4× refined,
//! `solver::fields`), or the exact solution where one exists (paper, cone). Prints a
//! markdown table and writes `bench/auto.csv`.

use oneshot_brdf::solver::by_name;
use oneshot_brdf::solver::cases::{Case, NoisePattern, cone, paper_trig};
use oneshot_brdf::solver::fields::{Field, refined_reference, stress_fields};

const SOLVERS: [&str; 3] = ["fmm2", "fmm2dc2", "auto"];

fn cases(n: usize) -> Vec<(String, Case)> {
    let mut all: Vec<(String, Case)> = stress_fields()
        .into_iter()
        .map(|(k, f)| (k.to_string(), f.sample(n)))
        .collect();
    for seed in 3..6 {
        let f = Field::Rough {
            peak_um: 10.0,
            share: 0.02 * seed as f64,
            seed,
        };
        all.push((format!("rough-{seed}"), f.sample(n)));
    }
    all.push(("paper".into(), paper_trig(n, 1.0)));
    all.push(("cone".into(), cone(n, 0.03)));
    for sigma in [0.005, 0.05] {
        let mut c = paper_trig(n, 1.0);
        c.slope = c.noisy_slope(sigma, NoisePattern::Uniform).0;
        c.exact_um = refined_reference(n, n, c.spacing_um, &c.slope, &c.cells);
        all.push((format!("paper+noise {sigma}°"), c));
    }
    all
}

pub fn run() {
    let mut csv = String::from("n,field,solver,max_err_pct,time_ms\n");
    println!("\n| n | field | fmm2 | fmm2dc2 | auto | auto/fmm2 | auto ms |");
    println!("|---|---|---|---|---|---|---|");
    for n in [128, 256, 512] {
        for (name, c) in cases(n) {
            let mut errs = Vec::new();
            let mut auto_ms = 0.0;
            for s in SOLVERS {
                let solver = by_name(s).expect("a known solver");
                let (t, sol) = super::time_best(3, || solver.solve(&c.problem()).unwrap());
                let e = c.errors(&sol.height_um).0;
                csv.push_str(&format!("{n},{name},{s},{:.6},{:.3}\n", e * 100.0, t * 1e3));
                errs.push(e);
                auto_ms = t * 1e3;
            }
            println!(
                "| {n} | {name} | {:.4} % | {:.4} % | {:.4} % | {:.2} | {auto_ms:.1} |",
                errs[0] * 100.0,
                errs[1] * 100.0,
                errs[2] * 100.0,
                errs[2] / errs[0]
            );
        }
    }
    std::fs::write("bench/auto.csv", csv).expect("bench/auto.csv is writable");
}
