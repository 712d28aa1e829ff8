//! The lens's blur at the sensor, read from the image's own colours, and what it does
//! to the heights.
//!
//! A lens that blurs the image (diffraction, defocus) mixes the light of neighbouring
//! pixels before the camera measures it. Where θ changes across the blur, the pixel's
//! colour is a mean of the colours of several angles: its hue reads a blurred θ, and
//! a contact line or a foot reads wider than it is, by a few σ of the blur. Heights
//! built on it are off by more than their U, with no other sign in the image (a lens
//! blur of σ = 1 px left 16 % of a 37 µm dome's heights within ±U, and none of three
//! droplets' peaks: their lines read 1.9 px outside the truth, the peaks 4 % high).
//!
//! **Reading σ.** A mean of colours on the filter's curved colour locus
//! ([`crate::calib::locus`], stored by the calibration) lies inside the locus: its
//! HSV saturation is below the locus's at its own hue. For a Gaussian blur of
//! variance σ² that deficit is, to first order, σ² times the deficit that a blur of
//! unit variance gives the colours of the measured θ field. So the model image of
//! the measured θ (each pixel the locus's colour at its θ) is blurred by σ = 1 px,
//! and σ² is the image's summed deficit over the model's, on the pixels where the
//! model's is at least [`MODEL_DEFICIT_MIN`], less the noise's own bias of the
//! saturation (the image's median deficit where the model's is under
//! [`REFERENCE_DEFICIT_MAX`]). A ratio of sums rather than a regression: where the
//! locus runs straight (rings wider than the spot), the mixing of neighbouring
//! pixels' noise, not the blur, sets the scatter of the model's deficit, and a
//! slope read from it falls to zero or below. Only pixels whose 9 × 9 neighbourhood
//! has valid angles count, on 32² tiles that are at least a quarter sloped, at most
//! 2¹⁸ pixels spread over the frame; with fewer than 1000 that the probe shows
//! (gentle slopes, where a blur hardly matters) it is not read. Measured on the
//! simulator's lens blur (`camera.blur_px`), paper's system: sharp images read
//! σ² ≤ 0.022 px², pixels integrating over their area (σ² = 1/12) 0.063, σ = 0.5 px
//! 0.22–0.30, σ = 1 px 0.84–1.0, σ = 2.5 px 3.8–5.3; the 18-ring system: sharp
//! ≤ 0.066, σ = 0.5 px 0.06–0.23, σ = 1 px 0.43–0.90 (low: much of its colour mixing
//! stays on the locus's straight parts).
//!
//! **What it does to the heights.** Where σ² ≥ [`BLUR_MIN_VARIANCE_PX2`] at
//! [`BLUR_MIN_T`] standard errors, a warning says so, with or without the
//! uncertainty. With it, the job blurs the image once more by the σ read and solves
//! it again: blurring by σ once more changes the heights by about what the first blur
//! did (σ² → 2σ²), so |h − h_reblurred| is added to every feature height's U (a known
//! bias left uncorrected and added to U, as GUM F.2.4.5 describes), and every peak,
//! volume and field parameter's U follows from the widened map. A droplet's or weld
//! toe's contact line reads outward by about 2σ (1.9 px for σ = 1 px), further than
//! a second blur moves it: features with a fitted contact line or a rim steeper than
//! the contact line's threshold have no U then. Features too steep for the blur no
//! longer alias (the blur smooths their hue steps) but read 17–31 % off: their
//! pixels' colours mix angles a quarter turn of hue apart and lie far inside the
//! locus ([`MIXED_DEFICIT_REL`]), and count as aliased pixels, so such a feature has
//! no U either. On a sharp image too, pixels whose colour lies more than
//! [`OFF_LOCUS_REL`] off the locus count as aliased (a lens's lateral chromatic
//! aberration shifts the channels apart: 0.3 px put a 2.9° droplet's peak 6 % off,
//! with a U; a shift of the channels is not estimated, so smaller rims can still read
//! off). The model is an isotropic Gaussian blur the same over the frame;
//! anything else that mixes neighbouring pixels' colours (chroma subsampling,
//! demosaicing) reads as one too.

use crate::calib::locus::ColourLocus;
use crate::grid::{Grid, convolve_separable, gaussian_kernel};
use crate::hue::hue_fast;
use palette::{FromColor, Hsv, Srgb};
use rayon::prelude::*;

