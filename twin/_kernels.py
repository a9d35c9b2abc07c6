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
def penetration(elev, bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, out, coarse, tspan, tiles):  # pragma: no cover
    """Rigid penetration ``δ = max(0, z_P + e)`` of the undeformed gel plane; returns ``(Σ δ (mm), n)``.

    Pixel (u, v) samples the height map ``elev`` bilinearly at column ``a00·u + a01·v + b0`` and row
    ``a10·u + a11·v + b1`` (zero outside, like ``cv2.warpAffine`` with a constant border); the gel
    plane's depth is ``p0 + pu·u + pv·v``. ``bmax``: :func:`block_max` of ``elev``; ``out`` must
    arrive filled with zeros (only tiles that can touch the plate are written). ``coarse`` (shape
    ``(H // f, W // f)`` for an integer factor f dividing H and W, or (0, 0) for none) receives the
    mean of δ over f × f blocks: ``cv2.resize(δ, INTER_AREA)``, at no extra pass. ``tspan`` (shape
    ``(⌈H / 8⌉, 2)``) receives, per row of 8 × 8 tiles, the columns ``[lo, hi)`` spanned by the
    tiles written (``(W, 0)`` for none): δ is zero outside them; ``tiles`` (``(≥ number of tiles,
    2)``) the ``(row, column)`` origins of the n tiles written.
    """
    H, W = out.shape
    f = H // coarse.shape[0] if coarse.shape[0] > 0 else 0
    total = 0.0
    n = 0
    coarse[:] = 0.0
    tspan[:, 0] = W
    tspan[:, 1] = 0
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
                    reach = _reach(bmax, a00, a01, b0, a10, a11, b1, p0, pu, pv, tu, tv, u1, v1)
                    if reach[0] <= 0.0:  # ``out`` arrives zeroed
                        continue
                    total += _tile(elev, reach, a00, a01, b0, a10, a11, b1, p0, pu, pv, out, coarse, f,
                                   tu, tv, u1, v1)
                    t = tv // TILE
                    tspan[t, 0] = min(tspan[t, 0], tu)
                    tspan[t, 1] = max(tspan[t, 1], u1)
                    tiles[n, 0], tiles[n, 1] = tv, tu
                    n += 1
    if f:
        coarse /= f * f
    return total, n


@njit(**_JIT)
def take_tiles(delta, tiles, n, values):  # pragma: no cover - compiled
    """Copy the n tiles of ``delta`` at ``tiles`` into ``values`` (``(n, 8, 8)``, zero-padded) and zero them there."""
    H, W = delta.shape
    for k in range(n):
        tv, tu = tiles[k, 0], tiles[k, 1]
        values[k] = 0.0
        for v in range(tv, min(tv + TILE, H)):
            for u in range(tu, min(tu + TILE, W)):
                values[k, v - tv, u - tu] = delta[v, u]
                delta[v, u] = 0.0


