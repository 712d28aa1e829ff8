//! A small fully connected tanh network with hand-written (analytic) back-propagation,
//! generic over `f32`/`f64`, for the native OneShot3DNet backend.
//!
//! Layout: layer `l` maps `sizes[l]` inputs to `sizes[l + 1]` outputs with a row-major
//! weight matrix `W_l` (`sizes[l] × sizes[l + 1]`) and a bias `b_l`; hidden layers apply
//! tanh, the last layer is linear. Samples are rows. Forward and backward passes run on
//! row chunks in parallel (rayon) with `matrixmultiply`'s packed GEMM kernels; each chunk
//! accumulates its own gradient and the chunks are summed in a fixed order, so a run does
//! not depend on the thread count's scheduling. Adam (Kingma & Ba 2015) with bias
//! correction updates the flat parameter vector. The gradient is checked against central
//! finite differences in the tests.

use rayon::prelude::*;

/// Samples per parallel chunk: large enough for GEMM efficiency.
const CHUNK_ROWS: usize = 512;

/// Floating-point type of the network: `f32` (training) or `f64` (gradient checks).
pub trait Real: num_traits::Float + Send + Sync + Default + std::fmt::Debug + 'static {
    /// `C = alpha·A·B + beta·C`, A `m×k`, B `k×n`, C `m×n` row-major; A and B with the
    /// given (row, column) element strides.
    #[allow(clippy::too_many_arguments)]
    fn gemm(
        m: usize,
        k: usize,
        n: usize,
        a: (&[Self], isize, isize),
        b: (&[Self], isize, isize),
        beta: Self,
        c: &mut [Self],
    );
    /// Conversion from f64.
    fn of(v: f64) -> Self;
}

fn check_extent(len: usize, rows: usize, cols: usize, rs: isize, cs: isize) {
    assert!(rs >= 0 && cs >= 0, "negative strides are not used");
    if rows > 0 && cols > 0 {
        let last = (rows - 1) * rs as usize + (cols - 1) * cs as usize;
        assert!(last < len, "matrix view exceeds its slice");
    }
}

macro_rules! impl_real {
    ($t:ty, $f:path) => {
        impl Real for $t {
            fn gemm(
                m: usize,
                k: usize,
                n: usize,
                a: (&[Self], isize, isize),
                b: (&[Self], isize, isize),
                beta: Self,
                c: &mut [Self],
            ) {
                check_extent(a.0.len(), m, k, a.1, a.2);
                check_extent(b.0.len(), k, n, b.1, b.2);
                assert!(c.len() >= m * n, "output too short");
                if m == 0 || n == 0 {
                    return;
                }
                // SAFETY: the extents of A, B and C were checked against their slices
                // above; C is exclusively borrowed and does not alias A or B.
                unsafe {
                    $f(
                        m,
                        k,
                        n,
                        1.0,
                        a.0.as_ptr(),
                        a.1,
                        a.2,
                        b.0.as_ptr(),
                        b.1,
                        b.2,
                        beta,
                        c.as_mut_ptr(),
                        n as isize,
                        1,
                    )
                }
            }
            fn of(v: f64) -> Self {
                v as $t
            }
        }
    };
}
impl_real!(f32, matrixmultiply::sgemm);
impl_real!(f64, matrixmultiply::dgemm);

/// Network parameters, flat: `W_0, b_0, W_1, b_1, …`.
#[derive(Debug, Clone)]
pub struct Mlp<T> {
    sizes: Vec<usize>,
    /// Start of each layer's weights in `params`.
    offsets: Vec<usize>,
    /// All parameters.
    pub params: Vec<T>,
}

/// Activations of one chunk, kept from the forward pass for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct ChunkCache<T> {
    rows: usize,
    /// Hidden-layer outputs (after tanh), `rows × sizes[l + 1]` each.
    hidden: Vec<Vec<T>>,
    /// Network output (before any output transform), `rows`.
    out: Vec<T>,
    scratch: [Vec<T>; 2],
    grad: Vec<T>,
}

