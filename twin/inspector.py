"""The defect inspector: what a tactile image shows versus the ground-truth dots (pure code).

It labels an image with the paper's taxonomy — **missing, incomplete, merged, deformed, spurious**
— by comparing the blobs of the binarised image (threshold 156, the paper's) with the raised dots
of ``plate.json`` projected into the image with the true gel pose ``T_PS``. An image is
*acceptable* iff it has no defect.

Definitions (A = nominal dot area in pixels, the base disc of diameter d; all fractions configurable):

* Each ground-truth dot inside or touching the window is **fully visible** when its whole base disc,
  grown by ``edge_margin_mm``, lies inside the sensing region, **edge-cut** when the window edge
  crosses it, else outside.
* Blobs smaller than ``noise_area_frac``·A are sensor noise and ignored.
* A blob is matched to the dots whose base disc it overlaps by at least ``match_frac``·A pixels.
* **merged** — a blob matched to two or more dots (each of them counts).
* **spurious** — a blob of at least ``spurious_area_frac``·A matched to no dot, or matched only to
  fully visible dots of *another* line than the one being read (a neighbouring line entering the
  window corrupts the reading of this one).
* For every fully visible dot of the target line that is not merged, with ``f`` the area of its blob
  divided by A: **missing** if there is no blob or ``f < missing_frac``; **incomplete** if
  ``f < incomplete_frac``; **deformed** if ``f > oversize_frac``, or its blob's principal-axis
  ratio exceeds ``max_aspect``, or its centroid is further than ``max_offset_frac``·r from the
  dot centre.
* **Edge-cut dots are judged differently**: the window edge, not the contact, decides how much of
  them is seen, so they are never missing, incomplete or deformed; their blobs are not spurious;
  they can still be merged. Instead, coverage is checked against the *ideal* window of the
  location: a target-line dot that the ideal window shows fully (with ``required_margin_mm`` to
  spare) must be fully visible now — if it is edge-cut it is **incomplete**, if it is outside the
  window it is **missing**. That is how a lateral offset (cells cut at the window edge) becomes a
  defect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from common.blobs import blobs
from plates.layout import Plate
from twin.kinematics import invert

DEFECTS = ("missing", "incomplete", "merged", "deformed", "spurious")


@dataclass
class InspectorConfig:
    """Thresholds of the inspector (fractions of the nominal dot area A unless named otherwise)."""

    threshold: int = 156
    noise_area_frac: float = 0.04
    match_frac: float = 0.10
    missing_frac: float = 0.15
    incomplete_frac: float = 0.40
    oversize_frac: float = 1.60
    max_aspect: float = 1.45
    max_offset_frac: float = 0.45
    spurious_area_frac: float = 0.25
    edge_margin_mm: float = 0.1
    required_margin_mm: float = 0.5

    def __post_init__(self) -> None:
        if not 0 < self.threshold < 255:
            raise ValueError(f"inspector.threshold={self.threshold}: allowed 1..254")
        fr = ("noise_area_frac", "match_frac", "missing_frac", "incomplete_frac", "spurious_area_frac")
        for name in fr:
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"inspector.{name}={getattr(self, name)}: allowed 0..1")
        if not self.missing_frac <= self.incomplete_frac <= 1 < self.oversize_frac:
            raise ValueError(
                f"inspector: need missing_frac ({self.missing_frac}) <= incomplete_frac ({self.incomplete_frac})"
                f" <= 1 < oversize_frac ({self.oversize_frac})"
            )
        if self.max_aspect < 1 or self.max_offset_frac <= 0 or self.edge_margin_mm < 0 or self.required_margin_mm < 0:
            raise ValueError("inspector: max_aspect >= 1, max_offset_frac > 0, margins >= 0 are required")


@dataclass(frozen=True)
class DotVerdict:
    """One ground-truth dot as the inspector saw it.

    Attributes:
        line, cell, dot: which dot (indices into ``plate.lines``; dot 1–6).
        u, v: its centre in image pixels.
        visibility: 'full', 'edge' or 'outside'.
        status: 'ok', one of :data:`DEFECTS`, or 'not_judged' (edge-cut or other-line dots).
        area_frac: area of its blob / nominal dot area (0 if none).
    """

    line: int
    cell: int
    dot: int
    u: float
    v: float
    visibility: str
    status: str
    area_frac: float


@dataclass(frozen=True)
class Inspection:
    """The inspector's verdict on one image."""

    counts: dict[str, int]
    dots: tuple[DotVerdict, ...]
    spurious_blobs: tuple[tuple[float, float, int], ...] = field(default_factory=tuple)  # (u, v, area px)

    @property
    def acceptable(self) -> bool:
        """True iff no defect of any kind."""
        return not any(self.counts.values())

    @property
    def summary(self) -> str:
        """'ok' or e.g. 'missing×2 merged×3'."""
        parts = [f"{k}×{n}" for k, n in self.counts.items() if n]
        return " ".join(parts) if parts else "ok"


