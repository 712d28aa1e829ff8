//! How the image's noise is spread over neighbouring pixels, measured on its level
//! background: what the θ-noise estimate and its propagation to heights
//! ([`crate::reconstruct::uncertainty`]) need to know beyond independent pixels.
//!
//! A camera that demosaics (a Bayer sensor) or compresses its frames correlates the
//! noise of neighbouring pixels. Two things then change:
//! * the local spread r = v − (3×3 mean) sees less of the noise: its variance is
//!   σ²·(1 − 2/9·Σ ρ + 1/81·ΣΣ ρ) over the window's correlations ρ, 8/9·σ² only for
//!   independent pixels ([`NoiseShape::variance_factor`] = σ² / E(r²), 9/8 for them);
//! * a height sums the slope along its path, and the variance of a sum of n
//!   correlated values is n·σ²·τ with τ = Σⱼ ρ(j) over the lags j along the path (1
//!   for independent pixels; [`NoiseShape::path_factor`]).
//!
//! Both are read off the dead zone, where the true hue is constant (the level
//! background, flat tops): in [`TILE_PX`]² tiles that hold only readable dead-zone
//! pixels ([`MARGIN_PX`] around them too), each less its own
//! mean, the variance, the correlations at lags 1…[`MAX_LAG_PX`] along rows and
//! columns (τ = 1 + Σⱼ (ρₓ(j) + ρᵧ(j)): the mean of the two directions' 1 + 2·Σⱼ ρ(j),
//! paths running either way), and the local spread's variance. The camera's noise
//! has the same spatial spread in the features (where the hue is not constant and
//! slopes curve, so it cannot be read there). Estimates under the independent case
//! are clamped to it: a shape the background cannot tell from independent noise is
//! taken as independent. Each tile's own mean takes a share of about τ²/[`TILE_PX`]²
//! of the variance and of every correlation, so a strongly correlated noise reads a
//! few per cent low (τ 5: 4.8). Values: the signed hue descent, degrees (any unit:
//! only ratios are returned).

use rayon::prelude::*;

/// Side of the square tiles the shape is measured on, pixels.
pub const TILE_PX: usize = 32;

/// The longest lag whose correlation is summed, pixels.
pub const MAX_LAG_PX: usize = 6;

/// Fewer clean background tiles than this: the shape is not measured (independent
/// pixels are assumed, and the report says so).
pub const MIN_TILES: usize = 8;

/// A tile counts only where the pixels this far around it are background too (the
/// hue of a flat patch's edge starts to move with the slope beyond it).
pub const MARGIN_PX: usize = 2;

/// At most this many tiles are read, spread evenly over the frame's clean ones.
pub const MAX_TILES: usize = 512;

/// The noise's spread over neighbouring pixels (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NoiseShape {
    /// σ² over the mean square of the local spread r = v − (3×3 mean): 9/8 for
    /// independent pixels, more for correlated ones.
    pub variance_factor: f64,
    /// τ: the variance of a sum of n values along a row or column over n·σ² (1 for
    /// independent pixels).
    pub path_factor: f64,
    /// Background pixels it was measured on (0: not measured, independent assumed).
    pub measured_px: usize,
}

impl NoiseShape {
    /// Independent pixels: what is assumed where the shape cannot be measured.
    pub const INDEPENDENT: NoiseShape = NoiseShape {
        variance_factor: 9.0 / 8.0,
        path_factor: 1.0,
        measured_px: 0,
    };

    /// A few words for the report: whether the noise was read as independent or
    /// correlated, or not read.
    pub fn describe(&self) -> String {
        if self.measured_px == 0 {
            "independent pixels assumed: too little flat area to read the noise's shape".into()
        } else if self.path_factor < 1.5 {
            format!("independent pixels (τ {:.2})", self.path_factor)
        } else {
            format!(
                "correlated over neighbouring pixels, τ {:.1}: the random part is conservative",
                self.path_factor
            )
        }
    }
}

