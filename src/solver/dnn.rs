//! OneShot3DNet, the paper's equation-driven neural-network solver (section 3, Fig. 5),
//! on the `candle` framework (CPU), behind the `dnn` cargo feature.
//!
//! The network maps grid coordinates (x, y), scaled to [−1, 1], through `depth` hidden
//! layers of `width` tanh neurons to one output, squashed by a sigmoid and scaled by
//! the height bound `H = 1.5 · max(tan α) · D`, where D is the largest distance from an
//! unknown cell to the reference (an upper bound of any height the slopes allow).
//! There is no training data: Adam minimises the paper's total loss G (Eq. 7), the mean
//! squared residual of `|∇h|² − tan²(θ/2)` with *central* differences of the network's
//! output on the grid (forward differences shift the surface by half a cell), with the
//! slopes scaled by their maximum (the literal G at α0 = 1° is ~1e-8 and drowns in Adam's
//! ε), plus `bc_weight · mean((h/H)²)` over the reference cells, since G alone is
//! blind to a constant offset. Weights are Xavier-initialised from a seeded ChaCha8
//! stream, so a run is reproducible.

use super::{Cell, HeightSolver, Problem, Solution, SolveReport, SolverError, Termination};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::optim::{AdamW, Optimizer, ParamsAdamW};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::time::Instant;

/// Heights recorded during training: (iteration, heights in µm, row-major).
pub type Checkpoints = std::sync::Arc<std::sync::Mutex<Vec<(usize, Vec<f32>)>>>;

/// Settings of the network and its training.
#[derive(Debug, Clone)]
pub struct Dnn {
    /// Neurons per hidden layer (paper: 100).
    pub width: usize,
    /// Hidden layers (paper: 3).
    pub depth: usize,
    /// Adam iterations (paper: 20 000).
    pub iterations: usize,
    /// Adam learning rate (3e-3: at 1e-3 with a reference weight of 1 the 64² case
    /// stalled at 99.6 % error after 3000 iterations; see BENCHMARKS.md).
    pub learning_rate: f64,
    /// Stop when the loss falls below this.
    pub loss_tolerance: f64,
    /// Weight of the reference-plane term.
    pub bc_weight: f64,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Called every 100 iterations with (iteration, loss).
    pub progress: Option<fn(usize, f64)>,
    /// Every this many iterations (0: never), the heights are appended to `checkpoints`
    /// (for error-against-iterations curves).
    pub checkpoint_every: usize,
    /// Where checkpoints go: (iteration, heights in µm, row-major).
    pub checkpoints: Option<Checkpoints>,
}

impl Default for Dnn {
    fn default() -> Self {
        Self {
            width: 100,
            depth: 3,
            iterations: 20_000,
            learning_rate: 3e-3,
            loss_tolerance: 1e-12,
            bc_weight: 0.1,
            seed: 1,
            progress: None,
            checkpoint_every: 0,
            checkpoints: None,
        }
    }
}

fn cerr(e: candle_core::Error) -> SolverError {
    SolverError::Backend(e.to_string())
}

/// Largest 4-neighbour distance (cells) from an unknown cell to the reference.
fn max_distance_cells(p: &Problem) -> usize {
    let (nx, ny) = (p.nx, p.ny);
    let mut d = vec![usize::MAX; nx * ny];
    let mut q = std::collections::VecDeque::new();
    for (k, dk) in d.iter_mut().enumerate() {
        if p.cells[k] == Cell::Reference {
            *dk = 0;
            q.push_back(k);
        }
    }
    let mut far = 0;
    while let Some(k) = q.pop_front() {
        far = far.max(d[k]);
        for n in crate::reconstruct::regions::neighbours4(k, nx, ny) {
            if d[n] == usize::MAX && p.cells[n] != Cell::Outside {
                d[n] = d[k] + 1;
                q.push_back(n);
            }
        }
    }
    far.max(1)
}

