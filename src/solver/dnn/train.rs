//! Native training of [`super::Dnn`]: the coarse-to-fine driver, one training phase
//! (forward, loss, backward, Adam, with the lowest-loss weights kept), and the loss of
//! the paper (Eq. 7, central differences, scaled slopes) with its gradient. Heights µm,
//! slopes tan α.

use super::{Coarse, Dnn, Setup, mlp};
use crate::solver::{Cell, Problem, SolverError, Termination};
use std::time::Instant;

/// The network and its optimiser across training phases; `it` counts all iterations.
pub(super) struct Trainer {
    net: mlp::Mlp<f32>,
    adam: mlp::Adam<f32>,
    it: usize,
    t0: Instant,
}

/// Bytes the native training of `s` holds: per cell the hidden activations, two
/// scratch layers, the inputs and four per-cell vectors (f32), the setup (f64), and one
/// gradient per chunk of samples.
pub(super) fn training_bytes(s: &Setup) -> u64 {
    let n = (s.nx * s.ny) as u64;
    let hidden: usize = s.sizes[1..s.sizes.len() - 1].iter().sum();
    let widest = *s.sizes.iter().max().unwrap_or(&1) as u64;
    let params: usize = s.sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
    let per_cell = 4 * (hidden as u64 + 2 * widest + 2 + 4) + 8 * 4;
    n * per_cell + n.div_ceil(512) * params as u64 * 4
}

/// h = H·sigmoid(z) per cell.
fn sigmoid_heights(z: &[f32], h_bound: f32, h: &mut [f32]) {
    for (hv, zv) in h.iter_mut().zip(z) {
        *hv = h_bound / (1.0 + (-*zv).exp());
    }
}

impl Dnn {
    /// Trains with the native backend, coarse-to-fine when asked; returns (heights µm
    /// per cell, iterations, the lowest loss, termination).
    pub(super) fn train_native(
        &self,
        p: &Problem,
        s: &Setup,
    ) -> Result<(Vec<f32>, usize, f64, Termination), SolverError> {
        let net = mlp::Mlp::<f32>::new(&s.sizes, &s.weights);
        let mut t = Trainer {
            adam: mlp::Adam::new(net.params.len(), self.learning_rate),
            net,
            it: 0,
            t0: Instant::now(),
        };
        let factor = |c: &Coarse| match c.factor {
            0 => (p.nx.max(p.ny) as f64 / 64.0).round() as usize,
            f => f,
        };
        if let Some(c) = self.coarse.filter(|c| factor(c) >= 2 && c.iterations > 0) {
            let (nx, ny, f) = (p.nx, p.ny, factor(&c));
            let (cx, cy) = ((nx - 1) / f + 1, (ny - 1) / f + 1);
            let pick = |k: usize| (k / cx) * f * nx + (k % cx) * f;
            let slope: Vec<f64> = (0..cx * cy).map(|k| p.slope[pick(k)]).collect();
            let cells: Vec<Cell> = (0..cx * cy).map(|k| p.cells[pick(k)]).collect();
            let cp = Problem {
                nx: cx,
                ny: cy,
                spacing_um: p.spacing_um * f as f64,
                slope: &slope,
                cells: &cells,
            };
            let full_scale = (nx.max(ny) - 1) as f64 / 2.0;
            // A subsample of a validated problem is valid once it keeps a reference
            // cell (setup validates it again).
            if cx >= 3 && cy >= 3 && cells.contains(&Cell::Reference) {
                let cs = self.setup_scaled(&cp, f, Some(full_scale), Some(s.h_bound))?;
                let until = c.iterations.min(self.iterations);
                self.phase(&cs, &mut t, until, false)?;
            }
        }
        let (h, loss, term) = self.phase(s, &mut t, self.iterations, true)?;
        Ok((h, t.it, loss, term))
    }

