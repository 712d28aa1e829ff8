//! The simulated camera: exposure, vignetting, shot and read noise, encoding and
//! quantisation of the light that passes the ring filter.
//!
//! Signal chain per channel: transmitted linear colour `c` (0–1, from [`crate::optics::spot`])
//! → `c · exposure · V(x, y)` with vignetting `V = 1 − vignetting·(r/r_corner)²`
//! → the lens's blur at the sensor (`blur_px`: [`blur_light`]) and its lateral
//! chromatic aberration (`chromatic_shift_px`: [`shift_channels`]) → electrons
//! `λ = that · full_well_e` → shot noise (Poisson; for `λ > 1000 e⁻` the
//! normal approximation `N(λ, λ)`, whose skewness error is below 3 %) plus Gaussian read
//! noise `read_noise_e` → back to full-scale units, clipped to [0, 1] → optional sRGB
//! encoding → 8- or 16-bit quantisation. Every draw comes from a ChaCha8 stream seeded
//! by `(seed, row)`, so a render is bit-reproducible whatever the thread count.
//!
//! A camera that demosaics or compresses its frames correlates the noise of
//! neighbouring pixels: `noise_correlation_px` > 0 blurs the noise (the noisy frame
//! minus the noiseless one) by a Gaussian of that σ, scaled so that each pixel keeps
//! its variance ([`correlate_noise`]), before the encoding.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Camera settings; `Default` is the toolkit's reference camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Full-scale fraction reached by a fully transmitting filter at the frame centre.
    pub exposure: f64,
    /// Electrons at full scale (sets the shot-noise level).
    pub full_well_e: f64,
    /// Gaussian read noise, electrons RMS.
    pub read_noise_e: f64,
    /// Relative brightness loss at the frame corners (0 = none).
    pub vignetting: f64,
    /// Draw shot and read noise (false: the noiseless expected image).
    pub noise: bool,
    /// Encode the output with the sRGB curve (false: linear output).
    pub srgb: bool,
    /// σ of the Gaussian that correlates the noise of neighbouring pixels, pixels
    /// (0: independent pixels; at most [`MAX_NOISE_CORRELATION_PX`]).
    pub noise_correlation_px: f64,
    /// Point samples per pixel side: each pixel integrates the light over its area as
    /// the mean of n × n samples (linear intensity, before noise), as a real sensor's
    /// pixel does; 1: the pixel sees its centre's ray only. At most
    /// [`MAX_PIXEL_SAMPLES`].
    pub pixel_samples: usize,
    /// σ of the lens's Gaussian point-spread function at the sensor, pixels: the
    /// light of neighbouring pixels mixes before the noise (0: a perfect lens; at
    /// most [`MAX_BLUR_PX`]).
    pub blur_px: f64,
    /// The lens's lateral chromatic aberration, pixels: the red image shifted by this
    /// along x and the blue one by minus this, before the noise (a uniform stand-in
    /// for the radial shift that grows towards the field's edge; 0: none; at most
    /// [`MAX_BLUR_PX`] either way).
    pub chromatic_shift_px: f64,
}

/// The largest `noise_correlation_px` accepted.
pub const MAX_NOISE_CORRELATION_PX: f64 = 8.0;

/// The largest `blur_px` accepted.
pub const MAX_BLUR_PX: f64 = 8.0;

/// The largest `pixel_samples` accepted (64 samples per pixel).
pub const MAX_PIXEL_SAMPLES: usize = 8;

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            exposure: 0.9,
            full_well_e: 20000.0,
            read_noise_e: 5.0,
            vignetting: 0.05,
            noise: true,
            srgb: false,
            noise_correlation_px: 0.0,
            pixel_samples: 1,
            blur_px: 0.0,
            chromatic_shift_px: 0.0,
        }
    }
}

/// Why camera settings are unusable.
#[derive(Debug, thiserror::Error)]
#[error("camera setting `{field}` {msg}")]
pub struct CameraError {
    /// The field.
    pub field: &'static str,
    /// What is wrong.
    pub msg: String,
}

