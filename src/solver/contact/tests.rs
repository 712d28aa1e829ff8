//! Tests of the contact-line locator on analytic caps ([`crate::solver::cases::cap`]:
//! exact θ, the analytic height as the reference) and on fields it must leave alone.

use super::*;
use crate::solver::by_name;
use crate::solver::cases::{Footprint, cap, cap_contact_deg, cone, paper_trig};

/// Max height error (share of the peak) of `auto` and of the contact-line solve, and
/// the located lines.
fn run(c: &crate::solver::cases::Case) -> (f64, f64, Vec<ContactLine>) {
    let p = c.problem();
    let before = c
        .errors(&by_name("auto").unwrap().solve(&p).unwrap().height_um)
        .0;
    let lines = contact_lines(&p);
    let after = c
        .errors(&solve_from_lines(&p, &lines, &[]).unwrap().height_um)
        .0;
    (before, after, lines)
}

/// The cap (2.5°, 1 mm footprint, 256² over ±1.2 mm) and its variations:
/// 0.5°–2.9°, off-centre, elliptic and turned, three-lobed. Each within 0.3 % of the
/// peak and 0.05° of the contact angle's mean along the line (1–2 % and a pixel-rim
/// mean before). Measured: 0.02–0.08 % and ≤ 0.002°.
#[test]
fn caps_at_256_are_within_a_third_of_a_percent_and_five_hundredths_of_a_degree() {
    let circle = |deg: f64, centre: [f64; 2]| (deg, Footprint::circle(centre, 1000.0));
    let ellipse = Footprint {
        centre_um: [60.0, 35.0],
        axes_um: [1050.0, 700.0],
        rot_deg: 30.0,
        lobes: vec![],
    };
    let lobed = Footprint {
        centre_um: [-80.0, 40.0],
        axes_um: [900.0, 800.0],
        rot_deg: 10.0,
        lobes: vec![(3, 0.06)],
    };
    for (deg, fp) in [
        circle(2.5, [0.0, 0.0]),
        circle(0.5, [0.0, 0.0]),
        circle(1.0, [0.0, 0.0]),
        circle(2.9, [0.0, 0.0]),
        circle(2.5, [137.0, -91.0]),
        (2.5, ellipse),
        (1.5, lobed),
    ] {
        let c = cap(256, deg, &fp);
        let (before, after, lines) = run(&c);
        assert_eq!(lines.len(), 1, "{deg}° {fp:?}");
        let (mean, lo, hi) = cap_contact_deg(deg, &fp);
        let a = lines[0].angle;
        eprintln!(
            "{deg}° {:?}: auto {:.3} %, contact line {:.3} %; angle {:.4}° for {mean:.4}° [{:.3}, {:.3}] for [{lo:.3}, {hi:.3}]",
            fp.axes_um,
            before * 100.0,
            after * 100.0,
            a.mean_deg,
            a.min_deg,
            a.max_deg
        );
        assert!(
            before > 0.01,
            "{deg}°: the pixel rim is 1–2 % off ({before})"
        );
        assert!(after <= 0.003, "{deg}° {fp:?}: {:.3} %", after * 100.0);
        assert!((a.mean_deg - mean).abs() <= 0.05, "{deg}° {fp:?}: {a:?}");
    }
}

/// A slope that falls to zero at the edge (the paper's surface) has no contact line and
/// is left to the solvers; a cone's foot (constant slope to the rim, a weld toe) has
/// one, and solving from it halves the error.
#[test]
fn a_slope_falling_to_zero_has_no_line_and_a_cone_foot_has_one() {
    assert!(contact_lines(&paper_trig(128, 1.0).problem()).is_empty());
    let c = cone(256, 0.03);
    let (before, after, lines) = run(&c);
    assert_eq!(lines.len(), 1);
    let a = lines[0].angle.mean_deg;
    assert!((a - 0.03f64.atan().to_degrees()).abs() < 1e-3, "{a}");
    assert!(after < 0.5 * before, "{after} vs {before}");
}

