//! The uncertainty of every height (GUM, JCGM 100:2008): a standard uncertainty u per
//! pixel from the angle's uncertainty, propagated through the solve, and the expanded
//! uncertainty U = k·u (k = 2, about 95 %) that `uncertainty.tiff` holds, µm.
//!
//! **Sources**, per pixel, in θ (degrees) unless said:
//! * *random*: the image's own θ noise, measured from the local spread inside the
//!   features: r = θ − (3×3 mean) has variance 8/9·σ² for independent noise, and is
//!   blind to planes; σ²(p) is the mean r² over a (2·[`NOISE_RADIUS_PX`] + 1)²
//!   window of pixels whose 3×3 neighbourhood lies inside a feature above the dead
//!   zone (a feature's median where a window has none), times the noise shape's
//!   variance factor ([`crate::reconstruct::noise_shape`]: 9/8 for independent
//!   pixels, more where the camera correlates neighbours, whose r sees less of the
//!   noise). The slopes' curvature also reads in r (∇²θ/3): small beside
//!   independent noise, but multiplied by the factor it makes σ conservative where
//!   the noise is strongly correlated (measured: 2.2 × at a Gaussian correlation of
//!   σ 1.5 px on the paper's surface, whose coverage then reads 99 %).
//! * *calibration*: the calibration's band u_cal(θ), the fitted curve's standard
//!   uncertainty per θ bin ([`crate::calib::band`]) with the repeatability (`fit.json`
//!   residuals; the held-out RMS per bin in a version-2 file, the global held-out RMS
//!   in a version-1 file).
//! * *dead zone*: slopes under the dead zone θ_d read as flat, a one-sided error of at
//!   most tan(θ_d/2) per unit length, taken as uniform (u = bound/√3), on a feature's
//!   pixels that read flat. Outside a feature's rim the reference plane swallows its
//!   foot: [`crate::reconstruct::feet`] gives the correction (which the height stage
//!   adds to the feature: GUM corrects known systematic effects) and its uncertainty.
//! * *pixel size*: a relative uncertainty of the pixel size scales the heights.
//! * *edge position* (per feature, `reconstruct::feature_u`): a feature solved from
//!   its fitted contact line moves with the line, tan β times the line's position
//!   uncertainty (the rim's scatter, and a pixel's half-diagonal where the rim pixels
//!   read off the interior, as pixels that integrate over their area do); a steep rim
//!   with no line starts its heights at its pixels, whose place on the edge is known
//!   to that half-diagonal too.
//!
//! **Propagation.** The height is the integral of f = tan α along its characteristic
//! back to the reference, and to first order a change δf of the slope changes it by
//! ∫ δf ds along the same characteristic: the difference of two solves, one with f + δf.
//! A systematic error (calibration, dead zone) adds along the path: δf = sec²α·u_α.
//! Independent noise adds in quadrature: the variance is Δs·∫ g² ds with g = sec²α·σ_α,
//! the solve of f + Δs·τ·g² (the bound for one path; the solver's averaging of
//! neighbouring paths makes the real variance smaller), τ the noise shape's path
//! factor: 1 for independent pixels, the sum of the correlations along a path for a
//! camera that correlates neighbours. The solve itself has a
//! truncation error that grows along the path (fmm2's: 0.003 µm on the paper's 11 µm
//! surface at 256² with exact angles), estimated as the difference from a solve of the
//! same angles by fmm2's defect correction (fmm2dc1; fmm2dc2 where fmm2dc1 is the
//! solver): an upper bound on camera images, where the correction also moves with the
//! noise. Three extra solves in all (a fourth for a frame cut, below); a part that is
//! not finite makes U NaN (unknown), never 0. U = k·u with u² = u_random² +
//! u_systematic² + u_solve² + u_foot² + (u_rel·h)², plus a frame cut's range, plus
//! where the lens blurs the image the change a second blur gives the height
//! ([`crate::reconstruct::blur`]: a bias, added to U).
//!
//! **Bounds, not errors** (`reconstruct::job`). A feature cut by the frame is solved
//! from inside it only: its heights near the cut are the least over paths within the
//! frame, an upper bound of the magnitude where the true path comes from beyond. A
//! fourth solve pins the cut's pixels at the level (the least the truth can be there)
//! and U grows by the range between the two, added to U (a bound, not a deviation),
//! so the truth stays inside; U is NaN where that solve fails or leaves a pixel
//! unreached (a feature standing on another and cut itself is left as it is).
//! Heights resting on slopes over the range are lower bounds by an unknown amount: U
//! is NaN there (along a characteristic the height away from the feature's base only
//! grows, so: the feature's pixels at or above the lowest of its over-range pixels),
//! and such a feature has no U of its peak or volume. So are heights that may rest on
//! a patch of more than [`crate::reconstruct::feature_u::FILLED_PATCH_MAX_PX`] pixels
//! without a valid angle (clipped, dark), which the solve fills from its neighbours:
//! the feature's pixels at or above the lowest of the patch's border (an
//! over-exposed paper surface read 4.41 ± 0.51 µm for 9.72 µm that way).