@njit(**_JIT)
def put_tiles(tiles, values, out):  # pragma: no cover - compiled
    """The inverse of :func:`take_tiles`: write the tiles into ``out`` (zero elsewhere)."""
    H, W = out.shape
    out[:] = 0.0
    for k in range(tiles.shape[0]):
        tv, tu = tiles[k, 0], tiles[k, 1]
        for v in range(tv, min(tv + TILE, H)):
            for u in range(tu, min(tu + TILE, W)):
                out[v, u] = values[k, v - tv, u - tu]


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
def _tile(elev, reach, a00, a01, b0, a10, a11, b1, p0, pu, pv, out, coarse, f, tu, tv, u1, v1):  # pragma: no cover
    """One tile of :func:`penetration` that may touch the plate (``reach``: its :func:`_reach`); returns its Σ δ.

    Arrays are indexed flat with unsigned indices (all ≥ 0 here) and no row views are made: numba
    then has no negative-index handling and no reference counting in the pixel loop.
    """
    hh, hw = elev.shape
    W = out.shape[1]
    total = 0.0
    _, emax, xmin, xmax, ymin, ymax = reach
    inside = xmin >= 0.0 and ymin >= 0.0 and xmax < hw - 1 and ymax < hh - 1
    ef, of = elev.reshape(-1), out.reshape(-1)
    one, hwu, hwu1 = np.uint64(1), np.uint64(hw), np.uint64(hw + 1)
    cw = coarse.shape[1]
    cf = coarse.reshape(-1)
    for v in range(tv, v1):
        cx = a01 * v + b0
        cy = a11 * v + b1
        pl = p0 + pv * v
        row = np.uint64(v * W)
        if emax == 0.0:  # flat base under the whole tile: the gel meets it along its plane
            for u in range(tu, u1):
                of[row + np.uint64(u)] = max(pl + pu * u, 0.0)
        elif inside:  # the whole footprint is inside the height map: no border tests
            for u in range(tu, u1):
                x = cx + a00 * u
                y = cy + a10 * u
                j = int(x)
                i = int(y)
                fx = x - j
                fy = y - i
                k = np.uint64(i * hw + j)
                e = ((ef[k] * (1.0 - fx) + ef[k + one] * fx) * (1.0 - fy)
                     + (ef[k + hwu] * (1.0 - fx) + ef[k + hwu1] * fx) * fy)
                of[row + np.uint64(u)] = max(pl + pu * u + e, 0.0)
        else:
            for u in range(tu, u1):
                of[row + np.uint64(u)] = max(pl + pu * u + _sample(elev, cx + a00 * u, cy + a10 * u), 0.0)
        r0 = row + np.uint64(tu)
        if f == 4 and u1 - tu == 8:  # the common case, unrolled (the same sums in the same order)
            c0s = 0.0 + of[r0] + of[r0 + one] + of[r0 + np.uint64(2)] + of[r0 + np.uint64(3)]
            c1s = 0.0 + of[r0 + np.uint64(4)] + of[r0 + np.uint64(5)] + of[r0 + np.uint64(6)] + of[r0 + np.uint64(7)]
            c = np.uint64((v >> 2) * cw + (tu >> 2))
            cf[c] += c0s
            cf[c + one] += c1s
            total += c0s + c1s
            continue
        rs = 0.0
        for c0 in range(tu, u1, max(f, 1)):
            cs = 0.0
            for u in range(c0, min(c0 + max(f, 1), u1)):
                cs += of[row + np.uint64(u)]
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
def _nonzero_span(row):  # pragma: no cover - compiled
    """``(first, last + 1)`` of the non-zero entries of ``row``, ``(n, 0)`` if there are none."""
    n = row.shape[0]
    lo = 0
    while lo < n and row[lo] == 0.0:
        lo += 1
    if lo == n:
        return n, 0
    hi = n
    while row[hi - 1] == 0.0:
        hi -= 1
    return lo, hi


