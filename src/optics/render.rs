//! Forward renderer: from a ray-angle field θ(x, y) to the camera's RGB image.
//!
//! Each pixel's ray lands on the filter at `ρ = f·tanθ` (Eq. 1); the colour is the
//! filter transmission averaged over the pinhole's blur spot there ([`crate::optics::spot`],
//! exact to 1e-6 via [`ColourTable`]); rays with θ ≥ 90° or beyond the outer radius are
//! blocked. A pixel sees its centre's ray, or integrates the light over its area as
//! the mean of n × n samples' colours ([`Renderer::render_integrated`], the camera's
//! `pixel_samples`). The camera model ([`crate::optics::camera`]) then applies
//! exposure, vignetting, the lens's blur and lateral chromatic aberration at the
//! sensor (`blur_px`, `chromatic_shift_px`) and noise. Rows
//! render in parallel; the result does not depend on the thread count.

use crate::grid::Grid;
use crate::hue::linear_to_srgb;
use crate::optics::camera::CameraConfig;
use crate::optics::geometry::filter_radius_mm;
use crate::optics::spot::{ColourTable, Filter};
use crate::optics::system::SystemDefinition;
use rayon::prelude::*;

/// A ready-to-use renderer for one system and camera.
#[derive(Debug, Clone)]
pub struct Renderer {
    filter: Filter,
    table: ColourTable,
    focal_length_mm: f64,
    camera: CameraConfig,
}

impl Renderer {
    /// Builds the renderer (tabulates the filter once).
    pub fn new(system: &SystemDefinition, camera: CameraConfig) -> Self {
        let filter = Filter::from_system(system);
        let table = ColourTable::new(&filter);
        Self {
            filter,
            table,
            focal_length_mm: system.imaging_focal_length_mm,
            camera,
        }
    }

    /// The filter model in use.
    pub fn filter(&self) -> &Filter {
        &self.filter
    }

    /// The camera settings in use.
    pub fn camera(&self) -> &CameraConfig {
        &self.camera
    }

    /// The noiseless linear colour transmitted for a ray at `theta_rad`, before exposure.
    #[inline]
    pub fn transmitted(&self, theta_rad: f64) -> [f32; 3] {
        if !theta_rad.is_finite() {
            return [0.0; 3];
        }
        self.table
            .colour(filter_radius_mm(theta_rad.abs(), self.focal_length_mm))
    }

    /// Renders a θ field (radians; NaN renders black) to full-scale RGB in [0, 1]
    /// (sRGB-encoded when the camera says so), reproducibly from `seed`.
    pub fn render(&self, theta_rad: &Grid<f64>, seed: u64) -> Grid<[f32; 3]> {
        self.render_integrated(theta_rad, 1, seed)
    }

    /// Renders a θ field sampled at `n` × `n` points per pixel
    /// ([`crate::optics::scene::Scene::theta_sampled_rad`]: `n·width` × `n·height`
    /// cells) to an image of `width` × `height` pixels, each the mean of its samples'
    /// linear colours before the camera's exposure and noise (a pixel integrating
    /// the light over its area). `n = 1` is [`Renderer::render`].
    pub fn render_integrated(&self, theta_rad: &Grid<f64>, n: usize, seed: u64) -> Grid<[f32; 3]> {
        let cam = &self.camera;
        let n = n.max(1);
        assert!(
            theta_rad.nx().is_multiple_of(n) && theta_rad.ny().is_multiple_of(n),
            "a field sampled {n} × {n} per pixel has a multiple of {n} cells per side"
        );
        let lens = cam.blur_px > 0.0 || cam.chromatic_shift_px != 0.0;
        let mut out = if lens {
            let clean = self.lens_linear(theta_rad, n, seed);
            self.add_noise(clean, seed)
        } else {
            self.render_linear(theta_rad, n, seed, cam.noise)
        };
        if cam.noise && cam.noise_correlation_px > 0.0 {
            let clean = if lens {
                self.lens_linear(theta_rad, n, seed)
            } else {
                self.render_linear(theta_rad, n, seed, false)
            };
            let nx = out.nx();
            crate::optics::camera::correlate_noise(
                clean.data(),
                out.data_mut(),
                nx,
                cam.noise_correlation_px,
            );
        }
        if cam.srgb {
            out.data_mut()
                .par_iter_mut()
                .for_each(|px| *px = px.map(|v| linear_to_srgb(v as f64) as f32));
        }
        out
    }

