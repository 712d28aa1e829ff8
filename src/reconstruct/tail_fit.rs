//! The shape of a feature's tail from the mean slopes (tan α) of its rim's rings
//! ([`crate::reconstruct::rim_rings`]), and the height the tail holds beyond the rim,
//! for [`crate::reconstruct::feet`]. Main type `Tail`; heights µm, slopes
//! dimensionless, distances t inward from the rim in pixels.
//!
//! **The family.** Every tail of the family α = a·(1 + t/(nL))ⁿ (n = 1 a linear
//! fall, n → ∞ an exponential one, n < −1 a power law) has the same shape κ =
//! α·α″/α′² = (n − 1)/n everywhere and lies α²/(α′·(2 − κ)) below any point of it,
//! exactly; less the height gained from the rim to that point, it is the rim's
//! height F. Rings 1 … 4 are fitted (ring 0 straddles the dead zone's threshold and
//! the flat) and κ, α and α′ read at the middle of their span, by one of two
//! quadratics in t:
//!
//! * through the slopes, α ≈ c₀ + c₁t + c₂t²/2 (κ = c₂α/α′²): exact on a linear fall,
//!   the paper's cosine edge (κ ≤ 0) and any polynomial one;
//! * through their logs, q = ln α ≈ c₀ + c₁t + c₂t²/2 (κ = 1 + q″/q′², F = α/(q′·(2 −
//!   κ)) less ∫ e^q from the rim): exact on an exponential fall, where the slopes'
//!   quadratic read a tail two pixels long 62 % short. Where q bends down (κ < 1) the
//!   tail may as well go on as the fit does, as a Gaussian's (e^q is one): the fit's
//!   integral outward from the rim, G (Simpson's rule), is near a Gaussian's, and a
//!   pad's super-Gaussian edge (h = H·exp(−(ρ/w)ⁿ)) lies near it, most often a
//!   little above (the pads of the unit tests read 6 … 12 % short; the slopes'
//!   quadratic 7 … 24 %).
//!
//! A Gaussian's or a pad's tail whose rim slope is well under its largest has κ in
//! or over [`GAUSS_KAPPA`]'s range, a linear fall κ = 0: the log's reading (F to G)
//! is taken above that range, the slopes' below it, blended linearly within (the
//! bending length by its inverse); the foot is then uniform over [F, G]
//! (`Tail::range_um`).

use crate::reconstruct::rim_rings::{RINGS, Rings, fit_rings, ring_t_px, spacing_px};

/// The largest shape κ a tail is read with (κ → 2 is a power law whose height does
/// not converge).
pub const KAPPA_MAX: f64 = 1.8;

/// The steepest tail shape the range of shapes allows: κ = 1.5, a slope falling as
/// the inverse square of the distance (n = −2), beyond a Lorentzian bump's (κ = 4/3).
pub const KAPPA_SHAPE_MAX: f64 = 1.5;

/// The shapes κ over which a tail may go on as a Gaussian's beyond the rim: none
/// below the first, fully from the second, linearly between. A Gaussian's slope has
/// κ = x²(x² − 3)/(x² − 1)² at x = ρ/σ (0.3 at 1.9σ, 0.6 at 2.2σ, 0.85 at 3σ): over
/// 0.69 where its rim slope is under [`crate::reconstruct::feet::WIDE_FOOT_SHARE`]
/// of its largest (a rim outside 2.33σ); a pad's of order 2 … 8 over 0.46 there
/// (0.74 … 0.86 where its rim height is e⁻⁵ of its top); a linear fall has κ = 0
/// and the paper's cosine edge κ ≤ 0.
pub const GAUSS_KAPPA: [f64; 2] = [0.3, 0.6];

