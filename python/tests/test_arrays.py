"""Shapes, dtypes, units and memory of what the package takes and gives."""

import numpy as np
import pytest

import oneshot_brdf as ob
from conftest import CONVEX


@pytest.fixture(scope="module")
def convex(calibration):
    rgb, px = ob.read_image(CONVEX)
    return rgb, px, ob.reconstruct_image(rgb, calibration, pixel_size_um=px)


def cap_field(n=64, px=2.0, r0_px=20.0, alpha_max_deg=2.0):
    """α (degrees) of a spherical cap whose rim slope is alpha_max_deg, and its height (µm)."""
    r0 = r0_px * px
    big_r = r0 / np.sin(np.radians(alpha_max_deg))
    j, i = np.mgrid[0:n, 0:n]
    r = np.hypot((i - (n - 1) / 2) * px, (j - (n - 1) / 2) * px)
    inside = r < r0
    alpha = np.where(inside, np.degrees(np.arctan(r / np.sqrt(np.maximum(big_r**2 - r**2, 1e-300)))), 0.0)
    return alpha, big_r - np.sqrt(big_r**2 - r0**2)


def same(a, b):
    np.testing.assert_array_equal(a, b)  # NaN equals NaN here


def test_maps_have_the_image_shape_and_dtypes(convex):
    rgb, px, res = convex
    assert rgb.shape == (640, 800, 3) and rgb.dtype == np.float32
    assert 0.0 <= rgb.min() and rgb.max() <= 1.0
    assert px == pytest.approx(4.7, rel=1e-5)
    for a in (res.alpha_deg, res.theta_deg, res.height_um, res.height_u_um):
        assert a.shape == (640, 800) and a.dtype == np.float64
    # U ≥ 0 wherever the height is valid, positive on the feature, 0 on the reference.
    u = res.height_u_um
    assert (u[np.isfinite(res.height_um)] >= 0).all()
    # The peak's U: the peak pixel's, or more where another pixel's |h| + U of the
    # feature (the one feature: U > 0) reaches higher, as the true summit may lie there.
    f = res.features[0]
    peak = f["peak_px"]
    on = np.isfinite(res.height_um) & (u > 0)
    reach = (np.abs(res.height_um[on]) + u[on]).max() - f["peak_height_um"]
    assert f["peak_u_um"] == pytest.approx(max(u[peak[1], peak[0]], reach))
    assert u[0, 0] == 0.0
    for m in (res.valid, res.ambiguous):
        assert m.shape == (640, 800) and m.dtype == np.bool_
    assert res.valid.all() and not res.ambiguous.any()


def test_units_theta_is_twice_alpha_heights_are_micrometres(convex):
    _, px, res = convex
    same(res.theta_deg, 2.0 * res.alpha_deg)
    assert res.pixel_size_um == px
    (f,) = res.features
    # The sample is a 37.05 µm feature with slopes up to 2.9° (calib-data/scenes).
    assert f["peak_height_um"] == pytest.approx(37.05, rel=0.01)
    assert np.nanmax(res.height_um) == pytest.approx(f["peak_height_um"], rel=1e-12)
    assert res.report["max_inclination_deg"] == pytest.approx(np.nanmax(res.alpha_deg))
    assert 2.8 < f["max_inclination_deg"] < 3.0
    assert res.iso["Sz"] > 0 and set(res.iso) >= {"Sa", "Sq", "Sp", "Sv", "Sz", "Ssk", "Sku"}
    assert set(res.timings) == {"decode_s", "angle_s", "height_s", "write_s"}
    start, end = res.wall_clock
    assert start <= end and end - start >= res.timings["height_s"]


def test_maps_are_read_only_views_of_the_library_buffers(convex):
    _, _, res = convex
    a = res.alpha_deg
    # A reshape of the vector the library computed: numpy does not own a copy of it.
    assert not a.flags.owndata and a.base is not None
    assert res.alpha_deg is a and res.height_um is res.height_um
    assert not a.flags.writeable and not res.height_um.flags.writeable
    with pytest.raises(ValueError):
        a[0, 0] = 1.0