impl HeightSolver for Dnn {
    fn name(&self) -> String {
        "dnn".into()
    }

    fn solve(&self, p: &Problem) -> Result<Solution, SolverError> {
        p.validate()?;
        let t0 = Instant::now();
        let (nx, ny, n) = (p.nx, p.ny, p.nx * p.ny);
        if nx < 3 || ny < 3 {
            return Err(SolverError::Shape(n));
        }
        let dev = Device::Cpu;
        let fmax = p
            .slope
            .iter()
            .zip(p.cells)
            .filter(|(_, c)| **c == Cell::Unknown)
            .map(|(s, _)| *s)
            .fold(0.0f64, f64::max)
            .max(1e-12);
        let h_bound = 1.5 * fmax * max_distance_cells(p) as f64 * p.spacing_um;
        // Inputs scaled to [-1, 1].
        let scale = (nx.max(ny) - 1) as f64 / 2.0;
        let coords: Vec<f32> = (0..n)
            .flat_map(|k| {
                [
                    ((k % nx) as f64 / scale - 1.0) as f32,
                    ((k / nx) as f64 / scale - 1.0) as f32,
                ]
            })
            .collect();
        let x = Tensor::from_vec(coords, (n, 2), &dev).map_err(cerr)?;
        // Interior unknown cells whose four neighbours are in the problem.
        let (iw, ih) = (nx - 2, ny - 2);
        let mut target = vec![0f32; iw * ih];
        let mut mask = vec![0f32; iw * ih];
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let k = j * nx + i;
                let ok = p.cells[k] == Cell::Unknown
                    && [k - 1, k + 1, k - nx, k + nx]
                        .iter()
                        .all(|&q| p.cells[q] != Cell::Outside);
                if ok {
                    let c = (j - 1) * iw + (i - 1);
                    target[c] = ((p.slope[k] / fmax).powi(2)) as f32;
                    mask[c] = 1.0;
                }
            }
        }
        let n_int = mask.iter().filter(|m| **m > 0.0).count().max(1) as f64;
        let target = Tensor::from_vec(target, (ih, iw), &dev).map_err(cerr)?;
        let mask = Tensor::from_vec(mask, (ih, iw), &dev).map_err(cerr)?;
        let refm: Vec<f32> = p
            .cells
            .iter()
            .map(|c| if *c == Cell::Reference { 1.0 } else { 0.0 })
            .collect();
        let n_ref = refm.iter().filter(|m| **m > 0.0).count().max(1) as f64;
        let refm = Tensor::from_vec(refm, (ny, nx), &dev).map_err(cerr)?;
        // Layers, Xavier-initialised.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        let mut sizes = vec![2];
        sizes.extend(std::iter::repeat_n(self.width.max(1), self.depth.max(1)));
        sizes.push(1);
        let mut vars = Vec::new();
        for w in sizes.windows(2) {
            let std = (2.0 / (w[0] + w[1]) as f64).sqrt();
            let nd = Normal::new(0.0, std).map_err(|e| SolverError::Backend(e.to_string()))?;
            let wv: Vec<f32> = (0..w[0] * w[1])
                .map(|_| nd.sample(&mut rng) as f32)
                .collect();
            vars.push(
                Var::from_tensor(&Tensor::from_vec(wv, (w[0], w[1]), &dev).map_err(cerr)?)
                    .map_err(cerr)?,
            );
            vars.push(Var::zeros((1, w[1]), DType::F32, &dev).map_err(cerr)?);
        }
        let forward = |vars: &[Var]| -> candle_core::Result<Tensor> {
            let mut a = x.clone();
            let layers = vars.len() / 2;
            for l in 0..layers {
                a = a
                    .matmul(vars[2 * l].as_tensor())?
                    .broadcast_add(vars[2 * l + 1].as_tensor())?;
                if l + 1 < layers {
                    a = a.tanh()?;
                }
            }
            (candle_nn::ops::sigmoid(&a)? * h_bound)?.reshape((ny, nx))
        };
        let inv2d = 1.0 / (2.0 * p.spacing_um * fmax);
        let loss_of = |h: &Tensor| -> candle_core::Result<(Tensor, Tensor)> {
            let hx = ((h.narrow(1, 2, iw)?.narrow(0, 1, ih)?
                - h.narrow(1, 0, iw)?.narrow(0, 1, ih)?)?
                * inv2d)?;
            let hy = ((h.narrow(0, 2, ih)?.narrow(1, 1, iw)?
                - h.narrow(0, 0, ih)?.narrow(1, 1, iw)?)?
                * inv2d)?;
            let r = ((hx.sqr()? + hy.sqr()?)? - &target)?;
            let eik = ((r.sqr()? * &mask)?.sum_all()? / n_int)?;
            let bc = (((h / h_bound)?.sqr()? * &refm)?.sum_all()? / n_ref)?;
            Ok((eik, bc))
        };
        let mut opt = AdamW::new(
            vars.clone(),
            ParamsAdamW {
                lr: self.learning_rate,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .map_err(cerr)?;
        let mut last = f64::INFINITY;
        let mut it = 0;
        let mut termination = Termination::MaxIterations;
        while it < self.iterations {
            let h = forward(&vars).map_err(cerr)?;
            let (eik, bc) = loss_of(&h).map_err(cerr)?;
            let loss = (eik + (bc * self.bc_weight).map_err(cerr)?).map_err(cerr)?;
            last = loss.to_scalar::<f32>().map_err(cerr)? as f64;
            if !last.is_finite() {
                return Err(SolverError::Backend(format!(
                    "the loss became {last} at iteration {it}: lower the learning rate"
                )));
            }
            if last < self.loss_tolerance {
                termination = Termination::Converged;
                break;
            }
            opt.backward_step(&loss).map_err(cerr)?;
            it += 1;
            if let Some(f) = self.progress
                && it % 100 == 0
            {
                f(it, last);
            }
            if self.checkpoint_every > 0
                && it % self.checkpoint_every == 0
                && let Some(store) = &self.checkpoints
            {
                let h = forward(&vars)
                    .map_err(cerr)?
                    .flatten_all()
                    .map_err(cerr)?
                    .to_vec1::<f32>()
                    .map_err(cerr)?;
                store
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((it, h));
            }
        }
        let h = forward(&vars)
            .map_err(cerr)?
            .flatten_all()
            .map_err(cerr)?
            .to_vec1::<f32>()
            .map_err(cerr)?;
        let height_um = h
            .iter()
            .zip(p.cells)
            .map(|(v, c)| match c {
                Cell::Reference => 0.0,
                Cell::Outside => f64::NAN,
                Cell::Unknown => *v as f64,
            })
            .collect();
        Ok(Solution {
            height_um,
            report: SolveReport {
                solver: self.name(),
                iterations: it,
                residual_um: last,
                termination,
                unreached: 0,
                elapsed: t0.elapsed(),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::cases::paper_trig;

    #[test]
    fn learns_the_paper_surface_on_a_small_grid_and_is_reproducible() {
        let c = paper_trig(24, 1.0);
        let p = c.problem();
        let d = Dnn {
            width: 32,
            depth: 3,
            iterations: 1500,
            learning_rate: 3e-3,
            ..Default::default()
        };
        let a = d.solve(&p).unwrap();
        let (err, _) = c.errors(&a.height_um);
        eprintln!(
            "dnn 24²: max error {:.2}% after {} iterations, loss {:.3e}",
            err * 100.0,
            a.report.iterations,
            a.report.residual_um
        );
        assert!(err < 0.15, "{err}");
        let b = d.solve(&p).unwrap();
        assert_eq!(a.height_um, b.height_um, "seeded: reproducible");
    }
}
