//! The `Reconstruction` Python object: the maps as numpy arrays (the library's buffers,
//! read-only, no copy), the report as plain Python values (the `summary.json` content),
//! `save` (the CLI's files), `summary_rows` (the CLI batch's `summary.csv` rows) and
//! `to_surfalize`.

use crate::convert::{array_grid, grid_array, json_to_py, read_only};
use numpy::{PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use oneshot_brdf::export::{Outputs, SaveOptions, save};
use oneshot_brdf::reconstruct::job::{ReconstructReport, Reconstruction as Rec};
use oneshot_brdf::station::batch::ImageResult;
use oneshot_brdf::station::summary::csv_rows;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::Value;
use std::path::PathBuf;

/// The result of a reconstruction: maps (numpy, read-only) and the report.
///
/// Maps are `(H, W)` arrays, row `y`, column `x`, NaN where invalid:
/// `alpha_deg` (inclination α, degrees), `theta_deg` (ray angle θ = 2α, degrees),
/// `height_um` (µm above the level background; None when only the inclination was
/// asked), `height_u_um` (expanded uncertainty U, k = 2, of every height, µm; None
/// when not computed: angle fields, `uncertainty=False`), `valid` (bool: α finite),
/// `ambiguous` (bool: heights one image cannot decide).
/// The report (`report`, the `summary.json` content) gives `features`, `iso`,
/// `warnings`, `status`, `timings` and the rest as plain Python values.
#[pyclass(module = "oneshot_brdf", frozen)]
pub struct Reconstruction {
    alpha: Py<PyArray2<f64>>,
    height: Option<Py<PyArray2<f64>>>,
    height_u: Option<Py<PyArray2<f64>>>,
    ambiguous_px: Vec<usize>,
    report: ReconstructReport,
    report_json: Value,
    wall_clock: (f64, f64),
    theta: std::sync::OnceLock<Py<PyArray2<f64>>>,
}

impl Reconstruction {
    /// Wraps the library's result; `wall_clock` is when its computation started and
    /// ended (seconds since the epoch).
    pub fn new(py: Python<'_>, rec: Rec, wall_clock: (f64, f64)) -> PyResult<Self> {
        let report_json = serde_json::to_value(&rec.report).unwrap_or(Value::Null);
        // Read-only, so that what `save` writes is what the library computed.
        let map = |g| -> PyResult<Py<PyArray2<f64>>> {
            let a = grid_array(py, g)?;
            read_only(&a)?;
            Ok(a.unbind())
        };
        Ok(Self {
            alpha: map(rec.alpha_deg)?,
            height: rec.height_um.map(map).transpose()?,
            height_u: rec.height_u_um.map(map).transpose()?,
            ambiguous_px: rec.ambiguous,
            report: rec.report,
            report_json,
            wall_clock,
            theta: std::sync::OnceLock::new(),
        })
    }

    fn shape(&self, py: Python<'_>) -> (usize, usize) {
        let s = self.alpha.bind(py).shape().to_vec();
        (s[0], s[1])
    }

    /// The library's reconstruction again (the maps copied back once).
    fn library(&self, py: Python<'_>) -> PyResult<Rec> {
        let px = self.report.pixel_um;
        Ok(Rec {
            alpha_deg: array_grid(self.alpha.bind(py), px)?,
            height_um: self
                .height
                .as_ref()
                .map(|h| array_grid(h.bind(py), px))
                .transpose()?,
            height_u_um: self
                .height_u
                .as_ref()
                .map(|h| array_grid(h.bind(py), px))
                .transpose()?,
            ambiguous: self.ambiguous_px.clone(),
            report: self.report.clone(),
        })
    }

    fn field<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, self.report_json.get(key).unwrap_or(&Value::Null))
    }
}

#[pymethods]
impl Reconstruction {
    /// Inclination α, degrees, `(H, W)` float64, NaN where invalid.
    #[getter]
    fn alpha_deg(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.alpha.clone_ref(py)
    }

    /// Reflected-ray angle θ = 2α, degrees, `(H, W)` float64, NaN where invalid.
    #[getter]
    fn theta_deg(&self, py: Python<'_>) -> PyResult<Py<PyArray2<f64>>> {
        if let Some(t) = self.theta.get() {
            return Ok(t.clone_ref(py));
        }
        let alpha = self.alpha.bind(py).try_readonly()?;
        let t = alpha.as_array().mapv(|a| 2.0 * a);
        let t = numpy::PyArray2::from_owned_array(py, t);
        read_only(&t)?;
        Ok(self.theta.get_or_init(|| t.unbind()).clone_ref(py))
    }

    /// Height above the level background, µm, `(H, W)` float64, NaN where invalid;
    /// None when only the inclination was asked.
    #[getter]
    fn height_um(&self, py: Python<'_>) -> Option<Py<PyArray2<f64>>> {
        self.height.as_ref().map(|h| h.clone_ref(py))
    }

    /// Expanded uncertainty U (k = 2) of every height, µm, `(H, W)` float64, NaN where
    /// invalid and on features whose hue was too fast to unwrap (`aliased_px`); None
    /// when not computed (angle fields, `uncertainty=False`).
    #[getter]
    fn height_u_um(&self, py: Python<'_>) -> Option<Py<PyArray2<f64>>> {
        self.height_u.as_ref().map(|h| h.clone_ref(py))
    }