impl<T: Real> Mlp<T> {
    /// A network with the given layer sizes (input first, output 1 last) and the given
    /// per-layer weights (row-major `in × out`); biases start at 0.
    pub fn new(sizes: &[usize], weights: &[Vec<f64>]) -> Self {
        assert!(sizes.len() >= 2 && *sizes.last().unwrap_or(&0) == 1);
        assert_eq!(weights.len(), sizes.len() - 1);
        let mut offsets = Vec::new();
        let mut params = Vec::new();
        for (l, w) in sizes.windows(2).enumerate() {
            assert_eq!(weights[l].len(), w[0] * w[1]);
            offsets.push(params.len());
            params.extend(weights[l].iter().map(|v| T::of(*v)));
            params.extend(std::iter::repeat_n(T::zero(), w[1]));
        }
        Self {
            sizes: sizes.to_vec(),
            offsets,
            params,
        }
    }

    fn layers(&self) -> usize {
        self.sizes.len() - 1
    }

    fn w(&self, l: usize) -> &[T] {
        let o = self.offsets[l];
        &self.params[o..o + self.sizes[l] * self.sizes[l + 1]]
    }

    fn b(&self, l: usize) -> &[T] {
        let o = self.offsets[l] + self.sizes[l] * self.sizes[l + 1];
        &self.params[o..o + self.sizes[l + 1]]
    }

    /// Chunk caches for `n` samples.
    pub fn caches(&self, n: usize) -> Vec<ChunkCache<T>> {
        let maxw = *self.sizes.iter().max().unwrap_or(&1);
        (0..n.div_ceil(CHUNK_ROWS))
            .map(|c| {
                let rows = CHUNK_ROWS.min(n - c * CHUNK_ROWS);
                ChunkCache {
                    rows,
                    hidden: (1..self.layers())
                        .map(|l| vec![T::zero(); rows * self.sizes[l]])
                        .collect(),
                    out: vec![T::zero(); rows],
                    scratch: [vec![T::zero(); rows * maxw], vec![T::zero(); rows * maxw]],
                    grad: vec![T::zero(); self.params.len()],
                }
            })
            .collect()
    }

    /// Forward pass of all samples `x` (`n × sizes[0]`, row-major); the outputs are
    /// written to `out` (`n`) and the activations kept in `caches`.
    pub fn forward(&self, x: &[T], caches: &mut [ChunkCache<T>], out: &mut [T]) {
        let d0 = self.sizes[0];
        caches
            .par_iter_mut()
            .zip(x.par_chunks(CHUNK_ROWS * d0))
            .zip(out.par_chunks_mut(CHUNK_ROWS))
            .for_each(|((c, xc), oc)| {
                self.forward_chunk(xc, c);
                oc.copy_from_slice(&c.out);
            });
    }

    fn forward_chunk(&self, x: &[T], c: &mut ChunkCache<T>) {
        let rows = c.rows;
        let last = self.layers() - 1;
        for l in 0..=last {
            let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
            let (done, rest) = c.hidden.split_at_mut(l.min(last));
            let input: &[T] = if l == 0 { x } else { &done[l - 1] };
            let target: &mut [T] = if l == last { &mut c.out } else { &mut rest[0] };
            for row in target.chunks_mut(dout) {
                row.copy_from_slice(self.b(l));
            }
            T::gemm(
                rows,
                din,
                dout,
                (input, din as isize, 1),
                (self.w(l), dout as isize, 1),
                T::one(),
                target,
            );
            if l < last {
                target.iter_mut().for_each(|v| *v = v.tanh());
            }
        }
    }

