"""Dot refinement (paper §IV-D): remove spurious components, regularise incomplete dots, separate merged ones.

``M`` is binarised at ``level``; each connected component of area a (in units of the nominal dot
area A at the map's resolution) is

* removed when ``a < min_area_frac`` (spurious specks, tile-boundary fragments) or
  ``a > max_area_frac`` (saturated regions where a tile pressed the base: no dot shape left);
* split into ``n = round(a / merge_unit_frac)`` dots when ``n ≥ 2`` (merged dots), by k-means of its
  pixel coordinates into n centres (seeded from the component's principal axis, deterministic);
* otherwise kept as one dot at its centroid (incomplete dots included).

Every kept centre is drawn as the nominal dot disc in ``M_r``. The thresholds were selected on the
*validation* plates (en03, zh03) with single presses — the strategy with the most defective tiles —
by the reconstruction they give (README, "Selecting the refinement thresholds"): ``min_area_frac``
0.05/0.10 → 98.5 %, 0.15 → 98.0 %, 0.25 → 97.5 %, 0.35 → 97.0 %; ``merge_unit_frac`` (1.1–1.5) and
``max_area_frac`` (5–10) made no difference. The values are fixed before reading the test plates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from common.blobs import blobs
from reconstruct.fusion import FusedMap


@dataclass
class RefineConfig:
    """Refinement thresholds (fractions of the nominal dot area)."""

    level: float = 0.5
    min_area_frac: float = 0.10
    max_area_frac: float = 7.0
    merge_unit_frac: float = 1.25

    def __post_init__(self) -> None:
        if not 0 < self.level < 1 or not 0 < self.min_area_frac < 1 or not 0.5 < self.merge_unit_frac < 5:
            raise ValueError(f"refine: 0 < level < 1, 0 < min_area_frac < 1, 0.5 < merge_unit_frac < 5; got {self}")


@dataclass(frozen=True)
class Refined:
    """``M_r`` (uint8 (h, w), 255 on dots) and the dot centres in P (N, 2) mm."""

    M_r: np.ndarray
    centres_mm: np.ndarray
    removed: int
    split: int


def _split(pts: np.ndarray, n: int) -> np.ndarray:
    """k-means of (N, 2) points into n centres, seeded along the principal axis (deterministic)."""
    mean = pts.mean(0)
    _u, _s, vt = np.linalg.svd(pts - mean, full_matrices=False)
    proj = (pts - mean) @ vt[0]
    seeds = np.quantile(proj, (np.arange(n) + 0.5) / n)
    centres = mean + seeds[:, None] * vt[0]
    for _ in range(20):
        lab = np.argmin(((pts[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
        new = np.array([pts[lab == k].mean(0) if np.any(lab == k) else centres[k] for k in range(n)])
        if np.allclose(new, centres):
            break
        centres = new
    return centres


def refine(fm: FusedMap, dot_radius_mm: float, cfg: RefineConfig | None = None) -> Refined:
    """Refine a fused map into nominal dots."""
    cfg = cfg or RefineConfig()
    res = fm.resolution_mm
    r_px = dot_radius_mm / res
    A = np.pi * r_px * r_px
    binary = cv2.compare(fm.M, cfg.level, cv2.CMP_GE)  # 255 where M ≥ level
    # label only the bounding box of what is set (a line's map is mostly empty margin)
    rows, cols = np.flatnonzero(binary.any(axis=1)), np.flatnonzero(binary.any(axis=0))
    centres_px, removed, split = [], 0, 0
    if len(rows):
        y0, x0 = int(rows[0]), int(cols[0])
        n, labels, stats, cents = blobs(binary[y0 : int(rows[-1]) + 1, x0 : int(cols[-1]) + 1])
        cents = cents + np.array([x0, y0])
    else:
        n = 0
    for i in range(1, n):
        a = stats[i, cv2.CC_STAT_AREA] / A
        if a < cfg.min_area_frac or a > cfg.max_area_frac:
            removed += 1
            continue
        k = round(a / cfg.merge_unit_frac)
        if k >= 2:
            x, y, w, h = (int(stats[i, j]) for j in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                      cv2.CC_STAT_HEIGHT))
            rr, cc = np.nonzero(labels[y : y + h, x : x + w] == i)
            pts = np.column_stack([cc + x + x0, rr + y + y0]).astype(float)
            centres_px.extend(_split(pts, k))
            split += 1
        else:
            centres_px.append(cents[i])
    M_r = np.zeros(binary.shape, np.uint8)
    for cx, cy in centres_px:
        cv2.circle(M_r, (round(cx * 16), round(cy * 16)), round(r_px * 16), 255, -1,
                   lineType=cv2.LINE_8, shift=4)
    centres = fm.to_plate(np.array(centres_px)) if centres_px else np.zeros((0, 2))
    return Refined(M_r=M_r, centres_mm=centres, removed=removed, split=split)
