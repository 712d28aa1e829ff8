//! OneShot3DNet, the paper's equation-driven neural-network solver (section 3, Fig. 5).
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
//!
//! Two backends train the same network from the same initial weights:
//! * [`Backend::Native`] (default, always built): [`mlp`], a hand-written f32 network
//!   with analytic back-propagation on `matrixmultiply` GEMM, parallel over samples,
//!   trained by the loop in `train` (coarse-to-fine driver, phases, the loss).
//!   It is the faster of the two per iteration (side-by-side times: BENCHMARKS.md).
//! * `Backend::Candle` (cargo feature `candle`): candle 0.11's autograd, kept as the
//!   reference implementation; a test checks that both backends follow the same
//!   training trajectory.
//!
//! Units: slopes are tan α (dimensionless), spacing and heights µm.

#[cfg(feature = "candle")]
mod candle;
pub mod mlp;
mod train;

use super::{Cell, HeightSolver, Problem, Solution, SolveReport, SolverError};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Heights recorded during training.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// Iterations done.
    pub iteration: usize,
    /// Wall time since training began, s.
    pub elapsed_s: f64,
    /// Network heights per cell, µm, row-major (reference cells as the network has them).
    pub height_um: Vec<f32>,
}

/// Where checkpoints go.
pub type Checkpoints = Arc<Mutex<Vec<Checkpoint>>>;

/// Training progress callback: (iterations done, iterations planned, loss).
pub type Progress = Arc<dyn Fn(usize, usize, f64) + Send + Sync>;

/// Which implementation trains the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// Hand-written f32 network with analytic gradients ([`mlp`]).
    Native,
    /// candle's autograd (feature `candle`).
    #[cfg(feature = "candle")]
    Candle,
}

/// Settings of the network and its training.
#[derive(Clone)]
pub struct Dnn {
    /// Neurons per hidden layer (paper: 100).
    pub width: usize,
    /// Hidden layers (paper: 3).
    pub depth: usize,
    /// Adam iterations (paper: 20 000).
    pub iterations: usize,
    /// Adam learning rate at the first iteration (default 3e-3).
    pub learning_rate: f64,
    /// Learning rate at the last iteration as a fraction of `learning_rate`: the rate
    /// decays exponentially over the run (1: constant, the paper's plain Adam), which
    /// damps Adam's late loss spikes.
    pub final_lr_fraction: f64,
    /// Stop when the loss falls below this.
    pub loss_tolerance: f64,
    /// Weight of the reference-plane term.
    pub bc_weight: f64,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Called every 10 iterations and at the end.
    pub progress: Option<Progress>,
    /// Every this many iterations (0: never), the heights are appended to `checkpoints`
    /// (for error-against-iterations curves).
    pub checkpoint_every: usize,
    /// Where checkpoints go.
    pub checkpoints: Option<Checkpoints>,
    /// Implementation.
    pub backend: Backend,
    /// Coarse-to-fine training (native backend only): first this many of the
    /// iterations on every `factor`-th cell in x and y (spacing × factor, the same
    /// coordinates and height bound), then the rest on the full grid, one learning-rate
    /// schedule and one Adam state across both. The network is a function of (x, y),
    /// so what it learns on the coarse grid carries over. `None`: the paper's plain
    /// training on the full grid.
    pub coarse: Option<Coarse>,
    /// Refuse problems whose training would need more memory than this (activations
    /// of every cell are kept for back-propagation), MiB.
    pub max_memory_mib: u64,
}

/// The coarse phase of coarse-to-fine training.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Coarse {
    /// Subsampling factor (2 or more; 0: automatic, a coarse grid about 64 cells
    /// across, none below 96 cells).
    pub factor: usize,
    /// Iterations on the coarse grid (part of `Dnn::iterations`).
    pub iterations: usize,
}

impl std::fmt::Debug for Dnn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dnn")
            .field("width", &self.width)
            .field("depth", &self.depth)
            .field("iterations", &self.iterations)
            .field("learning_rate", &self.learning_rate)
            .field("bc_weight", &self.bc_weight)
            .field("seed", &self.seed)
            .field("backend", &self.backend)
            .field("coarse", &self.coarse)
            .finish_non_exhaustive()
    }
}

impl Default for Dnn {
    fn default() -> Self {
        Self {
            width: 100,
            depth: 3,
            iterations: 20_000,
            learning_rate: 3e-3,
            final_lr_fraction: 0.1,
            loss_tolerance: 1e-12,
            bc_weight: 0.1,
            seed: 1,
            progress: None,
            checkpoint_every: 0,
            checkpoints: None,
            backend: Backend::Native,
            coarse: None,
            max_memory_mib: 4096,
        }
    }
}

