"""Type stubs of the extension module ``oneshot_brdf._native`` (re-exported by
``oneshot_brdf``). Maps are ``(H, W)`` arrays indexed ``[y, x]``; angles in degrees,
lengths in micrometres unless a name says otherwise."""

import os
from typing import Any, Literal, Optional, Sequence, Union, overload

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike[str]]
Polarity = Literal["bump", "dent"]
Reference = Union[tuple[int, int], tuple[int, int, float]]

SUMMARY_CSV_HEADER: list[str]
"""The columns of the batch's summary.csv (image, status, feature, peak_height_um, …)."""

class OneshotError(Exception):
    """Base class of the library's errors: ``str(e)`` is the CLI's message."""

    exit_code: int
    """The CLI's exit code for this error: 2 bad input or usage, 1 a failure while running."""

class CalibrationError(OneshotError):
    """A calibration that cannot be read or used, or a sweep that cannot be fitted."""

class InputError(OneshotError):
    """Bad input: image, field, scene, system, option, or a frame without a level reference."""

class SolveError(OneshotError):
    """The height solver failed while running."""

class OutputError(OneshotError):
    """An output folder that is not ours, or a file that could not be written whole."""

class Calibration:
    """A calibration (fit.json): θ from the hue descent u, and its metadata."""

    @staticmethod
    def load(path: PathLike) -> Calibration:
        """Reads and validates fit.json; raises CalibrationError with the CLI's message."""
    @overload
    def theta_deg(self, u_deg: float, exact: bool = False) -> float: ...
    @overload
    def theta_deg(self, u_deg: npt.ArrayLike, exact: bool = False) -> npt.NDArray[np.float64]:
        """θ (degrees) of the hue descent u (degrees); NaN outside the calibrated range.
        ``exact`` evaluates the monotone cubic instead of the reconstruction's table."""
    def u_deg(self, theta_deg: float) -> float:
        """The hue descent u (degrees) of θ (degrees), by inverting the curve."""
    @property
    def path(self) -> Optional[os.PathLike[str]]:
        """The file it was loaded from (None for a fit made in memory)."""
    @property
    def knots(self) -> dict[str, npt.NDArray[np.float64]]:
        """The curve's knots: u_deg, theta_deg, sigma_theta_deg."""
    @property
    def valid(self) -> dict[str, float]:
        """theta_min_deg, theta_max_deg, u_min_deg, u_max_deg."""
    @property
    def dead_zone(self) -> dict[str, float]:
        """theta_max_deg (θ below which the hue cannot change), u_tolerance_deg."""
    @property
    def residuals(self) -> dict[str, Any]:
        """n, rms_deg, max_abs_deg, heldout_rms_deg, heldout_max_deg, hysteresis_deg."""
    @property
    def system(self) -> dict[str, Any]:
        """The optical system the sweep was measured with (the system file's schema)."""
    @property
    def provenance(self) -> dict[str, Any]:
        """sweep_sha256, stage, date, tool."""
    @property
    def origin_deg(self) -> float:
        """Hue at θ = 0 (the central colour), degrees."""
    @property
    def pixel_size_um(self) -> float:
        """The system's pixel size, µm (used when an image gives none)."""
    @property
    def samples(self) -> list[dict[str, Any]]:
        """Per sweep sample (fit_sweep only): theta_deg, u_deg, residual_deg, heldout_deg,
        heldout_wide_deg, sigma_theta_deg, live."""
    def to_dict(self) -> dict[str, Any]:
        """The whole fit.json content."""
    def save(self, path: PathLike) -> None:
        """Writes fit.json."""