/// The blur variance, px², from which the heights' U takes the blur in: pixels that
/// integrate over their area (σ² = 1/12 px², read 0.06 with noise and 0.13 without),
/// whose droplets' rims the contact line's own test already widens, stay under it.
pub const BLUR_MIN_VARIANCE_PX2: f64 = 0.15;

/// The blur variance must also be this many of its standard errors from 0.
pub const BLUR_MIN_T: f64 = 3.0;

/// A pixel whose saturation is this share below the locus's at its own hue mixes
/// colours about a quarter turn of hue apart or more: its hue is no angle's. Sharp
/// images stay within 0.04 of the locus (noise), a pixel integrating over its area
/// at a droplet's contact line within 0.09, a lens blur of σ = 1 px on smooth
/// surfaces within 0.13; on features too steep for that blur (which read no longer
/// aliased, the blur having smoothed their hue steps, and 17–31 % off) most pixels
/// are 0.4–0.99 below.
pub const MIXED_DEFICIT_REL: f64 = 0.4;

/// Where the image reads sharp, a pixel whose saturation lies this share of the
/// locus's off it (either side) mixes colours that no angle gives: sharp images stay
/// within 0.04 of the locus, pixels integrating over their area within 0.09; a lens's
/// lateral chromatic aberration of 0.3 px (red and blue shifted apart) put a 2.9°
/// droplet's rim pixels 0.17–0.25 off, and its peak 6 % high (3.896 ± 0.022 µm for
/// the true 3.663).
pub const OFF_LOCUS_REL: f64 = 0.15;

/// Tile side, pixels.
const TILE_PX: usize = 32;
/// The probe blur's radius ([`gaussian_kernel`] of σ = 1 px), pixels.
const MARGIN_PX: usize = 4;
/// The jackknife's groups of tiles.
const JACKKNIFE_GROUPS: usize = 16;
/// At most this many pixels are read.
const MAX_SAMPLE_PX: usize = 1 << 18;
/// Only pixels whose model loses at least this much saturation to the probe blur
/// count: where the colours change too little across a pixel for a blur to show, the
/// noise's own mixing of the model (the measured θ is noisy) and the noise's bias of
/// the saturation, which both vary over the frame, are all the deficits hold (bumps
/// a few times the dead zone's slope read σ ≈ 0.9 px unblurred without this floor).
pub const MODEL_DEFICIT_MIN: f64 = 0.01;
/// Fewer pixels over that floor than this: the blur cannot be read.
const MIN_PIXELS: f64 = 1000.0;
/// Pixels whose model the probe blur leaves within this of the locus hold the
/// noise's bias of the saturation.
pub const REFERENCE_DEFICIT_MAX: f64 = 0.001;

/// The blur read from an image.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BlurEstimate {
    /// σ of the Gaussian blur, pixels (0 where the variance reads ≤ 0).
    pub sigma_px: f64,
    /// Its variance σ², px².
    pub variance_px2: f64,
    /// The standard error of the variance, px² (a jackknife over the tiles read);
    /// None with fewer than three tiles, and the blur is then not significant.
    pub variance_se_px2: Option<f64>,
    /// Pixels read.
    pub pixels: usize,
    /// Large enough for the heights' U to take it in ([`BLUR_MIN_VARIANCE_PX2`]).
    pub significant: bool,
    /// The sloped pixels whose colour mixes angles too far apart ([`MIXED_DEFICIT_REL`]
    /// where the blur is significant, [`OFF_LOCUS_REL`] elsewhere), which count as
    /// aliased.
    pub mixed_px: usize,
}

/// What a tile gives: the sums over the pixels the probe blur shows (model deficit
/// ≤ −[`MODEL_DEFICIT_MIN`]) of the model's and the image's deficits, their count,
/// and the image's deficits where the probe leaves the model alone (|model deficit|
/// < [`REFERENCE_DEFICIT_MAX`]), which hold the noise's own bias of the saturation.
#[derive(Default)]
struct TileDeficits {
    model: f64,
    image: f64,
    shown: usize,
    reference: Vec<f64>,
}

