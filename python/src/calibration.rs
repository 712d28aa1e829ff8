//! `Calibration`: a loaded `fit.json` (the monotone curve θ(u) of the hue descent u, its
//! valid range, dead zone, residuals, system and provenance) and `fit_sweep`, the fit
//! `gonio-calibrate fit` makes of a recorded sweep.

use crate::convert::json_to_py;
use numpy::{PyArray1, PyArrayDyn};
use oneshot_brdf::calib::fit::SampleResidual;
use oneshot_brdf::calib::fitfile::{Calibration as Table, FitFile};
use oneshot_brdf::calib::job::{JobError, fit_sweep_file, fit_sweep_path};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;

/// A calibration (`fit.json`): θ from the hue descent, and its metadata.
///
/// `Calibration.load(path)` reads and validates a file; `fit_sweep(path)` fits a
/// recorded sweep. `theta_deg(u)` maps the hue descent u (degrees, scalar or array) to
/// the reflected-ray angle θ (degrees; NaN outside the calibrated range), through the
/// same table the reconstruction uses.
#[pyclass(module = "oneshot_brdf", frozen)]
pub struct Calibration {
    pub(crate) fit: Arc<FitFile>,
    pub(crate) path: Option<PathBuf>,
    table: Table,
    samples: Vec<SampleResidual>,
}

impl Calibration {
    fn new(fit: FitFile, path: Option<PathBuf>, samples: Vec<SampleResidual>) -> Self {
        let table = fit.calibration();
        Self {
            fit: Arc::new(fit),
            path,
            table,
            samples,
        }
    }

    fn json<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let v = serde_json::to_value(&*self.fit).unwrap_or_default();
        json_to_py(py, v.get(key).unwrap_or(&serde_json::Value::Null))
    }
}

/// A calibration failure as `CalibrationError`, with the CLI's message and exit code.
pub(crate) fn fit_error(e: impl std::fmt::Display) -> PyErr {
    crate::error(crate::Kind::Calibration, e, 2)
}

#[pymethods]
impl Calibration {
    /// Reads and validates `fit.json` (raises `CalibrationError` with the CLI's message).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let p = path.clone();
        let fit = py.detach(move || FitFile::load(&p)).map_err(fit_error)?;
        Ok(Self::new(fit, Some(path), Vec::new()))
    }

    /// θ (degrees) of the hue descent `u_deg` (degrees): a float for a float, an array
    /// of the same shape for an array; NaN outside the calibrated range. `exact` evaluates
    /// the monotone cubic itself instead of the reconstruction's dense table.
    #[pyo3(signature = (u_deg, exact = false))]
    fn theta_deg<'py>(
        &self,
        py: Python<'py>,
        u_deg: &Bound<'py, PyAny>,
        exact: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let f = |u: f64| {
            if exact {
                self.table.theta_exact_deg(u)
            } else {
                self.table.theta_deg(u)
            }
            .unwrap_or(f64::NAN)
        };
        if let Ok(u) = u_deg.extract::<f64>() {
            return Ok(f(u).into_pyobject(py)?.into_any());
        }
        let arr =
            numpy::PyArrayLikeDyn::<f64, numpy::AllowTypeChange>::extract(u_deg.as_borrowed())?;
        let out = arr.as_array().mapv(f);
        Ok(PyArrayDyn::from_owned_array(py, out).into_any())
    }

    /// The hue descent u (degrees) of θ (degrees), by inverting the curve.
    fn u_deg(&self, theta_deg: f64) -> f64 {
        self.table.u_of_theta_deg(theta_deg)
    }

    /// The file it was loaded from (None for a fit made in memory).
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    /// The curve's knots: u_deg, theta_deg, sigma_theta_deg (float64 arrays).
    #[getter]
    fn knots<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let d = pyo3::types::PyDict::new(py);
        let c = &self.fit.curve;
        for (k, v) in [
            ("u_deg", &c.u_deg),
            ("theta_deg", &c.theta_deg),
            ("sigma_theta_deg", &c.sigma_theta_deg),
        ] {
            d.set_item(k, PyArray1::from_vec(py, v.clone()))?;
        }
        Ok(d)
    }

    /// Valid range: theta_min_deg, theta_max_deg, u_min_deg, u_max_deg.
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.json(py, "valid")
    }

    /// Dead zone: theta_max_deg (θ below which the hue cannot change), u_tolerance_deg.
    #[getter]
    fn dead_zone<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.json(py, "dead_zone")
    }

    /// Fit residuals (θ degrees): n, rms_deg, max_abs_deg, heldout_rms_deg, ….
    #[getter]
    fn residuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.json(py, "residuals")
    }

    /// The optical system the sweep was measured with (dict, the system file's schema).
    #[getter]
    fn system<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.json(py, "system")
    }

    /// Sweep provenance: sweep_sha256, stage, date, tool.
    #[getter]
    fn provenance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.json(py, "provenance")
    }

    /// Hue at θ = 0 (the central colour), degrees.
    #[getter]
    fn origin_deg(&self) -> f64 {
        self.fit.hue.origin_deg
    }

    /// The system's pixel size, µm (used when an image gives none).
    #[getter]
    fn pixel_size_um(&self) -> f64 {
        self.fit.system.pixel_um
    }

    /// Per sweep sample (from `fit_sweep` only; empty after `load`): theta_deg, u_deg,
    /// residual_deg, heldout_deg, heldout_wide_deg, sigma_theta_deg, live.
    #[getter]
    fn samples<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &serde_json::to_value(&self.samples).unwrap_or_default())
    }

    /// The whole `fit.json` content (dict).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &serde_json::to_value(&*self.fit).unwrap_or_default())
    }

    /// Writes `fit.json` to `path` (pretty JSON, the schema `load` reads).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.fit
            .save(&path)
            .map_err(|e| crate::error(crate::Kind::Output, format!("{}: {e}", path.display()), 1))
    }

    fn __repr__(&self) -> String {
        format!(
            "<Calibration {:?}: θ {}–{}°, {} knots, system {:?}>",
            self.path
                .as_deref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            self.fit.valid.theta_min_deg,
            self.fit.valid.theta_max_deg,
            self.fit.curve.u_deg.len(),
            self.fit.system.name
        )
    }
}

/// Fits a recorded goniometer sweep (`sweep.csv`) as `gonio-calibrate fit` does; with
/// `out` (a `fit.json` path) also writes it, `residuals.csv` and `fit.svg` beside it.
/// The GIL is released while fitting.
#[pyfunction]
#[pyo3(signature = (path, out = None))]
pub fn fit_sweep(py: Python<'_>, path: PathBuf, out: Option<PathBuf>) -> PyResult<Calibration> {
    let to_err = |e: JobError| {
        let code = e.exit_code();
        crate::error(crate::Kind::Calibration, e, code)
    };
    let o = out.clone();
    let fitted = py.detach(move || match &o {
        Some(fit_path) => fit_sweep_file(&path, fit_path).map(|(f, _)| f),
        None => fit_sweep_path(&path),
    });
    let f = fitted.map_err(to_err)?;
    Ok(Calibration::new(f.fit, out, f.samples))
}