def _visibility(u: np.ndarray, v: np.ndarray, rx: float, ry: float, W: int, H: int) -> np.ndarray:
    full = (u - rx >= -0.5) & (u + rx <= W - 0.5) & (v - ry >= -0.5) & (v + ry <= H - 0.5)
    touch = (u + rx >= -0.5) & (u - rx <= W - 0.5) & (v + ry >= -0.5) & (v - ry <= H - 0.5)
    return np.where(full, 0, np.where(touch, 1, 2))  # 0 full, 1 edge, 2 outside


class Inspector:
    """Applies :class:`InspectorConfig` to images of a given sensor geometry."""

    def __init__(self, cfg: InspectorConfig | None = None, width_px: int = 700, height_px: int = 400,
                 width_mm: float = 24.5, height_mm: float = 15.0):
        self.cfg = cfg or InspectorConfig()
        self.W, self.H = width_px, height_px
        self.px, self.py = width_mm / width_px, height_mm / height_px

    def _project(self, xy_P: np.ndarray, T_PS: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Plate points (on the base plane z_P = 0) → image pixel coordinates (u, v)."""
        T_SP = invert(T_PS)
        pts = np.column_stack([xy_P, np.zeros(len(xy_P)), np.ones(len(xy_P))]) @ T_SP.T
        u = pts[:, 0] / self.px + (self.W - 1) / 2
        v = pts[:, 1] / self.py + (self.H - 1) / 2
        return u, v

    def inspect(self, image: np.ndarray, plate: Plate, T_PS: np.ndarray, target_line: int,
                ideal_T_PS: np.ndarray | None = None) -> Inspection:
        """Judge one image.

        Args:
            image: ``(H, W)`` uint8, the paper's contrast-mapped image.
            plate: ground truth.
            T_PS: true pose of the sensor in the plate frame when the image was taken (mm).
            target_line: index of the line being read.
            ideal_T_PS: the location's ideal pose; enables the coverage check (see module doc).
        """
        cfg, W, H = self.cfg, self.W, self.H
        if image.shape != (H, W) or image.dtype != np.uint8:
            raise ValueError(f"image: expected uint8 of shape {(H, W)}, got {image.dtype} {image.shape}")
        g = plate.geometry
        r = g.dot_radius_mm
        rx, ry = r / self.px, r / self.py
        ex, ey = (r + cfg.edge_margin_mm) / self.px, (r + cfg.edge_margin_mm) / self.py
        nominal = math.pi * rx * ry

        table = plate.dot_table()  # (line, cell, dot, x, y, raised)
        dots = table[table[:, 5] > 0]
        u, v = self._project(dots[:, 3:5], T_PS)
        vis = _visibility(u, v, ex, ey, W, H)
        near = vis < 2
        dots, u, v, vis = dots[near], u[near], v[near], vis[near]
        target = dots[:, 0] == target_line

        # blobs
        binary = (image > cfg.threshold).astype(np.uint8)
        _n_lab, labels, stats, cents = blobs(binary)
        keep = stats[:, cv2.CC_STAT_AREA] >= cfg.noise_area_frac * nominal
        keep[0] = False
        # dot ownership map: pixel → 1 + index of the dot whose base disc covers it
        owner = np.zeros((H, W), np.int32)
        for i, (uu, vv) in enumerate(zip(u, v, strict=True)):
            cv2.ellipse(owner, (round(uu * 16), round(vv * 16)), (round(rx * 16), round(ry * 16)),
                        0, 0, 360, i + 1, -1, lineType=cv2.LINE_8, shift=4)
        both = (labels > 0) & (owner > 0)
        pair = labels[both].astype(np.int64) * (len(u) + 1) + owner[both]
        keys, overlap = np.unique(pair, return_counts=True)
        blob_dots: dict[int, list[int]] = {}
        for key, cnt in zip(keys, overlap, strict=True):
            b, d = divmod(int(key), len(u) + 1)
            if keep[b] and cnt >= cfg.match_frac * nominal:
                blob_dots.setdefault(b, []).append(d - 1)

        status = np.array(["ok" if vis[i] == 0 and target[i] else "not_judged" for i in range(len(u))], dtype=object)
        area_frac = np.zeros(len(u))
        counts = dict.fromkeys(DEFECTS, 0)
        spurious = []
        dot_blob: dict[int, int] = {}
        for b in np.flatnonzero(keep):
            matched = blob_dots.get(int(b), [])
            area = int(stats[b, cv2.CC_STAT_AREA])
            if len(matched) >= 2:
                for d in matched:
                    status[d] = "merged"
                    area_frac[d] = area / nominal
                counts["merged"] += len(matched)
                continue
            other_full = [d for d in matched if not target[d] and vis[d] == 0]
            if (not matched or other_full) and area >= cfg.spurious_area_frac * nominal:
                counts["spurious"] += 1
                spurious.append((float(cents[b, 0]), float(cents[b, 1]), area))
                for d in other_full:
                    status[d] = "spurious"
                continue
            for d in matched:
                dot_blob[d] = int(b)
                area_frac[d] = area / nominal

        for d in np.flatnonzero((vis == 0) & target):
            if status[d] != "ok":
                continue
            b = dot_blob.get(int(d))
            f = area_frac[d]
            if b is None or f < cfg.missing_frac:
                status[d] = "missing"
            elif f < cfg.incomplete_frac:
                status[d] = "incomplete"
            elif f > cfg.oversize_frac or self._misshapen(labels, stats, cents, b, u[d], v[d], rx, ry):
                status[d] = "deformed"
            if status[d] != "ok":
                counts[status[d]] += 1

        if ideal_T_PS is not None:  # coverage: what the ideal window shows fully must be fully seen
            iu, iv = self._project(dots[:, 3:5], ideal_T_PS)
            mx, my = (r + cfg.required_margin_mm) / self.px, (r + cfg.required_margin_mm) / self.py
            required = (_visibility(iu, iv, mx, my, W, H) == 0) & target
            for d in np.flatnonzero(required & (vis > 0)):
                status[d] = "incomplete" if vis[d] == 1 else "missing"
                counts[status[d]] += 1
            # required dots outside the projection window were dropped above: count them as missing
            all_u, all_v = self._project(table[table[:, 5] > 0][:, 3:5], ideal_T_PS)
            raised = table[table[:, 5] > 0]
            req_all = (_visibility(all_u, all_v, mx, my, W, H) == 0) & (raised[:, 0] == target_line)
            au, av = self._project(raised[:, 3:5], T_PS)
            gone = req_all & (_visibility(au, av, ex, ey, W, H) == 2)
            counts["missing"] += int(gone.sum())

        verdicts = tuple(
            DotVerdict(int(dots[i, 0]), int(dots[i, 1]), int(dots[i, 2]), float(u[i]), float(v[i]),
                       ("full", "edge", "outside")[int(vis[i])], str(status[i]), float(area_frac[i]))
            for i in range(len(u))
        )
        return Inspection(counts=counts, dots=verdicts, spurious_blobs=tuple(spurious))

    def _misshapen(self, labels, stats, cents, b, u0, v0, rx, ry) -> bool:
        x, y, w, h = (int(stats[b, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                  cv2.CC_STAT_HEIGHT))
        mask = (labels[y : y + h, x : x + w] == b).astype(np.uint8)
        m = cv2.moments(mask, binaryImage=True)
        if m["m00"] <= 0:
            return True
        # second moments in mm² so that non-square pixels do not count as elongation
        mu20, mu02, mu11 = m["mu20"] * self.px**2, m["mu02"] * self.py**2, m["mu11"] * self.px * self.py
        common = math.sqrt(max((mu20 - mu02) ** 2 + 4 * mu11**2, 0.0))
        l1, l2 = (mu20 + mu02 + common) / 2, (mu20 + mu02 - common) / 2
        aspect = math.sqrt(l1 / l2) if l2 > 1e-12 else float("inf")
        off = math.hypot((cents[b, 0] - u0) * self.px, (cents[b, 1] - v0) * self.py)
        r_mm = rx * self.px
        return aspect > self.cfg.max_aspect or off > self.cfg.max_offset_frac * r_mm