/// The median of `v` (reordered); NaN when empty.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// σ² = Σ(image − bias) / Σ model over the tiles' shown pixels, the bias the
/// reference pixels' median, with the standard error of a jackknife over up to
/// [`JACKKNIFE_GROUPS`] groups of tiles (each group's tiles left out in turn, the bias
/// read again without them: neighbouring pixels' deficits are not independent, and
/// the bias is uncertain too; None with fewer than three tiles); the pixels shown.
/// None with too few pixels.
fn variance(tiles: &[TileDeficits]) -> Option<(f64, Option<f64>, usize)> {
    let shown: usize = tiles.iter().map(|t| t.shown).sum();
    let n_ref: usize = tiles.iter().map(|t| t.reference.len()).sum();
    if (shown as f64) < MIN_PIXELS || n_ref < 100 {
        return None;
    }
    let estimate = |skip: Option<usize>, groups: usize| {
        let kept = |i: &usize| skip.is_none_or(|g| i % groups != g);
        let mut refs: Vec<f64> = (0..tiles.len())
            .filter(kept)
            .flat_map(|i| tiles[i].reference.iter().copied())
            .collect();
        let bias = median(&mut refs);
        let (mut sx, mut sy) = (0.0, 0.0);
        for i in (0..tiles.len()).filter(kept) {
            sx += tiles[i].model;
            sy += tiles[i].image - bias * tiles[i].shown as f64;
        }
        sy / sx
    };
    let groups = tiles.len().min(JACKKNIFE_GROUPS);
    let v = estimate(None, groups);
    if groups < 3 {
        return Some((v, None, shown));
    }
    let part: Vec<f64> = (0..groups).map(|g| estimate(Some(g), groups)).collect();
    let mean = part.iter().sum::<f64>() / groups as f64;
    let var =
        part.iter().map(|p| (p - mean).powi(2)).sum::<f64>() * (groups - 1) as f64 / groups as f64;
    // A group whose pixels are all left out gives NaN: no error can be read.
    Some((v, var.is_finite().then(|| var.sqrt()), shown))
}

/// The saturation of `rgb` (linear) below the locus's at its own hue, unwrapped to
/// the turn nearest the descent `u_deg`; None for black.
fn deficit(rgb: [f32; 3], u_deg: f64, origin_deg: f64, locus: &ColourLocus) -> Option<f64> {
    let (h, c, v) = hue_fast(rgb[0], rgb[1], rgb[2]);
    if v <= 0.0 {
        return None;
    }
    let w = (origin_deg - h as f64).rem_euclid(360.0);
    let u = w + 360.0 * ((u_deg - w) / 360.0).round();
    Some((c / v) as f64 - locus.saturation_at_u(u))
}

/// The locus's colour at ray angle `theta_deg` (linear RGB).
fn locus_colour(theta_deg: f64, origin_deg: f64, locus: &ColourLocus) -> [f32; 3] {
    let (u, s, b) = locus.at_theta(theta_deg);
    let hsv: Hsv<palette::encoding::Srgb, f64> = Hsv::new((origin_deg - u).rem_euclid(360.0), s, b);
    let c = Srgb::from_color(hsv);
    [c.red as f32, c.green as f32, c.blue as f32]
}

/// The top-left corners of the tiles read: inside the frame with the probe's margin,
/// at least a quarter of their pixels sloped, evenly thinned to [`MAX_SAMPLE_PX`].
fn tiles(theta_deg: &Grid<f64>) -> Vec<(usize, usize)> {
    let (nx, ny) = (theta_deg.nx(), theta_deg.ny());
    let span = TILE_PX + 2 * MARGIN_PX;
    if nx < span || ny < span {
        return Vec::new();
    }
    let mut out = Vec::new();
    for y0 in (MARGIN_PX..=ny - TILE_PX - MARGIN_PX).step_by(TILE_PX) {
        for x0 in (MARGIN_PX..=nx - TILE_PX - MARGIN_PX).step_by(TILE_PX) {
            let sloped = (y0..y0 + TILE_PX)
                .map(|y| {
                    theta_deg.data()[y * nx + x0..y * nx + x0 + TILE_PX]
                        .iter()
                        .filter(|t| **t > 0.0)
                        .count()
                })
                .sum::<usize>();
            if 4 * sloped >= TILE_PX * TILE_PX {
                out.push((x0, y0));
            }
        }
    }
    let keep = (out.len() * TILE_PX * TILE_PX)
        .div_ceil(MAX_SAMPLE_PX)
        .max(1);
    out.into_iter().step_by(keep).collect()
}