@njit(**_JIT)
def _spread_row(dr, small, sspan, v, tlo, thi, tmp, o):  # pragma: no cover - compiled
    """Row ``v`` of ``w = max(δ, up₄(small))`` into ``o``; returns the span outside which it is zero.

    ``up₄`` is ``cv2.resize(INTER_LINEAR)`` by 4: output pixel u samples ``(u + ½)/4 − ½`` of
    ``small``, i.e. for u = 4j + k the weights (⅜, ⅝), (⅛, ⅞) on columns (j − 1, j) for k = 0, 1
    and (⅞, ⅛), (⅝, ⅜) on (j, j + 1) for k = 2, 3 (rows likewise); coordinates are clamped at the
    borders. ``sspan``: the non-zero span of each row of ``small``; ``[tlo, thi)``: the columns of
    the tiles in which the penetration wrote this row of δ (``dr``), zero elsewhere. Outside both,
    every term is zero, so only the parts that can differ from zero are computed. ``tmp``: scratch
    of ``small``'s width + 2. (Loops run over slices from a constant start: numba's negative-index
    handling then folds away and they vectorise.)
    """
    W = o.shape[0]
    h4, w4 = small.shape
    y = (v + 0.5) / 4 - 0.5
    i0 = math.floor(y)
    fy = np.float32(y - i0)
    if i0 < 0:
        i0, fy = 0, np.float32(0.0)
    i1 = min(i0 + 1, h4 - 1)
    j0, j1 = min(sspan[i0, 0], sspan[i1, 0]), max(sspan[i0, 1], sspan[i1, 1])
    lo, hi = W, 0
    zero = np.float32(0.0)
    if j1 > j0:  # outputs 4j .. 4j + 3 read columns j − 1 .. j + 1: non-zero for j in [j0 − 1, j1 + 1) only
        ja, jb = max(j0 - 1, 0), min(j1 + 1, w4)
        ca, cb = max(ja - 1, 0), min(jb + 1, w4)  # the columns they read; tmp[j + 1] holds column j
        s0, s1, tt = small[i0, ca:cb], small[i1, ca:cb], tmp[ca + 1:cb + 1]
        for j in range(cb - ca):
            tt[j] = s0[j] + (s1[j] - s0[j]) * fy
        tmp[0], tmp[w4 + 1] = tmp[1], tmp[w4]  # clamped borders (read only when ja = 0, jb = w4)
        a, b, c, d = np.float32(0.375), np.float32(0.625), np.float32(0.125), np.float32(0.875)
        tt, oo = tmp[ja:jb + 2], o[4 * ja:4 * jb]
        for m in range(jb - ja):
            tm, t, tp = tt[m], tt[m + 1], tt[m + 2]
            oo[4 * m] = a * tm + b * t
            oo[4 * m + 1] = c * tm + d * t
            oo[4 * m + 2] = d * t + c * tp
            oo[4 * m + 3] = b * t + a * tp
        lo, hi = 4 * ja, 4 * jb
        o[:lo] = zero
        o[hi:] = zero
    else:
        o[:] = zero
    if thi > tlo:  # max(δ, ·) where δ was written (elsewhere δ = +0 and max(+0, x ≥ +0) = x)
        dd, oo = dr[tlo:thi], o[tlo:thi]
        for u in range(thi - tlo):
            oo[u] = max(dd[u], oo[u])
        lo, hi = min(lo, tlo), max(hi, thi)
    return lo, hi


@njit(**_JIT)
def _shear_row(r0, r1, r2, fsx, fsy, lo, hi, o):  # pragma: no cover - compiled
    """``o = max(0, w − w·(sx·∂w/∂u + sy·∂w/∂v))`` for the middle row ``r1`` of three rows of ``w``.

    The first-order tangential drag of a tilted press; ``sx``, ``sy`` include the Sobel
    normalisation (1 / (8·pixel pitch)) and the shear gain; ``∂/∂u``, ``∂/∂v`` are unscaled 3 × 3
    Sobel derivatives. ``r1`` is zero outside ``[lo, hi)``, and so is the result (w = 0 there).
    """
    W = o.shape[0]
    two, zero = np.float32(2.0), np.float32(0.0)
    o[:] = zero
    a, b = max(lo, 1) - 1, min(hi, W - 1) + 1  # columns [a + 1, b − 1) and their neighbours
    if b - a >= 3:
        q0, q1, q2, oo = r0[a:b], r1[a:b], r2[a:b], o[a:b]
        for u in range(1, b - a - 1):
            gx = (q0[u + 1] - q0[u - 1]) + two * (q1[u + 1] - q1[u - 1]) + (q2[u + 1] - q2[u - 1])
            gy = (q2[u - 1] - q0[u - 1]) + two * (q2[u] - q0[u]) + (q2[u + 1] - q0[u + 1])
            c = q1[u]
            oo[u] = max(c - c * (fsx * gx + fsy * gy), zero)
    for u, nb in ((0, 1), (W - 1, W - 2)):  # reflected columns: u ± 1 → the same neighbour, ∂/∂u = 0
        if lo <= u < hi:
            gy = two * (r2[nb] - r0[nb]) + two * (r2[u] - r0[u])
            c = r1[u]
            o[u] = max(c - c * (fsy * gy), zero)