    /// Pixels with a valid angle (α finite), `(H, W)` bool.
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let alpha = self.alpha.bind(py).try_readonly()?;
        Ok(numpy::PyArray2::from_owned_array(
            py,
            alpha.as_array().mapv(f64::is_finite),
        ))
    }

    /// Pixels whose height one image cannot decide (`ambiguous.png`), `(H, W)` bool.
    #[getter]
    fn ambiguous<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let (ny, nx) = self.shape(py);
        let mut mask = vec![false; nx * ny];
        for &k in &self.ambiguous_px {
            mask[k] = true;
        }
        numpy::PyArray1::from_vec(py, mask).reshape([ny, nx])
    }

    /// Pixel size at the object, µm.
    #[getter]
    fn pixel_size_um(&self) -> f64 {
        self.report.pixel_um
    }

    /// Where the pixel size came from: `"flag"` (the caller), `"png-phys"` (the file), `"calibration"`, `"default"`, ….
    #[getter]
    fn pixel_size_source<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, "pixel_size_source")
    }

    /// The input's name (the file, or the `name` given with an array).
    #[getter]
    fn input(&self) -> &str {
        &self.report.input
    }

    /// `"ok"`, or `"warning"` when `warnings` is not empty.
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, "status")
    }

    /// What may make the numbers wrong (also in `summary.json`).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.report.warnings.clone()
    }

    /// Per feature: label, bbox_px, peak_height_um, volume_um3, footprint_mm2,
    /// max_inclination_deg, contact_angle_deg, polarity, iso, solve, … (dicts).
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, "features")
    }

    /// ISO 25178-2 height parameters of the field (plane-levelled): Sa, Sq, Sp, Sv, Sz,
    /// Ssk, Sku in µm (Ssk, Sku unitless); None without heights.
    #[getter]
    fn iso<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, "iso")
    }

    /// Seconds per stage: decode_s, angle_s, height_s, write_s (after `save`).
    #[getter]
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.field(py, "timings")
    }

    /// When the library's computation started and ended, seconds since the epoch
    /// (`time.time()`'s clock), measured inside the call with the GIL released.
    #[getter]
    fn wall_clock(&self) -> (f64, f64) {
        self.wall_clock
    }

    /// The whole report, as `summary.json` holds it (dict).
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.report_json)
    }

    /// Writes the CLI's files into `out_dir` (`outputs`: "all" or a comma-separated list
    /// of height, inclination, png, x3p, gsf, ply, profile; summary.json always);
    /// `profile` `(x0, y0, x1, y1)` pixels; `force` reuses a folder oneshot-brdf did not
    /// write. Returns the files written. The GIL is released while writing.
    #[pyo3(signature = (out_dir, outputs = "all", profile = None, force = false))]
    fn save(
        &self,
        py: Python<'_>,
        out_dir: PathBuf,
        outputs: &str,
        profile: Option<[f64; 4]>,
        force: bool,
    ) -> PyResult<Vec<PathBuf>> {
        let outputs =
            Outputs::parse(outputs).map_err(|e| crate::error(crate::Kind::Input, e, 2))?;
        let mut rec = self.library(py)?;
        let opts = SaveOptions {
            out_dir,
            outputs,
            profile,
            force,
        };
        py.detach(move || save(&mut rec, &opts).map(|_| rec.report.files))
            .map_err(|e| crate::error(crate::Kind::Output, &e, output_exit_code(&e)))
    }

    /// The rows this result gives in the CLI batch's `summary.csv` (one per feature, or
    /// one for the image), as the CLI writes them (`SUMMARY_CSV_HEADER`'s columns);
    /// `image` names it (default: `input`).
    #[pyo3(signature = (image = None))]
    fn summary_rows(&self, image: Option<PathBuf>) -> Vec<Vec<String>> {
        let image = image.unwrap_or_else(|| PathBuf::from(&self.report.input));
        csv_rows(&ImageResult::from_report(
            &image,
            PathBuf::new(),
            &self.report,
        ))
    }

    /// The height map as a `surfalize.Surface` (µm, step = the pixel size in µm; NaN
    /// points are surfalize's non-measured points), for every ISO 25178 parameter
    /// surfalize computes: `res.to_surfalize().level().Sa()`. Needs `pip install surfalize`.
    fn to_surfalize<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let h = self.height.as_ref().ok_or_else(|| {
            PyValueError::new_err("this reconstruction has no heights (inclination_only)")
        })?;
        // surfalize may level or fill its data in place: give it a writable copy.
        let data = h.bind(py).call_method0("copy")?;
        let px = self.report.pixel_um;
        py.import("surfalize")?
            .getattr("Surface")?
            .call1((data, px, px))
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let (ny, nx) = self.shape(py);
        format!(
            "<Reconstruction {:?}: {nx}×{ny} px at {} µm, {} feature(s), {} warning(s)>",
            self.report.input,
            self.report.pixel_um,
            self.report.features.len(),
            self.report.warnings.len()
        )
    }

    /// The report as a dict (same as `report`), for `dict(res)`-style use in pandas.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        Ok(json_to_py(py, &self.report_json)?.cast_into::<PyDict>()?)
    }
}

/// The CLI's exit code for an output error (2: a folder that is not ours).
fn output_exit_code(e: &oneshot_brdf::io::outdir::OutDirError) -> u8 {
    use oneshot_brdf::io::outdir::OutDirError;
    if matches!(e, OutDirError::Foreign { .. }) {
        2
    } else {
        1
    }
}