    /// Backward pass: given dL/d(output) per sample (`n`), returns dL/d(params), using
    /// the activations of the last [`Mlp::forward`] on the same `x`.
    pub fn backward(&self, x: &[T], caches: &mut [ChunkCache<T>], d_out: &[T]) -> Vec<T> {
        let d0 = self.sizes[0];
        caches
            .par_iter_mut()
            .zip(x.par_chunks(CHUNK_ROWS * d0))
            .zip(d_out.par_chunks(CHUNK_ROWS))
            .for_each(|((c, xc), dc)| self.backward_chunk(xc, c, dc));
        let mut g = vec![T::zero(); self.params.len()];
        for c in caches.iter() {
            for (a, b) in g.iter_mut().zip(&c.grad) {
                *a = *a + *b;
            }
        }
        g
    }

    fn backward_chunk(&self, x: &[T], c: &mut ChunkCache<T>, d_out: &[T]) {
        let rows = c.rows;
        c.grad.iter_mut().for_each(|v| *v = T::zero());
        let [s0, s1] = &mut c.scratch;
        let (mut dz, mut next) = (s0, s1);
        dz[..rows].copy_from_slice(d_out);
        for l in (0..self.layers()).rev() {
            let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
            let input: &[T] = if l == 0 { x } else { &c.hidden[l - 1] };
            let dzl = &dz[..rows * dout];
            let o = self.offsets[l];
            let (gw, gb) = c.grad[o..o + din * dout + dout].split_at_mut(din * dout);
            // dW = inputᵀ · dz
            T::gemm(
                din,
                rows,
                dout,
                (input, 1, din as isize),
                (dzl, dout as isize, 1),
                T::zero(),
                gw,
            );
            for row in dzl.chunks(dout) {
                for (g, v) in gb.iter_mut().zip(row) {
                    *g = *g + *v;
                }
            }
            if l > 0 {
                // d(input) = dz · Wᵀ, then through tanh: (1 − a²).
                let da = &mut next[..rows * din];
                T::gemm(
                    rows,
                    dout,
                    din,
                    (dzl, dout as isize, 1),
                    (self.w(l), 1, dout as isize),
                    T::zero(),
                    da,
                );
                for (d, a) in da.iter_mut().zip(input) {
                    *d = *d * (T::one() - *a * *a);
                }
                std::mem::swap(&mut dz, &mut next);
            }
        }
    }
}

/// Adam (Kingma & Ba 2015) with bias correction; no weight decay.
#[derive(Debug, Clone)]
pub struct Adam<T> {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    t: i32,
    m: Vec<T>,
    v: Vec<T>,
}