/// Rim cells that read a share of the slope (mixed pixels) make a mixed rim: the angle
/// is taken from further in, and no heights are given.
#[test]
fn a_rim_that_reads_low_is_mixed() {
    let mut c = cap(256, 2.5, &Footprint::circle([0.0, 0.0], 1000.0));
    let n = c.n;
    let rim: Vec<usize> = (0..n * n)
        .filter(|&k| {
            c.cells[k] == Cell::Unknown
                && nbrs4(k, n, n)
                    .into_iter()
                    .flatten()
                    .any(|q| c.cells[q] == Cell::Reference)
        })
        .collect();
    for (i, k) in rim.iter().enumerate() {
        c.slope[*k] *= [0.2, 0.5, 0.8][i % 3];
    }
    let lines = contact_lines(&c.problem());
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0].rim, Rim::Mixed);
    assert!(lines[0].fixed.is_empty());
    assert!(
        (lines[0].angle.mean_deg - 2.5).abs() < 0.02,
        "{:?}",
        lines[0].angle
    );
}

/// Rim cells that read a little off the interior (pixels whose mixed colour still
/// reads most of the jump) keep a sharp line with its heights, but the angle comes
/// from further in, with the line's own reading beside it; exact rims read the model
/// and keep the angle at the line.
#[test]
fn a_rim_off_the_interior_reads_its_angle_from_further_in() {
    let mut c = cap(256, 2.5, &Footprint::circle([0.0, 0.0], 1000.0));
    let exact = contact_lines(&c.problem());
    assert_eq!(exact.len(), 1);
    assert_eq!(
        (exact[0].angle.from_cells, exact[0].angle.at_rim_deg),
        (0.0, None)
    );
    assert!(exact[0].angle.rim_residual_deg == 0.0);
    let n = c.n;
    for k in 0..n * n {
        let on_rim = c.cells[k] == Cell::Unknown
            && nbrs4(k, n, n)
                .into_iter()
                .flatten()
                .any(|q| c.cells[q] == Cell::Reference);
        if on_rim {
            // 0.05° low: a small share of the slope, far above an exact rim's residual.
            c.slope[k] = (c.slope[k].atan() - 0.05f64.to_radians()).tan();
        }
    }
    let lines = contact_lines(&c.problem());
    assert_eq!(lines.len(), 1);
    let l = &lines[0];
    assert_eq!(l.rim, Rim::Sharp);
    assert!(!l.fixed.is_empty());
    assert_eq!(l.angle.from_cells, MIXED_FROM_CELLS);
    assert!((l.angle.mean_deg - 2.5).abs() < 0.02, "{:?}", l.angle);
    let at_rim = l.angle.at_rim_deg.expect("the line's own reading is kept");
    assert!(at_rim < l.angle.mean_deg, "{:?}", l.angle);
}

/// Cells `(x, y) -> Some(slope)` inside, reference elsewhere, on an n×n grid.
fn grid(n: usize, f: impl Fn(f64, f64) -> Option<f64>) -> (Vec<f64>, Vec<Cell>) {
    (0..n * n)
        .map(|k| match f((k % n) as f64, (k / n) as f64) {
            Some(s) => (s, Cell::Unknown),
            None => (0.0, Cell::Reference),
        })
        .unzip()
}

fn problem<'a>(n: usize, slope: &'a [f64], cells: &'a [Cell]) -> Problem<'a> {
    Problem {
        nx: n,
        ny: n,
        spacing_um: 5.0,
        slope,
        cells,
    }
}

