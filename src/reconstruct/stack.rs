//! Features that stand on another's enclosed flat plateau (a particle on a crater's
//! floor, a bump on a pad's flat top): the feature at the bottom of each stack, the
//! feet's corrections applied through it ([`apply_feet`]), and the feet's standard
//! uncertainty per label ([`Stacks::foot_u_um`]).
//!
//! A foot ([`crate::reconstruct::feet`]) is the height the flat reference swallowed
//! under a feature on the level background; everything standing on that feature's
//! plateau was solved from the plateau, so it moves with the same foot (its base is
//! the plateau's height; its peak and volume above its base stay) and carries that
//! foot's uncertainty besides its own. Called by [`crate::reconstruct::job`] after the
//! height stage. Heights µm; vectors are indexed by label (0 unused).

use crate::grid::Grid;
use crate::reconstruct::feet::Foot;
use crate::reconstruct::height::{FeatureSummary, Polarity};

/// Which feature each label stands on.
#[derive(Debug, Clone, PartialEq)]
pub struct Stacks {
    parent: Vec<Option<usize>>,
}

impl Stacks {
    /// The stacks of `features`, for labels 0 … `n_labels` − 1.
    pub fn of(features: &[FeatureSummary], n_labels: usize) -> Self {
        let mut parent = vec![None; n_labels];
        for f in features.iter().filter(|f| f.label < n_labels) {
            parent[f.label] = f.stands_on;
        }
        Self { parent }
    }

    /// The feature at the bottom of the stack that `l` stands on, `l` itself on the
    /// level background (a cycle, which the height stage never makes, stops the walk).
    pub fn root(&self, mut l: usize) -> usize {
        for _ in 0..self.parent.len() {
            match self.parent.get(l).copied().flatten() {
                Some(p) if p != l => l = p,
                _ => break,
            }
        }
        l
    }

    /// The height every label moves by: `own_um` (signed, per label) of its stack's
    /// root; 0 where that label has none.
    pub fn shift_um(&self, own_um: &[f64]) -> Vec<f64> {
        (0..self.parent.len())
            .map(|l| own_um.get(self.root(l)).copied().unwrap_or(0.0))
            .collect()
    }

    /// The feet's standard uncertainty per label for the height map, from each label's
    /// own `u_um`: a feature on another's plateau carries the foot under its stack's
    /// root too (NaN where either is unknown).
    pub fn foot_u_um(&self, u_um: &[f64]) -> Vec<f64> {
        (0..u_um.len())
            .map(|l| {
                let root = self.root(l);
                let under = if root == l {
                    0.0
                } else {
                    u_um.get(root).copied().unwrap_or(0.0)
                };
                u_um[l].hypot(under)
            })
            .collect()
    }
}