impl<T: Real> Adam<T> {
    /// Adam for `n` parameters with β1 = 0.9, β2 = 0.999, ε = 1e-8.
    pub fn new(n: usize, lr: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![T::zero(); n],
            v: vec![T::zero(); n],
        }
    }

    /// Sets the learning rate of the next steps.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// One step on `params` with gradient `g`.
    pub fn step(&mut self, params: &mut [T], g: &[T]) {
        self.t += 1;
        let (b1, b2) = (T::of(self.beta1), T::of(self.beta2));
        let c1 = T::of(1.0 / (1.0 - self.beta1.powi(self.t)));
        let c2 = T::of(1.0 / (1.0 - self.beta2.powi(self.t)));
        let (lr, eps) = (T::of(self.lr), T::of(self.eps));
        for ((p, g), (m, v)) in params
            .iter_mut()
            .zip(g)
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            *m = b1 * *m + (T::one() - b1) * *g;
            *v = b2 * *v + (T::one() - b2) * *g * *g;
            let mh = *m * c1;
            let vh = *v * c2;
            *p = *p - lr * mh / (vh.sqrt() + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn net(seed: u64, sizes: &[usize]) -> Mlp<f64> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let w: Vec<Vec<f64>> = sizes
            .windows(2)
            .map(|w| {
                (0..w[0] * w[1])
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect()
            })
            .collect();
        let mut m = Mlp::new(sizes, &w);
        for p in m.params.iter_mut() {
            if *p == 0.0 {
                *p = rng.random_range(-0.5..0.5); // biases too
            }
        }
        m
    }

    /// A scalar loss of the outputs, L = Σ c_i·o_i + ½·Σ o_i², so dL/do = c + o.
    fn loss(m: &Mlp<f64>, x: &[f64], coef: &[f64]) -> (f64, Vec<f64>) {
        let n = coef.len();
        let mut caches = m.caches(n);
        let mut out = vec![0.0; n];
        m.forward(x, &mut caches, &mut out);
        let l = out.iter().zip(coef).map(|(o, c)| c * o + 0.5 * o * o).sum();
        let d: Vec<f64> = out.iter().zip(coef).map(|(o, c)| c + o).collect();
        (l, m.backward(x, &mut caches, &d))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// The analytic gradient equals central finite differences of the loss, for
        /// random networks, inputs and sample counts spanning several chunks.
        #[test]
        fn gradient_matches_finite_differences(
            seed in 0u64..1000,
            width in 1usize..7,
            depth in 1usize..4,
            n in prop::sample::select(vec![1usize, 3, 600, 1100]),
        ) {
            let mut sizes = vec![2];
            sizes.extend(std::iter::repeat_n(width, depth));
            sizes.push(1);
            let mut m = net(seed, &sizes);
            let x: Vec<f64> = (0..2 * n).map(|i| ((i * 7919 + seed as usize) % 200) as f64 / 100.0 - 1.0).collect();
            let coef: Vec<f64> = (0..n).map(|i| ((i * 31) % 17) as f64 / 8.0 - 1.0).collect();
            let (_, g) = loss(&m, &x, &coef);
            let scale = g.iter().fold(1e-3f64, |a, v| a.max(v.abs()));
            for k in (0..m.params.len()).step_by(3) {
                let p0 = m.params[k];
                let h = 1e-5 * p0.abs().max(1.0);
                m.params[k] = p0 + h;
                let lp = loss(&m, &x, &coef).0;
                m.params[k] = p0 - h;
                let lm = loss(&m, &x, &coef).0;
                m.params[k] = p0;
                let fd = (lp - lm) / (2.0 * h);
                prop_assert!((fd - g[k]).abs() <= 1e-6 * scale, "param {k}: fd {fd} analytic {}", g[k]);
            }
        }
    }

    #[test]
    fn adam_minimises_a_quadratic() {
        let mut p = vec![3.0f64, -2.0];
        let mut adam = Adam::new(2, 0.05);
        for _ in 0..2000 {
            let g = vec![2.0 * (p[0] - 1.0), 8.0 * (p[1] + 0.5)];
            adam.step(&mut p, &g);
        }
        assert!(
            (p[0] - 1.0).abs() < 1e-3 && (p[1] + 0.5).abs() < 1e-3,
            "{p:?}"
        );
    }

    #[test]
    fn f32_and_f64_forward_agree() {
        let m64 = net(7, &[2, 20, 20, 1]);
        let m32 = Mlp::<f32> {
            sizes: m64.sizes.clone(),
            offsets: m64.offsets.clone(),
            params: m64.params.iter().map(|v| *v as f32).collect(),
        };
        let x64: Vec<f64> = (0..2000).map(|i| (i % 97) as f64 / 48.5 - 1.0).collect();
        let x32: Vec<f32> = x64.iter().map(|v| *v as f32).collect();
        let (mut o64, mut o32) = (vec![0.0; 1000], vec![0.0f32; 1000]);
        m64.forward(&x64, &mut m64.caches(1000), &mut o64);
        m32.forward(&x32, &mut m32.caches(1000), &mut o32);
        for (a, b) in o64.iter().zip(&o32) {
            assert!((a - *b as f64).abs() < 1e-4 * a.abs().max(1.0), "{a} {b}");
        }
    }
}