    /// Trains on `s` until `t.it` reaches `until` (or the loss tolerance); returns the
    /// heights of the lowest loss of this phase, that loss and why it ended. `record`:
    /// checkpoints are taken (full grid only).
    fn phase(
        &self,
        s: &Setup,
        t: &mut Trainer,
        until: usize,
        record: bool,
    ) -> Result<(Vec<f32>, f64, Termination), SolverError> {
        let n = s.nx * s.ny;
        let x: Vec<f32> = s.coords.iter().map(|v| *v as f32).collect();
        let mut caches = t.net.caches(n);
        let (mut z, mut h, mut dh) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
        let hb = s.h_bound as f32;
        // The weights of the lowest loss seen: Adam's loss is not monotone, and a spike
        // near the end must not become the answer.
        let mut best = (f64::INFINITY, Vec::new());
        let start = t.it;
        loop {
            t.net.forward(&x, &mut caches, &mut z);
            sigmoid_heights(&z, hb, &mut h);
            let last = self.loss_and_gradient(s, &h, &mut dh);
            if !last.is_finite() {
                return Err(SolverError::Backend(format!(
                    "the loss became {last} at iteration {}: lower the learning rate",
                    t.it
                )));
            }
            if record && t.it > start {
                self.checkpoint(t.it, t.t0, || h.clone());
            }
            if last < best.0 {
                best = (last, t.net.params.clone());
            }
            if last < self.loss_tolerance {
                self.report_progress(t.it, last);
                return Ok((h, last, Termination::Converged));
            }
            if t.it >= until {
                self.report_progress(t.it, last);
                if best.0 < last {
                    t.net.params = best.1;
                    t.net.forward(&x, &mut caches, &mut z);
                    sigmoid_heights(&z, hb, &mut h);
                }
                return Ok((h, best.0.min(last), Termination::MaxIterations));
            }
            // Through the sigmoid: dh/dz = h (1 − h/H).
            for (d, hv) in dh.iter_mut().zip(&h) {
                *d *= *hv * (1.0 - *hv / hb);
            }
            let g = t.net.backward(&x, &mut caches, &dh);
            t.adam.set_lr(self.lr_at(t.it));
            t.adam.step(&mut t.net.params, &g);
            t.it += 1;
            if t.it.is_multiple_of(10) {
                self.report_progress(t.it, last);
            }
        }
    }

    /// The loss of heights `h` (µm, per cell) and its gradient dL/dh into `dh`.
    pub(super) fn loss_and_gradient(&self, s: &Setup, h: &[f32], dh: &mut [f32]) -> f64 {
        let (nx, ny) = (s.nx, s.ny);
        let iw = nx - 2;
        dh.iter_mut().for_each(|v| *v = 0.0);
        let mut eik = 0.0f64;
        let inv2d = s.inv2d;
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let c = (j - 1) * iw + (i - 1);
                if !s.mask[c] {
                    continue;
                }
                let k = j * nx + i;
                let hx = (h[k + 1] - h[k - 1]) as f64 * inv2d;
                let hy = (h[k + nx] - h[k - nx]) as f64 * inv2d;
                let r = hx * hx + hy * hy - s.target[c];
                eik += r * r;
                let g = 2.0 * r / s.n_int;
                let (gx, gy) = ((g * 2.0 * hx * inv2d) as f32, (g * 2.0 * hy * inv2d) as f32);
                dh[k + 1] += gx;
                dh[k - 1] -= gx;
                dh[k + nx] += gy;
                dh[k - nx] -= gy;
            }
        }
        let mut bc = 0.0f64;
        let w = self.bc_weight;
        for (k, r) in s.refm.iter().enumerate() {
            if *r {
                let q = h[k] as f64 / s.h_bound;
                bc += q * q;
                dh[k] += (w * 2.0 * q / (s.h_bound * s.n_ref)) as f32;
            }
        }
        eik / s.n_int + w * bc / s.n_ref
    }
}
