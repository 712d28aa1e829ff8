//! The candle backend of [`super::Dnn`] (cargo feature `candle`): the same network,
//! loss and Adam as the native backend, differentiated by candle 0.11's autograd on the
//! CPU in f32. Kept as the reference the native analytic gradients are checked against,
//! and for the per-iteration timing comparison in BENCHMARKS.md.

use super::{Dnn, Setup};
use crate::solver::{SolverError, Termination};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::optim::{AdamW, Optimizer, ParamsAdamW};

fn cerr(e: candle_core::Error) -> SolverError {
    SolverError::Backend(e.to_string())
}

fn mask_tensor(m: &[bool], shape: (usize, usize), dev: &Device) -> Result<Tensor, SolverError> {
    let v: Vec<f32> = m.iter().map(|b| if *b { 1.0 } else { 0.0 }).collect();
    Tensor::from_vec(v, shape, dev).map_err(cerr)
}

/// Trains the network; returns (heights µm per cell, iterations, loss, termination).
pub(super) fn train(
    d: &Dnn,
    s: &Setup,
) -> Result<(Vec<f32>, usize, f64, Termination), SolverError> {
    let dev = Device::Cpu;
    let (nx, ny, n) = (s.nx, s.ny, s.nx * s.ny);
    let (iw, ih) = (nx - 2, ny - 2);
    let coords: Vec<f32> = s.coords.iter().map(|v| *v as f32).collect();
    let x = Tensor::from_vec(coords, (n, 2), &dev).map_err(cerr)?;
    let target: Vec<f32> = s.target.iter().map(|v| *v as f32).collect();
    let target = Tensor::from_vec(target, (ih, iw), &dev).map_err(cerr)?;
    let mask = mask_tensor(&s.mask, (ih, iw), &dev)?;
    let refm = mask_tensor(&s.refm, (ny, nx), &dev)?;
    let mut vars = Vec::new();
    for (w, init) in s.sizes.windows(2).zip(&s.weights) {
        let wv: Vec<f32> = init.iter().map(|v| *v as f32).collect();
        vars.push(
            Var::from_tensor(&Tensor::from_vec(wv, (w[0], w[1]), &dev).map_err(cerr)?)
                .map_err(cerr)?,
        );
        vars.push(Var::zeros((1, w[1]), DType::F32, &dev).map_err(cerr)?);
    }
    let h_bound = s.h_bound;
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
    let (inv2d, n_int, n_ref) = (s.inv2d, s.n_int, s.n_ref);
    let loss_of = |h: &Tensor| -> candle_core::Result<Tensor> {
        let hx = ((h.narrow(1, 2, iw)?.narrow(0, 1, ih)?
            - h.narrow(1, 0, iw)?.narrow(0, 1, ih)?)?
            * inv2d)?;
        let hy = ((h.narrow(0, 2, ih)?.narrow(1, 1, iw)?
            - h.narrow(0, 0, ih)?.narrow(1, 1, iw)?)?
            * inv2d)?;
        let r = ((hx.sqr()? + hy.sqr()?)? - &target)?;
        let eik = ((r.sqr()? * &mask)?.sum_all()? / n_int)?;
        let bc = (((h / h_bound)?.sqr()? * &refm)?.sum_all()? / n_ref)?;
        eik + (bc * d.bc_weight)?
    };
    let mut opt = AdamW::new(
        vars.clone(),
        ParamsAdamW {
            lr: d.learning_rate,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .map_err(cerr)?;
    let heights = |h: &Tensor| -> Result<Vec<f32>, SolverError> {
        h.flatten_all()
            .map_err(cerr)?
            .to_vec1::<f32>()
            .map_err(cerr)
    };
    let t0 = std::time::Instant::now();
    let mut it = 0;
    // The weights of the lowest loss seen (as the native backend).
    let mut best: (f64, Vec<Tensor>) = (f64::INFINITY, Vec::new());
    loop {
        let h = forward(&vars).map_err(cerr)?;
        let loss = loss_of(&h).map_err(cerr)?;
        let last = loss.to_scalar::<f32>().map_err(cerr)? as f64;
        if !last.is_finite() {
            return Err(SolverError::Backend(format!(
                "the loss became {last} at iteration {it}: lower the learning rate"
            )));
        }
        if it > 0 {
            d.checkpoint(it, t0, || heights(&h).unwrap_or_default());
        }
        if last < best.0 {
            let copies: candle_core::Result<Vec<Tensor>> =
                vars.iter().map(|v| v.as_tensor().copy()).collect();
            best = (last, copies.map_err(cerr)?);
        }
        if last < d.loss_tolerance {
            d.report_progress(it, last);
            return Ok((heights(&h)?, it, last, Termination::Converged));
        }
        if it == d.iterations {
            d.report_progress(it, last);
            if best.0 < last {
                for (v, t) in vars.iter().zip(&best.1) {
                    v.set(t).map_err(cerr)?;
                }
                let h = forward(&vars).map_err(cerr)?;
                return Ok((heights(&h)?, it, best.0, Termination::MaxIterations));
            }
            return Ok((heights(&h)?, it, last, Termination::MaxIterations));
        }
        opt.set_learning_rate(d.lr_at(it));
        opt.backward_step(&loss).map_err(cerr)?;
        it += 1;
        if it.is_multiple_of(10) {
            d.report_progress(it, last);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Backend, Dnn};
    use crate::solver::HeightSolver;
    use crate::solver::cases::paper_trig;

    /// The native analytic gradients and candle's autograd follow the same training
    /// trajectory from the same weights (f32 rounding apart).
    #[test]
    fn native_and_candle_backends_agree() {
        let c = paper_trig(20, 1.0);
        let p = c.problem();
        let run = |backend| {
            Dnn {
                width: 16,
                iterations: 30,
                backend,
                ..Default::default()
            }
            .solve(&p)
            .unwrap()
        };
        let (a, b) = (run(Backend::Native), run(Backend::Candle));
        let peak = c.peak_um;
        let worst = a
            .height_um
            .iter()
            .zip(&b.height_um)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-3 * peak,
            "worst difference {worst} µm of {peak} µm"
        );
        let rel = (a.report.residual_um - b.report.residual_um).abs() / b.report.residual_um;
        assert!(
            rel < 1e-3,
            "loss {} vs {}",
            a.report.residual_um,
            b.report.residual_um
        );
    }
}
