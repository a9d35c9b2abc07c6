"""Braille cell organisation: dot centres → the line's cells with six positions → the cell sequence.

The reader knows the standard's spacing (dot, cell and line pitch) and where the line it scanned
begins (the start of its trajectory, on the *nominal* plate); it does not know the placement
error. The nominal grid of dot positions of the line is therefore registered to the detected dots
first — the (dx, dy) offset that maximises the number of dots within ``match_frac`` × dot pitch of a
grid position, refined by their mean residual (a grid search over ±``search_mm``) — and each cell's
six positions are then read as occupied when a detected dot lies within ``match_frac`` × dot pitch
of them. The cell sequence runs from the line's first cell to the last cell holding a dot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plates.geometry import BrailleGeometry
from plates.layout import DOT_OFFSETS


@dataclass
class CellConfig:
    """Registration and reading tolerances."""

    match_frac: float = 0.4
    search_mm: float = 2.0
    search_step_mm: float = 0.05
    max_cells: int = 200


def grid(first_cell_xy: tuple[float, float], n_cells: int, g: BrailleGeometry) -> np.ndarray:
    """The six dot positions of ``n_cells`` cells: (n, 6, 2) mm, dot 1 of cell 0 at ``first_cell_xy``."""
    x0, y0 = first_cell_xy
    k = np.arange(n_cells)[:, None, None]
    base = np.array([x0, y0])[None, None, :] + np.stack([k[..., 0] * g.cell_pitch_mm, 0 * k[..., 0]], -1)
    return base + DOT_OFFSETS[None] * g.dot_pitch_mm


def _nearest(values: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance to, and index of, the nearest entry of the sorted 1-D ``axis`` for every value."""
    hi = np.clip(np.searchsorted(axis, values), 0, len(axis) - 1)
    lo = np.maximum(hi - 1, 0)
    i = np.where(np.abs(values - axis[lo]) <= np.abs(values - axis[hi]), lo, hi)
    return np.abs(values - axis[i]), i


def register(centres: np.ndarray, columns: np.ndarray, rows: np.ndarray, tol: float, search: float,
             step: float) -> np.ndarray:
    """Offset (2,) mm of the grid ``columns × rows`` (sorted x and y positions, mm) that best explains ``centres``.

    A coarse grid search (5 × ``step``) over ±``search`` then a fine one around its best, scoring the
    number of centres (N, 2) within ``tol`` of a grid position (ties: smaller total distance), then the
    mean residual of the matched centres. The grid is a Cartesian product, so a point's nearest grid
    position is its nearest column and its nearest row: every candidate offset is scored at once
    with two sorted searches instead of a 2-D nearest-neighbour query.
    """
    if len(centres) == 0:
        return np.zeros(2)

    def distances(offsets: np.ndarray) -> np.ndarray:  # (O, N) distance to the nearest grid position
        dx = _nearest(centres[None, :, 0] - offsets[:, None, 0], columns)[0]
        dy = _nearest(centres[None, :, 1] - offsets[:, None, 1], rows)[0]
        return np.hypot(dx, dy)

    best_off = np.zeros(2)
    for span, st in ((search, 5 * step), (5 * step, step)):
        axis = np.arange(-span, span + 1e-9, st)
        cand = best_off + np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
        dist = distances(cand)
        score = (dist < tol).sum(1) - 1e-3 * np.minimum(dist, tol).sum(1)
        best_off = cand[int(np.argmax(score))]
    shifted = centres - best_off
    (dx, i), (dy, j) = _nearest(shifted[:, 0], columns), _nearest(shifted[:, 1], rows)
    near = np.hypot(dx, dy) < tol
    if near.any():
        matched = np.column_stack([columns[i[near]], rows[j[near]]])
        best_off = best_off + (shifted[near] - matched).mean(0)
    return best_off


def read_cells(centres: np.ndarray, first_cell_dot1: tuple[float, float], g: BrailleGeometry,
               cfg: CellConfig | None = None, offset_out: list | None = None) -> list[int]:
    """The line's cell masks (bit n−1 = dot n) from detected dot centres in P (mm).

    ``offset_out``, if given, receives the registration offset (2,) mm of the nominal grid.
    """
    cfg = cfg or CellConfig()
    tol = cfg.match_frac * g.dot_pitch_mm
    if len(centres) == 0:
        if offset_out is not None:
            offset_out.append(np.zeros(2))
        return []
    span = int(np.ceil((centres[:, 0].max() - first_cell_dot1[0]) / g.cell_pitch_mm)) + 2
    n = int(np.clip(span, 1, cfg.max_cells))
    nominal = grid(first_cell_dot1, n, g)
    off = register(centres, np.unique(nominal[..., 0]), np.unique(nominal[..., 1]), tol, cfg.search_mm,
                   cfg.search_step_mm)
    if offset_out is not None:
        offset_out.append(off)
    positions = nominal + off  # (n, 6, 2)
    flat = positions.reshape(-1, 2)
    d = np.sqrt(((flat[:, None, :] - centres[None]) ** 2).sum(-1)).min(1).reshape(n, 6)
    occupied = d < tol
    masks = [int(sum(1 << b for b in range(6) if occupied[k, b])) for k in range(n)]
    while masks and masks[-1] == 0:
        masks.pop()
    return masks


def cell_boxes(first_cell_dot1: tuple[float, float], n_cells: int, g: BrailleGeometry) -> np.ndarray:
    """(n, 4) boxes x0, y0, x1, y1 (mm) around each cell's dot grid (for figures)."""
    pos = grid(first_cell_dot1, n_cells, g)
    r = g.dot_radius_mm
    return np.column_stack([pos[:, :, 0].min(1) - r, pos[:, :, 1].min(1) - r, pos[:, :, 0].max(1) + r,
                            pos[:, :, 1].max(1) + r])


