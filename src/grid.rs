//! The one grid type for every 2D field of the toolkit (θ maps, heights, masks, images).
//!
//! [`Grid<T>`] stores `nx × ny` samples row-major (row `j` is the image row, growing
//! downwards) with the physical sample spacing `pixel_um` attached, so a field never loses
//! its scale. Physical coordinates are centred: sample `(i, j)` sits at
//! `x_um = (i − (nx−1)/2)·pixel_um`, `y_um = (j − (ny−1)/2)·pixel_um`.
//!
//! Also the one separable convolution of an RGB field ([`convolve_separable`], by a
//! [`gaussian_kernel`] or any odd kernel): the simulator's lens blur and correlated
//! noise, and the reconstruction's reading of the lens's blur.

use rayon::prelude::*;

/// A dense 2D field with its physical sample spacing in micrometres.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    nx: usize,
    ny: usize,
    pixel_um: f64,
    data: Vec<T>,
}

impl<T: Clone + Send + Sync> Grid<T> {
    /// A grid filled with `value`.
    pub fn filled(nx: usize, ny: usize, pixel_um: f64, value: T) -> Self {
        Self {
            nx,
            ny,
            pixel_um,
            data: vec![value; nx * ny],
        }
    }

    /// Wraps row-major `data`; `None` if its length is not `nx·ny`.
    pub fn from_vec(nx: usize, ny: usize, pixel_um: f64, data: Vec<T>) -> Option<Self> {
        (data.len() == nx * ny).then_some(Self {
            nx,
            ny,
            pixel_um,
            data,
        })
    }

    /// Evaluates `f(i, j)` at every sample, rows in parallel.
    pub fn from_fn_par(
        nx: usize,
        ny: usize,
        pixel_um: f64,
        f: impl Fn(usize, usize) -> T + Sync + Send,
    ) -> Self {
        let data: Vec<T> = (0..ny)
            .into_par_iter()
            .flat_map_iter(|j| {
                let f = &f;
                (0..nx).map(move |i| f(i, j))
            })
            .collect();
        Self {
            nx,
            ny,
            pixel_um,
            data,
        }
    }

    /// Applies `f` to every sample (in parallel), keeping shape and spacing.
    pub fn map_par<U: Clone + Send + Sync>(&self, f: impl Fn(&T) -> U + Sync + Send) -> Grid<U> {
        Grid {
            nx: self.nx,
            ny: self.ny,
            pixel_um: self.pixel_um,
            data: self.data.par_iter().map(f).collect(),
        }
    }
}

impl<T> Grid<T> {
    /// Number of columns.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Number of rows.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Sample spacing in micrometres (square samples).
    pub fn pixel_um(&self) -> f64 {
        self.pixel_um
    }
    /// The same samples at another spacing, µm.
    pub fn with_pixel_um(mut self, pixel_um: f64) -> Self {
        self.pixel_um = pixel_um;
        self
    }
    /// Row-major samples.
    pub fn data(&self) -> &[T] {
        &self.data
    }
    /// Mutable row-major samples.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// Consumes the grid, returning its samples.
    pub fn into_data(self) -> Vec<T> {
        self.data
    }
    /// Sample `(i, j)` (column, row).
    pub fn get(&self, i: usize, j: usize) -> &T {
        &self.data[j * self.nx + i]
    }
    /// Mutable sample `(i, j)`.
    pub fn get_mut(&mut self, i: usize, j: usize) -> &mut T {
        &mut self.data[j * self.nx + i]
    }
    /// Physical x of column `i`, micrometres from the field centre.
    pub fn x_um(&self, i: usize) -> f64 {
        centred(i, self.nx, self.pixel_um)
    }
    /// Physical y of row `j`, micrometres from the field centre.
    pub fn y_um(&self, j: usize) -> f64 {
        centred(j, self.ny, self.pixel_um)
    }
}

/// Centred physical coordinate of index `k` in a line of `n` samples spaced `pixel_um`.
pub fn centred(k: usize, n: usize, pixel_um: f64) -> f64 {
    (k as f64 - (n as f64 - 1.0) / 2.0) * pixel_um
}

/// The in-frame 4-neighbours of pixel `k`.
#[inline]
pub fn neighbours4(k: usize, nx: usize, ny: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (k % nx, k / nx);
    [
        (x > 0).then(|| k - 1),
        (x + 1 < nx).then(|| k + 1),
        (y > 0).then(|| k - nx),
        (y + 1 < ny).then(|| k + nx),
    ]
    .into_iter()
    .flatten()
}

