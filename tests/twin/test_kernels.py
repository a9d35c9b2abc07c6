"""The compiled sensor kernels against straightforward scipy/OpenCV implementations of the same model."""

import cv2
import numpy as np
import pytest
from scipy import ndimage

from tests.twin.conftest import pose
from twin import _kernels
from twin.sensor import TactileSensor


def reference_frame(sensor: TactileSensor, hm, T_PS: np.ndarray, noise_window):
    """The sensor model step by step with scipy/OpenCV: (δ, w, raw_gray, diff, force)."""
    cfg = sensor.cfg
    H, W = cfg.height_px, cfg.width_px
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float64)
    s = np.stack([(uu - (W - 1) / 2) * cfg.pixel_x_mm, (vv - (H - 1) / 2) * cfg.pixel_y_mm, 0 * uu, 1 + 0 * uu])
    p = np.tensordot(T_PS, s, axes=1)  # gel points in P
    rows = (p[1] - hm.origin_mm[1]) / hm.resolution_mm
    cols = (p[0] - hm.origin_mm[0]) / hm.resolution_mm
    elev = ndimage.map_coordinates(hm.elevation_mm.astype(np.float64), [rows, cols], order=1, mode="grid-constant")
    delta = np.maximum(p[2] + elev, 0.0).astype(np.float32)
    w = sensor._spread(delta)  # without the coarse grid: the OpenCV area-resize / resize / max path
    tx, ty = T_PS[2, 0], T_PS[2, 1]
    gx = cv2.Sobel(w, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / (8 * cfg.pixel_x_mm))
    gy = cv2.Sobel(w, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / (8 * cfg.pixel_y_mm))
    w = np.maximum(w - w * cfg.shear_gain * (tx * gx + ty * gy), 0).astype(np.float32)
    k, oy, ox = noise_window
    raw, diff = sensor.luminance_images(w, sensor.noise_bank_gray[k, oy:oy + H, ox:ox + W])
    area_px = cfg.pixel_x_mm * cfg.pixel_y_mm
    force = cfg.gel_modulus_mpa / cfg.gel_thickness_mm * delta.astype(np.float64).sum() * area_px
    return delta, w, raw, diff, force