/// The local spread r = v − (3×3 mean) at (x, y), 1 ≤ x, y, of a field read by
/// `v(x, y)`; None where any of the nine is unreadable. The statistic the θ noise is
/// read from inside the features ([`crate::reconstruct::uncertainty::theta_noise_deg`])
/// and whose mean square [`NoiseShape::variance_factor`] scales to σ²: one operator for
/// both, so the factor is the one the estimate needs.
pub fn local_spread(v: impl Fn(usize, usize) -> Option<f64>, x: usize, y: usize) -> Option<f64> {
    let mut sum = 0.0;
    for yy in y - 1..=y + 1 {
        for xx in x - 1..=x + 1 {
            sum += v(xx, yy)?;
        }
    }
    Some(v(x, y)? - sum / 9.0)
}

/// Sums over one tile: d² of the values less the tile's mean, the lag products along
/// rows and columns, and the local spread's r².
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    n: f64,
    d2: f64,
    row: [(f64, f64); MAX_LAG_PX],
    col: [(f64, f64); MAX_LAG_PX],
    r2: (f64, f64),
}

impl Sums {
    fn add(mut self, o: Sums) -> Sums {
        self.n += o.n;
        self.d2 += o.d2;
        for j in 0..MAX_LAG_PX {
            self.row[j] = (self.row[j].0 + o.row[j].0, self.row[j].1 + o.row[j].1);
            self.col[j] = (self.col[j].0 + o.col[j].0, self.col[j].1 + o.col[j].1);
        }
        self.r2 = (self.r2.0 + o.r2.0, self.r2.1 + o.r2.1);
        self
    }
}

/// One tile's sums; `v` the tile's values, row by row.
fn tile_sums(v: &[f64]) -> Sums {
    let t = TILE_PX;
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let d: Vec<f64> = v.iter().map(|x| x - mean).collect();
    let mut s = Sums {
        n: d.len() as f64,
        d2: d.iter().map(|x| x * x).sum(),
        ..Default::default()
    };
    for j in 1..=MAX_LAG_PX {
        let (mut row, mut col) = (0.0, 0.0);
        for y in 0..t {
            for x in 0..t - j {
                row += d[y * t + x] * d[y * t + x + j];
                col += d[x * t + y] * d[(x + j) * t + y];
            }
        }
        let pairs = (t * (t - j)) as f64;
        s.row[j - 1] = (row, pairs);
        s.col[j - 1] = (col, pairs);
    }
    for y in 1..t - 1 {
        for x in 1..t - 1 {
            let r = local_spread(|x, y| Some(d[y * t + x]), x, y).expect("inside the tile");
            s.r2 = (s.r2.0 + r * r, s.r2.1 + 1.0);
        }
    }
    s
}

