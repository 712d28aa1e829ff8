//! The one hue definition of the toolkit, used identically by the renderer's tests,
//! `gonio-calibrate` and `reconstruct`.
//!
//! **Definition.** Hue is the HSV (hexcone) hue, in degrees in [0, 360), of the pixel's
//! *linear* camera RGB (undo any sRGB encoding first), computed with the `palette`
//! crate. Red ≈ 0°, yellow 60°, green 120°, blue 240°. Chroma is `max − min` of the
//! linear channels and brightness is `max`, both in full-scale units (0–1).
//!
//! The filter's colours R→B→G→Y→R run *down* the hue circle, so the hue decreases by
//! 360° every four rings; [`unwrap_delta_deg`] and [`unwrap_sequence_deg`] turn the
//! wrapped hue into a continuous one.

use palette::{FromColor, Hsv, Srgb};

/// Hue, chroma and brightness of one linear RGB colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HueSample {
    /// HSV hue in degrees, [0, 360); meaningless when `chroma` is 0.
    pub hue_deg: f64,
    /// `max − min` of the linear channels.
    pub chroma: f64,
    /// `max` of the linear channels.
    pub brightness: f64,
}

/// The hue definition applied to linear camera RGB.
pub fn hue_of(rgb: [f64; 3]) -> HueSample {
    let hsv: Hsv<palette::encoding::Srgb, f64> = Hsv::from_color(Srgb::new(rgb[0], rgb[1], rgb[2]));
    let max = rgb[0].max(rgb[1]).max(rgb[2]);
    let min = rgb[0].min(rgb[1]).min(rgb[2]);
    HueSample {
        hue_deg: hsv.hue.into_positive_degrees(),
        chroma: max - min,
        brightness: max,
    }
}

/// The same hue as [`hue_of`] (HSV hexcone, degrees in [0, 360)), by the textbook
/// formula without the colour-space machinery, for per-pixel work; a test checks that it
/// equals `hue_of` to within 2e-4° (single precision; chroma and brightness to 1e-6).
/// Returns `(hue_deg, chroma, brightness)`.
#[inline]
pub fn hue_fast(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    // Branch-free: the sector's numerator and offset are selected, then one division,
    // so rows of pixels vectorise; the same arithmetic as the textbook branches.
    let (num, off) = if max == r {
        (g - b, 0.0)
    } else if max == g {
        (b - r, 2.0)
    } else {
        (r - g, 4.0)
    };
    let h = 60.0 * (num / c + off);
    let h = if h < 0.0 { h + 360.0 } else { h };
    if c > 0.0 {
        (h, c, max)
    } else {
        (0.0, 0.0, max)
    }
}

/// The smallest signed hue change from `from` to `to`, degrees in (−180, 180].
pub fn unwrap_delta_deg(from: f64, to: f64) -> f64 {
    let mut d = to - from;
    // `%` is a libm call; for |d| < 360 (wrapped hues) it is the identity.
    if !(d > -360.0 && d < 360.0) {
        d %= 360.0;
    }
    if d > 180.0 {
        d -= 360.0;
    } else if d <= -180.0 {
        d += 360.0;
    }
    d
}

/// Unwraps a hue sequence into a continuous one starting at `hues[0]`.
pub fn unwrap_sequence_deg(hues: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(hues.len());
    let mut acc = match hues.first() {
        Some(&h) => h,
        None => return out,
    };
    out.push(acc);
    for w in hues.windows(2) {
        acc += unwrap_delta_deg(w[0], w[1]);
        out.push(acc);
    }
    out
}

/// Decodes one sRGB-encoded channel (0–1) to linear light (IEC 61966-2-1, palette's
/// sRGB transfer function).
pub fn srgb_to_linear(v: f64) -> f64 {
    <palette::encoding::Srgb as palette::encoding::IntoLinear<f64, f64>>::into_linear(v)
}

/// A whole sRGB-encoded frame (channels 0–1) decoded to linear light, channel by
/// channel ([`srgb_to_linear`]), rows in parallel.
pub fn decoded(img: &crate::grid::Grid<[f32; 3]>) -> crate::grid::Grid<[f32; 3]> {
    img.map_par(|p| p.map(|v| srgb_to_linear(v as f64) as f32))
}

/// Encodes one linear channel (0–1) with the sRGB transfer curve (palette's).
pub fn linear_to_srgb(v: f64) -> f64 {
    <palette::encoding::Srgb as palette::encoding::FromLinear<f64, f64>>::from_linear(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_srgb_transfer_is_the_standards_and_round_trips() {
        // IEC 61966-2-1: the linear segment below 0.04045, the 2.4 power above.
        assert!((srgb_to_linear(0.02) - 0.02 / 12.92).abs() < 1e-12);
        assert!((srgb_to_linear(0.5) - ((0.5 + 0.055) / 1.055f64).powf(2.4)).abs() < 1e-12);
        for v in [0.0, 0.001, 0.04, 0.2, 0.73, 1.0] {
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-12, "{v}");
        }
    }

    #[test]
    fn primaries_have_textbook_hues() {
        assert!((hue_of([1.0, 0.0, 0.0]).hue_deg - 0.0).abs() < 1e-9);
        assert!((hue_of([1.0, 1.0, 0.0]).hue_deg - 60.0).abs() < 1e-9);
        assert!((hue_of([0.0, 1.0, 0.0]).hue_deg - 120.0).abs() < 1e-9);
        assert!((hue_of([0.0, 0.0, 0.5]).hue_deg - 240.0).abs() < 1e-9);
        let s = hue_of([0.8, 0.2, 0.4]);
        assert!((s.chroma - 0.6).abs() < 1e-12 && (s.brightness - 0.8).abs() < 1e-12);
    }

    #[test]
    fn fast_hue_equals_the_definition() {
        let mut k = 0u32;
        let mut worst: f64 = 0.0;
        for r in 0..24 {
            for g in 0..24 {
                for b in 0..24 {
                    k += 1;
                    let rgb = [
                        r as f64 / 23.0,
                        g as f64 / 23.0 * 0.97,
                        b as f64 / 23.0 * 0.93,
                    ];
                    let d = hue_of(rgb);
                    let (h, c, v) = hue_fast(rgb[0] as f32, rgb[1] as f32, rgb[2] as f32);
                    if d.chroma > 1e-3 {
                        let e = unwrap_delta_deg(d.hue_deg, h as f64).abs();
                        worst = worst.max(e);
                        assert!(e < 2e-4, "{rgb:?}: {} vs {h}", d.hue_deg);
                    }
                    assert!(
                        (c as f64 - d.chroma).abs() < 1e-6
                            && (v as f64 - d.brightness).abs() < 1e-6
                    );
                }
            }
        }
        assert_eq!(k, 24 * 24 * 24);
        assert!(worst > 0.0, "single precision cannot be exact everywhere");
    }

    #[test]
    fn unwrapping_follows_the_short_way() {
        assert_eq!(unwrap_delta_deg(10.0, 350.0), -20.0);
        assert_eq!(unwrap_delta_deg(350.0, 10.0), 20.0);
        let u = unwrap_sequence_deg(&[10.0, 300.0, 200.0, 100.0, 5.0, 270.0]);
        assert_eq!(u, vec![10.0, -60.0, -160.0, -260.0, -355.0, -450.0]);
    }

    #[test]
    fn srgb_round_trip() {
        for k in 0..=100 {
            let v = k as f64 / 100.0;
            assert!((srgb_to_linear(linear_to_srgb(v)) - v).abs() < 1e-12);
        }
    }
}
