"""What the image shows where the dots should be: measured responses at the registered expected grid.

The quality head's job is the inspector's question — is every dot of the line imaged whole, apart, and
nowhere else? — asked of the image alone. A randomly initialised CNN trained for six epochs on a CPU at
224 × 128 ranks that poorly (ROC AUC ≈ 0.89, ``docs/results.md``). The reader knows more than the
image: the location it asked for, so where each dot *position* of the line would lie at the ideal pose
(:func:`learn.grid.dot_positions`, raised or not: not the text), and from
:func:`learn.model.register_grid` how far the image's dots lie from there. With both, the tactile image
can be *measured* where each dot would be, without parameters, at the sensor's own 700 × 400 (the
network's input is reduced for the CPU's sake; a measurement costs ≈ 2 ms at full size):

1. the image binarised at the paper's threshold (156 of 255), its 8-connected blobs; those below 4 % of
   a dot's area are noise;
2. each dot position's base disc, moved by the registration's shift; a disc is *whole* when all of it
   lies in the image, *cut* when the image's edge crosses it;
3. a blob *belongs* to a disc it overlaps by a tenth of a dot's area or more.

The responses (:data:`DOT_FEATURES` numbers per image, in this order):

* ``area`` (9): the whole discs by the area of their blob(s) in dot areas — counts in the bins
  [0.04, 0.15), [0.15, 0.3), [0.3, 0.4), [0.4, 0.5), [0.5, 0.7), [0.7, 1.3), [1.3, 1.6), [1.6, 2.5), ≥ 2.5
  (a disc without a blob is in none: the position may simply not be raised);
* ``fill`` (7): the whole discs by the share of their own pixels that are bright — counts in
  [0, 0.05), [0.05, 0.15), [0.15, 0.3), [0.3, 0.45), [0.45, 0.6), [0.6, 0.8), [0.8, 1];
* ``blobs`` (3): blobs belonging to two or more discs; blobs of a quarter of a dot's area or more
  belonging to none; blobs belonging to one whole disc whose centroid is further than 0.45 of a radius
  from its centre;
* ``shares`` (2): the bright share of the image outside every disc (grown by a fifth of a radius), and
  of the whole image;
* ``discs`` (2): whole discs, cut discs.

What is not given: which dots are raised (the text), the true pose, the inspector's thresholds on these
numbers, its coverage rule — the quality head learns how they weigh from the expert's verdicts. Each
image is measured alone (a batch gives what its images give one by one), and the numbers do not change
when the image and its grid are mirrored together (the training's flips keep them).

**The pose responses** (:data:`POSE_FEATURES` numbers, ``pose=True``; for the correction head). A tilt
presses one side of the window deeper than the other, so the dots' contact patches grow and brighten
across it (``docs/twin.md``); a depth error grows or shrinks them all. A CNN's global average pool sums
over the dots, so the text's dot count and the contact's size mix in it; these numbers are per contact
dot instead. Over the discs of the dot positions (moved by the registration, grown by
:data:`POSE_GROWN` so that a patch off its centre stays in its disc), the whole discs with a bright
share above 0.05 are the *contacts*; with p the disc centres in mm from the window's centre (u along
x_S, v along y_S):

* ``contacts`` (2): the contacts, the whole discs;
* ``fill plane`` (3): the contacts' bright shares: their mean, and its slope along u and v (mm⁻¹;
  a weighted least-squares plane, :func:`_plane`);
* ``grey plane`` (3): the same of their discs' mean grey level (of 255: the patch's brightness and size);
* ``offset`` (2): the contacts' bright pixels' mean offset from their disc centres along u and v, in radii.

Mirroring the image (and its grid) along u negates what runs along u (the slopes along u, the offset
along u), along v what runs along v: :data:`POSE_PARITY`, which the training's flips apply.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from common.blobs import blobs
from learn.grid import dot_positions
from plates.layout import Plate
from plates.window import DEFAULT_REGION_MM
from twin.sensor import IMAGE_H, IMAGE_W

THRESHOLD = 156  # the paper's binarisation of the contrast-mapped image (twin.inspector.InspectorConfig)
AREA_BINS = (0.04, 0.15, 0.3, 0.4, 0.5, 0.7, 1.3, 1.6, 2.5, np.inf)
FILL_BINS = (0.0, 0.05, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0 + 1e-9)
NOISE, MATCH, SPURIOUS, OFFSET, GROWN = 0.04, 0.10, 0.25, 0.45, 1.2  # of a dot's area (OFFSET, GROWN: radius)
DOT_FEATURES = len(AREA_BINS) - 1 + len(FILL_BINS) - 1 + 3 + 2 + 2
POSE_FEATURES = 10
POSE_GROWN, POSE_CONTACT, POSE_RIDGE = 1.3, 0.05, 0.1  # disc radius grown by; a contact's share; mm² (_plane)
# the pose responses' signs when the image is mirrored along u (hflip) or v (vflip), in their order
POSE_PARITY = {"hflip": np.array([1, 1, 1, -1, 1, 1, -1, 1, -1, 1], np.float32),
               "vflip": np.array([1, 1, 1, 1, -1, 1, 1, -1, 1, -1], np.float32)}


def _discs(shape: tuple[int, int], u: np.ndarray, v: np.ndarray, ru: float, rv: float, grow: float = 1.0) -> np.ndarray:
    """``(h, w)`` int32: 1 + the index of the disc covering each pixel (0: none), drawn to 1/16 px."""
    out = np.zeros(shape, np.int32)
    axes = (max(1, round(ru * grow * 16)), max(1, round(rv * grow * 16)))
    for i, (uu, vv) in enumerate(zip(u, v, strict=True)):
        cv2.ellipse(out, (round(uu * 16), round(vv * 16)), axes, 0, 0, 360, i + 1, -1, lineType=cv2.LINE_8, shift=4)
    return out


def measure(bright: np.ndarray, u: np.ndarray, v: np.ndarray, ru: float, rv: float) -> np.ndarray:
    """``(DOT_FEATURES,)`` float32: the responses of one binarised image at discs centred on ``(u, v)`` px.

    ``bright``: ``(h, w)`` bool, the image above the threshold; ``u, v``: the disc centres already moved by
    the registration's shift; ``ru, rv``: the dot's base radius in pixels along u and v (module doc).
    """
    out = np.zeros(DOT_FEATURES, np.float32)
    h, w = bright.shape
    u, v = np.asarray(u, np.float64), np.asarray(v, np.float64)
    whole = (u - ru >= -0.5) & (u + ru <= w - 0.5) & (v - rv >= -0.5) & (v + rv <= h - 0.5)
    touch = (u + ru >= -0.5) & (u - ru <= w - 0.5) & (v + rv >= -0.5) & (v - rv <= h - 0.5)
    u, v, whole = u[touch], v[touch], whole[touch]
    n = len(u)
    nominal = math.pi * ru * rv
    bright = bright.astype(np.uint8)
    owner = _discs((h, w), u, v, ru, rv)
    n_blob, labels, stats, cents = blobs(bright)
    barea = stats[:, cv2.CC_STAT_AREA].astype(np.float64)
    kept = barea >= NOISE * nominal
    kept[0] = False
    both = (labels > 0) & (owner > 0)
    overlap = np.bincount(labels[both].astype(np.int64) * (n + 1) + owner[both], minlength=n_blob * (n + 1))
    b_of, d_of = np.divmod(np.flatnonzero(overlap >= MATCH * nominal), n + 1)
    keep = kept[b_of]
    b_of, d_of = b_of[keep], d_of[keep] - 1
    per_blob = np.bincount(b_of, minlength=n_blob)
    disc_area = np.bincount(d_of, weights=barea[b_of], minlength=n) / nominal
    has_blob = np.bincount(d_of, minlength=n) > 0
    flat_owner = owner.ravel()
    pixels = np.bincount(flat_owner, minlength=n + 1)[1:]
    lit = np.bincount(flat_owner[bright.ravel() > 0], minlength=n + 1)[1:]  # counts: a weighted bincount's sums
    fill = np.divide(lit, pixels, out=np.zeros(n), where=pixels > 0)

    k = 0
    out[k: k + len(AREA_BINS) - 1] = np.histogram(disc_area[whole & has_blob], AREA_BINS)[0]
    k += len(AREA_BINS) - 1
    out[k: k + len(FILL_BINS) - 1] = np.histogram(np.clip(fill[whole], 0, 1), FILL_BINS)[0]
    k += len(FILL_BINS) - 1
    blob_ids = np.flatnonzero(kept)
    out[k] = int((per_blob[blob_ids] >= 2).sum())
    out[k + 1] = int(((per_blob[blob_ids] == 0) & (barea[blob_ids] >= SPURIOUS * nominal)).sum())
    single = (per_blob[b_of] == 1) & whole[d_of]  # a cut disc's blob is off its centre by the cut
    if single.any():
        bs, ds = b_of[single], d_of[single]
        off = np.hypot((cents[bs, 0] - u[ds]) / ru, (cents[bs, 1] - v[ds]) / rv)  # in radii
        out[k + 2] = int((off > OFFSET).sum())
    k += 3
    outside = _discs((h, w), u, v, ru, rv, GROWN) == 0
    out[k] = float(bright[outside].mean()) if outside.any() else 0.0
    out[k + 1] = float(bright.mean())
    out[k + 2], out[k + 3] = int(whole.sum()), int((~whole).sum())
    return out


def _plane(p: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``(mean, slope along u, slope along v)`` of ``y`` at points ``p`` (n, 2) mm, weights ``w``.

    The weighted mean, and the least-squares slopes about the weighted centroid with :data:`POSE_RIDGE` mm²
    added to the points' spread, so that contacts on one row (or one column) give no slope across it
    rather than an arbitrary one; zeros without any weight.
    """
    total = w.sum()
    if total <= 0:
        return np.zeros(3)
    mean = (w * y).sum() / total
    d = p - (w[:, None] * p).sum(0) / total
    spread = (w[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0) / total + POSE_RIDGE * np.eye(2)
    slope = np.linalg.solve(spread, (w[:, None] * d * (y - mean)[:, None]).sum(0) / total)
    return np.array([mean, slope[0], slope[1]])


def pose_measure(image: np.ndarray, u: np.ndarray, v: np.ndarray, ru: float, rv: float,
                 mm_per_px: tuple[float, float]) -> np.ndarray:
    """``(POSE_FEATURES,)`` float32: the pose responses of one uint8 image at discs centred on ``(u, v)`` px.

    ``u, v``: the disc centres already moved by the registration's shift; ``ru, rv``: the dot's base radius
    in pixels; ``mm_per_px``: the pixel pitch along u and v (module doc).
    """
    h, w = image.shape
    u, v = np.asarray(u, np.float64), np.asarray(v, np.float64)
    gu, gv = ru * POSE_GROWN, rv * POSE_GROWN
    whole = (u - gu >= -0.5) & (u + gu <= w - 0.5) & (v - gv >= -0.5) & (v + gv <= h - 0.5)
    u, v = u[whole], v[whole]
    n = len(u)
    out = np.zeros(POSE_FEATURES, np.float32)
    out[1] = n
    if not n:
        return out
    owner = _discs((h, w), u, v, ru, rv, POSE_GROWN).ravel()
    inside = owner > 0
    owner = owner[inside] - 1
    grey = image.ravel()[inside].astype(np.float64)
    lit = (grey > THRESHOLD).astype(np.float64)
    flat = np.flatnonzero(inside)
    pu, pv = (flat % w).astype(np.float64), (flat // w).astype(np.float64)
    pixels = np.bincount(owner, minlength=n)
    bright = np.bincount(owner, weights=lit, minlength=n)
    fill = bright / np.maximum(pixels, 1)
    contact = (fill > POSE_CONTACT).astype(np.float64)
    out[0] = contact.sum()
    mean_grey = np.bincount(owner, weights=grey, minlength=n) / np.maximum(pixels, 1) / 255.0
    at = np.c_[(u - (w - 1) / 2) * mm_per_px[0], (v - (h - 1) / 2) * mm_per_px[1]]
    out[2:5] = _plane(at, fill, contact)
    out[5:8] = _plane(at, mean_grey, contact)
    if contact.sum():
        off_u = (np.bincount(owner, weights=lit * pu, minlength=n) / np.maximum(bright, 1) - u) / ru
        off_v = (np.bincount(owner, weights=lit * pv, minlength=n) / np.maximum(bright, 1) - v) / rv
        out[8] = (contact * off_u).sum() / contact.sum()
        out[9] = (contact * off_v).sum() / contact.sum()
    return out


def dot_responses(image: np.ndarray, plate: Plate, line: int, x_mm: float, shift_px: tuple[float, float],
                  input_size: tuple[int, int], window_mm: tuple[float, float] = DEFAULT_REGION_MM,
                  quality: bool = True, pose: bool = False) -> np.ndarray:
    """One 700 × 400 uint8 tactile image measured at its location's dot positions.

    Returns the dot responses (:data:`DOT_FEATURES`, with ``quality``) followed by the pose responses
    (:data:`POSE_FEATURES`, with ``pose``). ``shift_px``: the registration's (dx, dy) in pixels of the
    network's input (``input_size``), scaled here to the full image; the location is the plate, the line
    and the window's centre ``x_mm`` on it.
    """
    if image.shape != (IMAGE_H, IMAGE_W) or image.dtype != np.uint8:
        raise ValueError(f"image: expected uint8 of shape {(IMAGE_H, IMAGE_W)}, got {image.dtype} {image.shape}")
    u, v, ru, rv = dot_positions(plate, line, x_mm, (IMAGE_W, IMAGE_H), window_mm)
    dx, dy = (float(d) * full / inp for d, full, inp in zip(shift_px[:2], (IMAGE_W, IMAGE_H), input_size,
                                                               strict=True))
    parts = [measure(image > THRESHOLD, u + dx, v + dy, ru, rv)] if quality else []
    if pose:
        pitch = (float(window_mm[0]) / IMAGE_W, float(window_mm[1]) / IMAGE_H)
        parts.append(pose_measure(image, u + dx, v + dy, ru, rv, pitch))
    return np.concatenate(parts) if parts else np.zeros(0, np.float32)


def responses_size(quality: bool, pose: bool) -> int:
    """How many numbers :func:`dot_responses` gives with these parts."""
    return DOT_FEATURES * bool(quality) + POSE_FEATURES * bool(pose)


def responses_parity(quality: bool, pose: bool, kind: str) -> np.ndarray:
    """``(responses_size,)``: each response's sign when the image is mirrored (``kind``: hflip or vflip)."""
    return np.concatenate([np.ones(DOT_FEATURES * bool(quality), np.float32)]
                          + ([POSE_PARITY[kind]] if pose else []))