    /// The noiseless linear frame through the lens's blur and chromatic aberration.
    fn lens_linear(&self, theta_rad: &Grid<f64>, n: usize, seed: u64) -> Grid<[f32; 3]> {
        let cam = &self.camera;
        let mut clean = self.render_linear(theta_rad, n, seed, false);
        let nx = clean.nx();
        if cam.blur_px > 0.0 {
            crate::optics::camera::blur_light(clean.data_mut(), nx, cam.blur_px);
        }
        if cam.chromatic_shift_px != 0.0 {
            crate::optics::camera::shift_channels(clean.data_mut(), nx, cam.chromatic_shift_px);
        }
        clean
    }

    /// The camera's shot and read noise drawn on a noiseless full-scale frame, from
    /// the same per-row streams as an unblurred render (a copy when the camera has
    /// no noise).
    fn add_noise(&self, clean: Grid<[f32; 3]>, seed: u64) -> Grid<[f32; 3]> {
        let cam = &self.camera;
        let mut out = clean;
        if !cam.noise {
            return out;
        }
        let nx = out.nx();
        out.data_mut()
            .par_chunks_mut(nx.max(1))
            .enumerate()
            .for_each(|(j, row)| {
                let mut rng = CameraConfig::row_rng(seed, j);
                for px in row.iter_mut() {
                    for v in px.iter_mut() {
                        *v = cam.expose(*v as f64, &mut rng) as f32;
                    }
                }
            });
        out
    }

    /// The mean noiseless colour of pixel `i` of a row from its `n` × `n` samples
    /// (`rows`: the row's `n` sample rows, each `n·width` long).
    fn pixel_colour(&self, rows: &[f64], n: usize, i: usize) -> [f32; 3] {
        if n == 1 {
            return self.transmitted(rows[i]);
        }
        let stride = rows.len() / n;
        let mut sum = [0.0f64; 3];
        for b in 0..n {
            for &th in &rows[b * stride + n * i..b * stride + n * (i + 1)] {
                let c = self.transmitted(th);
                sum.iter_mut().zip(c).for_each(|(s, v)| *s += v as f64);
            }
        }
        sum.map(|s| (s / (n * n) as f64) as f32)
    }