use crate::grid::Grid;
use crate::reconstruct::noise_shape::{NoiseShape, local_spread};

/// Half-width of the window the local θ noise is averaged over, pixels.
pub const NOISE_RADIUS_PX: usize = 4;

/// Coverage factor of the expanded uncertainty.
pub const K: f64 = 2.0;

/// What the uncertainty model needs besides the angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UncertaintyParams {
    /// The calibration's standard uncertainty of θ, degrees (0 for an angle field).
    pub calibration_u_theta_deg: f64,
    /// θ at or below which a pixel reads flat, degrees.
    pub dead_zone_theta_deg: f64,
    /// Relative standard uncertainty of the pixel size.
    pub pixel_u_rel: f64,
    /// How the noise spreads over neighbouring pixels: its path factor τ scales the
    /// random part ([`crate::reconstruct::noise_shape`]).
    pub noise_shape: NoiseShape,
}

/// The model's inputs as measured on this image, for the report.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct UncertaintyBudget {
    /// Coverage factor of every U.
    pub k: f64,
    /// Median local θ noise inside the features, degrees.
    pub theta_noise_median_deg: f64,
    /// The calibration's standard uncertainty of θ, degrees.
    pub calibration_u_theta_deg: f64,
    /// The dead zone, θ degrees.
    pub dead_zone_theta_deg: f64,
    /// Relative standard uncertainty of the pixel size.
    pub pixel_u_rel: f64,
    /// How the noise spreads over neighbouring pixels (measured on the background, or
    /// independent pixels assumed where `measured_px` is 0).
    pub noise_shape: NoiseShape,
    /// The lens's blur read from the image's colours; null where it cannot be read
    /// (a calibration without its colour locus, too few sloped pixels, angle fields).
    pub blur: Option<crate::reconstruct::blur::BlurEstimate>,
}

/// The slope perturbations whose solves give the propagated uncertainty.
pub struct Perturbations {
    /// θ (degrees) with the random part's Δs·τ·g² added to tan α (feature pixels above
    /// the dead zone only, so the segmentation does not change).
    pub random_theta_deg: Grid<f64>,
    /// θ with the systematic part sec²α·u_α added to tan α, and the dead zone's
    /// tan(θ_d/2)/√3 on the feature pixels that read flat.
    pub systematic_theta_deg: Grid<f64>,
    /// Local θ noise, degrees (NaN off the features).
    pub noise_deg: Grid<f64>,
}

fn live(theta: f64, label: u32, dead_deg: f64) -> bool {
    label > 0 && theta.is_finite() && theta > dead_deg
}

/// The local θ noise of every feature pixel, degrees (see the module doc).
/// `variance_factor` is σ² over the local spread's mean square (the noise shape's,
/// 9/8 for independent pixels).
pub fn theta_noise_deg(
    theta_deg: &Grid<f64>,
    label: &[u32],
    dead_deg: f64,
    variance_factor: f64,
) -> Grid<f64> {
    let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
    let t = theta_deg.data();
    let ok = |k: usize| live(t[k], label[k], dead_deg);
    // r² where the whole 3×3 neighbourhood is live, else NaN.
    let value = |x: usize, y: usize| {
        let q = y * nx + x;
        ok(q).then(|| t[q])
    };
    let r2: Vec<f64> = (0..nx * ny)
        .map(|k| {
            let (x, y) = (k % nx, k / nx);
            if x == 0 || y == 0 || x + 1 == nx || y + 1 == ny {
                return f64::NAN;
            }
            local_spread(value, x, y).map_or(f64::NAN, |r| r * r)
        })
        .collect();
    let mean = box_mean(&r2, nx, ny, NOISE_RADIUS_PX);
    let mut per_label: std::collections::BTreeMap<u32, Vec<f64>> = Default::default();
    for k in 0..nx * ny {
        if label[k] > 0 && mean[k].is_finite() {
            per_label.entry(label[k]).or_default().push(mean[k]);
        }
    }
    let median: std::collections::BTreeMap<u32, f64> = per_label
        .into_iter()
        .map(|(l, mut v)| {
            v.sort_by(f64::total_cmp);
            (l, v[v.len() / 2])
        })
        .collect();
    let data = (0..nx * ny)
        .map(|k| match label[k] {
            0 => f64::NAN,
            l => {
                let m = if mean[k].is_finite() {
                    mean[k]
                } else {
                    median.get(&l).copied().unwrap_or(0.0)
                };
                (m * variance_factor).sqrt()
            }
        })
        .collect();
    Grid::from_vec(nx, ny, theta_deg.pixel_um(), data).expect("sized")
}