class Reconstruction:
    """The result of a reconstruction: maps (read-only numpy arrays that own the
    library's buffers) and the report (summary.json's content, as plain values)."""

    @property
    def alpha_deg(self) -> npt.NDArray[np.float64]:
        """Inclination α, degrees, (H, W), NaN where invalid."""
    @property
    def theta_deg(self) -> npt.NDArray[np.float64]:
        """Reflected-ray angle θ = 2α, degrees, (H, W), NaN where invalid."""
    @property
    def height_um(self) -> Optional[npt.NDArray[np.float64]]:
        """Height above the level background, µm, (H, W), NaN where invalid; None when
        only the inclination was asked."""
    @property
    def height_u_um(self) -> Optional[npt.NDArray[np.float64]]:
        """Expanded uncertainty U (k = 2) of every height, µm, (H, W), NaN where
        invalid and on features whose hue was too fast to unwrap (aliased_px); None
        when not computed (angle fields)."""
    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Pixels with a valid angle, (H, W)."""
    @property
    def ambiguous(self) -> npt.NDArray[np.bool_]:
        """Pixels whose height one image cannot decide (ambiguous.png), (H, W)."""
    @property
    def pixel_size_um(self) -> float:
        """Pixel size at the object, µm."""
    @property
    def pixel_size_source(self) -> str:
        """"flag" (the caller), "png-phys", "tiff-resolution", "tiff-description" (the file), "calibration",
        "system" or "default"."""
    @property
    def input(self) -> str:
        """The input's name (the file, or the ``name`` given with an array)."""
    @property
    def status(self) -> Literal["ok", "warning"]:
        """"warning" when ``warnings`` is not empty."""
    @property
    def warnings(self) -> list[str]:
        """What may make the numbers wrong (a feature cut by the frame, slopes beyond the
        calibrated range, invalid pixels, a tilted background, ambiguity, …)."""
    @property
    def features(self) -> list[dict[str, Any]]:
        """Per feature: label, bbox_px, peak_height_um, volume_um3, footprint_mm2,
        max_inclination_deg, contact_angle_deg, polarity, touches_frame, iso, solve, …"""
    @property
    def iso(self) -> Optional[dict[str, float]]:
        """ISO 25178-2 parameters of the field after plane levelling: Sa, Sq, Sp, Sv (a
        positive depth), Sz (µm), Ssk, Sku; None without heights."""
    @property
    def timings(self) -> dict[str, float]:
        """Seconds per stage: decode_s, angle_s, height_s, write_s."""
    @property
    def wall_clock(self) -> tuple[float, float]:
        """When the computation started and ended (time.time() clock), GIL released."""
    @property
    def report(self) -> dict[str, Any]:
        """The whole report, as summary.json holds it."""
    def to_dict(self) -> dict[str, Any]:
        """The report (same as ``report``)."""
    def save(
        self,
        out_dir: PathLike,
        outputs: str = "all",
        profile: Optional[tuple[float, float, float, float]] = None,
        force: bool = False,
    ) -> list[os.PathLike[str]]:
        """Writes the CLI's files (outputs: "all" or a list of height, inclination, png,
        x3p, gsf, ply, profile; summary.json always); returns the files written."""
    def summary_rows(self, image: Optional[PathLike] = None) -> list[list[str]]:
        """This result's rows of the CLI batch's summary.csv (SUMMARY_CSV_HEADER)."""
    def to_surfalize(self) -> Any:
        """The height map as a surfalize.Surface (µm; step = the pixel size)."""

def reconstruct_image(
    rgb: npt.NDArray[Union[np.uint8, np.uint16, np.float32]],
    calibration: Union[Calibration, PathLike],
    pixel_size_um: Optional[float] = None,
    polarity: Polarity = "bump",
    dents: Sequence[tuple[int, int]] = (),
    references: Sequence[Reference] = (),
    solver: str = "auto",
    srgb: bool = False,
    inclination_only: bool = False,
    contact_line: bool = True,
    name: str = "array",
    system: Union[dict[str, Any], PathLike, None] = None,
) -> Reconstruction:
    """Reconstructs an (H, W, 3) camera image (uint8, uint16 or float32 0–1)."""