/// Adds each foot correction to its feature on the level background (heights away
/// from the reference: up for a bump, down for a dent), with its peak and volume;
/// a feature standing on another's plateau moves with its stack's root (its base
/// grows; its peak and volume, above its base, stay).
pub fn apply_feet(
    features: &mut [FeatureSummary],
    label: &[u32],
    feet: &[Foot],
    h: &mut Grid<f64>,
) {
    let area_um2 = h.pixel_um() * h.pixel_um();
    let n_labels = features.iter().map(|f| f.label + 1).max().unwrap_or(0);
    let mut own = vec![0.0; n_labels];
    for f in features.iter().filter(|f| f.stands_on.is_none()) {
        let c = feet.get(f.label).map_or(0.0, |ft| ft.correction_um);
        if c > 0.0 {
            own[f.label] = if f.polarity == Polarity::Dent { -c } else { c };
        }
    }
    let shift = Stacks::of(features, n_labels).shift_um(&own);
    // One pass over the frame for every feature.
    let mut n = vec![0usize; n_labels];
    for (v, &l) in h.data_mut().iter_mut().zip(label) {
        let l = l as usize;
        if l < n_labels && shift[l] != 0.0 && v.is_finite() {
            *v += shift[l];
            n[l] += 1;
        }
    }
    for f in features.iter_mut().filter(|f| shift[f.label] != 0.0) {
        if f.stands_on.is_some() {
            f.base_height_um += shift[f.label];
            continue;
        }
        let c = shift[f.label].abs();
        f.foot_correction_um = c;
        f.peak_height_um += c;
        f.volume_um3 += c * n[f.label] as f64 * area_um2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reconstruct::height::{HeightParams, heights};

    #[test]
    fn a_foot_raises_a_bump_and_what_stands_on_it_and_lowers_a_dent() {
        // A mesa (ring of θ = 1° around a flat top) with a cone on its top, and a dent
        // (a cone read down) beside it.
        let g = Grid::from_fn_par(120, 80, 5.0, |i, j| {
            let r = (i as f64 - 39.5).hypot(j as f64 - 39.5);
            let d = (i as f64 - 95.5).hypot(j as f64 - 39.5);
            let on = (20.0..30.0).contains(&r) || r < 8.0 || d < 10.0;
            if on { 1.0 } else { 0.0 }
        });
        let solver = crate::solver::by_name("fmm2").unwrap();
        // By the feature's pixels (frame indices): the one right of x = 80 is a dent.
        let polarity = |_: usize, pix: &[usize]| {
            if pix.iter().all(|&k| k % 120 > 80) {
                Polarity::Dent
            } else {
                Polarity::Bump
            }
        };
        let r = heights(
            &g,
            &HeightParams {
                flat_theta_deg: 0.0,
                dead_zone_theta_deg: 0.0,
                solver: solver.as_ref(),
                polarity: &polarity,
                margin_px: 2,
                pins: &[],
                contact_line: false,
            },
        )
        .unwrap();
        let mut features = r.features.clone();
        assert_eq!(features.len(), 3, "{features:?}");
        let by = |p: fn(&FeatureSummary) -> bool| features.iter().find(|f| p(f)).unwrap().label;
        let mesa = by(|f| f.stands_on.is_none() && f.polarity == Polarity::Bump);
        let cone = by(|f| f.stands_on.is_some());
        let dent = by(|f| f.polarity == Polarity::Dent);
        let mut feet = vec![Foot::default(); 4];
        feet[mesa].correction_um = 0.02;
        feet[cone].correction_um = 0.5; // stands on the mesa: its own is not used
        feet[dent].correction_um = 0.01;
        let mut h = r.height_um.clone();
        apply_feet(&mut features, &r.label, &feet, &mut h);
        let moved = |x, y| h.get(x, y) - r.height_um.get(x, y);
        assert!((moved(39, 39) - 0.02).abs() < 1e-12, "the cone's apex");
        assert!((moved(39, 14) - 0.02).abs() < 1e-12, "the mesa's ring");
        assert!((moved(95, 39) + 0.01).abs() < 1e-12, "the dent's floor");
        assert_eq!(moved(2, 2), 0.0, "the level background");
        let (before, after) = (&r.features[cone - 1], &features[cone - 1]);
        assert_eq!(after.label, cone);
        assert!((after.base_height_um - before.base_height_um - 0.02).abs() < 1e-12);
        assert_eq!(after.peak_height_um, before.peak_height_um);
        assert_eq!(after.foot_correction_um, 0.0);
        let (before, after) = (&r.features[dent - 1], &features[dent - 1]);
        assert_eq!(after.label, dent);
        assert!((after.peak_height_um - before.peak_height_um - 0.01).abs() < 1e-12);
        assert_eq!(after.foot_correction_um, 0.01);
        let n = r.label.iter().filter(|&&l| l as usize == dent).count() as f64;
        let dv = after.volume_um3 - before.volume_um3;
        assert!((dv - 0.01 * n * 25.0).abs() < 1e-9, "{dv}");
    }

    /// 1 and 4 on the background, 2 on 1, 3 on 2 (a stack of three).
    fn stacks() -> Stacks {
        Stacks {
            parent: vec![None, None, Some(1), Some(2), None],
        }
    }

    #[test]
    fn every_label_finds_the_bottom_of_its_stack() {
        let s = stacks();
        assert_eq!((1..5).map(|l| s.root(l)).collect::<Vec<_>>(), [1, 1, 1, 4]);
        // A cycle (never made by the height stage) ends the walk, not the program.
        let cycle = Stacks {
            parent: vec![None, Some(2), Some(1)],
        };
        assert!([1, 2].contains(&cycle.root(1)));
    }

    #[test]
    fn a_stack_moves_with_the_foot_under_its_root() {
        // Only roots have a foot of their own: 1 (a bump) and 4 (a dent).
        let shift = stacks().shift_um(&[0.0, 0.02, 0.0, 0.0, -0.01]);
        assert_eq!(shift, [0.0, 0.02, 0.02, 0.02, -0.01]);
    }

    #[test]
    fn a_stacked_feature_carries_the_roots_foot_u_and_its_unknown() {
        let u = stacks().foot_u_um(&[0.0, 0.003, 0.004, 0.0, 0.001]);
        assert_eq!(u[1], 0.003);
        assert!((u[2] - 0.005).abs() < 1e-12, "{u:?}");
        assert_eq!(u[3], 0.003);
        assert_eq!(u[4], 0.001);
        let u = stacks().foot_u_um(&[0.0, f64::NAN, 0.004, 0.0, 0.001]);
        assert!(u[1].is_nan() && u[2].is_nan() && u[3].is_nan(), "{u:?}");
        assert_eq!(u[4], 0.001);
    }
}