    /// The linear full-scale image, with or without the camera's noise, from `n` × `n`
    /// samples per pixel.
    fn render_linear(
        &self,
        theta_rad: &Grid<f64>,
        n: usize,
        seed: u64,
        noise: bool,
    ) -> Grid<[f32; 3]> {
        let (nx, ny) = (theta_rad.nx() / n, theta_rad.ny() / n);
        let mut out = Grid::filled(nx, ny, theta_rad.pixel_um() * n as f64, [0.0f32; 3]);
        let cx = (nx as f64 - 1.0) / 2.0;
        let cy = (ny as f64 - 1.0) / 2.0;
        let corner_sq = (cx * cx + cy * cy).max(1.0);
        let cam = CameraConfig {
            noise,
            ..self.camera.clone()
        };
        out.data_mut()
            .par_chunks_mut(nx.max(1))
            .enumerate()
            .for_each(|(j, row)| {
                let mut rng = CameraConfig::row_rng(seed, j);
                let dy = j as f64 - cy;
                let src = &theta_rad.data()[j * n * n * nx..(j + 1) * n * n * nx];
                for (i, px) in row.iter_mut().enumerate() {
                    let dx = i as f64 - cx;
                    let gain = cam.exposure * cam.vignette((dx * dx + dy * dy) / corner_sq);
                    let c = self.pixel_colour(src, n, i);
                    for ch in 0..3 {
                        px[ch] = cam.expose(c[ch] as f64 * gain, &mut rng) as f32;
                    }
                }
            });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hue::{hue_of, unwrap_delta_deg};

    #[test]
    fn tilted_plate_renders_uniform_up_to_noise_and_vignetting() {
        let sys = SystemDefinition::default();
        let theta = 2.0 * 1.3f64.to_radians();
        let field = Grid::filled(64, 48, 4.7, theta);
        let clean = Renderer::new(
            &sys,
            CameraConfig {
                noise: false,
                vignetting: 0.0,
                ..Default::default()
            },
        );
        let img = clean.render(&field, 1);
        let first = *img.get(0, 0);
        assert!(
            img.data().iter().all(|p| p == &first),
            "noiseless, no vignetting: uniform"
        );
        let cam = CameraConfig::default();
        let noisy = Renderer::new(&sys, cam.clone()).render(&field, 1);
        let mut worst = 0.0f64;
        for j in 0..48 {
            for i in 0..64 {
                let dx = i as f64 - 31.5;
                let dy = j as f64 - 23.5;
                let v = cam.vignette((dx * dx + dy * dy) / (31.5f64.powi(2) + 23.5f64.powi(2)));
                for (&got, &clean) in noisy.get(i, j).iter().zip(&first) {
                    let expect = clean as f64 * v;
                    let sigma =
                        ((expect * cam.full_well_e + 25.0).sqrt() / cam.full_well_e).max(1e-6);
                    worst = worst.max((got as f64 - expect).abs() / sigma);
                }
            }
        }
        assert!(worst < 6.0, "deviation {worst} sigma");
        assert_eq!(
            noisy,
            Renderer::new(&sys, cam).render(&field, 1),
            "seeded: reproducible"
        );
    }

    /// A pixel integrating over n × n samples is their colours' mean: on a field that
    /// is uniform per pixel it renders as the point-sampled image; a pixel whose left
    /// half sees one ray and right half another reads the mean of their colours.
    #[test]
    fn an_integrating_pixel_is_the_mean_of_its_samples() {
        let cam = CameraConfig {
            noise: false,
            vignetting: 0.0,
            ..Default::default()
        };
        let r = Renderer::new(&SystemDefinition::default(), cam);
        let (a, b) = (1.0f64.to_radians(), 4.0f64.to_radians());
        let point = Grid::from_fn_par(3, 2, 4.7, |i, _| if i == 1 { b } else { a });
        let fine = Grid::from_fn_par(12, 8, 4.7 / 4.0, |i, _| if i / 4 == 1 { b } else { a });
        assert_eq!(
            r.render_integrated(&fine, 4, 7).data(),
            r.render(&point, 7).data()
        );
        let half = Grid::from_fn_par(4, 4, 4.7 / 4.0, |i, _| if i < 2 { a } else { b });
        let px = r.render_integrated(&half, 4, 7).data()[0];
        let (ca, cb) = (r.transmitted(a), r.transmitted(b));
        for ch in 0..3 {
            let want = 0.9 * (ca[ch] + cb[ch]) as f64 / 2.0;
            assert!((px[ch] as f64 - want).abs() < 1e-6, "{px:?} vs {want}");
        }
    }

    #[test]
    fn rays_beyond_the_filter_are_black() {
        let r = Renderer::new(&SystemDefinition::default(), CameraConfig::default());
        assert_eq!(r.transmitted(7.0f64.to_radians()), [0.0; 3]);
        assert_eq!(r.transmitted(f64::NAN), [0.0; 3]);
        assert_eq!(r.transmitted(2.0), [0.0; 3]);
    }

    /// The unwrapped hue decreases strictly with θ from the dead zone's end to the end of
    /// the informative range, for the default filter.
    #[test]
    fn unwrapped_hue_is_strictly_monotone_in_theta() {
        let sys = SystemDefinition::default();
        let f = Filter::from_system(&sys);
        let (lo, hi) = f.informative_range_mm();
        let th_lo = (lo / sys.imaging_focal_length_mm).atan();
        let th_hi = (hi / sys.imaging_focal_length_mm).atan();
        eprintln!(
            "dead zone: theta < {:.4} deg (alpha < {:.4} deg); informative to theta {:.4} deg",
            th_lo.to_degrees(),
            th_lo.to_degrees() / 2.0,
            th_hi.to_degrees()
        );
        assert!((th_lo.to_degrees() - 0.1296).abs() < 1e-3);
        let n = 200_000;
        let mut prev = hue_of(f.colour_exact(lo + 1e-9)).hue_deg;
        let (mut min_step, mut total) = (f64::INFINITY, 0.0);
        for k in 1..=n {
            let th = th_lo + (th_hi - th_lo) * k as f64 / n as f64;
            let rho = sys.imaging_focal_length_mm * th.tan() - if k == n { 1e-9 } else { 0.0 };
            let h = hue_of(f.colour_exact(rho)).hue_deg;
            let d = unwrap_delta_deg(prev, h);
            assert!(
                d < 0.0,
                "hue not strictly decreasing at theta {} deg: step {d}",
                th.to_degrees()
            );
            min_step = min_step.min(-d);
            total -= d;
            prev = h;
        }
        // Nowhere does the hue nearly stall: its slowest step is at least 0.5 % of the
        // mean step (a stall would leave a range of θ the hue cannot resolve).
        let mean_step = total / n as f64;
        assert!(
            min_step >= 0.005 * mean_step,
            "slowest hue step {min_step}° against a mean of {mean_step}°"
        );
    }
}