def test_uint16_uint8_float32_and_strided_inputs_agree(calibration, convex):
    rgb, px, res = convex
    u16 = np.round(rgb * 65535).astype(np.uint16)
    r16 = ob.reconstruct_image(u16, calibration, pixel_size_um=px)
    same(r16.height_um, res.height_um)  # the PNG's own codes: the same image
    u8 = (u16 >> 8).astype(np.uint8)
    r8 = ob.reconstruct_image(u8, calibration, pixel_size_um=px)
    f8 = ob.reconstruct_image(u8.astype(np.float32) / np.float32(255), calibration, pixel_size_um=px)
    same(r8.height_um, f8.height_um)  # integers are scaled exactly as a file's
    assert r8.features[0]["peak_height_um"] == pytest.approx(37.05, rel=0.02)
    flipped = rgb[:, ::-1]  # a strided view
    same(
        ob.reconstruct_image(flipped, calibration, pixel_size_um=px).height_um,
        ob.reconstruct_image(np.ascontiguousarray(flipped), calibration, pixel_size_um=px).height_um,
    )


def test_an_image_without_pixel_size_takes_the_calibrations_and_warns(calibration, convex):
    rgb, _, _ = convex
    res = ob.reconstruct_image(rgb, calibration, name="part-7")
    assert res.pixel_size_um == calibration.pixel_size_um
    assert res.pixel_size_source == "calibration" and res.status == "warning"
    assert any("part-7 records no pixel size" in w for w in res.warnings), res.warnings


def test_inclination_only_has_no_heights(calibration, convex):
    rgb, px, res = convex
    inc = ob.reconstruct_image(rgb, calibration, pixel_size_um=px, inclination_only=True)
    assert inc.height_um is None and inc.iso is None and inc.features == []
    same(inc.alpha_deg, res.alpha_deg)
    with pytest.raises(ValueError, match="no heights"):
        inc.to_surfalize()


def test_angle_field_kinds_and_units_give_the_same_heights():
    alpha, truth = cap_field()
    base = ob.reconstruct_angle_field(alpha, pixel_size_um=2.0, kind="alpha")
    (f,) = base.features
    assert f["peak_height_um"] == pytest.approx(truth, rel=0.02)
    for field, kind, unit in [
        (2 * alpha, "theta", "deg"),
        (np.radians(alpha), "alpha", "rad"),
        (np.radians(2 * alpha), "theta", "rad"),
    ]:
        other = ob.reconstruct_angle_field(field, pixel_size_um=2.0, kind=kind, unit=unit)
        np.testing.assert_allclose(other.height_um, base.height_um, rtol=1e-12, atol=1e-12)
    single = ob.reconstruct_angle_field(alpha.astype(np.float32), pixel_size_um=2.0, kind="alpha")
    np.testing.assert_allclose(single.height_um, base.height_um, rtol=1e-5, atol=1e-6)


def test_heights_scale_with_the_pixel_size():
    alpha, _ = cap_field()
    a = ob.reconstruct_angle_field(alpha, pixel_size_um=2.0, kind="alpha")
    b = ob.reconstruct_angle_field(alpha, pixel_size_um=6.0, kind="alpha")
    np.testing.assert_allclose(b.height_um, 3.0 * a.height_um, rtol=1e-9, atol=1e-9)
    assert b.features[0]["footprint_mm2"] == pytest.approx(9.0 * a.features[0]["footprint_mm2"])


def test_a_field_without_pixel_size_uses_the_papers_and_warns():
    alpha, _ = cap_field()
    res = ob.reconstruct_angle_field(alpha, kind="alpha", name="cap")
    assert res.pixel_size_um == 4.7 and res.pixel_size_source == "default"
    assert res.status == "warning" and "cap records no pixel size" in res.warnings[0]
