//! `oneshot_brdf._native`: the Python face of the `oneshot-brdf` library (pyo3, abi3).
//!
//! Every computation is the library's own: the functions here turn numpy arrays and
//! Python values into the library's in-memory inputs ([`oneshot_brdf::reconstruct::job`]
//! `Source::ImageData` / `Source::AngleData`), run the job with the GIL released
//! (`Python::detach`, pyo3's `allow_threads`), and hand the maps back as numpy arrays
//! that own the library's buffers (no copy). Errors keep the library's messages, raised as
//! [`OneshotError`] or one of its subclasses, with the CLI's `exit_code` attached.
//!
//! * [`convert`] – numpy and Python values in and out; option parsing.
//! * [`result`] – the `Reconstruction` object: maps, report, `save`, summary rows.
//! * [`calibration`] – `Calibration` (a loaded `fit.json`) and `fit_sweep`.
//! * [`functions`] – `reconstruct_image`, `reconstruct_angle_field`, `reconstruct_file`,
//!   `simulate`, `read_image`, `read_field`.
//! * [`batch`] – one image as the CLI batch runs it, and the batch folder's
//!   `summary.csv`, for engines that map a function over images (Dask).

use pyo3::exceptions::PyException;
use pyo3::prelude::*;

mod batch;
mod calibration;
mod convert;
mod functions;
mod result;

pyo3::create_exception!(
    oneshot_brdf,
    OneshotError,
    PyException,
    "Base class of every error the library reports; `str(e)` is the CLI's message and `e.exit_code` the CLI's exit code (2 bad input, 1 a failure while running)."
);
pyo3::create_exception!(
    oneshot_brdf,
    CalibrationError,
    OneshotError,
    "A calibration (fit.json) that cannot be read or used, or a sweep that cannot be fitted."
);
pyo3::create_exception!(
    oneshot_brdf,
    InputError,
    OneshotError,
    "Bad input: an image, angle field, scene, system, option or a frame without a level reference."
);
pyo3::create_exception!(
    oneshot_brdf,
    SolveError,
    OneshotError,
    "The height solver failed while running."
);
pyo3::create_exception!(
    oneshot_brdf,
    OutputError,
    OneshotError,
    "An output folder that is not ours, or a file that could not be written whole."
);

/// The kind of library error, for the Python class it is raised as.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Kind {
    Calibration,
    Input,
    Solve,
    Output,
}

/// A library error as a Python exception of `kind`, with the CLI's message and exit code.
pub(crate) fn error(kind: Kind, msg: impl std::fmt::Display, exit_code: u8) -> PyErr {
    let msg = msg.to_string();
    let err = match kind {
        Kind::Calibration => CalibrationError::new_err(msg),
        Kind::Input => InputError::new_err(msg),
        Kind::Solve => SolveError::new_err(msg),
        Kind::Output => OutputError::new_err(msg),
    };
    Python::attach(|py| {
        // An attribute on the instance; failing to set it changes nothing else.
        let _ = err.value(py).setattr("exit_code", exit_code);
    });
    err
}

/// A reconstruction's failure, classified as the CLI classifies it.
pub(crate) fn reconstruct_error(e: oneshot_brdf::reconstruct::job::ReconstructError) -> PyErr {
    use oneshot_brdf::reconstruct::angles::AnglesError;
    use oneshot_brdf::reconstruct::height::HeightError;
    use oneshot_brdf::reconstruct::job::ReconstructError as E;
    let kind = match &e {
        E::Angles(AnglesError::Fit(_) | AnglesError::OtherSystem { .. }) => Kind::Calibration,
        E::Height(HeightError::Solver(_)) => Kind::Solve,
        E::Output(_) => Kind::Output,
        _ => Kind::Input,
    };
    error(kind, &e, e.exit_code())
}

/// One-shot BRDF surface metrology from Python: from one colour image taken through a
/// ring filter (or an angle field), the inclination map α = θ/2 and the height map of a
/// shiny surface, computed by the Rust library with the GIL released.
#[pymodule]
mod _native {
    #[pymodule_export]
    use super::{CalibrationError, InputError, OneshotError, OutputError, SolveError};

    #[pymodule_export]
    use super::calibration::{Calibration, fit_sweep};

    #[pymodule_export]
    use super::result::Reconstruction;

    #[pymodule_export]
    use super::functions::{
        read_field, read_image, reconstruct_angle_field, reconstruct_file, reconstruct_image,
        simulate,
    };

    #[pymodule_export]
    use super::batch::{BatchFolder, batch_folder_names, batch_image, expand_inputs};

    #[pymodule_export]
    const SUMMARY_CSV_HEADER: [&str; oneshot_brdf::station::summary::CSV_HEADER.len()] =
        oneshot_brdf::station::summary::CSV_HEADER;
}