@njit(**_JIT)
def _shade_row(r0, r1, r2, fkx, fky, flx, fly, flz, fg, lo, hi, row):  # pragma: no cover - compiled
    """Shading of the middle row ``r1`` of three rows of ``w`` (see :func:`optics`) into ``row``.

    Outside ``[lo, hi)`` the 3 × 3 neighbourhood of w is zero, so ∇w = 0 and the shading is ``lz``
    exactly: only ``[lo, hi)`` is computed (branch-free, so it vectorises).
    """
    W = row.shape[0]
    one, two = np.float32(1.0), np.float32(2.0)
    row[:] = flz
    a, b = max(lo, 1) - 1, min(hi, W - 1) + 1  # columns [a + 1, b − 1) and their neighbours
    if b - a >= 3:
        q0, q1, q2, rr = r0[a:b], r1[a:b], r2[a:b], row[a:b]
        for u in range(1, b - a - 1):
            gx = fkx * ((q0[u + 1] - q0[u - 1]) + two * (q1[u + 1] - q1[u - 1]) + (q2[u + 1] - q2[u - 1]))
            gy = fky * ((q2[u - 1] - q0[u - 1]) + two * (q2[u] - q0[u]) + (q2[u + 1] - q0[u + 1]))
            rr[u] = (gx * flx + gy * fly + flz) / np.sqrt(gx * gx + gy * gy + one) + fg * q1[u]
    for u, nb in ((0, 1), (W - 1, W - 2)):  # reflected columns: ∂/∂u = 0
        if lo <= u < hi:
            gy = fky * (two * (r2[nb] - r0[nb]) + two * (r2[u] - r0[u]))
            row[u] = (gy * fly + flz) / np.sqrt(gy * gy + one) + fg * r1[u]


@njit(**_JIT)
def _histogram(gray, hist):  # pragma: no cover - compiled
    """256-bin histogram of a C-contiguous uint8 array, read 8 pixels at a time where its size allows."""
    g = gray.reshape(-1)
    h = np.zeros((4, 256), np.int32)  # int32: twice as fast as int64 here; interleaved counters break
    if g.size % 8 == 0:  # the store-to-load chains
        d = g.view(np.uint64)
        for i in range(d.size):
            x = d[i]
            h[0, x & 255] += 1
            h[1, (x >> 8) & 255] += 1
            h[2, (x >> 16) & 255] += 1
            h[3, (x >> 24) & 255] += 1
            h[0, (x >> 32) & 255] += 1
            h[1, (x >> 40) & 255] += 1
            h[2, (x >> 48) & 255] += 1
            h[3, x >> 56] += 1
    else:
        for i in range(g.size):
            h[i & 3, g[i]] += 1
    for k in range(256):
        hist[k] = h[0, k] + h[1, k] + h[2, k] + h[3, k]