/// One tile's deficits.
fn tile_deficits(
    img: &Grid<[f32; 3]>,
    theta_deg: &Grid<f64>,
    (x0, y0): (usize, usize),
    origin_deg: f64,
    locus: &ColourLocus,
) -> TileDeficits {
    let nx = img.nx();
    let w = TILE_PX + 2 * MARGIN_PX;
    let (rx, ry) = (x0 - MARGIN_PX, y0 - MARGIN_PX);
    let mut model = vec![[0.0f32; 3]; w * w];
    let mut valid = vec![false; w * w];
    for j in 0..w {
        for i in 0..w {
            let t = theta_deg.data()[(ry + j) * nx + rx + i];
            if t.is_finite() {
                model[j * w + i] = locus_colour(t, origin_deg, locus);
                valid[j * w + i] = true;
            }
        }
    }
    let blurred = convolve_separable(&model, w, &gaussian_kernel(1.0));
    let mut out = TileDeficits::default();
    let m = MARGIN_PX;
    for j in m..m + TILE_PX {
        for i in m..m + TILE_PX {
            let whole = (j - m..=j + m).all(|b| (i - m..=i + m).all(|a| valid[b * w + a]));
            if !whole {
                continue;
            }
            let k = (ry + j) * nx + rx + i;
            let (u, _, _) = locus.at_theta(theta_deg.data()[k]);
            let x = deficit(blurred[j * w + i], u, origin_deg, locus);
            let y = deficit(img.data()[k], u, origin_deg, locus);
            match (x, y) {
                (Some(x), Some(y)) if x <= -MODEL_DEFICIT_MIN => {
                    out.model += x;
                    out.image += y;
                    out.shown += 1;
                }
                (Some(x), Some(y)) if x.abs() < REFERENCE_DEFICIT_MAX => out.reference.push(y),
                _ => {}
            }
        }
    }
    out
}

/// The lens's blur read from image `img` (linear channels 0–1: [`crate::hue::decoded`]
/// for an sRGB-encoded one) and its θ field (degrees, NaN where invalid) through the calibration's hue origin
/// and colour locus; None where too few sloped pixels are in the frame to read it.
pub fn estimate(
    img: &Grid<[f32; 3]>,
    theta_deg: &Grid<f64>,
    origin_deg: f64,
    locus: &ColourLocus,
) -> Option<BlurEstimate> {
    let read: Vec<TileDeficits> = tiles(theta_deg)
        .into_par_iter()
        .map(|t| tile_deficits(img, theta_deg, t, origin_deg, locus))
        .collect();
    let (variance, se, n) = variance(&read)?;
    Some(BlurEstimate {
        sigma_px: variance.max(0.0).sqrt(),
        variance_px2: variance,
        variance_se_px2: se,
        pixels: n,
        significant: variance >= BLUR_MIN_VARIANCE_PX2
            && se.is_some_and(|se| variance >= BLUR_MIN_T * se),
        mixed_px: 0,
    })
}

/// The sloped pixels (θ > 0) of `img` (linear) whose colour lies off the locus at
/// their own hue, ascending: where `blurred`, those whose saturation lies more than
/// [`MIXED_DEFICIT_REL`] of the locus's below it (a blur moves every colour inward),
/// else those more than [`OFF_LOCUS_REL`] off it either side.
pub fn mixed_pixels(
    img: &Grid<[f32; 3]>,
    theta_deg: &Grid<f64>,
    (origin_deg, blurred): (f64, bool),
    locus: &ColourLocus,
) -> Vec<usize> {
    img.data()
        .par_iter()
        .zip(theta_deg.data())
        .enumerate()
        .filter_map(|(k, (px, &t))| {
            if t.is_nan() || t <= 0.0 {
                return None;
            }
            let (u, _, _) = locus.at_theta(t);
            let d = deficit(*px, u, origin_deg, locus)?;
            let s_ref = (locus.saturation_at_u(u)).max(1e-3);
            let off = if blurred {
                d < -MIXED_DEFICIT_REL * s_ref
            } else {
                d.abs() > OFF_LOCUS_REL * s_ref
            };
            off.then_some(k)
        })
        .collect()
}

/// `img` (linear) blurred once more by a Gaussian of σ `sigma_px`.
pub fn reblurred(img: &Grid<[f32; 3]>, sigma_px: f64) -> Grid<[f32; 3]> {
    let out = convolve_separable(img.data(), img.nx(), &gaussian_kernel(sigma_px));
    Grid::from_vec(img.nx(), img.ny(), img.pixel_um(), out).expect("same size")
}