/// The rim's height (µm) for the tail shapes κ from 0 (a linear fall) to
/// [`KAPPA_SHAPE_MAX`] through the straight line fitted to the rings' slopes: the
/// family's α²/(α′·(2 − κ)) mid-span less the line's gain from the rim, (lowest,
/// highest); None where the slope or its rise inward is not positive.
pub(crate) fn shape_range_um(r: &Rings, px_um: f64) -> Option<(f64, f64)> {
    let line = fit_rings::<2>(r, Some)?;
    let (a, b) = (line[0], line[1]);
    let tc = mid_span_px(r)?;
    let alpha = a + b * tc;
    if !(alpha > 0.0 && b > 0.0) {
        return None;
    }
    let gained = a * tc + b * tc * tc / 2.0;
    let h = |k: f64| (alpha * alpha / (b * (2.0 - k)) - gained) * px_um;
    Some((h(0.0), h(KAPPA_SHAPE_MAX)))
}

/// A rim's tail read from its rings (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Tail {
    /// The family's height mid-span less the fit's gain from the rim, µm.
    pub family_um: f64,
    /// The fit carried on outward from the rim where its log bends down (κ < 1, a
    /// Gaussian's tail), µm; the family's height elsewhere.
    pub outward_um: f64,
    /// The slope's bending length α′/α″ mid-span, pixels (∞ where α″ ≤ 0).
    pub bend_px: f64,
    /// The family's height were the tail to fall no faster than exponentially (κ at
    /// least 1), µm.
    pub long_um: f64,
}

impl Tail {
    /// The range of feet the tail allows, (lowest, highest), µm.
    pub fn range_um(&self) -> (f64, f64) {
        (
            self.family_um.min(self.outward_um),
            self.family_um.max(self.outward_um),
        )
    }

    /// The middle of [`Tail::range_um`], µm.
    pub fn mid_um(&self) -> f64 {
        let (lo, hi) = self.range_um();
        (lo + hi) / 2.0
    }
}

/// The rim's tail (see the module doc): from the log of the slopes where its shape
/// is a Gaussian's (κ over [`GAUSS_KAPPA`]), from the slopes themselves where it
/// falls as a polynomial (a quadratic holds a linear fall exactly, where the log's
/// only nears it), blended between; None where neither fit can read it.
pub(crate) fn tail_um(r: &Rings, px_um: f64, clamp: bool) -> Option<Tail> {
    let tc = mid_span_px(r)?;
    let slopes = fit_rings::<3>(r, Some).and_then(|c| slope_tail(&c, tc, px_um, clamp));
    let logs = fit_rings::<3>(r, |a| (a > 0.0).then(|| a.ln()))
        .and_then(|c| log_tail(&c, tc, px_um, clamp));
    match (slopes, logs) {
        (Some(p), Some((_, 0.0))) => Some(p),
        (Some(p), Some((l, w))) => {
            let mix = |a: f64, b: f64| a + w * (b - a);
            Some(Tail {
                family_um: mix(p.family_um, l.family_um),
                outward_um: mix(p.outward_um, l.outward_um),
                bend_px: 1.0 / ((1.0 - w) / p.bend_px + w / l.bend_px),
                long_um: mix(p.long_um, l.long_um),
            })
        }
        (None, Some((l, w))) => Some(Tail {
            outward_um: l.family_um + w * (l.outward_um - l.family_um),
            ..l
        }),
        (p, None) => p,
    }
}

/// The middle of the fitted rings' span inward, pixels, where κ, α and α′ are read
/// (None where the rings have no spacing).
fn mid_span_px(r: &Rings) -> Option<f64> {
    let spacing = spacing_px(r)?;
    Some(0.5 * (ring_t_px(r, 1, spacing) + ring_t_px(r, RINGS - 1, spacing)))
}

/// The reading of κ: None where it is NaN or, unless `clamp`, at least
/// [`KAPPA_MAX`]; clamped to 0 … [`KAPPA_SHAPE_MAX`] with `clamp`.
fn read_kappa(kappa: f64, clamp: bool) -> Option<f64> {
    match (kappa.is_nan(), clamp) {
        (true, _) => None,
        (false, true) => Some(kappa.clamp(0.0, KAPPA_SHAPE_MAX)),
        (false, false) => (kappa < KAPPA_MAX).then_some(kappa),
    }
}

