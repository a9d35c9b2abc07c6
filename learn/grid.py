"""The expected dot grid of a location: where its line's dots would lie at the location's ideal pose.

What the reader knows without reading: the window it asked for (the location's ideal pose ``T_PS``
on the plate, here its centre ``x_mm`` on the line) and the line's cells in the standard's geometry —
not which dots are raised. The grid draws *every* dot position of the line's cells (raised or not) as
a disc of the dot's base radius, anti-aliased, at the network's input size, in the image's own frame
(u along x_S = x_P at the ideal pose, v along y_S; the inspector's projection,
:meth:`twin.inspector.Inspector._project`).

Why: the x part of Δu* is the pull towards the window the location asked for. A good window of
Braille shifted along the line is still a good window, so one tactile image cannot show how far it
is from the one asked for (``docs/results.md``: x R² ≈ 0 from the image alone, on the training images
too); beside the expected grid the offset is the local shift between the two. The policy's
correction head sees it (:class:`learn.model.MultiHeadPolicy` with ``grid=True``); its quality head
and the trunk see the image alone.
"""

from __future__ import annotations

import numpy as np

from plates.layout import Plate
from plates.window import DEFAULT_REGION_MM
from twin.sensor import IMAGE_H, IMAGE_W


def _checked(plate: Plate, line: int, size: tuple[int, int]) -> tuple[int, int]:
    if not 0 <= line < len(plate.lines):
        raise ValueError(f"line={line}: plate {plate.plate_id} has lines 0..{len(plate.lines) - 1}")
    w, h = (int(v) for v in size)
    if w <= 0 or h <= 0:
        raise ValueError(f"input_size={tuple(size)}: both must be > 0")
    return w, h


def dot_positions(plate: Plate, line: int, x_mm: float, size: tuple[int, int],
                  window_mm: tuple[float, float] = DEFAULT_REGION_MM) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Where the line's dot positions lie in an image ``size`` (width, height) of the window centred on ``x_mm``.

    Returns ``(u, v, ru, rv)``: each position's centre in that image's pixel coordinates (pixel centres at
    integers; the 700 × 400 image's centring, resampled) and the dot's base radius in pixels along u and v.

    Raises:
        ValueError: for a line the plate does not have or a non-positive size.
    """
    w, h = _checked(plate, line, size)
    width_mm, height_mm = (float(v) for v in window_mm)
    table = plate.dot_table()  # (line, cell, dot, x, y, raised)
    pos = table[table[:, 0] == line][:, 3:5]
    # a point m mm from the window centre lies at 700 × 400 pixel m / pitch + (N − 1) / 2, resampled to the size
    u = ((pos[:, 0] - x_mm) / (width_mm / IMAGE_W) + 0.5 + (IMAGE_W - 1) / 2) * (w / IMAGE_W) - 0.5
    v = ((pos[:, 1] - plate.lines[line].y_mm) / (height_mm / IMAGE_H) + 0.5 + (IMAGE_H - 1) / 2) * (h / IMAGE_H) - 0.5
    r = plate.geometry.dot_radius_mm
    return u, v, r / (width_mm / w), r / (height_mm / h)


def expected_grid(plate: Plate, line: int, x_mm: float, input_size: tuple[int, int],
                  window_mm: tuple[float, float] = DEFAULT_REGION_MM) -> np.ndarray:
    """``(h, w)`` float32 in [0, 1]: the line's dot positions at the window centred on ``x_mm`` (module doc).

    ``window_mm``: the sensing region ``(width, height)`` the 700 × 400 image covers.

    Each pixel holds the share of it a disc covers (a one-pixel linear ramp across the disc's edge,
    the elliptical pixel footprint of the 700 × 400 image's resampling taken into account); where
    discs meet (they do not on any standard's geometry) the larger value is kept.

    Raises:
        ValueError: for a line the plate does not have or a non-positive input size.
    """
    w, h = _checked(plate, line, input_size)
    width_mm, height_mm = (float(v) for v in window_mm)
    mm_u, mm_v = width_mm / w, height_mm / h  # mm per input pixel along u and v
    table = plate.dot_table()  # (line, cell, dot, x, y, raised)
    pos = table[table[:, 0] == line][:, 3:5]
    # pixel centres of the input, in mm from the window centre (the same centring as the 700 × 400 image's)
    cu = ((np.arange(w) + 0.5) * (IMAGE_W / w) - 0.5 - (IMAGE_W - 1) / 2) * (width_mm / IMAGE_W)
    cv = ((np.arange(h) + 0.5) * (IMAGE_H / h) - 0.5 - (IMAGE_H - 1) / 2) * (height_mm / IMAGE_H)
    r = plate.geometry.dot_radius_mm
    out = np.zeros((h, w), np.float32)
    y_line = plate.lines[line].y_mm
    for x, y in pos:
        du, dv = cu - (x - x_mm), cv - (y - y_line)
        iu = np.flatnonzero(np.abs(du) <= r + mm_u)
        iv = np.flatnonzero(np.abs(dv) <= r + mm_v)
        if not len(iu) or not len(iv):
            continue
        d = np.hypot(du[iu][None, :], dv[iv][:, None])  # mm from the disc's centre
        # the edge's ramp is one pixel wide along the direction of the pixel (its footprint's radius there)
        ang_u, ang_v = np.abs(du[iu][None, :]) / np.maximum(d, 1e-9), np.abs(dv[iv][:, None]) / np.maximum(d, 1e-9)
        px = np.hypot(ang_u * mm_u, ang_v * mm_v)
        cover = np.clip((r - d) / px + 0.5, 0.0, 1.0).astype(np.float32)
        block = out[iv[0]:iv[-1] + 1, iu[0]:iu[-1] + 1]
        np.maximum(block, cover, out=block)
    return out