/// The training problem, shared by the backends.
pub(crate) struct Setup {
    pub nx: usize,
    pub ny: usize,
    /// (x, y) per cell scaled to [−1, 1], row-major pairs.
    pub coords: Vec<f64>,
    /// (tan α / max tan α)² on the interior grid ((nx−2) × (ny−2)).
    pub target: Vec<f64>,
    /// Interior cells in the eikonal term.
    pub mask: Vec<bool>,
    pub n_int: f64,
    /// Reference cells (whole grid).
    pub refm: Vec<bool>,
    pub n_ref: f64,
    /// Height bound H, µm.
    pub h_bound: f64,
    /// 1 / (2·spacing·max tan α): central difference to scaled slope.
    pub inv2d: f64,
    /// Layer sizes, input first.
    pub sizes: Vec<usize>,
    /// Initial weights per layer (row-major in × out); biases start at 0.
    pub weights: Vec<Vec<f64>>,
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
        for n in crate::grid::neighbours4(k, nx, ny) {
            if d[n] == usize::MAX && p.cells[n] != Cell::Outside {
                d[n] = d[k] + 1;
                q.push_back(n);
            }
        }
    }
    far.max(1)
}

impl Dnn {
    fn setup(&self, p: &Problem) -> Result<Setup, SolverError> {
        self.setup_scaled(p, 1, None, None)
    }

    /// The setup of `p` whose cell (i, j) sits at (i·step, j·step) of a grid with
    /// coordinate scale `scale` (cells per unit of the network's input), with the
    /// height bound `h_bound` when given.
    fn setup_scaled(
        &self,
        p: &Problem,
        step: usize,
        scale: Option<f64>,
        h_bound: Option<f64>,
    ) -> Result<Setup, SolverError> {
        p.validate()?;
        let (nx, ny, n) = (p.nx, p.ny, p.nx * p.ny);
        if nx < 3 || ny < 3 {
            return Err(SolverError::Shape(n));
        }
        let fmax = p
            .slope
            .iter()
            .zip(p.cells)
            .filter(|(_, c)| **c == Cell::Unknown)
            .map(|(s, _)| *s)
            .fold(0.0f64, f64::max)
            .max(1e-12);
        let scale = scale.unwrap_or((nx.max(ny) - 1) as f64 / 2.0);
        let st = step as f64;
        let coords = (0..n)
            .flat_map(|k| {
                [
                    (k % nx) as f64 * st / scale - 1.0,
                    (k / nx) as f64 * st / scale - 1.0,
                ]
            })
            .collect();
        let (iw, ih) = (nx - 2, ny - 2);
        let mut target = vec![0.0; iw * ih];
        let mut mask = vec![false; iw * ih];
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let k = j * nx + i;
                let ok = p.cells[k] == Cell::Unknown
                    && [k - 1, k + 1, k - nx, k + nx]
                        .iter()
                        .all(|&q| p.cells[q] != Cell::Outside);
                if ok {
                    let c = (j - 1) * iw + (i - 1);
                    target[c] = (p.slope[k] / fmax).powi(2);
                    mask[c] = true;
                }
            }
        }
        let refm: Vec<bool> = p.cells.iter().map(|c| *c == Cell::Reference).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        let mut sizes = vec![2];
        sizes.extend(std::iter::repeat_n(self.width.max(1), self.depth.max(1)));
        sizes.push(1);
        let mut weights = Vec::new();
        for w in sizes.windows(2) {
            let std = (2.0 / (w[0] + w[1]) as f64).sqrt();
            let nd = Normal::new(0.0, std).map_err(|e| SolverError::Backend(e.to_string()))?;
            weights.push((0..w[0] * w[1]).map(|_| nd.sample(&mut rng)).collect());
        }
        Ok(Setup {
            nx,
            ny,
            coords,
            n_int: mask.iter().filter(|m| **m).count().max(1) as f64,
            target,
            mask,
            n_ref: refm.iter().filter(|m| **m).count().max(1) as f64,
            refm,
            h_bound: h_bound.unwrap_or(1.5 * fmax * max_distance_cells(p) as f64 * p.spacing_um),
            inv2d: 1.0 / (2.0 * p.spacing_um * fmax),
            sizes,
            weights,
        })
    }

    /// Learning rate of step `it`: exponential decay to `final_lr_fraction`.
    fn lr_at(&self, it: usize) -> f64 {
        let t = it as f64 / self.iterations.max(1) as f64;
        self.learning_rate * self.final_lr_fraction.clamp(1e-6, 1.0).powf(t)
    }

    fn report_progress(&self, it: usize, loss: f64) {
        if let Some(f) = &self.progress {
            f(it, self.iterations, loss);
        }
    }

    fn checkpoint(&self, it: usize, t0: Instant, h: impl FnOnce() -> Vec<f32>) {
        if self.checkpoint_every > 0
            && it.is_multiple_of(self.checkpoint_every)
            && let Some(store) = &self.checkpoints
        {
            let c = Checkpoint {
                iteration: it,
                elapsed_s: t0.elapsed().as_secs_f64(),
                height_um: h(),
            };
            store.lock().unwrap_or_else(|e| e.into_inner()).push(c);
        }
    }
}