/// The tail from the quadratic α = c₀ + c₁t + c₂t²/2
/// through the slopes: the family's α²/(α′·(2 − κ)) at `tc_px` less the
/// quadratic's gain from the rim, κ = c₂α/α′²; None where the slope or its rise is
/// not positive.
fn slope_tail(c: &nalgebra::Vector3<f64>, tc_px: f64, px_um: f64, clamp: bool) -> Option<Tail> {
    let (alpha, slope) = (
        c[0] + c[1] * tc_px + c[2] * tc_px * tc_px / 2.0,
        c[1] + c[2] * tc_px,
    );
    if !(alpha > 0.0 && slope > 0.0) {
        return None;
    }
    let kappa = read_kappa(c[2] * alpha / (slope * slope), clamp)?;
    let gained = c[0] * tc_px + c[1] * tc_px * tc_px / 2.0 + c[2] * tc_px.powi(3) / 6.0;
    let height = |k: f64| (alpha * alpha / (slope * (2.0 - k)) - gained) * px_um;
    Some(Tail {
        family_um: height(kappa),
        outward_um: height(kappa),
        bend_px: if c[2] > 0.0 {
            slope / c[2]
        } else {
            f64::INFINITY
        },
        long_um: height(kappa.max(1.0)),
    })
}

/// The tail from the quadratic q = c₀ + c₁t + c₂t²/2
/// through the logs of the slopes, and how far it may be a Gaussian's (0 … 1, see
/// [`GAUSS_KAPPA`]); None where the fit's slope does not rise inward.
fn log_tail(c: &nalgebra::Vector3<f64>, tc: f64, px_um: f64, clamp: bool) -> Option<(Tail, f64)> {
    let q = |t: f64| c[0] + c[1] * t + c[2] * t * t / 2.0;
    let (alpha, g1, g2) = (q(tc).exp(), c[1] + c[2] * tc, c[2]);
    if !(alpha > 0.0 && g1 > 0.0 && alpha.is_finite() && g2.is_finite()) {
        return None;
    }
    let kappa = read_kappa(1.0 + g2 / (g1 * g1), clamp)?;
    let gained = simpson(|t| q(t).exp(), 0.0, tc, 16);
    let height = |k: f64| (alpha / (g1 * (2.0 - k)) - gained) * px_um;
    let gauss = ((kappa - GAUSS_KAPPA[0]) / (GAUSS_KAPPA[1] - GAUSS_KAPPA[0])).clamp(0.0, 1.0);
    let family = height(kappa);
    let outward = if g2 < 0.0 && c[1] > 0.0 && gauss > 0.0 {
        outward_px(|t| q(t).exp(), c[1], g2) * px_um
    } else {
        family
    };
    let curve = g1 * g1 + g2;
    let tail = Tail {
        family_um: family,
        outward_um: outward,
        bend_px: if curve > 0.0 {
            g1 / curve
        } else {
            f64::INFINITY
        },
        long_um: height(kappa.max(1.0)),
    };
    Some((tail, gauss))
}

/// ∫₋∞⁰ f, pixels × slope, for f the fit's exp(q) with q′(0) = `c1` > 0 and q″ =
/// `c2` < 0: f falls at least as fast as e^{c₁t} and e^{c₂t²/2} outward, so the
/// integral ends where either is under e⁻¹² of the rim's (what it leaves out is
/// under 10⁻⁵ of it), in 64 panels (0.19 of a decay length or less: Simpson's error
/// is under 10⁻⁵ too).
fn outward_px(f: impl Fn(f64) -> f64, c1: f64, c2: f64) -> f64 {
    let end = (12.0 / c1).min((24.0 / -c2).sqrt());
    simpson(|s| f(-s), 0.0, end, 64)
}