def reconstruct_angle_field(
    angle: npt.NDArray[Union[np.float64, np.float32]],
    pixel_size_um: Optional[float] = None,
    kind: Literal["theta", "alpha"] = "theta",
    unit: Literal["deg", "rad"] = "deg",
    polarity: Polarity = "bump",
    dents: Sequence[tuple[int, int]] = (),
    references: Sequence[Reference] = (),
    solver: str = "auto",
    flat_theta_deg: float = 1e-6,
    inclination_only: bool = False,
    contact_line: bool = True,
    name: str = "array",
    system: Union[dict[str, Any], PathLike, None] = None,
) -> Reconstruction:
    """Reconstructs an (H, W) angle field (θ or α, degrees or radians; NaN invalid)."""

def reconstruct_file(
    path: PathLike,
    calibration: Union[Calibration, PathLike],
    pixel_size_um: Optional[float] = None,
    polarity: Polarity = "bump",
    dents: Sequence[tuple[int, int]] = (),
    references: Sequence[Reference] = (),
    solver: str = "auto",
    srgb: bool = False,
    inclination_only: bool = False,
    contact_line: bool = True,
    system: Union[dict[str, Any], PathLike, None] = None,
) -> Reconstruction:
    """Reconstructs an image file exactly as ``reconstruct --calib CAL IMAGE`` does."""

def fit_sweep(path: PathLike, out: Optional[PathLike] = None) -> Calibration:
    """Fits a recorded sweep.csv as ``gonio-calibrate fit`` does; ``out`` (a fit.json
    path) also writes fit.json, residuals.csv and fit.svg."""

def simulate(
    scene: Union[dict[str, Any], str],
    system: Union[dict[str, Any], PathLike, None] = None,
    seed: Optional[int] = None,
    noiseless: bool = False,
) -> dict[str, Any]:
    """Renders a scene: image (H, W, 3) float32, height_um and theta_deg (H, W) float64,
    pixel_size_um, seed, dead_zone_theta_deg, render_s."""

def read_image(path: PathLike) -> tuple[npt.NDArray[np.float32], Optional[float]]:
    """An 8/16-bit RGB PNG or TIFF as (H, W, 3) float32 0–1, and its recorded pixel size."""

def read_field(path: PathLike) -> tuple[npt.NDArray[np.float64], Optional[float]]:
    """A float TIFF, CSV grid or .npy as (H, W) float64, and its recorded pixel size."""

def expand_inputs(paths: Sequence[PathLike]) -> list[os.PathLike[str]]:
    """Files and folders as the batch's list of images (a folder: .png/.tif/.tiff, sorted)."""

def batch_folder_names(images: Sequence[PathLike]) -> list[str]:
    """Each image's output folder name in a batch: 00000-<stem>, …"""

def batch_image(
    image: PathLike,
    calibration: Union[Calibration, PathLike],
    out_dir: PathLike,
    pixel_size_um: Optional[float] = None,
    polarity: Polarity = "bump",
    dents: Sequence[tuple[int, int]] = (),
    references: Sequence[Reference] = (),
    solver: str = "auto",
    srgb: bool = False,
    inclination_only: bool = False,
    contact_line: bool = True,
    outputs: str = "all",
) -> dict[str, Any]:
    """One image as the CLI batch runs it, saved into out_dir: image, status, out_dir,
    error, summary, rows (its summary.csv rows). A bad image is an "error" result."""

class BatchFolder:
    """A batch's root folder, claimed as the CLI claims it."""

    def __init__(self, out_dir: PathLike, force: bool = False) -> None: ...
    @property
    def path(self) -> os.PathLike[str]: ...
    def image_dir(self, name: str) -> os.PathLike[str]:
        """The output folder of the image named ``name`` (a batch_folder_names entry)."""
    def finish(self, results: Sequence[dict[str, Any]]) -> os.PathLike[str]:
        """Writes summary.csv from batch_image's results (in order), records the image
        folders, removes an earlier batch's leftovers; returns summary.csv's path."""