impl CameraConfig {
    /// Checks the settings, naming the first bad field.
    pub fn validate(&self) -> Result<(), CameraError> {
        let check = |field, v: f64, ok: bool| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(CameraError {
                    field,
                    msg: format!("has impossible value {v}"),
                })
            }
        };
        check("exposure", self.exposure, self.exposure > 0.0)?;
        check("full_well_e", self.full_well_e, self.full_well_e >= 1.0)?;
        check("read_noise_e", self.read_noise_e, self.read_noise_e >= 0.0)?;
        check(
            "vignetting",
            self.vignetting,
            (0.0..1.0).contains(&self.vignetting),
        )?;
        check(
            "noise_correlation_px",
            self.noise_correlation_px,
            (0.0..=MAX_NOISE_CORRELATION_PX).contains(&self.noise_correlation_px),
        )?;
        check(
            "blur_px",
            self.blur_px,
            (0.0..=MAX_BLUR_PX).contains(&self.blur_px),
        )?;
        check(
            "chromatic_shift_px",
            self.chromatic_shift_px,
            self.chromatic_shift_px.abs() <= MAX_BLUR_PX,
        )?;
        if !(1..=MAX_PIXEL_SAMPLES).contains(&self.pixel_samples) {
            return Err(CameraError {
                field: "pixel_samples",
                msg: format!(
                    "is {}; give 1 (point-sampled) to {MAX_PIXEL_SAMPLES}",
                    self.pixel_samples
                ),
            });
        }
        Ok(())
    }

    /// Vignetting factor at normalised radius `r_rel` (0 centre, 1 corner).
    #[inline]
    pub fn vignette(&self, r_rel_sq: f64) -> f64 {
        1.0 - self.vignetting * r_rel_sq
    }

    /// The reproducible noise stream of one image row.
    pub fn row_rng(seed: u64, row: usize) -> ChaCha8Rng {
        let mut s = seed ^ (row as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        s = (s ^ (s >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        ChaCha8Rng::seed_from_u64(s ^ (s >> 27))
    }

    /// Adds shot and read noise to one full-scale value, returning a full-scale value
    /// clipped to [0, 1].
    #[inline]
    pub fn expose(&self, value: f64, rng: &mut ChaCha8Rng) -> f64 {
        if !self.noise {
            return value.clamp(0.0, 1.0);
        }
        let lambda = (value * self.full_well_e).max(0.0);
        let shot = if lambda <= 0.0 {
            0.0
        } else if lambda < 1000.0 {
            Poisson::new(lambda).map_or(lambda, |p| p.sample(rng))
        } else {
            let z: f64 = StandardNormal.sample(rng);
            lambda + z * lambda.sqrt()
        };
        let z: f64 = StandardNormal.sample(rng);
        ((shot + z * self.read_noise_e) / self.full_well_e).clamp(0.0, 1.0)
    }
}

/// The unit-energy Gaussian kernel of σ `sigma_px` (Σ w² = 1, radius 3σ): a noise
/// field blurred by it along rows and then columns keeps each pixel's variance.
fn unit_energy_kernel(sigma_px: f64) -> Vec<f32> {
    let r = (3.0 * sigma_px).ceil() as i64;
    let w: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
    w.iter().map(|v| (v / norm) as f32).collect()
}

/// `clean + blur(noisy − clean)`, clipped to [0, 1]: the noise of `noisy` (linear,
/// full scale, channel by channel) correlated over neighbouring pixels by a Gaussian
/// of σ `sigma_px` that keeps each pixel's variance; the frame's edges are mirrored.
pub fn correlate_noise(clean: &[[f32; 3]], noisy: &mut [[f32; 3]], nx: usize, sigma_px: f64) {
    let noise: Vec<[f32; 3]> = clean
        .iter()
        .zip(noisy.iter())
        .map(|(c, v)| [0, 1, 2].map(|ch| v[ch] - c[ch]))
        .collect();
    let blurred = crate::grid::convolve_separable(&noise, nx, &unit_energy_kernel(sigma_px));
    for ((v, c), b) in noisy.iter_mut().zip(clean).zip(&blurred) {
        for ch in 0..3 {
            v[ch] = (c[ch] + b[ch]).clamp(0.0, 1.0);
        }
    }
}

/// The light of a noiseless full-scale frame (rows of `nx` pixels) spread by a
/// Gaussian point-spread function of σ `sigma_px` at the sensor (the lens's
/// diffraction and defocus), edges mirrored: each pixel mixes its neighbours'
/// colours in linear intensity.
pub fn blur_light(clean: &mut [[f32; 3]], nx: usize, sigma_px: f64) {
    let blurred =
        crate::grid::convolve_separable(clean, nx, &crate::grid::gaussian_kernel(sigma_px));
    clean.copy_from_slice(&blurred);
}

/// The red channel of a noiseless frame (rows of `nx` pixels) moved by `shift_px`
/// along x and the blue one by −`shift_px`, by linear interpolation, edges held: a
/// lens's lateral chromatic aberration.
pub fn shift_channels(clean: &mut [[f32; 3]], nx: usize, shift_px: f64) {
    clean.par_chunks_mut(nx.max(1)).for_each(|row| {
        let src: Vec<[f32; 3]> = row.to_vec();
        let at = |ch: usize, x: f64| {
            let x = x.clamp(0.0, (nx - 1) as f64);
            let i = (x.floor() as usize).min(nx - 1);
            let f = (x - i as f64) as f32;
            let j = (i + 1).min(nx - 1);
            src[i][ch] * (1.0 - f) + src[j][ch] * f
        };
        for (i, px) in row.iter_mut().enumerate() {
            px[0] = at(0, i as f64 - shift_px);
            px[2] = at(2, i as f64 + shift_px);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_stated_variance() {
        let cam = CameraConfig::default();
        let mut rng = CameraConfig::row_rng(1, 0);
        for value in [0.002, 0.5] {
            let n = 40_000;
            let xs: Vec<f64> = (0..n).map(|_| cam.expose(value, &mut rng)).collect();
            let mean = xs.iter().sum::<f64>() / n as f64;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
            let expect =
                (value * cam.full_well_e + cam.read_noise_e.powi(2)) / cam.full_well_e.powi(2);
            assert!((mean - value).abs() < 4.0 * (expect / n as f64).sqrt());
            assert!(
                (var / expect - 1.0).abs() < 0.05,
                "{value}: {var} vs {expect}"
            );
        }
    }

    #[test]
    fn correlated_noise_keeps_its_variance_and_is_correlated() {
        let (nx, ny) = (256, 256);
        let cam = CameraConfig::default();
        let clean = vec![[0.5f32; 3]; nx * ny];
        let mut rng = CameraConfig::row_rng(3, 0);
        let mut noisy: Vec<[f32; 3]> = clean
            .iter()
            .map(|c| c.map(|v| cam.expose(v as f64, &mut rng) as f32))
            .collect();
        let var = |v: &[[f32; 3]], lag: usize| {
            let n = v.len() - lag;
            (0..n)
                .map(|k| ((v[k][1] - 0.5) * (v[k + lag][1] - 0.5)) as f64)
                .sum::<f64>()
                / n as f64
        };
        let before = var(&noisy, 0);
        correlate_noise(&clean, &mut noisy, nx, 1.5);
        let after = var(&noisy, 0);
        assert!((after / before - 1.0).abs() < 0.1, "{after} vs {before}");
        // A Gaussian of σ 1.5 px correlates neighbours by exp(−1/(4σ²)) ≈ 0.89.
        let rho = var(&noisy, 1) / after;
        assert!((rho - 0.895).abs() < 0.05, "{rho}");
        assert!(unit_energy_kernel(1.5).iter().map(|w| w * w).sum::<f32>() - 1.0 < 1e-5);
    }

    #[test]
    fn the_lens_blur_keeps_the_light_and_spreads_an_edge() {
        let nx = 40;
        let mut frame: Vec<[f32; 3]> = (0..nx * 10)
            .map(|k| {
                if k % nx < 20 {
                    [0.8, 0.1, 0.1]
                } else {
                    [0.1, 0.1, 0.8]
                }
            })
            .collect();
        let total = |f: &[[f32; 3]]| f.iter().map(|p| p[0] as f64).sum::<f64>();
        let before = total(&frame);
        blur_light(&mut frame, nx, 1.0);
        assert!((total(&frame) - before).abs() < 1e-3 * before, "light kept");
        // The edge between columns 19 and 20 is spread over a few pixels, evenly.
        let (a, b) = (frame[19][0], frame[20][0]);
        assert!(
            (a + b - 0.9).abs() < 1e-5 && (0.5..0.7).contains(&a),
            "{a} {b}"
        );
        assert!(
            (frame[15][0] - 0.8).abs() < 1e-3,
            "far from the edge: unchanged"
        );
    }

    #[test]
    fn chromatic_aberration_moves_red_and_blue_apart() {
        let nx = 10;
        let mut row: Vec<[f32; 3]> = (0..nx).map(|i| [i as f32, i as f32, i as f32]).collect();
        shift_channels(&mut row, nx, 0.25);
        assert!(
            (row[4][0] - 3.75).abs() < 1e-6,
            "red moved right: {:?}",
            row[4]
        );
        assert_eq!(row[4][1], 4.0, "green stays");
        assert!((row[4][2] - 4.25).abs() < 1e-6, "blue moved left");
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let cam = CameraConfig::default();
        let a: Vec<f64> = (0..5)
            .map(|_| cam.expose(0.3, &mut CameraConfig::row_rng(9, 4)))
            .collect();
        let mut r1 = CameraConfig::row_rng(9, 4);
        let mut r2 = CameraConfig::row_rng(9, 5);
        assert_eq!(cam.expose(0.3, &mut r1), a[0]);
        assert_ne!(cam.expose(0.3, &mut r2), a[0]);
        assert!(
            CameraConfig {
                vignetting: 1.5,
                ..Default::default()
            }
            .validate()
            .is_err()
        );
    }
}