/// Simpson's rule for ∫ₐᵇ f over `panels` (even) panels.
fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, panels: usize) -> f64 {
    let h = (b - a) / panels as f64;
    let inner: f64 = (1..panels)
        .map(|k| f(a + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 })
        .sum();
    (f(a) + inner + f(b)) * h / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rings of one pixel, 100 pixels each, along a straight rim, with the slope α(t)
    /// at every ring's distance t from the rim (pixels).
    fn rings_of(alpha: impl Fn(f64) -> f64) -> Rings {
        let mut r = Rings {
            n: [100; RINGS],
            width: 1,
            inv_spacing: 1.0,
            n_dir: 1,
            ..Rings::default()
        };
        for i in 0..RINGS {
            r.alpha[i] = 100.0 * alpha(ring_t_px(&r, i, 1.0));
        }
        r.alpha_max = r.alpha[RINGS - 1] / 100.0;
        r
    }

    /// ∫₋∞⁰ f by the trapezoid rule on a fine grid.
    fn reference_outward(f: impl Fn(f64) -> f64) -> f64 {
        let (h, n) = (1e-3, 200_000);
        (0..n).map(|k| f(-(k as f64 + 0.5) * h) * h).sum()
    }

    #[test]
    fn simpson_integrates_an_exponential() {
        let exact = (2f64).exp() - 1.0;
        assert!((simpson(f64::exp, 0.0, 2.0, 16) / exact - 1.0).abs() < 1e-5);
    }

    /// A linear fall α = a + g·t holds a²/(2g) beyond the rim, read by the slopes'
    /// quadratic exactly and no Gaussian's range (κ = 0).
    #[test]
    fn a_linear_fall_is_read_exactly() {
        let (a, g) = (0.001, 2e-4);
        let tail = tail_um(&rings_of(|t| a + g * t), 1.0, true).unwrap();
        let exact = a * a / (2.0 * g);
        assert!(
            (tail.family_um / exact - 1.0).abs() < 1e-9,
            "{tail:?} vs {exact}"
        );
        assert_eq!(tail.range_um(), (tail.family_um, tail.family_um));
    }

    /// An exponential fall a·e^{t/L} holds a·L beyond the rim: the log's quadratic
    /// reads it exactly (κ = 1), where the slopes' fell short by its bend.
    #[test]
    fn an_exponential_fall_is_read_exactly() {
        let (a, l) = (0.001, 2.0);
        let r = rings_of(|t| a * (t / l).exp());
        let tail = tail_um(&r, 4.7, true).unwrap();
        let exact = a * l * 4.7;
        assert!(
            (tail.mid_um() / exact - 1.0).abs() < 1e-5,
            "{tail:?} vs {exact}"
        );
        let tc = mid_span_px(&r).unwrap();
        let slopes = slope_tail(&fit_rings::<3>(&r, Some).unwrap(), tc, 4.7, true).unwrap();
        assert!(slopes.family_um < 0.9 * exact, "{slopes:?} vs {exact}");
    }

    /// A slope e^q with q a concave quadratic (a Gaussian's shape, κ over
    /// [`GAUSS_KAPPA`]): the range reaches the Gaussian carried on outward, ∫₋∞⁰ e^q.
    #[test]
    fn a_gaussian_shape_reaches_its_outward_integral() {
        let q = |t: f64| (0.001f64).ln() + 0.5 * t - 0.01 * t * t / 2.0;
        let tail = tail_um(&rings_of(|t| q(t).exp()), 1.0, true).unwrap();
        let exact = reference_outward(|t| q(t).exp());
        let (lo, hi) = tail.range_um();
        assert!((hi / exact - 1.0).abs() < 1e-5, "{tail:?} vs {exact}");
        assert!(lo < hi, "{tail:?}");
    }
}