/// Two droplets in one problem get a line each; a droplet cut by the grid's border, a
/// ring (reference inside it) and a crescent (not star-shaped about its centroid) get
/// none.
#[test]
fn one_line_per_whole_droplet_and_none_for_cut_ringed_or_crescent_rims() {
    let n = 160;
    let drop = |x: f64, y: f64, cx: f64, cy: f64, r: f64| {
        let d = (x - cx).hypot(y - cy);
        (d < r).then(|| 0.04 + 0.02 * d / r)
    };
    let (s, c) = grid(n, |x, y| {
        drop(x, y, 45.0, 50.0, 30.0).or(drop(x, y, 115.0, 100.0, 38.0))
    });
    let lines = contact_lines(&problem(n, &s, &c));
    assert_eq!(lines.len(), 2);
    for l in &lines {
        let r = (l.curve.area() / std::f64::consts::PI).sqrt();
        assert!((r - 30.0).abs() < 0.1 || (r - 38.0).abs() < 0.1, "{r}");
        assert!((l.angle.mean_deg - 0.06f64.atan().to_degrees()).abs() < 0.01);
    }
    let (s, c) = grid(n, |x, y| drop(x, y, 20.0, 80.0, 30.0));
    assert!(
        contact_lines(&problem(n, &s, &c)).is_empty(),
        "cut by the border"
    );
    let ring = |x: f64, y: f64| {
        let d = (x - 80.0).hypot(y - 80.0);
        (d > 20.0 && d < 50.0).then_some(0.05)
    };
    let (s, c) = grid(n, ring);
    assert!(contact_lines(&problem(n, &s, &c)).is_empty(), "ring");
    let crescent = |x: f64, y: f64| {
        let outer = (x - 80.0).hypot(y - 80.0) < 50.0;
        let bite = (x - 110.0).hypot(y - 80.0) < 40.0;
        (outer && !bite).then_some(0.05)
    };
    let (s, c) = grid(n, crescent);
    assert!(contact_lines(&problem(n, &s, &c)).is_empty(), "crescent");
}

/// A sweep over random droplets (contact angle 0.5°–2.9°, semi-axes 0.4–1 mm and
/// aspect 0.45–1, turned, off-centre, every other one three- to five-lobed) at 128²,
/// 256² and 384² over ±1.2 mm, printing auto's and the contact line's max height
/// error and the contact angle's error:
/// `cargo test --release --lib contact::tests::sweep -- --ignored --nocapture`.
#[test]
#[ignore]
fn sweep() {
    let mut seed: u64 = 12345;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut worst = [(0.0f64, 0.0f64); 3];
    for trial in 0..60 {
        let n = [128, 256, 384][trial % 3];
        let deg = 0.5 + 2.4 * rnd();
        let a = 400.0 + 600.0 * rnd();
        let fp = Footprint {
            centre_um: [300.0 * (rnd() - 0.5), 300.0 * (rnd() - 0.5)],
            axes_um: [a, a * (0.45 + 0.55 * rnd())],
            rot_deg: 180.0 * rnd(),
            lobes: if trial % 2 == 1 {
                vec![(3 + (rnd() * 3.0) as u32, 0.08 * rnd())]
            } else {
                vec![]
            },
        };
        let c = cap(n, deg, &fp);
        let (before, after, lines) = run(&c);
        let Some(l) = lines.first() else {
            eprintln!("{trial}: n {n} {deg:.2}° {fp:?}: no line");
            continue;
        };
        let da = l.angle.mean_deg - cap_contact_deg(deg, &fp).0;
        let w = &mut worst[trial % 3];
        *w = (w.0.max(after), w.1.max(da.abs()));
        eprintln!(
            "{trial}: n {n} {deg:.2}° axes {:.0}×{:.0} lobes {:?}: auto {:.3} %, contact line {:.3} % (order {}), angle {da:+.4}°",
            fp.axes_um[0],
            fp.axes_um[1],
            fp.lobes,
            before * 100.0,
            after * 100.0,
            l.curve.order()
        );
    }
    for (n, w) in [128, 256, 384].iter().zip(worst) {
        eprintln!("n = {n}: worst {:.3} %, {:.4}°", w.0 * 100.0, w.1);
    }
}
