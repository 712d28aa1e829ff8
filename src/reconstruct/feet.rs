//! The foot of a feature that the flat reference swallowed: slopes under the dead zone
//! θ_d read as flat, so a feature whose slope falls smoothly to the flat (no contact
//! line; the job drops the foot of a feature solved from one, and of a droplet's
//! mixed rim, [`crate::reconstruct::job::FOOT_RISE`]) starts its solve some height
//! above the true base. [`feet`] estimates that
//! height per feature from the slope profile just inside the rim, with its standard
//! uncertainty (GUM: a known systematic effect is corrected, and the correction's
//! uncertainty stays in the budget).
//!
//! **Model.** The rim (ring 0) is the feature's pixels with a 4-neighbour on the level
//! background (not on another feature, nor on a plateau it encloses), ring r those with
//! a 4-neighbour of the same feature in ring r − 1; the rings' spacing along the
//! normal is max(|cos φ|, |sin φ|) pixels for a rim at angle φ to the pixel grid (one
//! on a straight rim, 1/√2 on a diagonal one), read from the direction of θ's
//! gradient at every rim pixel. Beyond the rim, rings are w pixel rings wide, w the
//! slope's length α/α′ over [`RING_TAIL_PX`] (a straight line through rings of one
//! pixel first): the four rings then span the same share of the tail whatever the
//! pixel size, where rings of one pixel on fine pixels see too little of its bend for
//! the noise. The rings' mean slopes give the tail's shape κ and the rim's height
//! above the flat ([`crate::reconstruct::tail_fit`]: a family of tails exact on
//! linear, exponential and power-law falls, carried on as a Gaussian where the shape
//! is one's), uniform over a range [F, G]: the middle, with (G − F)/√12 in u. Its
//! standard
//! uncertainty is the spread of the same estimate over [`SECTORS`] sectors of the rim
//! (how much the foot under a pixel can differ from the feature's; less the part
//! the noise of each sector's own pixels explains, from draws as below, at most
//! ¾ of it), with a
//! [`MODEL_U_REL`] model term (the Gaussian's deviation, the spacing's reading, the
//! extrapolation to the rim), larger for a tail only a few pixels long
//! ([`SHARP_TAIL_PX2`]); the unit tests put linear, exponential and Gaussian tails on
//! 2, 4.7 and 9.4 µm pixels, and the coverage bench checks the simulated scenes.
//! Where the rim's slope is over [`WIDE_FOOT_SHARE`] of the feature's largest (a low
//! bump, its rim near its steepest circle), or the innermost ring's over
//! [`INNER_RING_SHARE`] (rings that reach the flank of a bump a few pixels across),
//! the slope inside cannot tell the tail: the
//! foot is taken uniform up to the larger of the family's height and that of an
//! exponential fall from the rim (κ at least 1), within the bound by the size below,
//! from the family's height where the slope inside still bends like a tail (α″ > 0),
//! from none where it bends towards its maximum: there α′ → 0 and both read far too
//! high (a Gaussian's rim inside √3σ; its foot with the rim at r, 1 … 2.45σ, is σ²/r²
//! of the size's bound, inside the range). The
//! solver already put the rim
//! pixels a step above their flat neighbours: the correction is the rim's height less
//! their mean solved |h| (never below 0), which keeps the step from being counted
//! twice. A feature too small for the rings (a ring past the rim under 3 pixels) has
//! an unknown foot (u NaN): its own size bounds nothing where it is a speck of noise
//! on another feature's foot. A rim the fit cannot read otherwise (a slope that does
//! not rise inward) gets at most its slope times the feature's equivalent radius,
//! half of it ± half. Heights µm, slopes dimensionless, distances pixels then µm.
//!
//! **Noise and calibration.** The whole rim's estimate (κ clamped to 0 … 1.5 there)
//! is propagated by Monte Carlo (GUM Supplement 1, [`RESAMPLES`] draws): every
//! ring's mean slope moves by a normal deviate of its standard uncertainty, the
//! image's θ noise over the ring's pixels
//! ([`crate::reconstruct::uncertainty::theta_noise_deg`]) with the calibration's
//! local error at the ring's θ (one error for all its pixels; `u_cal_deg`, from the
//! sweep's in-fit residuals around that θ). The foot stays the estimate from the
//! measured rings; half the draws' central 68 % interval, with their median's shift
//! from it, is its part of u: the curvature behind κ is a difference of
//! differences of the rings, which a calibration off by 0.002° at one ring can
//! double on a low tail. Where over 16 % of the draws cannot be read, the range of
//! shapes κ = 0 … 1.5 through a straight line fitted to the rings stands in.