/// Adds to every feature height's U the change of its height when the image is
/// blurred once more (`h_reblurred_um`); where the blurred image has no height (next
/// to a clipped or dark patch the blur spreads), the 99th percentile of the changes
/// over the frame. The level background (U 0) is left as it is: a feature the second
/// blur widens onto it does not make it less level.
pub fn widen(u_um: &mut Grid<f64>, h_um: &Grid<f64>, h_reblurred_um: &Grid<f64>) {
    let feature = |u: f64, h: f64| h.is_finite() && u.is_finite() && u != 0.0;
    let mut changes: Vec<f64> = u_um
        .data()
        .iter()
        .zip(h_um.data())
        .zip(h_reblurred_um.data())
        .filter(|((u, h), h2)| feature(**u, **h) && h2.is_finite())
        .map(|((_, h), h2)| (h - h2).abs())
        .collect();
    let p99 = if changes.is_empty() {
        f64::NAN
    } else {
        let k = (changes.len() * 99 / 100).min(changes.len() - 1);
        *changes.select_nth_unstable_by(k, f64::total_cmp).1
    };
    for ((u, h), h2) in u_um
        .data_mut()
        .iter_mut()
        .zip(h_um.data())
        .zip(h_reblurred_um.data())
    {
        if feature(*u, *h) {
            *u += if h2.is_finite() { (h - h2).abs() } else { p99 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A locus of a saturated hue circle: u runs 0–720° over θ 0–4°.
    fn circle() -> ColourLocus {
        let n = 401;
        ColourLocus {
            theta_deg: (0..n).map(|i| i as f64 * 0.01).collect(),
            u_deg: (0..n).map(|i| i as f64 * 1.8).collect(),
            saturation: vec![0.9; n],
            brightness_rel: vec![0.8; n],
        }
    }

    /// θ rising radially, so the hue turns across the frame.
    fn cone(n: usize) -> Grid<f64> {
        Grid::from_fn_par(n, n, 4.7, |i, j| {
            let (x, y) = (i as f64 - n as f64 / 2.0, j as f64 - n as f64 / 2.0);
            (0.02 * (x * x + y * y).sqrt()).min(3.9)
        })
    }

    #[test]
    fn the_blur_of_a_rendered_field_reads_back() {
        let locus = circle();
        let theta = cone(200);
        let sharp = theta.map_par(|t| locus_colour(*t, 30.0, &locus));
        let est = estimate(&sharp, &theta, 30.0, &locus).unwrap();
        assert!(est.variance_px2.abs() < 0.01, "{est:?}");
        assert!(!est.significant);
        for sigma in [0.6, 1.0] {
            let blurred = reblurred(&sharp, sigma);
            // The θ field the blurred image reads is the blurred θ, near enough.
            let est = estimate(&blurred, &theta, 30.0, &locus).unwrap();
            assert!(
                (est.sigma_px / sigma - 1.0).abs() < 0.15,
                "σ {sigma}: {est:?}"
            );
            assert!(est.significant);
        }
    }

    #[test]
    fn a_flat_frame_reads_no_blur_and_widening_adds_the_change() {
        let locus = circle();
        let theta = Grid::filled(100, 100, 4.7, 0.0);
        let img = theta.map_par(|t| locus_colour(*t, 30.0, &locus));
        assert!(estimate(&img, &theta, 30.0, &locus).is_none());
        let h = Grid::from_vec(3, 1, 1.0, vec![1.0, 2.0, f64::NAN]).unwrap();
        let h2 = Grid::from_vec(3, 1, 1.0, vec![1.5, f64::NAN, 1.0]).unwrap();
        let mut u = Grid::from_vec(3, 1, 1.0, vec![0.1, 0.1, 0.1]).unwrap();
        widen(&mut u, &h, &h2);
        assert!((u.data()[0] - 0.6).abs() < 1e-12);
        assert!(
            (u.data()[1] - 0.6).abs() < 1e-12,
            "no height after the blur: the largest change"
        );
        assert_eq!(u.data()[2], 0.1, "no height: left as it is");
        let mut level = Grid::filled(3, 1, 1.0, 0.0);
        widen(&mut level, &Grid::filled(3, 1, 1.0, 0.0), &h2);
        assert_eq!(level.data()[0], 0.0, "the level background stays U 0");
    }
}