/// The noise shape of an nx × ny frame whose pixel k (row-major) has the value
/// `background(k)` where it is readable level background (None elsewhere), or None
/// where fewer than [`MIN_TILES`] tiles hold only such pixels.
pub fn measure(
    background: &(dyn Fn(usize) -> Option<f64> + Sync),
    nx: usize,
    ny: usize,
) -> Option<NoiseShape> {
    let t = TILE_PX;
    let value = |k: usize| background(k).filter(|v| v.is_finite());
    let m = MARGIN_PX;
    let clean = |tx: usize, ty: usize| {
        let (x0, y0) = ((tx * t).saturating_sub(m), (ty * t).saturating_sub(m));
        let (x1, y1) = (((tx + 1) * t + m).min(nx), ((ty + 1) * t + m).min(ny));
        (y0..y1).all(|y| (x0..x1).all(|x| value(y * nx + x).is_some()))
    };
    // A large frame's tiles are tried on a regular subset (at most 4 × MAX_TILES of
    // them), so the search costs little beside the hue pass.
    let all = (nx / t) * (ny / t);
    let tiles: Vec<(usize, usize)> = (0..all)
        .step_by(all.div_ceil(4 * MAX_TILES).max(1))
        .map(|i| (i % (nx / t), i / (nx / t)))
        .collect::<Vec<_>>()
        .into_par_iter()
        .filter(|&(tx, ty)| clean(tx, ty))
        .collect();
    if tiles.len() < MIN_TILES {
        return None;
    }
    let step = tiles.len().div_ceil(MAX_TILES);
    let used: Vec<(usize, usize)> = tiles.into_iter().step_by(step).collect();
    let s = used
        .par_iter()
        .map(|&(tx, ty)| {
            let v: Vec<f64> = (ty * t..(ty + 1) * t)
                .flat_map(|y| (tx * t..(tx + 1) * t).map(move |x| value(y * nx + x).unwrap_or(0.0)))
                .collect();
            tile_sums(&v)
        })
        .reduce(Sums::default, Sums::add);
    let var = s.d2 / s.n;
    if var <= 0.0 || s.r2.0 <= 0.0 {
        return None;
    }
    let rho = |(sum, pairs): (f64, f64)| sum / pairs / var;
    let tau = 1.0
        + (0..MAX_LAG_PX)
            .map(|j| rho(s.row[j]) + rho(s.col[j]))
            .sum::<f64>();
    let factor = var / (s.r2.0 / s.r2.1);
    Some(NoiseShape {
        variance_factor: factor.max(NoiseShape::INDEPENDENT.variance_factor),
        path_factor: tau.max(1.0),
        measured_px: used.len() * t * t,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn white(nx: usize, ny: usize, seed: u64) -> Vec<f32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n = Normal::new(0.0, 0.3).unwrap();
        (0..nx * ny).map(|_| n.sample(&mut rng) as f32).collect()
    }

    /// A w-wide box blur along rows and columns (unit energy): ρ(j) = 1 − j/w along
    /// either axis, so τ = w.
    fn box_blurred(v: &[f32], nx: usize, w: usize) -> Vec<f32> {
        let ny = v.len() / nx;
        let norm = 1.0 / w as f32;
        let rows: Vec<f32> = (0..nx * ny)
            .map(|k| {
                (0..w)
                    .map(|i| v[(k / nx) * nx + (k % nx + i) % nx])
                    .sum::<f32>()
            })
            .collect();
        (0..nx * ny)
            .map(|k| {
                (0..w)
                    .map(|i| rows[((k / nx + i) % ny) * nx + k % nx])
                    .sum::<f32>()
                    * norm
            })
            .collect()
    }

    #[test]
    fn independent_noise_reads_as_independent() {
        let (nx, ny) = (640, 480);
        let v = white(nx, ny, 1);
        let s = measure(&|k| Some(v[k] as f64), nx, ny).unwrap();
        assert!((s.path_factor - 1.0).abs() < 0.03, "{s:?}");
        assert!((s.variance_factor - 9.0 / 8.0).abs() < 0.02, "{s:?}");
        assert_eq!(s.measured_px, 300 * TILE_PX * TILE_PX);
    }

    #[test]
    fn a_large_frame_is_read_on_a_subset_of_its_tiles() {
        let (nx, ny) = (2048, 1536);
        let v = white(nx, ny, 4);
        let s = measure(&|k| Some(v[k] as f64), nx, ny).unwrap();
        assert!((s.path_factor - 1.0).abs() < 0.03, "{s:?}");
        assert_eq!(s.measured_px, MAX_TILES * TILE_PX * TILE_PX);
    }

    #[test]
    fn blurred_noise_reads_its_path_factor() {
        let (nx, ny) = (640, 480);
        for w in [2, 3, 5] {
            let v = box_blurred(&white(nx, ny, 2), nx, w);
            let s = measure(&|k| Some(v[k] as f64), nx, ny).unwrap();
            // The tile's own mean takes a share of the variance (τ²/tile area).
            assert!(
                (s.path_factor / w as f64 - 1.0).abs() < 0.08,
                "w {w}: {s:?}"
            );
            assert!(s.variance_factor > 1.5, "w {w}: {s:?}");
        }
    }

    #[test]
    fn only_clean_background_tiles_count() {
        let (nx, ny) = (320, 320);
        let v = white(nx, ny, 3);
        // A feature over the middle and an unreadable pixel in one corner tile.
        let bg = |k: usize| {
            let (x, y) = (k % nx, k / nx);
            !(64..256).contains(&x) || !(64..256).contains(&y)
        };
        let mut v2 = v.clone();
        v2[5 * nx + 5] = f32::NAN;
        let s = measure(&|k| bg(k).then_some(v2[k] as f64), nx, ny).unwrap();
        // The 36 tiles under the feature, the 28 beside it (within the margin) and
        // the one with the unreadable pixel are left out.
        assert_eq!(s.measured_px, (100 - 36 - 28 - 1) * TILE_PX * TILE_PX);
        let strip = |k: usize| (k % nx < 200 && k / nx < 32).then_some(v[k] as f64);
        assert!(measure(&strip, nx, ny).is_none());
    }
}
