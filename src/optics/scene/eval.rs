//! The analytic features' heights and gradients, and a sampled height layer's
//! central-difference gradient: what [`super::Scene::height_and_slope`] adds up per
//! pixel. Heights µm, positions µm from the frame centre, gradients µm/µm.

use super::{Feature, Polarity};
use crate::grid::Grid;

/// Adds a sampled height layer and its central-difference gradient.
pub(super) fn add_layer(hg: &mut Grid<[f64; 3]>, layer: &Grid<f32>, scale: f64, pixel: f64) {
    let (nx, ny) = (layer.nx(), layer.ny());
    let at = |i: usize, j: usize| *layer.get(i, j) as f64 * scale;
    let diff = |lo: f64, hi: f64, span: usize| {
        if span == 0 {
            0.0
        } else {
            (hi - lo) / (span as f64 * pixel)
        }
    };
    for j in 0..ny {
        for i in 0..nx {
            let (il, ir) = (i.saturating_sub(1), (i + 1).min(nx - 1));
            let (jl, jr) = (j.saturating_sub(1), (j + 1).min(ny - 1));
            let v = hg.get_mut(i, j);
            v[0] += at(i, j);
            v[1] += diff(at(il, j), at(ir, j), ir - il);
            v[2] += diff(at(i, jl), at(i, jr), jr - jl);
        }
    }
}

/// Height (µm) and gradient (µm/µm) of one analytic feature at `(x, y)` µm.
pub fn eval_feature(f: &Feature, x: f64, y: f64) -> [f64; 3] {
    use std::f64::consts::PI;
    let radial = |c: &[f64; 2], s: Polarity, h: f64, dh_drho: f64, rho: f64| {
        let s = s.sign();
        if rho > 0.0 {
            [
                s * h,
                s * dh_drho * (x - c[0]) / rho,
                s * dh_drho * (y - c[1]) / rho,
            ]
        } else {
            [s * h, 0.0, 0.0]
        }
    };
    match f {
        Feature::Trig {
            alpha0_deg,
            r0_mm,
            center_um: c,
            polarity,
        } => {
            let (a0, r0) = (alpha0_deg.to_radians(), r0_mm * 1e3);
            let rho = (x - c[0]).hypot(y - c[1]);
            if rho > r0 / 2.0 {
                return [0.0; 3];
            }
            let ph = 2.0 * PI * rho / r0;
            radial(
                c,
                *polarity,
                a0 * r0 / (2.0 * PI) * (ph.cos() + 1.0),
                -a0 * ph.sin(),
                rho,
            )
        }
        Feature::Gaussian {
            height_um,
            sigma_um,
            center_um: c,
            polarity,
        } => {
            let rho = (x - c[0]).hypot(y - c[1]);
            let h = height_um * (-rho * rho / (2.0 * sigma_um * sigma_um)).exp();
            radial(c, *polarity, h, -h * rho / (sigma_um * sigma_um), rho)
        }
        Feature::Pad {
            height_um,
            radius_um: w,
            order: n,
            center_um: c,
            polarity,
        } => {
            let rho = (x - c[0]).hypot(y - c[1]);
            let q = (rho / w).powf(*n);
            let h = height_um * (-q).exp();
            radial(
                c,
                *polarity,
                h,
                -h * n * q / rho.max(f64::MIN_POSITIVE),
                rho,
            )
        }
        Feature::Cap {
            contact_angle_deg,
            base_radius_um: a,
            center_um: c,
            polarity,
        } => {
            let b = contact_angle_deg.to_radians();
            let rs = a / b.sin();
            let rho = (x - c[0]).hypot(y - c[1]);
            if rho >= *a {
                return [0.0; 3];
            }
            let z = (rs * rs - rho * rho).sqrt();
            radial(c, *polarity, z - rs * b.cos(), -rho / z, rho)
        }
        Feature::Bead {
            height_um,
            sigma_um: w,
            length_um,
            angle_deg,
            center_um: c,
            polarity,
        } => {
            let (s, co) = angle_deg.to_radians().sin_cos();
            let (dx, dy) = (x - c[0], y - c[1]);
            let u = dx * co + dy * s;
            let v = -dx * s + dy * co;
            let d = (u.abs() - length_um / 2.0).max(0.0);
            let h = height_um * (-(v * v + d * d) / (2.0 * w * w)).exp();
            let dhdu = -h * d * u.signum() / (w * w);
            let dhdv = -h * v / (w * w);
            let sg = polarity.sign();
            [
                sg * h,
                sg * (dhdu * co - dhdv * s),
                sg * (dhdu * s + dhdv * co),
            ]
        }
        Feature::Tilt {
            alpha_deg,
            azimuth_deg,
        } => {
            let t = alpha_deg.to_radians().tan();
            let (s, co) = azimuth_deg.to_radians().sin_cos();
            [t * (x * co + y * s), t * co, t * s]
        }
        Feature::Tiff { .. } => [0.0; 3],
    }
}
