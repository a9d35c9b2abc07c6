"""A G1-WS-like optical tactile sensor rendered from the plate's height map (pure code, no PyBullet).

Units: mm, N, MPa; images are ``(H, W) = (400, 700)`` over the 24.5 × 15.0 mm sensing region, so
pixels are 35 µm wide and 37.5 µm tall (as the vendor specifies both numbers). Sensor frame S:
origin at the centre of the undeformed gel surface, x along the image width (columns), y along the
height (rows), z from the gel towards the plate. Inputs are the
plate's height map (frame P, elevation = −z_P) and ``T_PS``, the 4 × 4 pose of S in P (mm).

The model, step by step (each step is a documented, configurable physical effect):

1. **Penetration.** Pixel (u, v) is the gel point ``s = ((u − c_u)·p, (v − c_v)·p, 0)`` in S. Its
   P coordinates ``T_PS·s`` give the plate elevation ``e`` under it (bilinear lookup) and the depth
   of the undeformed gel plane ``z_P`` (tilt included). The rigid penetration along z is
   ``δ = max(0, z_P + e)``: the dots push into the gel where the gel plane lies below their caps,
   and once ``z_P > 0`` the gel meets the base.
2. **Gel mechanics** (:mod:`twin.gel`, physical). δ is the rigid interference of the plate with the
   undeformed gel; the gel, a linear elastic layer of thickness t bonded to the sensor's rigid
   window (E, ν), is pressed through unilateral contact: pressure p ≥ 0 only where it touches,
   the surface following the plate exactly there and sagging (never through the plate) elsewhere,
   w = K_layer ∗ p; a second-order (finite-strain) term stiffens the pressure in contact. The
   contact is solved on a grid 8× coarser than the image (0.28 × 0.30 mm cells; δ averaged over
   each cell) and the sag reaches the image through the 4× grid, bilinearly: the gel surface's
   displacement (the depth map, like the vendor SDK's Depth output) is ``w = max(δ, sag)``, with
   ``sag = max(w_layer − ε, 0)`` and ε = ``sag_floor_mm`` (0.1 µm: below it the membrane images as
   flat — 0.04 grey levels — which the renderer exploits). E, ν, t and the stiffening come from
   ``braille-calibrate`` on real presses (``twin/assets/gel_fit.json``, docs/twin.md).
3. **Shear.** A tilted indenter drags the gel surface tangentially, most where it is pressed
   deepest: material points move by ``ζ·w·tan(tilt)`` down the tilt gradient (first-order warp),
   which stretches the deep-side dots.
4. **Optics.** The camera views the gel's reflective membrane under ``lights`` (GelSight/TACTO
   style): ``I = B·V + Σ_k c_k (n·l_k − n₀·l_k) + g·w + noise``, clipped to 8 bits, with B the
   background colour, V a radial vignetting, n the membrane normal from ∇w, n₀ = +z,
   ``g = indent_gain_per_mm`` the brightening of pressed membrane (light path through compressed
   gel), Gaussian camera noise (σ = ``noise_std`` per channel; TACTO uses 7 on a 0–255 scale).
   The clip to 255 matters: under excessive indentation the dots saturate while the gaps keep
   brightening, and the contrast-mapped dots merge. The paper's image is computed from the
   luminance of I (the shading is linear in the lights, so it is one effective light), clipped
   at 8 bits; the RGB image, which costs four times as much, is rendered when asked for
   (``render(..., rgb=True)``) with each channel clipped on its own.
5. **The paper's image.** The grey difference to the no-contact reference frame, mapped so that
   its 2nd percentile is 0 and its 98th is 255 (paper §IV), with the range kept ≥
   ``contrast_min_range`` grey levels so that a frame without contact stays dark instead of
   amplifying noise.
6. **Force.** ``F = Σ p · A_cell`` (N) over the contact grid, from the same solution; the pressure
   map is ``TactileFrame.pressure_mpa``.

Physical: the contact, the pressure, the sag and the force (step 2, 6). Phenomenological: the
optics (steps 3–5: shear gain, lights, brightening, noise), calibrated by eye on contact sheets,
because no measured image of a known contact is at hand to fit them to.

Everything random comes from the ``numpy.random.Generator`` passed to :meth:`TactileSensor.render`.

Implementation: every step of the paper's image runs as compiled, single-threaded kernels
(:mod:`twin._kernels`, numba): penetration (skipping the tiles that provably cannot touch the
plate), the contact solve (FFT convolutions in scipy, :mod:`twin.gel`), then one row-pipelined
pass for spreading, shear, optics, quantisation and histogram that computes only the runs of
columns where the gel is displaced, and the contrast mapping. The OpenCV formulation
(:meth:`TactileSensor._spread`, :meth:`TactileSensor.luminance_images`) is the reference the
kernels are tested against, and the path taken with markers. The grey background is separable
(vignetting of r² = x² + y²), and the luminance noise bank is stored in int16 steps of 1/1024 grey
level (the same values on both paths).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources

import cv2
import numpy as np

from plates.heightmap import HeightMap
from plates.window import SensingWindow
from twin import _kernels
from twin.gel import ContactSolution, GelLayer

IMAGE_W, IMAGE_H = 700, 400
# the gel constants fitted by `braille-calibrate` to real presses of a Xense G1-series gel
# (twin/assets/gel_fit.json: the fit, its data, its errors; docs/twin.md "Gel mechanics")
GEL_FIT = json.loads(resources.files("twin").joinpath("assets/gel_fit.json").read_text())["parameters"]



@dataclass
class LightConfig:
    """One light: azimuth (deg, from +x_S towards +y_S), elevation above the gel (deg), RGB gain."""

    azimuth_deg: float = 0.0
    elevation_deg: float = 30.0
    rgb: list[float] = field(default_factory=lambda: [120.0, 0.0, 0.0])


def _default_lights() -> list[LightConfig]:
    return [
        LightConfig(azimuth_deg=90.0, rgb=[140.0, 10.0, 10.0]),
        LightConfig(azimuth_deg=210.0, rgb=[10.0, 140.0, 10.0]),
        LightConfig(azimuth_deg=330.0, rgb=[10.0, 10.0, 140.0]),
    ]


@dataclass
class SensorConfig:
    """Optical tactile sensor parameters (units in the names).

    The sensing region and resolution are the G1-WS's; the gel and optics values are a first
    calibration of this model, chosen so that a dot cap is fully imaged at 60–90 % of its height
    and the gaps of a cell merge when the gel presses the base (see ``braille-press``).
    """

    width_px: int = IMAGE_W  # camera resolution; the region it images is plates.window.SensingWindow
    height_px: int = IMAGE_H
    gel_thickness_mm: float = 3.0  # Xense's own FEM model of the G1-series gel (g1-ws.inp)
    gel_poisson: float = 0.352  # Xense's calibration of the same gel
    gel_modulus_mpa: float = GEL_FIT["gel_modulus_mpa"]  # fitted by braille-calibrate to real presses
    gel_stiffening: float = GEL_FIT["gel_stiffening"]  # ζ of the finite-strain term, fitted likewise
    contact_tol: float = 1e-3  # the contact solver's convergence (relative change of the pressure)
    contact_max_iter: int = 60
    sag_floor_mm: float = 1e-4  # gel displaced by less than this images as flat (0.04 grey levels)
    shear_gain: float = 6.0
    indent_gain_per_mm: float = 950.0
    background_rgb: list[float] = field(default_factory=lambda: [88.0, 92.0, 96.0])
    vignetting: float = 0.25
    lights: list[LightConfig] = field(default_factory=_default_lights)
    noise_std: float = 2.0
    contrast_low_pct: float = 2.0
    contrast_high_pct: float = 98.0
    contrast_min_range: float = 40.0
    markers: bool = False
    marker_grid: list[int] = field(default_factory=lambda: [26, 14])
    marker_radius_mm: float = 0.15

    def __post_init__(self) -> None:
        checks = {
            "width_px": (16, 4096), "height_px": (16, 4096),
            "gel_thickness_mm": (0.2, 10.0), "gel_modulus_mpa": (0.001, 100.0), "gel_poisson": (0.0, 0.499),
            "gel_stiffening": (0.0, 1000.0), "contact_tol": (1e-8, 0.1), "contact_max_iter": (1, 10000),
            "sag_floor_mm": (0.0, 0.01), "shear_gain": (0.0, 100.0),
            "indent_gain_per_mm": (0.0, 5000.0),
            "vignetting": (0.0, 0.9), "noise_std": (0.0, 50.0), "contrast_low_pct": (0.0, 50.0),
            "contrast_high_pct": (50.0, 100.0), "contrast_min_range": (1.0, 255.0), "marker_radius_mm": (0.01, 1.0),
        }
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"sensor.{name}={value!r}: allowed {lo}..{hi}")
        if self.width_px % 4 or self.height_px % 4:
            raise ValueError(f"sensor.width_px={self.width_px}, sensor.height_px={self.height_px}: both must be "
                             "multiples of 4 (the gel's sag is computed on a 4× coarser grid)")
        if len(self.background_rgb) != 3 or len(self.marker_grid) != 2:
            raise ValueError("sensor.background_rgb needs 3 values and sensor.marker_grid 2")


@dataclass(frozen=True)
class TactileFrame:
    """One rendered contact.

    Attributes:
        depth_mm: ``(H, W)`` float32 gel surface displacement along z_S (mm).
        raw_rgb: ``(H, W, 3)`` uint8 camera image, or ``None`` unless rendered with ``rgb=True``.
        raw_gray: ``(H, W)`` uint8 luminance camera image (what the paper's image is computed from).
        image: ``(H, W)`` uint8, the paper's contrast-mapped single-channel image.
        force_n: normal contact force (N).
        penetration_tiles: the rigid penetration δ before spreading, sparse: ``(origins, values, (H, W))``
            with the ``(row, column)`` origins of the 8 × 8 tiles where it may be non-zero and their
            values (``(n, 8, 8)`` float32, mm); :attr:`penetration_mm` is the full map.
        noise_window: ``(bank, row, col)`` of the camera-noise window used (to re-render the frame).
        pressure_mpa: the contact pressure on the contact grid (``(H/8, W/8)`` cells of
            ``contact_cell_mm`` = (rows, columns) mm; cell (i, j) covers image rows 8i…8i+7, columns 8j…8j+7).

    A rendered frame has every map. A press the closed loop keeps (``learn.closed_loop.loop.Presses``)
    holds its image alone: ``depth_mm``, ``raw_gray`` and ``penetration_tiles`` are ``None`` there.
    """

    depth_mm: np.ndarray | None
    raw_rgb: np.ndarray | None
    raw_gray: np.ndarray | None
    image: np.ndarray
    force_n: float
    penetration_tiles: tuple[np.ndarray, np.ndarray, tuple[int, int]] | None
    noise_window: tuple[int, int, int] = (0, 0, 0)
    pressure_mpa: np.ndarray | None = None
    contact_cell_mm: tuple[float, float] = (0.3, 0.28)

    @property
    def penetration_mm(self) -> np.ndarray:
        """``(H, W)`` float32 rigid penetration δ (mm) before spreading."""
        if self.penetration_tiles is None:
            raise ValueError("this frame keeps its image alone (a closed-loop press): no penetration map")
        origins, values, shape = self.penetration_tiles
        out = np.empty(shape, np.float32)
        _kernels.put_tiles(origins, values, out)
        return out


def contrast_map(gray: np.ndarray, low_pct: float = 2.0, high_pct: float = 98.0, min_range: float = 1.0,
                 hist: np.ndarray | None = None) -> np.ndarray:
    """Map the ``low_pct`` percentile to 0 and the ``high_pct`` one to 255 (uint8 in, uint8 out).

    Percentiles come from the 256-bin histogram (exact for uint8 input) so the mapping costs a
    histogram and a lookup table; ``min_range`` keeps the stretch finite on flat frames. ``hist``:
    the 256-bin histogram of ``gray`` when the caller has it already.
    """
    if gray.dtype != np.uint8:
        raise TypeError(f"contrast_map needs uint8, got {gray.dtype}")
    if hist is not None and gray.flags.c_contiguous:  # the sensor's path: percentiles, table, lookup compiled
        out = np.empty(gray.shape, np.uint8)
        _kernels.contrast(gray, np.asarray(hist, np.int64), low_pct / 100.0, high_pct / 100.0, float(min_range), out)
        return out
    if hist is None:
        hist = cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel()
    cdf = np.cumsum(hist) / gray.size
    lo = float(np.searchsorted(cdf, low_pct / 100.0))
    hi = float(np.searchsorted(cdf, high_pct / 100.0))
    span = max(hi - lo, min_range)
    lut = np.clip((np.arange(256) - lo) * (255.0 / span), 0, 255).astype(np.uint8)
    return cv2.LUT(gray, lut)


def _halve(x: np.ndarray, axis: int) -> np.ndarray:
    """Half the samples along ``axis``, symmetric under mirroring: pair means, or (¼, ½, ¼) at even nodes."""
    x = np.moveaxis(x, axis, 0)
    n = x.shape[0]
    if n % 2 == 0:
        out = 0.5 * (x[0::2] + x[1::2])
    else:
        pad = np.concatenate([x[:1] * 0, x, x[:1] * 0])  # zero beyond the frame: nothing touches there
        out = 0.25 * pad[0:-2:2] + 0.5 * pad[1:-1:2] + 0.25 * pad[2::2]
    return np.moveaxis(out, 0, axis)


def _double(y: np.ndarray, n: int, axis: int) -> np.ndarray:
    """Back to ``n`` samples along ``axis`` by linear interpolation (the inverse layout of :func:`_halve`)."""
    y = np.moveaxis(y, axis, 0)
    if n % 2 == 0:  # pair cells: centres at 2k + ½; samples at i
        pos = (np.arange(n) - 0.5) / 2.0
    else:  # nodes at even samples
        pos = np.arange(n) / 2.0
    k0 = np.clip(np.floor(pos).astype(int), 0, y.shape[0] - 1)
    k1 = np.clip(k0 + 1, 0, y.shape[0] - 1)
    t = np.clip(pos - k0, 0.0, 1.0).reshape(-1, *([1] * (y.ndim - 1)))
    out = (1 - t) * y[k0] + t * y[k1]
    return np.moveaxis(out, 0, axis)


def _halve_taps(n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_halve` along an axis of ``n`` samples as taps ``(index, weight)``, shape ``(⌈n/2⌉, 3)``."""
    if n % 2 == 0:
        k = np.arange(n // 2)
        return np.stack([2 * k, 2 * k + 1, 2 * k], 1), np.tile([0.5, 0.5, 0.0], (n // 2, 1))
    m = (n + 1) // 2
    idx = np.stack([2 * np.arange(m) - 1, 2 * np.arange(m), 2 * np.arange(m) + 1], 1)
    w = np.tile([0.25, 0.5, 0.25], (m, 1))
    w[(idx < 0) | (idx >= n)] = 0.0  # zero beyond the frame
    return np.clip(idx, 0, n - 1), w


def _double_taps(m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_double` from ``m`` to ``n`` samples as taps ``(index, weight)``, shape ``(n, 2)``."""
    pos = (np.arange(n) - 0.5) / 2.0 if n % 2 == 0 else np.arange(n) / 2.0
    k0 = np.clip(np.floor(pos).astype(int), 0, m - 1)
    k1 = np.clip(k0 + 1, 0, m - 1)
    t = np.clip(pos - k0, 0.0, 1.0)
    return np.stack([k0, k1], 1), np.stack([1 - t, t], 1)


class TactileSensor:
    """Renders :class:`TactileFrame` s; holds the pixel grids and the no-contact reference frame.

    Camera noise is drawn as a random window of a bank of pre-drawn Gaussian frames (seeded by
    ``noise_seed``), so that a frame costs a slice instead of 840 k fresh normal samples; which
    bank and which window comes from one draw of the ``rng`` passed to :meth:`render`.

    A sensor renders one frame at a time (it keeps per-frame scratch arrays); use one per thread.
    """

    NOISE_BANKS = 4
    NOISE_PAD = 64
    NOISE_SCALE = 1024  # int16 units per grey level of the luminance noise bank
    reuse_contact = True  # a frame whose interference is the last one solved takes that solution (see contact)

    def __init__(self, cfg: SensorConfig | None = None, window: SensingWindow | None = None, noise_seed: int = 0):
        self.cfg = cfg = cfg or SensorConfig()
        self.window = window or SensingWindow()  # the imaged region (mm); its step is the trajectory's
        self.pixel_x_mm = self.window.width_mm / cfg.width_px  # pixel pitch along x_S, image columns (mm/px)
        self.pixel_y_mm = self.window.height_mm / cfg.height_px  # along y_S, image rows (mm/px)
        W, H = cfg.width_px, cfg.height_px
        self.xs = ((np.arange(W, dtype=np.float32) - (W - 1) / 2) * self.pixel_x_mm)[None, :]  # (1, W) x_S (mm)
        self.ys = ((np.arange(H, dtype=np.float32) - (H - 1) / 2) * self.pixel_y_mm)[:, None]  # (H, 1) y_S (mm)
        r2 = (self.xs / (self.window.width_mm / 2)) ** 2 + (self.ys / (self.window.width_mm / 2)) ** 2
        vignette = (1.0 - cfg.vignetting * r2).astype(np.float32)  # (H, W)
        self.background = np.ascontiguousarray(
            vignette[..., None] * np.asarray(cfg.background_rgb, dtype=np.float32))  # (H, W, 3)
        self.lights = np.array(
            [[math.cos(math.radians(L.elevation_deg)) * math.cos(math.radians(L.azimuth_deg)),
              math.cos(math.radians(L.elevation_deg)) * math.sin(math.radians(L.azimuth_deg)),
              math.sin(math.radians(L.elevation_deg))] for L in cfg.lights], dtype=np.float32)  # (K, 3)
        # per-pixel colour mix: rgb = Σ_k shade_k · c_k + g·w  → one (3 × (K+1)) matrix for cv2.transform
        self.mix = np.hstack([np.array([L.rgb for L in cfg.lights], dtype=np.float32).T,
                              np.full((3, 1), cfg.indent_gain_per_mm, np.float32)])
        self.marker_mask = self._markers() if cfg.markers else None
        # luminance path: Y = 0.299 R + 0.587 G + 0.114 B of every term (OpenCV's RGB2GRAY weights)
        lum = np.array([0.299, 0.587, 0.114], dtype=np.float32)
        self.light_gray = (self.mix[:, :-1].T @ lum)[:, None] * self.lights  # (K, 3), Σ over lights below
        self.light_gray = self.light_gray.sum(axis=0)  # one effective light for the luminance
        # the grey background is separable: G·(1 − V·(x'² + y'²)) − lz = row term − column term, so the
        # compiled optics compute it from two vectors instead of reading a frame of it (a float32 subtraction,
        # the same here and there)
        grey = float(np.asarray(cfg.background_rgb, np.float64) @ lum.astype(np.float64))
        lz = float(self.light_gray[2])
        xn = self.xs[0].astype(np.float64) / (self.window.width_mm / 2)
        yn = self.ys[:, 0].astype(np.float64) / (self.window.width_mm / 2)
        self._bg_cols = np.ascontiguousarray((grey * cfg.vignetting * xn ** 2).astype(np.float32))  # (W,)
        self._bg_rows = np.ascontiguousarray((grey - lz - grey * cfg.vignetting * yn ** 2).astype(np.float32))  # (H,)
        self.background_gray_minus_lz = np.ascontiguousarray(self._bg_rows[:, None] - self._bg_cols[None, :])
        self._light_gray = tuple(float(v) for v in self.light_gray)
        self._indent_gain = float(cfg.indent_gain_per_mm)
        self.marker_dim = None if self.marker_mask is None else (1.0 - 0.7 * self.marker_mask)
        bank_rng = np.random.default_rng(noise_seed)
        shape = (self.NOISE_BANKS, H + self.NOISE_PAD, W + self.NOISE_PAD)
        self.noise_bank = bank_rng.standard_normal((*shape, 3), dtype=np.float32) * np.float32(cfg.noise_std)
        # luminance of independent per-channel noise (same draws, so gray and RGB frames agree), kept as
        # int16 in 1/1024 grey levels (half the memory traffic of float32; the steps are far below the noise)
        self._noise_i16 = np.ascontiguousarray(np.round((self.noise_bank @ lum) * self.NOISE_SCALE).astype(np.int16))
        self.noise_bank_gray = self._noise_i16.astype(np.float32) / np.float32(self.NOISE_SCALE)  # the same values
        zero = np.zeros((H, W), np.float32)
        self.reference_gray = self._luminance(zero, None)  # noise-free, no contact
        # per-frame scratch (a sensor renders one frame at a time): δ is kept zero between frames (the
        # tiles a frame writes are moved out into the frame), so no frame pays for clearing 280 k pixels
        f, c = self.SPREAD_FACTOR, self.CONTACT_FACTOR // self.SPREAD_FACTOR
        self._delta = np.zeros((H, W), np.float32)
        self._coarse = np.zeros((H // f, W // f), np.float32)  # δ's block means (the penetration kernel's)
        self._tspan = np.empty((-(-H // _kernels.TILE), 2), np.int64)
        self._tiles = np.empty((-(-H // _kernels.TILE) * -(-W // _kernels.TILE), 2), np.int64)
        self._diff = np.empty((H, W), np.uint8)
        self._hist = np.empty(256, np.int64)
        self._stretch = np.array([cfg.contrast_low_pct / 100.0, cfg.contrast_high_pct / 100.0, cfg.contrast_min_range])
        self._no_small = np.zeros((0, 0), np.float32)
        h4, w4 = self._coarse.shape
        self._sseg = np.empty((h4, _kernels.MAXSEG, 2), np.int64)
        self._snum = np.zeros(h4, np.int64)
        # the contact grid: the coarse grid halved along each axis (twin.sensor._halve)
        self._contact_shape = (-(-h4 // c), -(-w4 // c))
        # (interference, linear pressure, iterations) of the last contact solved: a frame rendered at the pose
        # whose force was just asked for (the arm's compliance ends on the pose it renders) reuses it
        self._last_contact: tuple[np.ndarray, np.ndarray, int] | None = None
        self.contact_cell_mm = (self.pixel_y_mm * self.CONTACT_FACTOR, self.pixel_x_mm * self.CONTACT_FACTOR)
        self.gel = GelLayer(cfg.gel_modulus_mpa, cfg.gel_poisson, cfg.gel_thickness_mm, cfg.gel_stiffening,
                            self._contact_shape, self.contact_cell_mm, cfg.contact_tol, cfg.contact_max_iter)
        self._halve_taps = (*_halve_taps(h4), *_halve_taps(w4))  # the coarse grid ↔ the contact grid, compiled
        self._double_taps = (*_double_taps(self._contact_shape[0], h4), *_double_taps(self._contact_shape[1], w4))
        self._no_image = np.zeros((0, 0), np.uint8)

    def _markers(self) -> np.ndarray:
        cfg = self.cfg
        mask = np.zeros((cfg.height_px, cfg.width_px), np.float32)
        nx, ny = cfg.marker_grid
        rad = max(1, round(cfg.marker_radius_mm / self.pixel_x_mm))
        for i in range(nx):
            for j in range(ny):
                u = round((i + 0.5) * cfg.width_px / nx)
                v = round((j + 0.5) * cfg.height_px / ny)
                cv2.circle(mask, (u, v), rad, 1.0, -1, lineType=cv2.LINE_AA)
        return mask

    SPREAD_FACTOR = 4  # the sag reaches the optics on a grid this many times coarser than the image
    CONTACT_FACTOR = 8  # the contact is solved on a grid this many times coarser (0.28 × 0.30 mm cells)

    def contact(self, coarse: np.ndarray, displacement: bool = True) -> tuple[np.ndarray | None, ContactSolution]:
        """The gel's contact from δ's block means on the 4× grid: ``(sag on that grid, the solution)``.

        ``sag = max(w − ε, 0)`` with w the gel surface's displacement (the layer's response to the
        contact pressure, interpolated linearly from the contact grid) and ε = ``sag_floor_mm``.
        The contact grid halves the 4× grid along each axis symmetrically (mirroring the frame
        mirrors the solution): an even count in pairs, an odd one at every other node with
        (¼, ½, ¼) weights. An interference equal to the last one solved takes that solve's pressure:
        the compliant arm asks for the force at the pose it then renders (:meth:`twin.world.TwinWorld.comply`),
        and the solve is deterministic, so the frame is the same bit for bit. ``displacement=False``
        (the force alone): no w and no sag (None), which the frame at that pose computes when it needs them.
        """
        ch, cw = self._contact_shape
        g = np.empty((ch, cw))  # δ averaged over each contact cell (mm): _halve along 0, then 1
        _kernels.resample(coarse.astype(np.float64), *self._halve_taps, np.empty((ch, coarse.shape[1])), g)
        last = self._last_contact
        if self.reuse_contact and last is not None and np.array_equal(last[0], g):  # the last solve's interference
            p, it = last[1], last[2]
        else:
            p, it = self.gel.pressure(g)
            self._last_contact = (g, p, it)  # finish() copies p: the kept one is never handed out
        sol = self.gel.finish(g, p, it, displacement)
        if not displacement:
            return None, sol
        up = np.empty(coarse.shape)  # _double along 0, then 1
        _kernels.resample(sol.displacement_mm, *self._double_taps, np.empty((coarse.shape[0], cw)), up)
        up = up.astype(np.float32)
        sag = cv2.max(cv2.subtract(up, float(self.cfg.sag_floor_mm)), 0.0)
        return sag, sol

    def forget_contact(self) -> None:
        """Drop the last solved contact, so that the next frame solves its own (benchmarks time the solve)."""
        self._last_contact = None

    def _spread(self, delta: np.ndarray) -> np.ndarray:
        """``w = max(δ, sag)`` at full resolution with OpenCV calls (area means, the contact, linear upsampling).

        The reference of the compiled spreading in :func:`twin._kernels.optics` (tests compare the two).
        """
        cfg, f = self.cfg, self.SPREAD_FACTOR
        sag, _ = self.contact(cv2.resize(delta, (cfg.width_px // f, cfg.height_px // f), interpolation=cv2.INTER_AREA))
        return cv2.max(delta, cv2.resize(sag, (cfg.width_px, cfg.height_px), interpolation=cv2.INTER_LINEAR))

    def _luminance(self, w: np.ndarray, noise: np.ndarray | None) -> np.ndarray:
        """Luminance of the raw camera image (float32 (H, W), unclipped) for a displacement ``w``."""
        gx = cv2.Sobel(w, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / (8 * self.pixel_x_mm))  # ∂w/∂x
        gy = cv2.Sobel(w, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / (8 * self.pixel_y_mm))  # ∂w/∂y
        lx, ly, lz = (float(v) for v in self.light_gray)
        # Σ_k c_k (n·l_k − n₀·l_k) = n·L − n₀·L with L = Σ_k c_k l_k, n = (∂w/∂x, ∂w/∂y, 1)/|·|
        # (OpenCV element-wise calls: SIMD and no temporaries, several times faster than numpy here)
        img = cv2.addWeighted(gx, lx, gy, ly, lz)
        norm = cv2.magnitude(gx, gy)
        norm = cv2.sqrt(cv2.add(cv2.multiply(norm, norm), 1.0))
        img = cv2.divide(img, norm)
        img = cv2.scaleAdd(w, float(self.cfg.indent_gain_per_mm), img)
        img = cv2.add(img, self.background_gray_minus_lz)
        if self.marker_dim is not None:
            img = cv2.multiply(img, self.marker_dim)
        if noise is not None:
            img = cv2.add(img, np.ascontiguousarray(noise))
        return img

    def luminance_images(self, w: np.ndarray, noise: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``(raw_gray, diff)`` uint8 from :meth:`_luminance` with OpenCV calls.

        The reference implementation of the compiled shading in :func:`twin._kernels.optics` (tests compare the
        two) and the path used with markers.
        """
        raw_gray = cv2.convertScaleAbs(cv2.max(self._luminance(w, noise), 0.0))  # saturating cast: the camera clips
        diff = cv2.convertScaleAbs(cv2.max(cv2.subtract(raw_gray.astype(np.float32), self.reference_gray), 0.0))
        return raw_gray, diff

    def _optics(self, w: np.ndarray, noise: np.ndarray | None) -> np.ndarray:
        """Raw camera image (float32 (H, W, 3), unclipped) of a membrane displaced by ``w`` (mm)."""
        gx = cv2.Sobel(w, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / (8 * self.pixel_x_mm))  # ∂w/∂x
        gy = cv2.Sobel(w, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / (8 * self.pixel_y_mm))  # ∂w/∂y
        inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        # membrane normal seen from the camera: n = (∂w/∂x, ∂w/∂y, 1)/|·| — the membrane bulges towards
        # the camera (−z_S) where pressed, so its normal tilts up the slope of w; shade_k = n·l_k − n₀·l_k
        planes = [(gx * lx + gy * ly + lz) * inv - lz for lx, ly, lz in self.lights]
        img = cv2.transform(cv2.merge([*planes, w]), self.mix)  # (H, W, 3)
        img += self.background
        if self.marker_dim is not None:
            img *= self.marker_dim[..., None]
        if noise is not None:
            img += noise
        return img

    def _kernels(self, heightmap: HeightMap, affine: tuple[float, ...], tilt: tuple[float, float],
                 window: tuple[int, int, int]) -> tuple:
        """Penetration, the gel's contact, spreading, shear, optics and contrast on the scratch δ.

        ``affine``: ``(a00, a01, b0, a10, a11, b1, p0, pu, pv)`` of :func:`twin._kernels.penetration`;
        ``tilt``: ``(R20, R21)`` of T_PS; ``window``: the noise window. Returns ``(Σδ, tiles, values,
        w, raw_gray, image)`` (``raw_gray`` and ``image`` empty with markers: :meth:`render` shades
        those frames itself). Leaves δ's scratch zero.
        """
        cfg = self.cfg
        H, W = cfg.height_px, cfg.width_px
        px, py = self.pixel_x_mm, self.pixel_y_mm
        delta = self._delta  # zero: see __init__
        _total, n = _kernels.penetration(heightmap.elevation_mm, heightmap.block_max, *affine, delta, self._coarse,
                                         self._tspan, self._tiles)
        sag, sol = self.contact(self._coarse)
        _kernels.row_runs(sag, self._sseg, self._snum)
        # shear: tilt of the gel plane relative to the plate, as a gradient of depth (dimensionless);
        # tangential displacement s = ζ·w·tilt (mm): deeper points move further; w(x − s) ≈ w − s·∇w
        sx = sy = 0.0
        if cfg.shear_gain > 0 and math.hypot(*tilt) > 1e-6:
            sx, sy = tilt[0] * cfg.shear_gain / (8 * px), tilt[1] * cfg.shear_gain / (8 * py)
        k, oy, ox = window
        w = np.empty((H, W), np.float32)
        if self.marker_dim is None:
            raw_gray, diff, image = np.empty((H, W), np.uint8), self._diff, np.empty((H, W), np.uint8)
        else:  # markers multiply the shading: render() takes the OpenCV path
            raw_gray = diff = image = self._no_image
        lx, ly, lz = self._light_gray
        _kernels.optics(delta, self._tspan, sag, self._sseg, self._snum, self._no_small, sx, sy,
                        1.0 / (8 * px), 1.0 / (8 * py), lx, ly, lz, self._indent_gain, self._bg_rows, self._bg_cols,
                        self._noise_i16[k], 1.0 / self.NOISE_SCALE, oy, ox, w, raw_gray, diff, self._hist,
                        self._stretch, image)
        tiles = self._tiles[:n].copy()
        values = np.empty((n, _kernels.TILE, _kernels.TILE), np.float32)
        _kernels.take_tiles(delta, tiles, n, values)  # δ's scratch is zero again
        return sol, tiles, values, w, raw_gray, image

    def _pixel_affine(self, heightmap: HeightMap, T_PS: np.ndarray) -> tuple[tuple[float, ...], tuple[float, float]]:
        """``T_PS`` as the penetration kernel's pixel maps: ``(a00, a01, b0, a10, a11, b1, p0, pu, pv)`` and the tilt.

        Pixel (u, v) → P (x, y): x = t_x + R00·(u − cu)·px + R01·(v − cv)·py, likewise y, in height-map
        pixels; the gel plane's depth there is z_P = t_z + R20·(u − cu)·px + R21·(v − cv)·py. The tilt is
        ``(R20, R21)``.
        """
        (r00, r01, tx), (r10, r11, ty), (r20, r21, tz) = np.asarray(T_PS, np.float64)[:3, (0, 1, 3)].tolist()
        px, py, res = self.pixel_x_mm, self.pixel_y_mm, heightmap.resolution_mm
        cu, cv_ = (self.cfg.width_px - 1) / 2, (self.cfg.height_px - 1) / 2
        a00, a01, a10, a11 = r00 * px / res, r01 * py / res, r10 * px / res, r11 * py / res
        b0 = (tx - heightmap.origin_mm[0]) / res - (a00 * cu + a01 * cv_)
        b1 = (ty - heightmap.origin_mm[1]) / res - (a10 * cu + a11 * cv_)
        pu, pv = r20 * px, r21 * py
        return (a00, a01, b0, a10, a11, b1, tz - pu * cu - pv * cv_, pu, pv), (r20, r21)

    def contact_force(self, heightmap: HeightMap, T_PS: np.ndarray) -> tuple[float, np.ndarray]:
        """The gel's contact at ``T_PS`` without the optics: ``(force N, centre of pressure (x, y) in S, mm)``.

        The same penetration and contact solve as :meth:`render` (its force, to the solver's
        tolerance); used where only the mechanics is needed (the arm's compliance).
        """
        affine, _tilt = self._pixel_affine(heightmap, T_PS)
        delta = self._delta
        try:
            _t, n = _kernels.penetration(heightmap.elevation_mm, heightmap.block_max, *affine, delta, self._coarse,
                                         self._tspan, self._tiles)
            _kernels.take_tiles(delta, self._tiles[:n].copy(), n, np.empty((n, _kernels.TILE, _kernels.TILE),
                                                                              np.float32))  # δ's scratch is zero again
        except BaseException:
            self._delta[:] = 0.0
            raise
        _sag, sol = self.contact(self._coarse, displacement=False)
        p = sol.pressure_mpa
        total = float(p.sum())
        if total <= 0:
            return 0.0, np.zeros(2)
        ny, nx = p.shape
        cy, cx = self.contact_cell_mm
        xs = (np.arange(nx) + 0.5) * cx - nx * cx / 2  # cell centres in S (the grid is centred on the window)
        ys = (np.arange(ny) + 0.5) * cy - ny * cy / 2
        cop = np.array([float((p.sum(0) * xs).sum()) / total, float((p.sum(1) * ys).sum()) / total])
        return sol.force_n, cop

    def render(self, heightmap: HeightMap, T_PS: np.ndarray, rng: np.random.Generator | None,
               rgb: bool = False, noise_window: tuple[int, int, int] | None = None) -> TactileFrame:
        """Render the contact of the gel at pose ``T_PS`` (4 × 4, mm) on a plate.

        Args:
            heightmap: the plate's elevation map in P.
            T_PS: pose of S in P.
            rng: the only source of randomness (camera noise).
            rgb: also render the colour camera image (4× the cost of the rest).
            noise_window: reuse a frame's ``noise_window`` instead of drawing one (re-rendering).
        """
        cfg = self.cfg
        if noise_window is None:  # one draw: bank, row offset, column offset
            k, rest = divmod(int(rng.integers(self.NOISE_BANKS * self.NOISE_PAD ** 2)), self.NOISE_PAD ** 2)
            oy, ox = divmod(rest, self.NOISE_PAD)
        else:
            k, oy, ox = (int(v) for v in noise_window)
            if not (0 <= k < self.NOISE_BANKS and 0 <= oy < self.NOISE_PAD and 0 <= ox < self.NOISE_PAD):
                raise ValueError(f"noise_window={noise_window}: allowed bank < {self.NOISE_BANKS}, offsets < "
                                 f"{self.NOISE_PAD}")
        H, W = cfg.height_px, cfg.width_px
        affine, tilt = self._pixel_affine(heightmap, T_PS)
        try:
            sol, tiles, values, w, raw_gray, image = self._kernels(heightmap, affine, tilt, (k, oy, ox))
        except BaseException:
            self._delta[:] = 0.0  # whatever failed, the next frame starts from a clean scratch
            raise
        if self.marker_dim is not None:  # markers multiply the shading: the OpenCV formulation
            raw_gray, diff = self.luminance_images(w, self.noise_bank_gray[k, oy:oy + H, ox:ox + W])
            image = contrast_map(diff, cfg.contrast_low_pct, cfg.contrast_high_pct, cfg.contrast_min_range)
        raw_rgb = None
        if rgb:
            window = self.noise_bank[k, oy:oy + H, ox:ox + W]
            raw_rgb = cv2.convertScaleAbs(cv2.max(self._optics(w, window), 0.0))
        return TactileFrame(depth_mm=w, raw_rgb=raw_rgb, raw_gray=raw_gray, image=image, force_n=sol.force_n,
                            penetration_tiles=(tiles, values, (H, W)), noise_window=(k, oy, ox),
                            pressure_mpa=sol.pressure_mpa, contact_cell_mm=self.contact_cell_mm)