use crate::grid::Grid;
pub use crate::reconstruct::rim_rings::{MAX_RING_WIDTH, RING_TAIL_PX, RINGS, SECTORS};
use crate::reconstruct::rim_rings::{Rings, pixel_rings, ring_width, rings, spacing_px};
use crate::reconstruct::tail_fit::{shape_range_um, tail_um};

/// Where the rim's slope is more than this share of the feature's largest, the dead
/// zone has swallowed the tail's bend (a low bump whose rim lies near its steepest
/// circle): the slope inside the rim no longer tells how the tail goes on, which may
/// be anything from a fall at once to an exponential one, and the foot is taken
/// uniform over that range.
pub const WIDE_FOOT_SHARE: f64 = 0.3;

/// Where the innermost ring's slope is more than this share of the feature's
/// largest, the rings reach past the tail into the feature's flank (a bump a few
/// pixels across, or a Gaussian whose rim lies inside 2.6σ): its bend there says
/// little of the tail beyond the rim, and the foot is taken uniform over the range of
/// tails as for [`WIDE_FOOT_SHARE`]. On exact Gaussian tails (σ of 4 … 60 pixels,
/// rims at 2.25 … 2.6σ) the family's height fell 14 … 72 % short where this share
/// was 0.39 … 0.87, beyond its model term; under it, within [`MODEL_U_REL`].
pub const INNER_RING_SHARE: f64 = 0.35;

/// The foot model's relative standard uncertainty (see the module doc).
pub const MODEL_U_REL: f64 = 0.1;

/// The model's relative uncertainty grows as SHARP_TAIL_PX2 / ℓ² for a tail whose
/// slope bends over ℓ pixels (ℓ = α′/α″ mid-span; none where α″ ≤ 0, as on a linear
/// tail, which the family holds exactly): four rings cannot follow a tail that bends
/// within a few pixels. Measured on exact tails (power law n = −3, exponential,
/// Gaussian beyond 3.3σ; σ, L 10 … 40 µm on 2 … 20 µm pixels): the estimate falls
/// short by at most 1.35/ℓ² (−23 % at ℓ = 2.35 px, −8 % at 4.1 px; the exponential
/// within 4 % at any ℓ); 4.3 keeps the margin the simulated pads need (with 2.2 a
/// 2 µm pad's foot pixels in `coverage/pads` were covered at 87 … 93 %). Under
/// ℓ = 2 px a power law's tail can read several times too high, within this term.
pub const SHARP_TAIL_PX2: f64 = 4.3;

/// A feature's foot, µm (≥ 0, away from the reference in the feature's direction).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Foot {
    /// The correction the height stage adds to the feature, µm.
    pub correction_um: f64,
    /// Its standard uncertainty, µm; NaN (unknown) for a feature too small for the
    /// rings.
    pub u_um: f64,
}

/// Every feature's [`Foot`] (index = label, 0 unused), from the angles (θ, degrees),
/// the solved heights `h_um`, the dead zone, the image's θ noise per pixel
/// (`noise_deg`, [`crate::reconstruct::uncertainty::theta_noise_deg`]) and the
/// calibration's local standard error at a θ, `u_cal_deg` (degrees; see the module
/// doc). A steep rim (three times
/// the dead zone's slope or more: a contact line) has no foot; a feature too small
/// for the rings has an unknown one (u NaN).
pub fn feet(
    theta_deg: &Grid<f64>,
    h_um: &Grid<f64>,
    label: &[u32],
    dead_deg: f64,
    noise_deg: &Grid<f64>,
    u_cal_deg: &dyn Fn(f64) -> f64,
) -> Vec<Foot> {
    let px_um = theta_deg.pixel_um();
    let a_d = (dead_deg.to_radians() / 2.0).tan();
    let depth = pixel_rings(label, theta_deg.nx(), theta_deg.ny());
    let noise = noise_deg;
    let first = rings(theta_deg, h_um, label, &depth, &[], noise.data());
    let width: Vec<usize> = first.iter().map(|r| ring_width(&r[0])).collect();
    let rims = if width.iter().all(|&w| w == 1) {
        first
    } else {
        // Wider rings where the feature is deep enough for them; rings of one pixel
        // where the wide ones past the rim come out too thin to read.
        let wide = rings(theta_deg, h_um, label, &depth, &width, noise.data());
        wide.into_iter()
            .zip(first)
            .map(|(w, one)| if spacing_px(&w[0]).is_some() { w } else { one })
            .collect()
    };
    rims.iter()
        .enumerate()
        .map(|(l, rims)| {
            if l == 0 || rims[0].n[0] == 0 {
                return Foot::default();
            }
            foot_of(rims, l as u64, a_d, px_um, u_cal_deg)
        })
        .collect()
}

