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
    s = np.stack([(uu - (W - 1) / 2) * sensor.pixel_x_mm, (vv - (H - 1) / 2) * sensor.pixel_y_mm, 0 * uu, 1 + 0 * uu])
    p = np.tensordot(T_PS, s, axes=1)  # gel points in P
    rows = (p[1] - hm.origin_mm[1]) / hm.resolution_mm
    cols = (p[0] - hm.origin_mm[0]) / hm.resolution_mm
    elev = ndimage.map_coordinates(hm.elevation_mm.astype(np.float64), [rows, cols], order=1, mode="grid-constant")
    delta = np.maximum(p[2] + elev, 0.0).astype(np.float32)
    w = sensor._spread(delta)  # OpenCV: area means, the gel's contact, linear upsampling, max
    tx, ty = T_PS[2, 0], T_PS[2, 1]
    gx = cv2.Sobel(w, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / (8 * sensor.pixel_x_mm))
    gy = cv2.Sobel(w, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / (8 * sensor.pixel_y_mm))
    w = np.maximum(w - w * cfg.shear_gain * (tx * gx + ty * gy), 0).astype(np.float32)
    k, oy, ox = noise_window
    raw, diff = sensor.luminance_images(w, sensor.noise_bank_gray[k, oy:oy + H, ox:ox + W])
    f = sensor.SPREAD_FACTOR
    _, sol = sensor.contact(cv2.resize(delta, (W // f, H // f), interpolation=cv2.INTER_AREA))
    return delta, w, raw, diff, sol.force_n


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
        tspan, tiles = np.empty((8, 2), np.int64), np.empty((8 * 12, 2), np.int64)
        a00, a01, a10, a11 = 1.03, 0.11, -0.09, 0.97
        total, n = _kernels.penetration(elev, _kernels.block_max(elev), a00, a01, j - 50.0, a10, a11, i - 30.0,
                                        -0.5, 0.0, 0.0, out, coarse, tspan, tiles)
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
        # the tile spans cover every touching pixel, and only tile rows that touch have one
        for t in range(8):
            cols = np.nonzero((out[8 * t:8 * t + 8] > 0).any(axis=0))[0]
            if cols.size:
                assert tspan[t, 0] <= cols[0] and cols[-1] < tspan[t, 1] and tspan[t, 1] - tspan[t, 0] <= 32
            else:
                assert tspan[t, 0] >= tspan[t, 1] or not (ref[8 * t:8 * t + 8] > 0).any()
        # the tiles written, moved out and back, give the map again; the scratch is left zero
        assert 0 < n <= 12  # a few tiles around the raised pixel, of 96
        values = np.empty((n, 8, 8), np.float32)
        _kernels.take_tiles(out, tiles[:n], n, values)
        assert not out.any() and values.any()
        _kernels.put_tiles(tiles[:n], values, out)
        np.testing.assert_allclose(out, ref, atol=1e-6)


def _upsample4(small):
    """``cv2.resize(small, 4×, INTER_LINEAR)`` in float32 numpy, in the kernel's order of operations."""
    h4, w4 = small.shape
    f32 = np.float32
    y = (np.arange(4 * h4) + 0.5) / 4 - 0.5
    i0 = np.floor(y).astype(int)
    fy = (y - i0).astype(f32)
    fy[i0 < 0], i0[i0 < 0] = 0, 0
    i1 = np.minimum(i0 + 1, h4 - 1)
    tmp = small[i0] + (small[i1] - small[i0]) * fy[:, None]
    j = np.arange(w4)
    t, tm, tp = tmp, tmp[:, np.maximum(j - 1, 0)], tmp[:, np.minimum(j + 1, w4 - 1)]
    a, b, c, d = f32(0.375), f32(0.625), f32(0.125), f32(0.875)
    return np.stack([a * tm + b * t, c * tm + d * t, d * t + c * tp, b * t + a * tp], axis=2).reshape(4 * h4, 4 * w4)


def _runs_of(small):
    """The non-zero runs of each row of ``small``, as :func:`twin._kernels.row_runs` returns them."""
    segs = np.zeros((small.shape[0], _kernels.MAXSEG, 2), np.int64)
    nseg = np.zeros(small.shape[0], np.int64)
    for i, r in enumerate(small != 0):
        edges = np.flatnonzero(np.diff(np.r_[0, r.astype(np.int8), 0]))
        for k, (lo, hi) in enumerate(edges.reshape(-1, 2)):
            m = min(k, _kernels.MAXSEG - 1)
            segs[i, m] = (lo if k < _kernels.MAXSEG else segs[i, m, 0], hi)
        nseg[i] = min(len(edges) // 2, _kernels.MAXSEG)
    return segs, nseg


def _tile_spans(delta, exact=False):
    """Per row of 8 × 8 tiles, the columns of the tiles holding δ > 0 (or exactly those columns)."""
    H, W = delta.shape
    tspan = np.empty((-(-H // 8), 2), np.int64)
    for t in range(tspan.shape[0]):
        cols = np.nonzero((delta[8 * t:8 * t + 8] > 0).any(axis=0))[0]
        if not cols.size:
            tspan[t] = (W, 0)
        else:
            tspan[t] = (cols[0], cols[-1] + 1) if exact else (cols[0] // 8 * 8, min(cols[-1] // 8 * 8 + 8, W))
    return tspan


def _run_optics(sensor, delta, tspan, small, wpre, sx, sy, window):
    """The fused optics kernel on explicit inputs: ``(w, raw, diff, hist, image)``."""
    cfg = sensor.cfg
    H, W = delta.shape
    sseg, snum = _runs_of(small)
    k, oy, ox = window
    w, raw, diff, image = (np.empty((H, W), t) for t in (np.float32, np.uint8, np.uint8, np.uint8))
    hist = np.empty(256, np.int64)
    lx, ly, lz = (float(v) for v in sensor.light_gray)
    px, py = sensor.pixel_x_mm, sensor.pixel_y_mm
    stretch = np.array([cfg.contrast_low_pct / 100, cfg.contrast_high_pct / 100, cfg.contrast_min_range])
    _kernels.optics(delta, tspan, small, sseg, snum, wpre, sx, sy, 1 / (8 * px), 1 / (8 * py), lx, ly, lz,
                    cfg.indent_gain_per_mm, sensor._bg_rows, sensor._bg_cols, sensor._noise_i16[k],
                    1 / sensor.NOISE_SCALE, oy, ox, w, raw, diff, hist, stretch, image)
    return w, raw, diff, hist, image


def _optics(sensor, frame, T, full):
    """Re-run the fused optics kernel for ``frame``; ``full``: spreading given as a whole map, every pixel shaded."""
    cfg = sensor.cfg
    H, W = frame.depth_mm.shape
    delta = frame.penetration_mm
    coarse = cv2.resize(delta, (W // 4, H // 4), interpolation=cv2.INTER_AREA)
    small, _ = sensor.contact(coarse)
    up = _upsample4(small)
    wpre = np.maximum(delta, up) if full else np.zeros((0, 0), np.float32)
    sx = T[2, 0] * cfg.shear_gain / (8 * sensor.pixel_x_mm)
    sy = T[2, 1] * cfg.shear_gain / (8 * sensor.pixel_y_mm)
    out = _run_optics(sensor, delta, _tile_spans(delta), small, wpre, sx, sy, frame.noise_window)
    return (*out, up)


@pytest.mark.parametrize("shear", [0.0, 0.02])
def test_optics_runs_are_exact_at_sharp_isolated_contacts(sensor, shear):
    """Isolated steep patches (no spreading), some at the frame's borders: skipping changes nothing."""
    H, W = 400, 700
    rng = np.random.default_rng(5)
    for v0, u0 in [(0, 0), (390, 690), (0, 350), (200, 0), (123, 457), (37, 691)]:
        delta = np.zeros((H, W), np.float32)
        delta[v0:v0 + 10, u0:u0 + 9] = rng.uniform(0.05, 0.1, (10, 9)).astype(np.float32)[:H - v0, :W - u0]
        delta[(v0 + 40) % H, (u0 + 300) % W] = 0.08  # a second run in some rows
        tspan = _tile_spans(delta, exact=True)  # as tight as allowed: exactly the columns where δ > 0
        small = np.zeros((H // 4, W // 4), np.float32)
        runs = _run_optics(sensor, delta, tspan, small, np.zeros((0, 0), np.float32), shear, -shear, (1, 3, 4))
        every = _run_optics(sensor, delta, tspan, small, delta, shear, -shear, (1, 3, 4))  # every pixel
        for a, b in zip(runs, every, strict=True):
            np.testing.assert_array_equal(a, b)
        assert (runs[2] > 30).sum() >= 20  # the patch and its edges show


def test_optics_upsampling_runs_are_exact(sensor):
    """A sag in several runs per row, some reaching the borders: the runs give every pixel's value."""
    H, W = 400, 700
    small = np.zeros((H // 4, W // 4), np.float32)
    rng = np.random.default_rng(2)
    for i0, j0, h, w_ in [(0, 0, 5, 9), (30, 60, 12, 20), (31, 100, 8, 4), (60, 168, 40, 7), (95, 5, 5, 30)]:
        small[i0:i0 + h, j0:j0 + w_] = rng.uniform(0.001, 0.05, (h, w_)).astype(np.float32)[:H // 4 - i0, :W // 4 - j0]
    small[70:72, 3:170:12] = 0.02  # 14 runs in a row: more than MAXSEG, the last ones merged
    delta = np.zeros((H, W), np.float32)
    tspan = _tile_spans(delta)
    runs = _run_optics(sensor, delta, tspan, small, np.zeros((0, 0), np.float32), 0.0, 0.0, (0, 0, 0))
    every = _run_optics(sensor, delta, tspan, small, np.maximum(delta, _upsample4(small)), 0.0, 0.0, (0, 0, 0))
    for a, b in zip(runs, every, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (runs[0] > 0).mean() > 0.04 and (runs[0] == 0).mean() > 0.3


def test_row_runs_cover_the_sag_and_merge_past_maxseg(en01, location):
    """The sag's runs cover exactly its non-zeros; the floor ends the sag; more than MAXSEG runs are merged."""
    from twin.sensor import SensorConfig

    _, hm = en01
    _, _, ideal = location
    reach = {}
    for floor in (0.0, 1e-4):
        s = TactileSensor(SensorConfig(sag_floor_mm=floor))
        f = s.render(hm, pose(ideal, dy=1.5, roll=0.5), None, noise_window=(0, 0, 0))  # dots at the top border
        coarse = cv2.resize(f.penetration_mm, (175, 100), interpolation=cv2.INTER_AREA)
        out, _sol = s.contact(coarse)
        segs, nseg = np.empty((100, _kernels.MAXSEG, 2), np.int64), np.empty(100, np.int64)
        _kernels.row_runs(out, segs, nseg)
        covered = np.zeros_like(out, bool)
        for i in range(100):
            for lo, hi in segs[i, :nseg[i]]:
                covered[i, lo:hi] = True
        np.testing.assert_array_equal(covered, out != 0)
        reach[floor] = (out > 0).mean()
    assert 0.2 < reach[1e-4] <= reach[0.0] < 1.0  # the layer's sag decays within a few t; the floor ends it sooner
    row = np.zeros((1, 175), np.float32)
    row[0, 4:175:12] = 5e-3  # 15 runs: more than MAXSEG, the last ones merged into one that covers them
    segs, nseg = np.empty((1, _kernels.MAXSEG, 2), np.int64), np.empty(1, np.int64)
    _kernels.row_runs(row, segs, nseg)
    nz = np.flatnonzero(row[0])
    assert nseg[0] == _kernels.MAXSEG and segs[0, 0, 0] == nz[0] and segs[0, -1, 1] == nz[-1] + 1


@pytest.mark.parametrize("tilted", [False, True])
def test_optics_computes_only_where_it_matters_without_changing_a_pixel(en01, sensor, location, tilted):
    """On a rendered frame: the runs give the same bits as every pixel; histogram and contrast are the plain ones."""
    from twin.sensor import contrast_map

    _, hm = en01
    _, _, ideal = location
    T = pose(ideal, roll=0.3, pitch=-0.2) if tilted else ideal
    f = sensor.render(hm, T, np.random.default_rng(1))
    w, raw, diff, hist, image, up = _optics(sensor, f, T, full=False)
    every = _optics(sensor, f, T, full=True)
    assert (w == 0).mean() > 0.3 and (f.penetration_mm > 0).mean() < 0.1  # a sparse frame: skipping pays
    for a, b in zip((w, raw, diff, hist, image), every, strict=False):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(hist, np.bincount(diff.ravel(), minlength=256))
    cfg = sensor.cfg
    np.testing.assert_array_equal(image, contrast_map(diff, cfg.contrast_low_pct, cfg.contrast_high_pct,
                                                      cfg.contrast_min_range))
    assert diff.max() > 100 and image.max() == 255  # the dots stand out of the reference frame
    if not tilted:  # the frame's own w: max(δ, up₄(sag))
        np.testing.assert_allclose(f.depth_mm, np.maximum(f.penetration_mm, up), rtol=1e-5, atol=2e-7)
        assert (f.depth_mm > f.penetration_mm).mean() > 0.2  # the gel sags beyond the contacts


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


def test_compiled_resampling_is_halve_and_double_bit_for_bit():
    """The contact grid ↔ coarse grid maps of the sensor, compiled: the same bits as the numpy reference."""
    from twin import _kernels
    from twin.sensor import _double, _double_taps, _halve, _halve_taps

    rng = np.random.default_rng(3)
    for h, w in ((100, 175), (99, 176), (7, 8)):
        x = rng.random((h, w))
        x[x < 0.7] = 0.0
        ref = _halve(_halve(x, 0), 1)
        out = np.empty(ref.shape)
        _kernels.resample(x, *_halve_taps(h), *_halve_taps(w), np.empty((ref.shape[0], w)), out)
        assert np.array_equal(out, ref)
        y = rng.random(ref.shape)
        back = _double(_double(y, h, 0), w, 1)
        up = np.empty((h, w))
        _kernels.resample(y, *_double_taps(*ref.shape[:1], h), *_double_taps(ref.shape[1], w),
                          np.empty((h, ref.shape[1])), up)
        assert np.array_equal(up, back)