impl HeightSolver for Dnn {
    fn name(&self) -> String {
        if self.coarse.is_some() {
            "dnn-c2f".into()
        } else {
            "dnn".into()
        }
    }

    fn solve(&self, p: &Problem) -> Result<Solution, SolverError> {
        let t0 = Instant::now();
        let s = self.setup(p)?;
        let need_mib = train::training_bytes(&s) >> 20;
        if need_mib > self.max_memory_mib {
            return Err(SolverError::Backend(format!(
                "training on this {}×{} feature would need ~{need_mib} MiB (limit {} MiB): use a numerical solver (fmm2dc2, fmm2) or crop the image",
                p.nx, p.ny, self.max_memory_mib
            )));
        }
        let (h, iterations, loss, termination) = match self.backend {
            Backend::Native => self.train_native(p, &s)?,
            #[cfg(feature = "candle")]
            Backend::Candle if self.coarse.is_some() => {
                return Err(SolverError::Backend(
                    "coarse-to-fine training needs the native backend".into(),
                ));
            }
            #[cfg(feature = "candle")]
            Backend::Candle => candle::train(self, &s)?,
        };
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
                iterations,
                residual_um: loss,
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

    #[test]
    fn coarse_to_fine_learns_as_well_as_plain_training() {
        let c = paper_trig(25, 1.0);
        let p = c.problem();
        let plain = Dnn {
            width: 32,
            iterations: 1500,
            ..Default::default()
        };
        let c2f = Dnn {
            coarse: Some(Coarse {
                factor: 2,
                iterations: 1200,
            }),
            ..plain.clone()
        };
        let (a, b) = (plain.solve(&p).unwrap(), c2f.solve(&p).unwrap());
        assert_eq!(b.report.iterations, 1500);
        let (ea, eb) = (c.errors(&a.height_um).0, c.errors(&b.height_um).0);
        eprintln!(
            "25²: plain {:.2}%, coarse-to-fine {:.2}%",
            ea * 100.0,
            eb * 100.0
        );
        assert!(eb < 1.5 * ea, "coarse-to-fine {eb}, plain {ea}");
    }

    #[test]
    fn a_feature_too_large_for_the_memory_limit_is_refused() {
        let c = paper_trig(64, 1.0);
        let d = Dnn {
            max_memory_mib: 1,
            ..Default::default()
        };
        let e = d.solve(&c.problem()).unwrap_err().to_string();
        assert!(e.contains("MiB") && e.contains("64×64"), "{e}");
    }

    #[test]
    fn loss_gradient_matches_finite_differences() {
        let c = paper_trig(12, 1.0);
        let p = c.problem();
        let d = Dnn::default();
        let s = d.setup(&p).unwrap();
        // Heights near the exact surface, perturbed, so every term is active.
        let h: Vec<f32> = c
            .exact_um
            .iter()
            .enumerate()
            .map(|(k, v)| (*v * 0.9 + (k % 5) as f64 * 0.3) as f32)
            .collect();
        let mut dh = vec![0f32; h.len()];
        d.loss_and_gradient(&s, &h, &mut dh);
        let mut scratch = vec![0f32; h.len()];
        let scale = dh.iter().fold(0f32, |a, v| a.max(v.abs())) as f64;
        for k in 0..h.len() {
            let step = 0.05f32;
            let (mut hp, mut hm) = (h.clone(), h.clone());
            hp[k] += step;
            hm[k] -= step;
            let fd = (d.loss_and_gradient(&s, &hp, &mut scratch)
                - d.loss_and_gradient(&s, &hm, &mut scratch))
                / (2.0 * step as f64);
            assert!(
                (fd - dh[k] as f64).abs() < 2e-3 * scale,
                "cell {k}: fd {fd} analytic {}",
                dh[k]
            );
        }
    }

    #[test]
    fn progress_and_checkpoints_are_reported() {
        let c = paper_trig(16, 1.0);
        let p = c.problem();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s2 = seen.clone();
        let store: Checkpoints = Arc::new(Mutex::new(Vec::new()));
        let d = Dnn {
            width: 8,
            iterations: 40,
            progress: Some(Arc::new(move |i, n, l| s2.lock().unwrap().push((i, n, l)))),
            checkpoint_every: 20,
            checkpoints: Some(store.clone()),
            ..Default::default()
        };
        let sol = d.solve(&p).unwrap();
        assert_eq!(sol.report.iterations, 40);
        let seen = seen.lock().unwrap();
        assert_eq!(
            seen.iter().map(|s| s.0).collect::<Vec<_>>(),
            [10, 20, 30, 40, 40]
        );
        assert!(seen.iter().all(|s| s.1 == 40 && s.2.is_finite()));
        let its: Vec<usize> = store.lock().unwrap().iter().map(|c| c.iteration).collect();
        assert_eq!(its, [20, 40]);
    }
}