/// One feature's foot from its whole rim `rims[0]` and its sectors (see the module
/// doc): the fitted tail's height from the measured rings, with [`RESAMPLES`] draws
/// of the rings' mean slopes within their noise and calibration uncertainty (half
/// their central 68 % interval and their median's shift as its part of u); the range of tail shapes through the
/// straight line where the draws cannot be read; and never an uncertainty above the
/// bound by the feature's size.
fn foot_of(
    rims: &[Rings; SECTORS + 1],
    seed: u64,
    a_d: f64,
    px_um: f64,
    u_cal_deg: &dyn Fn(f64) -> f64,
) -> Foot {
    let r = &rims[0];
    let a_rim = r.alpha[0] / r.n[0] as f64;
    if a_rim >= crate::reconstruct::contact::LINE_OVER_FLAT * a_d {
        return Foot::default();
    }
    if spacing_px(r).is_none() {
        // Too small for rings: its own size bounds nothing where it is a speck on
        // another feature's foot (a noise pixel over the threshold beside a low bump).
        return Foot {
            correction_um: 0.0,
            u_um: f64::NAN,
        };
    }
    let h_rim_um = r.h_rim_um / r.n_h.max(1) as f64;
    let cap_um = a_rim * (r.area_px as f64 / std::f64::consts::PI).sqrt() * px_um;
    let sigma = ring_sigma(r, u_cal_deg);
    // The bound by the size: at most the rim's slope times the equivalent radius.
    let mut best = (0.5 * cap_um, 0.5 * cap_um / 3f64.sqrt());
    let mut consider = |(f, u): (f64, f64)| {
        if f > 0.0 && f <= cap_um && u < best.1 {
            best = (f, u);
        }
    };
    // Where the rim is near the feature's steepest slope, the slope inside cannot
    // tell the tail: uniform over the range of tails (see the module doc).
    let inner = r.alpha[RINGS - 1] / r.n[RINGS - 1] as f64;
    let wide = a_rim > WIDE_FOOT_SHARE * r.alpha_max || inner > INNER_RING_SHARE * r.alpha_max;
    let range_of = |s: &Rings| {
        let tail = tail_um(s, px_um, true)?;
        if !wide {
            return Some(tail.range_um());
        }
        let f = tail.family_um;
        let hi = tail.long_um.max(tail.outward_um).max(f).min(cap_um);
        // A slope that bends towards its maximum (α″ ≤ 0) is no tail, nor one the
        // size cuts short: the fit is no lower bound there.
        Some((
            if tail.bend_px.is_finite() && f <= hi {
                f
            } else {
                0.0
            },
            hi,
        ))
    };
    let estimate = |s: &Rings| range_of(s).map(|(lo, hi)| (lo + hi) / 2.0);
    let drawn = resampled_um(r, &sigma, seed, &estimate);
    if let (Some((median, half)), Some((lo, hi)), Some(tail)) =
        (drawn, range_of(r), tail_um(r, px_um, true))
    {
        let (f, range) = ((lo + hi) / 2.0, (hi - lo) / 12f64.sqrt());
        // The draws' shift from the estimate shows its bias by the noise.
        let noise = half.hypot(median - f);
        // ℓ in rings: four rings follow a bend over so many of them.
        let ell = tail.bend_px / r.width as f64;
        let model = (MODEL_U_REL.max(SHARP_TAIL_PX2 / (ell * ell)) * f).max(range);
        let spread = spread_um(&rims[1..], px_um, f, seed);
        consider((f, spread.hypot(model).hypot(noise)));
    } else if let Some((lo, hi)) = shape_range_um(r, px_um) {
        let f = (lo + hi) / 2.0;
        let spread = spread_um(&rims[1..], px_um, f, seed);
        consider((f, ((hi - lo) / 12f64.sqrt()).hypot(spread)));
    }
    Foot {
        correction_um: (best.0 - h_rim_um).max(0.0),
        u_um: best.1,
    }
}