/// The mean of the finite values in a (2r + 1)² box around every pixel (NaN where the
/// box has none), by summed-area tables.
fn box_mean(v: &[f64], nx: usize, ny: usize, r: usize) -> Vec<f64> {
    let w = nx + 1;
    let (mut s, mut c) = (vec![0.0; w * (ny + 1)], vec![0u32; w * (ny + 1)]);
    for y in 0..ny {
        for x in 0..nx {
            let (val, n) = if v[y * nx + x].is_finite() {
                (v[y * nx + x], 1)
            } else {
                (0.0, 0)
            };
            let k = (y + 1) * w + x + 1;
            s[k] = val + s[k - 1] + s[k - w] - s[k - w - 1];
            c[k] = n + c[k - 1] + c[k - w] - c[k - w - 1];
        }
    }
    (0..nx * ny)
        .map(|k| {
            let (x, y) = (k % nx, k / nx);
            let (x0, y0, x1, y1) = (
                x.saturating_sub(r),
                y.saturating_sub(r),
                (x + r + 1).min(nx),
                (y + r + 1).min(ny),
            );
            let sum = s[y1 * w + x1] - s[y0 * w + x1] - s[y1 * w + x0] + s[y0 * w + x0];
            let n = c[y1 * w + x1] + c[y0 * w + x0] - c[y0 * w + x1] - c[y1 * w + x0];
            if n > 0 { sum / n as f64 } else { f64::NAN }
        })
        .collect()
}

/// θ (degrees) whose tan(θ/2) is tan(θ₀/2) + `df`.
fn add_slope(theta_deg: f64, df: f64) -> f64 {
    2.0 * ((theta_deg.to_radians() / 2.0).tan() + df)
        .atan()
        .to_degrees()
}

/// The two perturbed θ fields of the propagation (see the module doc); `u_cal_deg`
/// gives the calibration's standard uncertainty at a θ (degrees), `noise_deg` the
/// image's θ noise ([`theta_noise_deg`] with `p`'s dead zone: the feet read it too).
pub fn perturbations(
    theta_deg: &Grid<f64>,
    label: &[u32],
    p: &UncertaintyParams,
    u_cal_deg: &dyn Fn(f64) -> f64,
    noise_deg: Grid<f64>,
) -> Perturbations {
    let ds_um = theta_deg.pixel_um();
    let dead_slope = (p.dead_zone_theta_deg.to_radians() / 2.0).tan() / 3f64.sqrt();
    let mut random = theta_deg.clone();
    let mut systematic = theta_deg.clone();
    for (k, &t) in theta_deg.data().iter().enumerate() {
        if label[k] == 0 || !t.is_finite() {
            continue;
        }
        if t <= p.dead_zone_theta_deg {
            systematic.data_mut()[k] = add_slope(t, dead_slope);
            continue;
        }
        let sec2 = 1.0 + (t.to_radians() / 2.0).tan().powi(2);
        let g = sec2 * (noise_deg.data()[k] / 2.0).to_radians();
        random.data_mut()[k] = add_slope(t, ds_um * g * g * p.noise_shape.path_factor);
        let u_sys = sec2 * (u_cal_deg(t) / 2.0).to_radians();
        systematic.data_mut()[k] = add_slope(t, u_sys);
    }
    Perturbations {
        random_theta_deg: random,
        systematic_theta_deg: systematic,
        noise_deg,
    }
}

/// Combines the parts into the expanded uncertainty U = K·u of every height, µm (NaN
/// where the height is NaN): `h` the heights, `h_random` and `h_systematic` the solves
/// of the perturbed fields, `h_reference` the same angles through a solver of another
/// order (their difference is the solve's truncation error), `foot_u` the feet's
/// standard uncertainties per label (index 0 unused).
pub fn expanded_um(
    h: &Grid<f64>,
    h_random: &Grid<f64>,
    h_systematic: &Grid<f64>,
    h_reference: &Grid<f64>,
    label: &[u32],
    foot_u: &[f64],
    pixel_u_rel: f64,
) -> Grid<f64> {
    let data = h
        .data()
        .iter()
        .enumerate()
        .map(|(k, &v)| {
            if !v.is_finite() {
                return f64::NAN;
            }
            if label[k] == 0 {
                return 0.0;
            }
            let var = (h_random.data()[k] - v).abs();
            let sys = h_systematic.data()[k] - v;
            let foot = foot_u.get(label[k] as usize).copied().unwrap_or(0.0);
            let solve = h_reference.data()[k] - v;
            let u2 = var + sys * sys + solve * solve + foot * foot + (pixel_u_rel * v).powi(2);
            if u2.is_finite() {
                K * u2.sqrt()
            } else {
                f64::NAN
            }
        })
        .collect();
    Grid::from_vec(h.nx(), h.ny(), h.pixel_um(), data).expect("sized")
}