/// The in-frame 8-neighbours of pixel `k` (row by row, `k` itself left out).
#[inline]
pub fn neighbours8(k: usize, nx: usize, ny: usize) -> impl Iterator<Item = usize> {
    let (x, y) = ((k % nx) as isize, (k / nx) as isize);
    (-1..=1isize)
        .flat_map(move |dy| (-1..=1isize).map(move |dx| (dx, dy)))
        .filter(|&d| d != (0, 0))
        .filter_map(move |(dx, dy)| {
            let (xx, yy) = (x + dx, y + dy);
            (xx >= 0 && yy >= 0 && xx < nx as isize && yy < ny as isize)
                .then(|| yy as usize * nx + xx as usize)
        })
}

/// The discrete Gaussian kernel of variance σ² (`sigma_px` squared): T(n, t) =
/// e^(−t)·I_n(t) for t = σ² (I_n the modified Bessel function, summed from its series),
/// out to ⌈3σ⌉ + 1 taps each side and scaled to unit sum. Unlike samples of the
/// continuous Gaussian, whose variance falls well below σ² under σ ≈ 0.6 px (0.013
/// px² for σ 0.32), its variance is σ² for every σ (Lindeberg's scale-space kernel).
pub fn gaussian_kernel(sigma_px: f64) -> Vec<f32> {
    let t = sigma_px * sigma_px;
    let r = (3.0 * sigma_px).ceil() as usize + 1;
    // I_n(t) = Σ_k (t/2)^(2k+n) / (k!·(k+n)!): terms fall fast for t ≤ 64.
    let bessel = |n: usize| {
        let half = t / 2.0;
        let mut term = half.powi(n as i32) / (1..=n).map(|k| k as f64).product::<f64>();
        let mut sum = term;
        for k in 1..200 {
            term *= half * half / (k as f64 * (k + n) as f64);
            sum += term;
            if term < 1e-17 * sum {
                break;
            }
        }
        sum * (-t).exp()
    };
    let side: Vec<f64> = (0..=r).map(bessel).collect();
    let w: Vec<f64> = (0..2 * r + 1).map(|i| side[i.abs_diff(r)]).collect();
    let sum = w.iter().sum::<f64>();
    w.iter().map(|v| (v / sum) as f32).collect()
}

/// An RGB field `src` (rows of `nx` pixels) convolved by the odd-length kernel `w`
/// along rows and then columns, the frame's edges mirrored.
pub fn convolve_separable(src: &[[f32; 3]], nx: usize, w: &[f32]) -> Vec<[f32; 3]> {
    let ny = src.len() / nx.max(1);
    let r = (w.len() / 2) as i64;
    let mirror = |i: i64, n: usize| {
        let n = n as i64;
        let i = i.rem_euclid(2 * n);
        (if i < n { i } else { 2 * n - 1 - i }) as usize
    };
    let pass = |src: &[[f32; 3]], along_rows: bool| -> Vec<[f32; 3]> {
        (0..nx * ny)
            .into_par_iter()
            .map(|k| {
                let (x, y) = ((k % nx) as i64, (k / nx) as i64);
                let mut acc = [0.0f32; 3];
                for (i, &wi) in w.iter().enumerate() {
                    let d = i as i64 - r;
                    let q = if along_rows {
                        (y as usize) * nx + mirror(x + d, nx)
                    } else {
                        mirror(y + d, ny) * nx + x as usize
                    };
                    for ch in 0..3 {
                        acc[ch] += wi * src[q][ch];
                    }
                }
                acc
            })
            .collect()
    };
    pass(&pass(src, true), false)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_gaussian_kernel_has_the_variance_asked_for() {
        for sigma in [0.3, 0.5, 1.0, 2.5] {
            let w = gaussian_kernel(sigma);
            let r = (w.len() / 2) as f64;
            let var: f64 = w
                .iter()
                .enumerate()
                .map(|(i, &v)| v as f64 * (i as f64 - r).powi(2))
                .sum();
            assert!(
                (var / (sigma * sigma) - 1.0).abs() < 0.01,
                "σ {sigma}: {var}"
            );
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
    }

    use super::*;

    #[test]
    fn coordinates_are_centred_and_scaled() {
        let g = Grid::filled(5, 3, 2.0, 0u8);
        assert_eq!(g.x_um(0), -4.0);
        assert_eq!(g.x_um(2), 0.0);
        assert_eq!(g.y_um(2), 2.0);
    }

    #[test]
    fn from_fn_par_is_row_major() {
        let g = Grid::from_fn_par(4, 3, 1.0, |i, j| (i, j));
        assert_eq!(*g.get(3, 1), (3, 1));
        assert_eq!(g.data()[4 + 3], (3, 1));
        assert!(Grid::from_vec(2, 2, 1.0, vec![0; 3]).is_none());
    }
}