def yawed(T: np.ndarray, deg: float) -> np.ndarray:
    """``T`` turned by ``deg`` about its own z axis."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return out


@pytest.mark.parametrize("kind", ["ideal", "tilted", "deep_tilted", "shallow_yawed", "off_the_plate_edge"])
def test_render_matches_the_reference_implementation(en01, sensor, location, kind):
    plate, hm = en01
    _, _, ideal = location
    T = {
        "ideal": ideal,
        "tilted": pose(ideal, dx=0.3, roll=1.5, pitch=-2.0),
        "deep_tilted": pose(ideal, ddepth=0.12, roll=-2.5, pitch=3.0),  # the gel meets the base at one side
        "shallow_yawed": yawed(pose(ideal, ddepth=-0.2, dy=0.7), 4.0),
        # window centre halfway between the plate edge and the first dots: it crosses the height map's
        # border and sees dots
        "off_the_plate_edge": pose(ideal, dx=(plate.bounds_mm[0] + plate.dot_centres()[:, 0].min()) / 2 - ideal[0, 3]),
    }[kind]
    frame = sensor.render(hm, T, np.random.default_rng(3))
    delta, w, raw, diff, force = reference_frame(sensor, hm, T, frame.noise_window)
    assert delta.max() > 0.01  # every case touches the plate
    np.testing.assert_allclose(frame.penetration_mm, delta, atol=2e-6)
    np.testing.assert_allclose(frame.depth_mm, w, atol=2e-5)
    assert frame.force_n == pytest.approx(force, rel=1e-5)
    # 8-bit images: identical except where a value lies within float rounding of a rounding boundary
    d = np.abs(frame.raw_gray.astype(int) - raw.astype(int))
    assert d.max() <= 1 and (d > 0).mean() < 1e-4
    mapped = cv2.LUT(diff, _lut_from(diff, sensor))
    d = np.abs(frame.image.astype(int) - mapped.astype(int))
    assert (d > 3).mean() < 1e-4


def _lut_from(diff, sensor):
    cfg = sensor.cfg
    cdf = np.cumsum(np.bincount(diff.ravel(), minlength=256)) / diff.size
    lo = float(np.searchsorted(cdf, cfg.contrast_low_pct / 100))
    hi = float(np.searchsorted(cdf, cfg.contrast_high_pct / 100))
    return np.clip((np.arange(256) - lo) * (255.0 / max(hi - lo, cfg.contrast_min_range)), 0, 255).astype(np.uint8)


def test_penetration_skips_only_tiles_that_cannot_touch():
    """Tile skipping is exact: a height map with one raised pixel is found wherever it lies."""
    elev = np.zeros((300, 400), np.float32)
    rng = np.random.default_rng(0)
    for _ in range(20):
        i, j = rng.integers(1, 299), rng.integers(1, 399)
        elev[:] = 0
        elev[i, j] = 1.0
        out = np.zeros((64, 96), np.float32)
        coarse = np.zeros((16, 24), np.float32)
        a00, a01, a10, a11 = 1.03, 0.11, -0.09, 0.97
        total = _kernels.penetration(elev, _kernels.block_max(elev), a00, a01, j - 50.0, a10, a11, i - 30.0,
                                     -0.5, 0.0, 0.0, out, coarse)
        vv, uu = np.mgrid[0:64, 0:96].astype(np.float64)
        ref = ndimage.map_coordinates(elev.astype(np.float64), [a10 * uu + a11 * vv + i - 30.0,
                                                                a00 * uu + a01 * vv + j - 50.0],
                                      order=1, mode="grid-constant")
        ref = np.maximum(ref - 0.5, 0.0)
        assert ref.max() > 0
        np.testing.assert_allclose(out, ref, atol=1e-6)
        assert total == pytest.approx(ref.sum(), rel=1e-6)
        np.testing.assert_allclose(coarse, cv2.resize(ref.astype(np.float32), (24, 16), interpolation=cv2.INTER_AREA),
                                   atol=1e-6)


def test_luminance_histogram_counts_the_difference_image(en01, sensor, location):
    _, hm = en01
    _, _, ideal = location
    f = sensor.render(hm, pose(ideal, roll=1.0), np.random.default_rng(1))
    H, W = f.depth_mm.shape
    raw, diff, hist = np.empty((H, W), np.uint8), np.empty((H, W), np.uint8), np.empty(256, np.int64)
    lx, ly, lz = (float(v) for v in sensor.light_gray)
    k, oy, ox = f.noise_window
    _kernels.luminance(f.depth_mm, 1 / (8 * sensor.cfg.pixel_x_mm), 1 / (8 * sensor.cfg.pixel_y_mm), lx, ly, lz,
                       sensor.cfg.indent_gain_per_mm, sensor.background_gray_minus_lz, sensor.noise_bank_gray[k],
                       oy, ox, raw, diff, hist)
    np.testing.assert_array_equal(raw, f.raw_gray)
    np.testing.assert_array_equal(hist, np.bincount(diff.ravel(), minlength=256))
    assert hist.sum() == H * W and diff.max() > 100  # the dots stand out of the reference frame


@pytest.mark.parametrize("case", ["noisy", "flat", "two_levels", "dark_with_bright_dots"])
def test_contrast_kernel_is_the_percentile_stretch(case, sensor):
    from twin.sensor import contrast_map

    rng = np.random.default_rng(7)
    gray = {
        "noisy": np.clip(rng.normal(60, 30, (400, 700)), 0, 255),
        "flat": np.full((400, 700), 37),
        "two_levels": np.where(rng.random((400, 700)) < 0.5, 10, 200),
        "dark_with_bright_dots": np.where(rng.random((400, 700)) < 0.03, 240, rng.integers(0, 20, (400, 700))),
    }[case].astype(np.uint8)
    lut = _lut_from(gray, sensor)  # the stretch written with numpy: cumsum, searchsorted, clip, truncation
    expected = cv2.LUT(gray, lut)
    cfg = sensor.cfg
    hist = np.bincount(gray.ravel(), minlength=256)  # as the luminance kernel counts it
    np.testing.assert_array_equal(contrast_map(gray, cfg.contrast_low_pct, cfg.contrast_high_pct,
                                               cfg.contrast_min_range, hist=hist), expected)
    if case == "dark_with_bright_dots":
        assert expected.max() == 255 and (expected == 255).mean() > 0.02  # the dots saturate, the rest spreads