@njit(**_JIT)
def optics(delta, tspan, small, wpre, sx, sy, kx, ky, lx, ly, lz, gain, base, noise, oy, ox,
           w, raw, diff, hist):  # pragma: no cover - compiled
    """Spreading, shear, luminance, quantisation and histogram in one pass over the rows.

    * ``w = max(δ, up₄(small))`` (:func:`_spread_row`; ``small``: the blurred coarse grid), or
      ``w = wpre`` when ``wpre`` is not empty (spreading computed elsewhere);
    * when ``(sx, sy) ≠ 0``, the shear of :func:`_shear_row`; ``w`` receives the result;
    * ``I = (lx·∂w/∂x + ly·∂w/∂y + lz) / |(∂w/∂x, ∂w/∂y, 1)| + gain·w + base + noise`` with
      ``∂w/∂x = kx·Sobel_u``, ``∂w/∂y = ky·Sobel_v`` (3 × 3, BORDER_REFLECT_101) and ``base`` the
      background minus ``lz``; ``raw = u8(I)``, ``diff = u8(raw − reference)``, ``u8``: to nearest,
      saturated to 0..255; ``hist``: the 256-bin histogram of ``diff``. ``noise`` is read at
      ``[oy + v, ox + u]``. Empty ``raw`` (markers: the caller shades ``w`` itself): ``w`` only.

    Each stage lags the one it reads by a row, so the rows it needs are still in cache; every stage
    computes only the columns where its inputs are not all zero (the spans are exact, so the result
    is the same as computing every pixel).
    """
    H, W = w.shape
    shade = raw.shape[0] > 0
    sheared = sx != 0.0 or sy != 0.0
    sspan = np.empty((small.shape[0], 2), np.int64)
    for i in range(small.shape[0]):
        sspan[i, 0], sspan[i, 1] = _nonzero_span(small[i])
    ring = np.empty((3 if sheared else 0, W), np.float32)  # pre-shear rows r − 2 .. r
    span = np.empty((H, 2), np.int64)  # w is zero outside span[v]
    tmp = np.empty(small.shape[1] + 2, np.float32)
    row = np.empty(W, np.float32)
    fsx, fsy = np.float32(sx), np.float32(sy)
    fkx, fky, flx, fly, flz, fg = (np.float32(kx), np.float32(ky), np.float32(lx), np.float32(ly),
                                   np.float32(lz), np.float32(gain))
    half, zero, top = np.float32(0.5), np.float32(0.0), np.float32(255.0)
    for r in range(H + 2):
        if r < H:
            dst = ring[r % 3] if sheared else w[r]
            if wpre.shape[0] > 0:
                dst[:] = wpre[r]
                span[r, 0], span[r, 1] = 0, W
            else:
                t = r // TILE
                span[r, 0], span[r, 1] = _spread_row(delta[r], small, sspan, r, tspan[t, 0], tspan[t, 1], tmp, dst)
        if sheared and 1 <= r <= H:
            p = r - 1
            _shear_row(ring[_reflect(p - 1, H) % 3], ring[p % 3], ring[_reflect(p + 1, H) % 3], fsx, fsy,
                       span[p, 0], span[p, 1], w[p])
        v = r - 2 if sheared else r - 1
        if not shade or v < 0 or v >= H:
            continue
        a, b = _reflect(v - 1, H), _reflect(v + 1, H)
        lo = max(min(span[a, 0], span[v, 0], span[b, 0]) - 1, 0)
        hi = min(max(span[a, 1], span[v, 1], span[b, 1]) + 1, W)
        _shade_row(w[a], w[v], w[b], fkx, fky, flx, fly, flz, fg, lo, hi, row)
        bv, n, ro, do = base[v], noise[oy + v, ox:ox + W], raw[v], diff[v]
        for u in range(W):
            q = np.int32(min(max(row[u] + bv[u] + n[u] + half, zero), top))  # clip; truncation rounds to nearest
            ro[u] = q
            do[u] = np.int32(min(max(np.float32(q) - (bv[u] + flz) + half, zero), top))
    if shade:
        _histogram(diff, hist)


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
    if n % 8:
        for i in range(n):
            o[i] = lut[g[i]]
        return
    lw = lut.astype(np.uint64)  # 8 pixels per load and store
    g8, o8 = g.view(np.uint64), o.view(np.uint64)
    for i in range(g8.size):
        x = g8[i]
        o8[i] = (lw[x & 255] | (lw[(x >> 8) & 255] << 8) | (lw[(x >> 16) & 255] << 16) | (lw[(x >> 24) & 255] << 24)
                 | (lw[(x >> 32) & 255] << 32) | (lw[(x >> 40) & 255] << 40) | (lw[(x >> 48) & 255] << 48)
                 | (lw[x >> 56] << 56))