/// The standard deviation of the sectors' rim heights (µm) less the part their own
/// noise explains (the mean variance of [`draws_um`] of each sector's rings with the
/// image's noise, at most ¾ of the scatter; the calibration's error is common to
/// all): how much the foot under a pixel can differ from the feature's; half of
/// `foot_um` where fewer than half the sectors can be read.
fn spread_um(sectors: &[Rings], px_um: f64, foot_um: f64, seed: u64) -> f64 {
    let estimate = |s: &Rings| tail_um(s, px_um, false).map(|t| t.mid_um());
    let readable: Vec<(u64, &Rings, f64)> = (0u64..)
        .zip(sectors)
        .filter_map(|(k, s)| Some((k, s, estimate(s)?)))
        .collect();
    if readable.len() * 2 < sectors.len() {
        return 0.5 * foot_um;
    }
    let n = readable.len() as f64;
    let mean = readable.iter().map(|r| r.2).sum::<f64>() / n;
    let scatter = readable.iter().map(|r| (r.2 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    // Each sector's estimate moves with the noise of its own few pixels, which is no
    // difference of the foot: the scatter's expectation is the feet's own variance
    // plus the sectors' mean noise variance (method of moments). Each sector draws
    // with its own seed; one with any unreadable draw is left out (its interval
    // would be too wide), and at most ¾ of the scatter is taken as noise (the noise
    // map also holds some of a small bump's real bend).
    let noise: Vec<f64> = readable
        .iter()
        .map(|&(k, s, _)| {
            let seed = seed * (SECTORS as u64 + 1) + k + 1;
            draws_um(s, &ring_sigma(s, &|_| 0.0), seed, &estimate)
        })
        .filter(|d| d.last().is_some_and(|v| v.is_finite()))
        .map(|d| {
            let [lo, _, hi] = percentiles(&d);
            ((hi - lo) / 2.0).powi(2)
        })
        .collect();
    let own = if noise.is_empty() {
        0.0
    } else {
        noise.iter().sum::<f64>() / noise.len() as f64
    };
    (scatter - own.min(0.75 * scatter)).sqrt()
}

/// How many draws of the rings' mean slopes the foot's Monte Carlo reads.
pub const RESAMPLES: usize = 200;

/// The estimate over [`RESAMPLES`] draws of the rim's rings, each ring's mean slope
/// moved by a normal deviate of its standard uncertainty `sigma` (a Monte Carlo
/// propagation, GUM Supplement 1, which keeps the estimate's nonlinearity): the
/// median and half the central 68 % interval, µm; None where more than 16 % of the
/// draws cannot be read.
fn resampled_um(
    r: &Rings,
    sigma: &[f64; RINGS],
    seed: u64,
    estimate: &dyn Fn(&Rings) -> Option<f64>,
) -> Option<(f64, f64)> {
    let [lo, mid, hi] = percentiles(&draws_um(r, sigma, seed, estimate));
    hi.is_finite().then(|| (mid, (hi - lo) / 2.0))
}

/// The 16th, 50th and 84th percentiles of sorted draws (the central 68 % and the
/// median).
fn percentiles(v: &[f64]) -> [f64; 3] {
    [0.16, 0.5, 0.84].map(|p| v[((v.len() - 1) as f64 * p).round() as usize])
}

/// The [`RESAMPLES`] draws of [`resampled_um`], sorted, µm (∞ where a draw cannot be
/// read).
fn draws_um(
    r: &Rings,
    sigma: &[f64; RINGS],
    seed: u64,
    estimate: &dyn Fn(&Rings) -> Option<f64>,
) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut v: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            let mut draw = *r;
            for ((a, s), &n) in draw.alpha.iter_mut().zip(sigma).zip(&r.n) {
                let z: f64 = StandardNormal.sample(&mut rng);
                *a += z * s * n as f64;
            }
            estimate(&draw).unwrap_or(f64::INFINITY)
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The standard uncertainty of every ring's mean slope (tan α): the image's noise
/// over the ring's pixels (their summed variance) and the calibration's band
/// `u_cal_deg` at the ring's mean θ (one error for all of a ring's pixels).
fn ring_sigma(r: &Rings, u_cal_deg: &dyn Fn(f64) -> f64) -> [f64; RINGS] {
    std::array::from_fn(|i| {
        let n = r.n[i].max(1) as f64;
        let alpha = r.alpha[i] / n;
        let theta_deg = 2.0 * alpha.atan().to_degrees();
        let cal = (1.0 + alpha * alpha) * (u_cal_deg(theta_deg) / 2.0).to_radians();
        cal.hypot(r.noise_var[i].sqrt() / n)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`feet`] with the θ noise the angles themselves show.
    fn feet_of(
        theta: &Grid<f64>,
        h: &Grid<f64>,
        label: &[u32],
        dead_deg: f64,
        u_cal_deg: &dyn Fn(f64) -> f64,
    ) -> Vec<Foot> {
        let noise =
            crate::reconstruct::uncertainty::theta_noise_deg(theta, label, dead_deg, 9.0 / 8.0);
        feet(theta, h, label, dead_deg, &noise, u_cal_deg)
    }

    /// The true foot within ±2u of the correction.
    fn assert_covers(f: &Foot, truth: f64, case: &str) {
        assert!(
            (f.correction_um - truth).abs() <= 2.0 * f.u_um,
            "{case}: {f:?} vs {truth}"
        );
    }

    /// A tail: the slope (radians) at s µm inside the edge, the height gained from
    /// the edge to there (µm), and the true foot: the tail's height beyond the edge.
    type TestTail = (
        Box<dyn Fn(f64) -> f64 + Sync>,
        Box<dyn Fn(f64) -> f64 + Sync>,
        f64,
    );

    /// A disk of radius 60 px with the tail's slope and heights (the ideal solve: 0 at
    /// the edge, as if the reference plane ran to it).
    fn disk(tail: &TestTail, px: f64) -> (Grid<f64>, Grid<f64>, Vec<u32>) {
        disk_of(tail, px, 60)
    }

    /// The same on a disk of radius `r` px.
    fn disk_of(tail: &TestTail, px: f64, r: usize) -> (Grid<f64>, Grid<f64>, Vec<u32>) {
        let (n, c) = (2 * r + 21, (r + 10) as f64);
        let s_um = |x: usize, y: usize| (r as f64 - (x as f64 - c).hypot(y as f64 - c)) * px;
        let label: Vec<u32> = (0..n * n)
            .map(|k| u32::from(s_um(k % n, k / n) > 0.0))
            .collect();
        let inside = |x, y, v: f64| if s_um(x, y) > 0.0 { v } else { 0.0 };
        let theta = Grid::from_fn_par(n, n, px, |x, y| {
            inside(x, y, 2.0 * (tail.0)(s_um(x, y)).atan().to_degrees())
        });
        let h = Grid::from_fn_par(n, n, px, |x, y| inside(x, y, (tail.1)(s_um(x, y))));
        (theta, h, label)
    }

    /// A Gaussian bump's tail from `r_e` off its centre, scaled to slope `a0` there.
    fn gaussian(a0: f64, sigma: f64, r_e: f64) -> TestTail {
        let gauss_h = move |s: f64| {
            let r = r_e - s;
            a0 * sigma * sigma / r_e * (-(r * r - r_e * r_e) / (2.0 * sigma * sigma)).exp()
        };
        let foot = gauss_h(0.0);
        (
            Box::new(move |s| gauss_h(s) * (r_e - s) / sigma / sigma),
            Box::new(move |s| gauss_h(s) - foot),
            foot,
        )
    }

    /// A pad's tail, `h = H·exp(−(ρ/w)ⁿ)` from `r_e` off its centre, H such that the
    /// slope there is `a0`.
    fn pad(a0: f64, w: f64, order: f64, r_e: f64) -> TestTail {
        let q = move |s: f64| ((r_e - s) / w).powf(order);
        let top = a0 * r_e / (order * q(0.0) * (-q(0.0)).exp());
        let foot = top * (-q(0.0)).exp();
        (
            Box::new(move |s| top * order * q(s) / (r_e - s) * (-q(s)).exp()),
            Box::new(move |s| top * (-q(s)).exp() - foot),
            foot,
        )
    }

    fn tails() -> Vec<(&'static str, TestTail)> {
        let (a0, g, l, sigma) = (0.0015, 5e-5, 20.0, 150.0);
        vec![
            (
                "linear",
                (
                    Box::new(move |s| a0 + g * s),
                    Box::new(move |s| a0 * s + g * s * s / 2.0),
                    a0 * a0 / (2.0 * g),
                ),
            ),
            (
                "exponential",
                (
                    Box::new(move |s| a0 * (s / l).exp()),
                    Box::new(move |s| a0 * l * ((s / l).exp() - 1.0)),
                    a0 * l,
                ),
            ),
            ("gaussian", gaussian(a0, sigma, 3.2 * sigma)),
        ]
    }

    #[test]
    fn a_steep_rim_has_no_foot() {
        let steep: TestTail = (Box::new(|_| 0.04), Box::new(|s| 0.04 * s), 0.0);
        let (theta, h, label) = disk(&steep, 2.0);
        assert_eq!(
            feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1],
            Foot::default()
        );
    }

    /// On 2, 4.7 and 9.4 µm pixels: the exponential tail (20 µm long) is 2 pixels long
    /// on the coarsest, where a quadratic through the slopes read it 62 % short; the
    /// log of the slopes' (exact on the tail itself) reads its rings 4 % short, and U
    /// says how far it may be off.
    #[test]
    fn linear_exponential_and_gaussian_tails_are_found_within_their_u() {
        for px in [2.0, 4.7, 9.4] {
            for (name, tail) in tails() {
                let (theta, h, label) = disk(&tail, px);
                let f = feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1];
                let truth = tail.2;
                assert_covers(&f, truth, &format!("{name} at {px} µm"));
                if px < 5.0 {
                    assert!(f.u_um < 0.5 * truth, "{name} at {px} µm: {f:?} vs {truth}");
                }
            }
        }
    }

    /// Pads (super-Gaussians of order 2 … 8, rims where (ρ/w)ⁿ = 5 and the slope is
    /// 1.05 × a 0.12° dead zone's): a quadratic through the slopes read the feet of
    /// orders 2 … 6 7 … 24 % short (on 4.7 µm pixels beyond its ±2u); the log of the
    /// slopes' quadratic, carried outward as a Gaussian, 6 … 12 %, within ±2u. Order
    /// 8's rim is near its steepest slope: its foot is the wide range of tails.
    #[test]
    fn pad_tails_are_found_within_their_u_and_near_the_truth() {
        let a_d = (0.06f64).to_radians().tan();
        for px in [2.0, 4.7] {
            for (w, order) in [(150.0, 2.0), (150.0, 4.0), (250.0, 6.0), (120.0, 8.0)] {
                let r_e = w * 5f64.powf(1.0 / order);
                let r_px = (r_e / px).round() as usize;
                let tail = pad(1.05 * a_d, w, order, r_px as f64 * px);
                let (theta, h, label) = disk_of(&tail, px, r_px);
                let f = feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1];
                let (truth, case) = (tail.2, format!("n {order}, w {w} µm at {px} µm"));
                assert_covers(&f, truth, &case);
                if order < 7.0 {
                    let off = f.correction_um / truth - 1.0;
                    assert!(off.abs() < 0.15, "{case}: {f:?} vs {truth}");
                    assert!(f.u_um < 0.25 * truth, "{case}: {f:?} vs {truth}");
                }
            }
        }
    }

    /// Smooth polynomial bumps H·(1 − ρ²/R²)ᵐ meet the flat with a slope that falls as
    /// (R − ρ)ᵐ⁻¹ (κ = (m − 2)/(m − 1), the family's, 0 … ⅔): their rim's shape is no
    /// Gaussian's. Read within their u: m = 3 and 4 within 11 % (blended towards the
    /// slopes' reading below κ = 0.6); m = 2's foot at 4.7 µm, its slope gone within
    /// a pixel of the rim, is the wide range of tails (0.020 ± 0.013 µm for 0.002).
    #[test]
    fn polynomial_bump_edges_are_found_within_their_u() {
        let a_d = (0.06f64).to_radians().tan();
        for px in [2.0, 4.7] {
            for m in [2.0f64, 3.0, 4.0] {
                let (big_r, height) = (300.0, 3.0);
                let slope = move |rho: f64| {
                    let x = rho / big_r;
                    height * m * 2.0 * x / big_r * (1.0 - x * x).max(0.0).powf(m - 1.0)
                };
                let h_of = move |rho: f64| height * (1.0 - (rho / big_r).powi(2)).max(0.0).powf(m);
                // The rim: where the slope falls to 1.05 × the dead zone's.
                let mut r_e = big_r;
                while slope(r_e) < 1.05 * a_d {
                    r_e -= 0.01;
                }
                let foot = h_of(r_e);
                let tail: TestTail = (
                    Box::new(move |s| slope(r_e - s)),
                    Box::new(move |s| h_of(r_e - s) - foot),
                    foot,
                );
                let r_px = (r_e / px).round() as usize;
                let (theta, h, label) = disk_of(&tail, px, r_px);
                let f = feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1];
                let case = format!("m {m} at {px} µm");
                assert_covers(&f, foot, &case);
            }
        }
    }

    /// θ plus a noise uniform in ±0.003° on the feature, from a fixed hash of the
    /// pixel (SplitMix64's finaliser).
    fn with_noise(theta: &Grid<f64>) -> Grid<f64> {
        let n = theta.nx();
        let noise = |k: usize| {
            let mut z = (k as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            0.003 * ((z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
        };
        Grid::from_fn_par(n, theta.ny(), theta.pixel_um(), |x, y| {
            let t = *theta.get(x, y);
            if t > 0.0 { t + noise(y * n + x) } else { t }
        })
    }

    /// A rim whose two halves have different tails (linear and a long exponential:
    /// feet of 0.0225 and 0.0675 µm), in noise: the sectors' real difference is not
    /// taken for their noise, and ±U of the one correction holds the foot of either
    /// half (with no spread at all, U misses both).
    #[test]
    fn a_rim_of_two_tails_keeps_its_spread_in_noise() {
        let (a0, l) = (0.0015, 45.0);
        let long: TestTail = (
            Box::new(move |s| a0 * (s / l).exp()),
            Box::new(move |s| a0 * l * ((s / l).exp() - 1.0)),
            a0 * l,
        );
        let t = [tails().swap_remove(0), ("long", long)];
        for px in [2.0, 4.7] {
            let (lin, exp) = (disk(&t[0].1, px), disk(&t[1].1, px));
            let half = |a: &Grid<f64>, b: &Grid<f64>| {
                let c = a.nx() / 2;
                Grid::from_fn_par(a.nx(), a.ny(), px, |x, y| {
                    *if x < c { a.get(x, y) } else { b.get(x, y) }
                })
            };
            let theta = with_noise(&half(&lin.0, &exp.0));
            let f = feet_of(&theta, &half(&lin.1, &exp.1), &lin.2, 0.12, &|_| 0.0)[1];
            for truth in [t[0].1.2, t[1].1.2] {
                assert_covers(&f, truth, &format!("{px} µm"));
            }
        }
    }

    /// On fine pixels four rings of one pixel see too little of a Gaussian's bend for
    /// the noise (θ noise 0.0017° RMS per pixel, as a camera image's): at 2 µm the
    /// fit's curvature came out beyond the family and the foot was guessed (± 70 %).
    /// Wider rings read it.
    #[test]
    fn a_gaussian_tail_on_fine_noisy_pixels_is_read_not_guessed() {
        let (_, tail) = tails().swap_remove(2);
        for px in [1.0, 2.0] {
            let (theta, h, label) = disk(&tail, px);
            let noisy = with_noise(&theta);
            let f = feet_of(&noisy, &h, &label, 0.12, &|_| 0.0)[1];
            let truth = tail.2;
            assert_covers(&f, truth, &format!("{px} µm"));
            // A round bump's sectors differ by their own pixels' noise only, which is
            // no difference of the foot: u is near the model's 10 %, not the sectors'
            // scatter (0.135 of the foot when that was counted as one).
            assert!(f.u_um < 0.12 * truth, "{px} µm: {f:?} vs {truth}");
        }
    }

    /// A low bump whose rim (where the slope reaches the dead zone's) lies at 1.7σ, near
    /// its steepest circle and inside the slope's inflection (√3σ): the slope inside
    /// bends the wrong way to tell the tail, and the family's fit read the foot 50 %
    /// short with a u of 5 %. Now the foot is uniform from none to the exponential
    /// fall, u the range over √12: about f/√3 (wide, as the image cannot tell the
    /// tail; bounded by 0.6 of the foot).
    #[test]
    fn a_rim_near_the_steepest_slope_gets_the_range_of_tails() {
        let r_e = 1.7 * 150.0;
        let tail = gaussian(0.0015, 150.0, r_e);
        for px in [2.0, 4.7] {
            let (theta, h, label) = disk_of(&tail, px, (r_e / px).round() as usize);
            let f = feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1];
            let truth = tail.2;
            assert_covers(&f, truth, &format!("{px} µm"));
            assert!(f.u_um < 0.6 * truth, "{px} µm: {f:?} vs {truth}");
        }
    }

    /// A calibration curve off by ±0.0015° in a wave two sweep steps long (the
    /// smoother's bias where the hue turns fast): on a Gaussian's low tail (dead
    /// zone θ 0.18°) the rings' curvature came out many times the truth's and the foot
    /// read 0.33 µm for 0.06 µm, with a u of 0.06 µm. Its local error, propagated,
    /// covers it (without it, at 2 µm: 0.043 ± 0.0045 µm for 0.054 µm).
    #[test]
    fn a_calibration_wiggle_on_a_low_tail_is_covered_by_its_local_error() {
        let (sigma, dead_deg) = (110.0, 0.18f64);
        let a0 = (dead_deg.to_radians() / 2.0).tan();
        let r_e = 3.2 * sigma;
        let tail = gaussian(a0, sigma, r_e);
        let bias = |t: f64| 0.0015 * (std::f64::consts::TAU * t / 0.04).sin();
        for px in [2.0, 3.45] {
            let (theta, h, label) = disk_of(&tail, px, (r_e / px).round() as usize);
            let off = theta.map_par(|t| if *t > 0.0 { t + bias(*t) } else { 0.0 });
            let truth = tail.2;
            let f = feet_of(&off, &h, &label, dead_deg, &|_| 0.0015 / 2f64.sqrt())[1];
            assert_covers(&f, truth, &format!("{px} µm"));
            assert!(f.u_um < truth, "{px} µm: {f:?} vs {truth}");
        }
    }

    /// A low bump whose rim lies at 1.43σ, just outside its steepest circle (a
    /// 0.5 µm, σ 150 µm Gaussian under a 0.18° dead zone): the slope inside barely
    /// changes, and both the family's fit and the exponential fall read about twice
    /// the foot, which the range between them (u 0.04 µm) missed.
    #[test]
    fn a_rim_just_outside_the_steepest_circle_is_covered() {
        let sigma = 150.0;
        let r_e = 1.43 * sigma;
        let a0 = (0.09f64).to_radians().tan();
        let tail = gaussian(a0, sigma, r_e);
        for px in [3.45, 4.7] {
            let (theta, h, label) = disk_of(&tail, px, (r_e / px).round() as usize);
            let f = feet_of(&theta, &h, &label, 0.18, &|_| 0.0)[1];
            let truth = tail.2;
            assert_covers(&f, truth, &format!("{px} µm"));
            // Uniform from none to twice the estimate: u = f/√3, not the size's bound.
            assert!(f.u_um < 0.65 * truth, "{px} µm: {f:?} vs {truth}");
        }
    }

    /// Gaussians a few pixels across (σ 25 … 50 µm on 4.7 µm pixels) whose rim lies
    /// at 2.3 … 2.6σ: the rings reach the flank, where the slope no longer bends like
    /// the tail, and the family's height fell 21 … 66 % short with a u of 10 … 13 %
    /// in five of the nine (4 % of the pixels covered on such a bump in a simulated
    /// image). Where the innermost ring is over [`INNER_RING_SHARE`] of the largest
    /// slope the foot takes the range of tails.
    #[test]
    fn a_small_gaussian_whose_rings_reach_its_flank_is_covered() {
        let (px, a_d) = (4.7, (0.06f64).to_radians().tan());
        for sigma in [25.0f64, 35.0, 50.0] {
            for x in [2.3, 2.45, 2.6] {
                let r_px = (x * sigma / px).round() as usize;
                let tail = gaussian(1.05 * a_d, sigma, r_px as f64 * px);
                let (theta, h, label) = disk_of(&tail, px, r_px);
                let f = feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1];
                let truth = tail.2;
                assert_covers(&f, truth, &format!("σ {sigma} µm, rim {x}σ"));
                assert!(f.u_um < truth, "σ {sigma} µm, rim {x}σ: {f:?} vs {truth}");
            }
        }
    }

    /// A noise pixel over the threshold beside a low bump: its own size bounded its
    /// foot at 0.003 µm where it sat on 0.17 µm of the bump's. Too small for the
    /// rings, its foot is unknown.
    #[test]
    fn a_speck_has_an_unknown_foot() {
        let n = 9;
        let label: Vec<u32> = (0..n * n).map(|k| u32::from(k == 40)).collect();
        let theta = Grid::from_fn_par(n, n, 3.45, |x, y| if (x, y) == (4, 4) { 0.19 } else { 0.0 });
        let h = Grid::from_fn_par(n, n, 3.45, |_, _| 0.0);
        let f = feet_of(&theta, &h, &label, 0.18, &|_| 0.0)[1];
        assert!(f.u_um.is_nan() && f.correction_um == 0.0, "{f:?}");
    }

    #[test]
    fn the_solved_rim_height_is_not_added_twice() {
        let (_, tail) = tails().swap_remove(0);
        let (theta, h, label) = disk(&tail, 2.0);
        let f = feet_of(&theta, &h, &label, 0.12, &|_| 0.0)[1];
        assert!(f.correction_um > 0.0, "{f:?}");
        let step = 0.3 * f.correction_um;
        let stepped = h.map_par(|v| if *v > 0.0 { v + step } else { 0.0 });
        let g = feet_of(&theta, &stepped, &label, 0.12, &|_| 0.0)[1];
        assert!(
            (f.correction_um - g.correction_um - step).abs() < 1e-9,
            "{f:?} {g:?}"
        );
        assert!((f.u_um - g.u_um).abs() < 1e-9);
    }
}
