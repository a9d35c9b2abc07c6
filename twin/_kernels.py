"""Compiled per-pixel kernels of the tactile sensor model (numba, one thread, no fastmath).

Each kernel fuses the element-wise steps of one stage of :mod:`twin.sensor` into a single pass over
the 700 × 400 frame, so that a frame costs a handful of passes instead of some thirty OpenCV/numpy
calls. The mathematics is the one documented in :mod:`twin.sensor`; the stencils are OpenCV's
(3 × 3 Sobel, ``BORDER_REFLECT_101``), images are rounded to nearest and saturated to 0..255 like
``cv2.convertScaleAbs``. Compiled code is cached on disk (``cache=True``), so only the first process
on a machine pays the compilation (seconds).

Penetration is sparse (a few per cent of the pixels touch a dot), so :func:`penetration` skips
16 × 16 super-tiles, then 8 × 8 tiles, that provably cannot touch the plate: the highest elevation
under the footprint, read from the height map's block maxima, plus the deepest gel-plane point of
the tile is ≤ 0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from plates.heightmap import BLOCK_PX as BLOCK
from plates.heightmap import block_max  # noqa: F401  (the block maxima penetration() expects)

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}
TILE = 8


@njit(**_JIT)
def _sample(elev, x, y):  # pragma: no cover - compiled
    """Bilinear sample of ``elev`` at column ``x``, row ``y``; zero beyond the border."""
    hh, hw = elev.shape
    if x >= 0.0 and y >= 0.0 and x < hw - 1 and y < hh - 1:  # inside: truncation is floor
        j0 = int(x)
        i0 = int(y)
        fx = x - j0
        fy = y - i0
        return ((elev[i0, j0] * (1.0 - fx) + elev[i0, j0 + 1] * fx) * (1.0 - fy)
                + (elev[i0 + 1, j0] * (1.0 - fx) + elev[i0 + 1, j0 + 1] * fx) * fy)
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    i0 = int(y0)
    j0 = int(x0)
    if i0 < -1 or i0 >= hh or j0 < -1 or j0 >= hw:
        return 0.0
    e00 = elev[i0, j0] if (i0 >= 0 and j0 >= 0) else 0.0
    e01 = elev[i0, j0 + 1] if (i0 >= 0 and j0 + 1 < hw) else 0.0
    e10 = elev[i0 + 1, j0] if (i0 + 1 < hh and j0 >= 0) else 0.0
    e11 = elev[i0 + 1, j0 + 1] if (i0 + 1 < hh and j0 + 1 < hw) else 0.0
    return (e00 * (1.0 - fx) + e01 * fx) * (1.0 - fy) + (e10 * (1.0 - fx) + e11 * fx) * fy


@njit(**_JIT)
def penetration(elev, bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, out, coarse):  # pragma: no cover - compiled
    """Rigid penetration ``δ = max(0, z_P + e)`` of the undeformed gel plane; returns ``Σ δ`` (mm).

    Pixel (u, v) samples the height map ``elev`` bilinearly at column ``a00·u + a01·v + b0`` and row
    ``a10·u + a11·v + b1`` (zero outside, like ``cv2.warpAffine`` with a constant border); the gel
    plane's depth is ``p0 + pu·u + pv·v``. ``bmax``: :func:`block_max` of ``elev``; ``out`` must
    arrive filled with zeros (only tiles that can touch the plate are written). ``coarse`` (zeroed,
    shape ``(H // f, W // f)`` for an integer factor f dividing H and W, or (0, 0) for none)
    receives the mean of δ over f × f blocks: ``cv2.resize(δ, INTER_AREA)``, at no extra pass.
    """
    H, W = out.shape
    f = H // coarse.shape[0] if coarse.shape[0] > 0 else 0
    total = 0.0
    S = 2 * TILE  # super-tiles first: most of a frame is far from any dot
    for sv in range(0, H, S):
        sv1 = min(sv + S, H)
        for su in range(0, W, S):
            su1 = min(su + S, W)
            if _reach(bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, su, sv, su1, sv1)[0] <= 0.0:
                continue
            for tv in range(sv, sv1, TILE):
                v1 = min(tv + TILE, H)
                for tu in range(su, su1, TILE):
                    u1 = min(tu + TILE, W)
                    total += _tile(elev, bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, out, coarse, f,
                                   tu, tv, u1, v1)
    if f:
        coarse /= f * f
    return total


@njit(**_JIT)
def _reach(bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, tu, tv, u1, v1):  # pragma: no cover - compiled
    """Bound on δ over the pixels [tu, u1) × [tv, v1); ≤ 0 means none of them can touch the plate.

    The bound: the highest elevation under their footprint (± 1 px: the bilinear neighbours) plus the
    deepest gel-plane point. Returns ``(bound, emax, xmin, xmax, ymin, ymax)`` (footprint in height-map pixels).
    """
    nbh, nbw = bmax.shape
    # footprint of the corners in the height map (the map is affine), and the deepest gel-plane point
    xmin = xmax = a00 * tu + a01 * tv + b0
    ymin = ymax = a10 * tu + a11 * tv + b1
    pmax = p0 + pu * tu + pv * tv
    for cu, cv in ((u1 - 1, tv), (tu, v1 - 1), (u1 - 1, v1 - 1)):
        x = a00 * cu + a01 * cv + b0
        y = a10 * cu + a11 * cv + b1
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
        pmax = max(pmax, p0 + pu * cu + pv * cv)
    j0 = max(math.floor((xmin - 1.0) / BLOCK), 0)
    j1 = min(math.floor((xmax + 1.0) / BLOCK), nbw - 1)
    i0 = max(math.floor((ymin - 1.0) / BLOCK), 0)
    i1 = min(math.floor((ymax + 1.0) / BLOCK), nbh - 1)
    emax = 0.0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            emax = max(emax, bmax[i, j])
    return pmax + emax, emax, xmin, xmax, ymin, ymax


@njit(**_JIT)
def _tile(elev, bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, out, coarse, f, tu, tv, u1, v1):  # pragma: no cover
    """One tile of :func:`penetration`; returns its Σ δ (0 for a tile that cannot touch: left as it was)."""
    hh, hw = elev.shape
    total = 0.0
    reach, emax, xmin, xmax, ymin, ymax = _reach(bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, tu, tv, u1, v1)
    if reach <= 0.0:  # ``out`` arrives zeroed
        return total
    inside = xmin >= 0.0 and ymin >= 0.0 and xmax < hw - 1 and ymax < hh - 1
    for v in range(tv, v1):
        cx = a01 * v + b0
        cy = a11 * v + b1
        pl = p0 + pv * v
        o = out[v]
        if emax == 0.0:  # flat base under the whole tile: the gel meets it along its plane
            for u in range(tu, u1):
                o[u] = max(pl + pu * u, 0.0)
        elif inside:  # the whole footprint is inside the height map: no border tests
            for u in range(tu, u1):
                x = cx + a00 * u
                y = cy + a10 * u
                j = int(x)
                i = int(y)
                fx = x - j
                fy = y - i
                e = ((elev[i, j] * (1.0 - fx) + elev[i, j + 1] * fx) * (1.0 - fy)
                     + (elev[i + 1, j] * (1.0 - fx) + elev[i + 1, j + 1] * fx) * fy)
                o[u] = max(pl + pu * u + e, 0.0)
        else:
            for u in range(tu, u1):
                o[u] = max(pl + pu * u + _sample(elev, cx + a00 * u, cy + a10 * u), 0.0)
        if f == 4 and u1 - tu == 8:  # the common case, unrolled (the same sums in the same order)
            c0s = 0.0 + o[tu] + o[tu + 1] + o[tu + 2] + o[tu + 3]
            c1s = 0.0 + o[tu + 4] + o[tu + 5] + o[tu + 6] + o[tu + 7]
            coarse[v // 4, tu // 4] += c0s
            coarse[v // 4, tu // 4 + 1] += c1s
            total += c0s + c1s
            continue
        rs = 0.0
        for c0 in range(tu, u1, max(f, 1)):
            cs = 0.0
            for u in range(c0, min(c0 + max(f, 1), u1)):
                cs += o[u]
            rs += cs
            if f:
                coarse[v // f, c0 // f] += cs
        total += rs
    return total


@njit(**_JIT)
def _reflect(i, n):  # pragma: no cover - compiled
    """OpenCV's BORDER_REFLECT_101 index for a 3 × 3 stencil."""
    if i < 0:
        return 1
    if i >= n:
        return n - 2
    return i


@njit(**_JIT)
def shear(w, sx, sy, out):  # pragma: no cover - compiled
    """``out = max(0, w − w·(sx·∂w/∂u + sy·∂w/∂v))``: the first-order tangential drag of a tilted press.

    ``sx``, ``sy`` already include the Sobel normalisation (1 / (8·pixel pitch)) and the shear gain;
    ``∂/∂u``, ``∂/∂v`` are unscaled 3 × 3 Sobel derivatives.
    """
    H, W = w.shape
    fsx, fsy = np.float32(sx), np.float32(sy)
    two, zero = np.float32(2.0), np.float32(0.0)
    for v in range(H):
        r0, r1, r2, o = w[_reflect(v - 1, H)], w[v], w[_reflect(v + 1, H)], out[v]
        for u in range(1, W - 1):
            gx = (r0[u + 1] - r0[u - 1]) + two * (r1[u + 1] - r1[u - 1]) + (r2[u + 1] - r2[u - 1])
            gy = (r2[u - 1] - r0[u - 1]) + two * (r2[u] - r0[u]) + (r2[u + 1] - r0[u + 1])
            c = r1[u]
            o[u] = max(c - c * (fsx * gx + fsy * gy), zero)
        for u, nb in ((0, 1), (W - 1, W - 2)):  # reflected columns: u ± 1 → the same neighbour, ∂/∂u = 0
            gy = two * (r2[nb] - r0[nb]) + two * (r2[u] - r0[u])
            c = r1[u]
            o[u] = max(c - c * (fsy * gy), zero)


@njit(**_JIT)
def luminance(w, kx, ky, lx, ly, lz, gain, base, noise, oy, ox, raw, diff, hist):  # pragma: no cover
    """Raw luminance image and its difference to the reference frame.

    ``I = (lx·∂w/∂x + ly·∂w/∂y + lz) / |(∂w/∂x, ∂w/∂y, 1)| + gain·w + base + noise`` with
    ``∂w/∂x = kx·Sobel_u``, ``∂w/∂y = ky·Sobel_v`` and ``base`` the background minus ``lz``;
    ``raw = u8(I)``, ``diff = u8(raw − reference)``, ``u8``: to nearest, saturated to 0..255;
    ``hist``: the 256-bin histogram of ``diff``. Per row, one loop computes I (branch-free, so it
    vectorises), one quantises it and one counts.
    """
    H, W = w.shape
    fkx, fky, flx, fly, flz, fg = (np.float32(kx), np.float32(ky), np.float32(lx), np.float32(ly),
                                   np.float32(lz), np.float32(gain))
    one, two, half, zero, top = np.float32(1.0), np.float32(2.0), np.float32(0.5), np.float32(0.0), np.float32(255.0)
    row = np.empty(W, np.float32)
    h = np.zeros((4, 256), np.int32)  # int32: twice as fast as int64 here; a frame has < 2³¹ pixels
    for v in range(H):
        r0, r1, r2 = w[_reflect(v - 1, H)], w[v], w[_reflect(v + 1, H)]
        for u in range(1, W - 1):
            gx = fkx * ((r0[u + 1] - r0[u - 1]) + two * (r1[u + 1] - r1[u - 1]) + (r2[u + 1] - r2[u - 1]))
            gy = fky * ((r2[u - 1] - r0[u - 1]) + two * (r2[u] - r0[u]) + (r2[u + 1] - r0[u + 1]))
            row[u] = (gx * flx + gy * fly + flz) / np.sqrt(gx * gx + gy * gy + one) + fg * r1[u]
        for u, nb in ((0, 1), (W - 1, W - 2)):  # reflected columns: ∂/∂u = 0
            gy = fky * (two * (r2[nb] - r0[nb]) + two * (r2[u] - r0[u]))
            row[u] = (gy * fly + flz) / np.sqrt(gy * gy + one) + fg * r1[u]
        b, n, ro, do = base[v], noise[oy + v, ox:ox + W], raw[v], diff[v]
        for u in range(W):
            q = np.int32(min(max(row[u] + b[u] + n[u] + half, zero), top))  # clip; truncation rounds to nearest
            ro[u] = q
            do[u] = np.int32(min(max(np.float32(q) - (b[u] + flz) + half, zero), top))
        for u in range(0, W - 3, 4):  # interleaved counters break the store-to-load chains
            h[0, do[u]] += 1
            h[1, do[u + 1]] += 1
            h[2, do[u + 2]] += 1
            h[3, do[u + 3]] += 1
        for u in range(W - W % 4, W):
            h[0, do[u]] += 1
    for k in range(256):
        hist[k] = h[0, k] + h[1, k] + h[2, k] + h[3, k]


@njit(**_JIT)
def spread_max(delta, small, out):  # pragma: no cover - compiled
    """``out = max(δ, up₄(small))``: ``small`` upsampled 4× bilinearly as ``cv2.resize(INTER_LINEAR)`` does.

    Output pixel u samples ``(u + ½)/4 − ½`` of ``small``, i.e. for u = 4j + k the weights
    (⅜, ⅝), (⅛, ⅞) on columns (j − 1, j) for k = 0, 1 and (⅞, ⅛), (⅝, ⅜) on (j, j + 1) for
    k = 2, 3 (rows likewise); coordinates are clamped at the borders.
    """
    H = out.shape[0]
    h4, w4 = small.shape  # out is (4·h4, 4·w4)
    tmp = np.empty(w4, np.float32)
    a, b, c, d = np.float32(0.375), np.float32(0.625), np.float32(0.125), np.float32(0.875)
    for v in range(H):
        y = (v + 0.5) / 4 - 0.5
        i0 = math.floor(y)
        fy = np.float32(y - i0)
        if i0 < 0:
            i0, fy = 0, np.float32(0.0)
        i1 = min(i0 + 1, h4 - 1)
        s0, s1 = small[i0], small[i1]
        for j in range(w4):
            tmp[j] = s0[j] + (s1[j] - s0[j]) * fy
        dr, o = delta[v], out[v]
        for j in range(w4):
            jm = j - 1 if j > 0 else 0
            jp = j + 1 if j < w4 - 1 else w4 - 1
            t, tm, tp = tmp[j], tmp[jm], tmp[jp]
            u = 4 * j
            o[u] = max(dr[u], a * tm + b * t)
            o[u + 1] = max(dr[u + 1], c * tm + d * t)
            o[u + 2] = max(dr[u + 2], d * t + c * tp)
            o[u + 3] = max(dr[u + 3], b * t + a * tp)


@njit(**_JIT)
def contrast(gray, hist, p_lo, p_hi, min_range, out):  # pragma: no cover - compiled
    """``out = lut[gray]`` for the percentile stretch of :func:`twin.sensor.contrast_map`, in one call.

    ``p_lo``, ``p_hi``: fractions (0.02, 0.98); the percentile is the first grey level whose
    cumulative share of ``hist`` reaches it (``np.searchsorted`` on the normalised cumulative sum);
    ``lut[k] = trunc(clip((k − lo)·255 / max(hi − lo, min_range), 0, 255))``.
    """
    n = gray.size
    lo = hi = 256
    c = 0
    for k in range(256):
        c += hist[k]
        if lo == 256 and c / n >= p_lo:
            lo = k
        if c / n >= p_hi:
            hi = k
            break
    scale = 255.0 / max(float(hi - lo), min_range)
    lut = np.empty(256, np.uint8)
    for k in range(256):
        lut[k] = np.uint8(min(max((k - lo) * scale, 0.0), 255.0))
    g = gray.reshape(-1)
    o = out.reshape(-1)
    for i in range(n):
        o[i] = lut[g[i]]
