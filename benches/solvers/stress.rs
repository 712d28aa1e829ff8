//! Stress section of the solver benchmark: how each numerical solver's error responds
//! to θ noise, masked pixels, the slope scale, f32 storage on large grids, and fields
//! that provoke oscillation. Every figure goes to `bench/stress.csv` as
//! `test,parameter,solver,max_err_pct,extra`.

use oneshot_brdf::grid::Grid;
use oneshot_brdf::reconstruct::height::{HeightParams, Polarity, heights};
use oneshot_brdf::solver::cases::{Case, NoisePattern, cone, paper_trig, pyramid};
use oneshot_brdf::solver::fmm::{FastMarching, Stencil};
use oneshot_brdf::solver::{HeightSolver, Problem, by_name};

const SOLVERS: [&str; 10] = [
    "fsm1", "fmm1", "fmm2", "fmm3", "msfm1", "msfm2", "msfm3", "fmm2dc1", "fmm2dc2", "fmm2dc3",
];

fn solve(name: &str, c: &Case, slope: &[f64]) -> Vec<f64> {
    by_name(name)
        .unwrap()
        .solve(&Problem {
            slope,
            ..c.problem()
        })
        .unwrap()
        .height_um
}

pub fn run() {
    let mut csv = String::from("test,parameter,solver,max_err_pct,extra\n");
    let mut row = |t: &str, p: String, s: &str, e: f64, x: f64| {
        csv.push_str(&format!("{t},{p},{s},{:.6},{x:.6}\n", e * 100.0));
    };
    let head = |title: &str, extra: &str| {
        println!(
            "\n{title}\n\n| parameter | {} |{extra}",
            SOLVERS.join(" | ")
        );
        let cols = SOLVERS.len() + usize::from(!extra.is_empty());
        println!("|---|{}", "---|".repeat(cols));
    };

    head(
        "θ noise on Eq. 8 at 256², α0 = 1° (uniform, standard deviation σ): max error % of peak; \
         bound = noiseless error + reach × max|Δ tan α| (the solution is Lipschitz in the slope)",
        " bound |",
    );
    let c = paper_trig(256, 1.0);
    for sigma in [0.0, 0.001, 0.003, 0.01, 0.03, 0.1] {
        let (slope, worst) = c.noisy_slope(sigma, NoisePattern::Uniform);
        let mut line = format!("| {sigma}° |");
        for s in SOLVERS {
            let e = c.errors(&solve(s, &c, &slope)).0;
            row("noise", format!("{sigma}"), s, e, worst);
            line += &format!(" {:.4} |", e * 100.0);
        }
        let bound = c.reach_um * worst / c.peak_um;
        println!("{line} +{:.3} |", bound * 100.0);
    }

    head(
        "Masked pixels in Eq. 8 at 256², α0 = 1° (NaN θ at hashed positions, filled by the reconstruct \
         height stage, error over valid pixels; NaN in valid pixels counted)",
        " NaN in valid |",
    );
    for frac in [0.001, 0.01, 0.1] {
        let mut line = format!("| {}% |", frac * 100.0);
        let mut nan_valid = 0;
        for s in SOLVERS {
            let (e, nan) = masked(&c, frac, s);
            nan_valid += nan;
            row("masked", format!("{frac}"), s, e, nan as f64);
            line += &format!(" {:.4} |", e * 100.0);
        }
        println!("{line} {nan_valid} |");
    }

    head(
        "Slope scale on Eq. 8 at 256² (α0 from 0.01° to 30°; 2.99° is the filter's limit): max error % of peak",
        "",
    );
    for a0 in [0.01, 1.0, 2.99, 10.0, 30.0] {
        let c = paper_trig(256, a0);
        let mut line = format!("| α0 = {a0}° |");
        for s in SOLVERS {
            let e = c.errors(&solve(s, &c, &c.slope)).0;
            row("alpha0", format!("{a0}"), s, e, 0.0);
            line += &format!(" {:.5} |", e * 100.0);
        }
        println!("{line}");
    }

    head(
        "Fields that provoke oscillation, 256²: max error % of peak / oscillating part of the error \
         (max |e − 3×3 mean of e|, % of peak)",
        "",
    );
    let base = paper_trig(256, 1.0);
    let (checker, _) = base.noisy_slope(0.01, NoisePattern::Checkerboard);
    let cases: [(&str, Case, Option<Vec<f64>>); 3] = [
        ("cone, slope 0.03", cone(256, 0.03), None),
        ("pyramid, slope 0.03", pyramid(256, 0.03), None),
        ("Eq. 8 + checkerboard θ ±0.01°", base.clone(), Some(checker)),
    ];
    for (name, c, slope) in &cases {
        let slope = slope.as_ref().unwrap_or(&c.slope);
        let mut line = format!("| {name} |");
        for s in SOLVERS {
            let h = solve(s, c, slope);
            let (e, osc) = (c.errors(&h).0, c.oscillation(&h));
            row("oscillation", name.to_string(), s, e, osc * 100.0);
            line += &format!(" {:.4} / {:.4} |", e * 100.0, osc * 100.0);
        }
        println!("{line}");
    }

    println!(
        "\nf32 against f64 storage of the height field, fmm2 on Eq. 8, α0 = 1° (max error % of peak; \
         difference f32 − f64 storage; rounding the f64 result to f32 as height.tiff stores it):\n"
    );
    println!("| n | f64 storage | f32 storage | max |f32 − f64| | f64 → f32 output rounding |");
    println!("|---|---|---|---|---|");
    for n in [1024usize, 8192] {
        let c = paper_trig(n, 1.0);
        let p = c.problem();
        let h64 = FastMarching::new(2, Stencil::Four)
            .solve(&p)
            .unwrap()
            .height_um;
        let h32 = FastMarching {
            f32_storage: true,
            ..FastMarching::new(2, Stencil::Four)
        }
        .solve(&p)
        .unwrap()
        .height_um;
        let (e64, e32) = (c.errors(&h64).0, c.errors(&h32).0);
        let diff = h64
            .iter()
            .zip(&h32)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
            / c.peak_um;
        let round = h64
            .iter()
            .map(|a| (a - *a as f32 as f64).abs())
            .fold(0.0, f64::max)
            / c.peak_um;
        row("f32", format!("{n}"), "fmm2", e64, 0.0);
        row("f32", format!("{n}"), "fmm2-f32", e32, diff * 100.0);
        println!(
            "| {n} | {:.2e} % | {:.2e} % | {:.2e} % | {:.2e} % |",
            e64 * 100.0,
            e32 * 100.0,
            diff * 100.0,
            round * 100.0
        );
    }
    std::fs::write("bench/stress.csv", csv).unwrap();
}

/// Masks `frac` of the pixels of `c` (NaN θ), runs the reconstruct height stage and
/// returns (max error over valid pixels as a fraction of the peak, NaN heights in valid
/// pixels).
fn masked(c: &Case, frac: f64, solver: &str) -> (f64, usize) {
    let n = c.n;
    let theta = c.masked_theta_deg(frac);
    let grid = Grid::from_vec(n, n, c.spacing_um, theta.clone()).unwrap();
    let s = by_name(solver).unwrap();
    let pol = |_: usize, _: &[usize]| Polarity::Bump;
    let r = heights(
        &grid,
        &HeightParams {
            flat_theta_deg: 0.0,
            dead_zone_theta_deg: 0.0,
            solver: s.as_ref(),
            polarity: &pol,
            margin_px: 2,
            pins: &[],
            contact_line: true,
        },
    )
    .unwrap();
    let (mut worst, mut nan): (f64, usize) = (0.0, 0);
    for (k, h) in r.height_um.data().iter().enumerate() {
        if theta[k].is_nan() {
            continue;
        }
        if h.is_finite() {
            worst = worst.max((h - c.exact_um[k]).abs());
        } else {
            nan += 1;
        }
    }
    (worst / c.peak_um, nan)
}