/// How well `uncertainty.tiff` covers the truth on one frame: valid feature pixels
/// (U > 0: the level background is h = 0 by definition), those whose true height lies
/// within ±U, the absolute errors and U of them all (for medians), and the pixels
/// with a height whose U is unknown (NaN), which the share leaves out.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Coverage {
    /// Feature pixels with a valid height.
    pub pixels: usize,
    /// Of them, those with |truth − h| ≤ U.
    pub covered: usize,
    /// |truth − h| of every pixel counted, µm.
    pub errors_um: Vec<f64>,
    /// U of every pixel counted, µm.
    pub u_um: Vec<f64>,
    /// Pixels with a valid height and an unknown U.
    pub unknown: usize,
}

impl Coverage {
    /// Adds a frame: the true heights, the reconstructed ones and their U, µm.
    pub fn add(&mut self, truth: &Grid<f32>, h: &Grid<f32>, u: &Grid<f32>) {
        for ((&t, &v), &uu) in truth.data().iter().zip(h.data()).zip(u.data()) {
            let (t, v, uu) = (t as f64, v as f64, uu as f64);
            if v.is_finite() && uu.is_nan() {
                self.unknown += 1;
            } else if v.is_finite() && uu > 0.0 {
                self.pixels += 1;
                self.covered += usize::from((t - v).abs() <= uu);
                self.errors_um.push((t - v).abs());
                self.u_um.push(uu);
            }
        }
    }

    /// The share of pixels covered.
    pub fn share(&self) -> f64 {
        self.covered as f64 / self.pixels.max(1) as f64
    }

    /// The share of the pixels with a height and a U or an unknown one whose U is
    /// unknown.
    pub fn unknown_share(&self) -> f64 {
        self.unknown as f64 / (self.pixels + self.unknown).max(1) as f64
    }

    /// The median |error| and the median U, µm.
    pub fn medians_um(&self) -> (f64, f64) {
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        (median(&self.errors_um), median(&self.u_um))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn a_part_that_is_not_finite_makes_u_unknown_not_zero() {
        let g = |v: Vec<f64>| Grid::from_vec(3, 1, 1.0, v).unwrap();
        let h = g(vec![0.0, 2.0, 3.0]);
        let u = expanded_um(
            &h,
            &g(vec![0.0, 2.0 + 1e-6, 3.0 + 1e-6]),
            &g(vec![0.0, 2.01, 3.01]),
            &g(vec![0.0, f64::NAN, 3.002]),
            &[0, 1, 1],
            &[0.0, 0.001],
            0.0,
        );
        assert_eq!(
            u.data()[0],
            0.0,
            "the level background is h = 0 by definition"
        );
        assert!(u.data()[1].is_nan(), "{:?}", u.data());
        // u² = 1e-6 + 0.01² + 0.002² + 0.001², k = 2.
        let want = K * (1e-6f64 + 1e-4 + 4e-6 + 1e-6).sqrt();
        assert!(
            (u.data()[2] - want).abs() < 1e-9,
            "{} vs {want}",
            u.data()[2]
        );
    }

    #[test]
    fn coverage_counts_feature_pixels_within_u() {
        let g = |v: Vec<f32>| Grid::from_vec(4, 1, 1.0, v).unwrap();
        let mut c = Coverage::default();
        c.add(
            &g(vec![0.0, 1.0, 2.0, 3.0]),
            &g(vec![0.0, 1.1, 2.5, f32::NAN]),
            &g(vec![0.0, 0.2, 0.2, 0.2]),
        );
        assert_eq!((c.pixels, c.covered), (2, 1));
        assert_eq!(c.share(), 0.5);
    }

    #[test]
    fn the_local_noise_estimate_finds_the_noise_of_a_sloped_field() {
        let (n, sigma) = (80, 0.02);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, sigma).unwrap();
        // A plane of θ (the estimator must not see it) plus white noise.
        let g = Grid::from_vec(
            n,
            n,
            5.0,
            (0..n * n)
                .map(|k| 1.0 + 0.01 * (k % n) as f64 + noise.sample(&mut rng))
                .collect(),
        )
        .unwrap();
        let label = vec![1u32; n * n];
        let est = theta_noise_deg(&g, &label, 0.1, 9.0 / 8.0);
        let mut v: Vec<f64> = est.data().to_vec();
        v.sort_by(f64::total_cmp);
        let median = v[v.len() / 2];
        assert!((median / sigma - 1.0).abs() < 0.1, "{median} vs {sigma}");
    }
}
