"""Compiled per-pixel kernels of the tactile sensor model (numba, one thread, no fastmath).

A frame is four calls: :func:`penetration`, :func:`row_runs` (the non-zero runs of the gel's sag on
the coarse grid, which :mod:`twin.gel` computes), :func:`optics` (spreading, shear, shading,
quantisation, histogram and :func:`contrast`, pipelined
over the rows) and :func:`take_tiles`. The mathematics is the one documented in :mod:`twin.sensor`;
the stencils are OpenCV's (3 × 3 Sobel, ``BORDER_REFLECT_101``), images are rounded to nearest and
saturated to 0..255 like ``cv2.convertScaleAbs``. Compiled code is cached on disk (``cache=True``),
so only the first process on a machine pays the compilation (≈ 20 s).

The work follows the contact, which is sparse: :func:`penetration` skips 16 × 16 super-tiles, then
8 × 8 tiles, that provably cannot touch the plate (the highest elevation under the footprint, read
from the height map's block maxima, plus the deepest gel-plane point of the tile is ≤ 0); the sag
ends at its floor; each row stage of
:func:`optics` computes only the runs of columns where its inputs are not all zero. The runs are
exact: computing every pixel gives the same bits (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from plates.heightmap import BLOCK_PX as BLOCK
from plates.heightmap import block_max  # noqa: F401  (the block maxima penetration() expects)

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}
TILE = 8
U = np.uint64  # flat, unsigned indices: see the row stages below


@njit(**_JIT)
def _sample(ef, hh, hw, x, y):  # pragma: no cover - compiled
    """Bilinear sample of the ``hh × hw`` map ``ef`` (flat) at column ``x``, row ``y``; zero beyond the border."""
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    i0 = int(y0)
    j0 = int(x0)
    if i0 < -1 or i0 >= hh or j0 < -1 or j0 >= hw:
        return 0.0
    e00 = ef[i0 * hw + j0] if (i0 >= 0 and j0 >= 0) else 0.0
    e01 = ef[i0 * hw + j0 + 1] if (i0 >= 0 and j0 + 1 < hw) else 0.0
    e10 = ef[(i0 + 1) * hw + j0] if (i0 + 1 < hh and j0 >= 0) else 0.0
    e11 = ef[(i0 + 1) * hw + j0 + 1] if (i0 + 1 < hh and j0 + 1 < hw) else 0.0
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
    hh, hw = elev.shape
    nbh, nbw = bmax.shape
    # flat views made once: the per-tile helpers then take no array views (no reference counting)
    ef, bf, of, cf = elev.reshape(-1), bmax.reshape(-1), out.reshape(-1), coarse.reshape(-1)
    cw = coarse.shape[1]
    tspan[:, 0] = W
    tspan[:, 1] = 0
    S = 2 * TILE  # super-tiles first: most of a frame is far from any dot
    for sv in range(0, H, S):
        sv1 = min(sv + S, H)
        for su in range(0, W, S):
            su1 = min(su + S, W)
            if _reach(bf, nbh, nbw, a00, a01, b0, a10, a11, b1, p0, pu, pv, su, sv, su1, sv1)[0] <= 0.0:
                continue
            for tv in range(sv, sv1, TILE):
                v1 = min(tv + TILE, H)
                for tu in range(su, su1, TILE):
                    u1 = min(tu + TILE, W)
                    reach = _reach(bf, nbh, nbw, a00, a01, b0, a10, a11, b1, p0, pu, pv, tu, tv, u1, v1)
                    if reach[0] <= 0.0:  # ``out`` arrives zeroed
                        continue
                    total += _tile(ef, hh, hw, reach, a00, a01, b0, a10, a11, b1, p0, pu, pv, of, W, cf, cw, f,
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
    df, vf = delta.reshape(-1), values.reshape(-1)
    vf[:] = 0.0
    for k in range(n):
        tv, tu = tiles[k, 0], tiles[k, 1]
        for v in range(tv, min(tv + TILE, H)):
            o, t = U(v * W + tu), U((k * TILE + v - tv) * TILE)
            for u in range(min(TILE, W - tu)):
                vf[t + U(u)] = df[o + U(u)]
                df[o + U(u)] = 0.0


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


@njit(inline='always', **_JIT)
def _reach(bf, nbh, nbw, a00, a01, b0, a10, a11, b1, p0, pu, pv, tu, tv, u1, v1):  # pragma: no cover - compiled
    """Bound on δ over the pixels [tu, u1) × [tv, v1); ≤ 0 means none of them can touch the plate.

    The bound: the highest elevation under their footprint (± 1 px: the bilinear neighbours) plus the
    deepest gel-plane point. ``bf``: the block maxima (``nbh × nbw``), flat. Returns ``(bound, emax, xmin, xmax,
    ymin, ymax)`` (footprint in height-map pixels).
    """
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
            emax = max(emax, bf[U(i * nbw + j)])
    return pmax + emax, emax, xmin, xmax, ymin, ymax


@njit(inline='always', **_JIT)
def _tile(ef, hh, hw, reach, a00, a01, b0, a10, a11, b1, p0, pu, pv, of, W, cf, cw, f,
          tu, tv, u1, v1):  # pragma: no cover - compiled
    """One tile of :func:`penetration` that may touch the plate (``reach``: its :func:`_reach`); returns its Σ δ.

    ``ef``: the height map (``hh × hw``), ``of``: δ (rows of ``W``), ``cf``: the coarse grid (rows of
    ``cw``), all flat; indices are unsigned (all ≥ 0 here), so numba has no negative-index handling.
    """
    total = 0.0
    _, emax, xmin, xmax, ymin, ymax = reach
    inside = xmin >= 0.0 and ymin >= 0.0 and xmax < hw - 1 and ymax < hh - 1
    one, hwu, hwu1 = U(1), U(hw), U(hw + 1)
    for v in range(tv, v1):
        cx = a01 * v + b0
        cy = a11 * v + b1
        pl = p0 + pv * v
        row = U(v * W)
        if emax == 0.0:  # flat base under the whole tile: the gel meets it along its plane
            for u in range(tu, u1):
                of[row + U(u)] = max(pl + pu * u, 0.0)
        elif inside:  # the whole footprint is inside the height map: no border tests
            for u in range(tu, u1):
                x = cx + a00 * u
                y = cy + a10 * u
                j = int(x)
                i = int(y)
                fx = x - j
                fy = y - i
                k = U(i * hw + j)
                e = ((ef[k] * (1.0 - fx) + ef[k + one] * fx) * (1.0 - fy)
                     + (ef[k + hwu] * (1.0 - fx) + ef[k + hwu1] * fx) * fy)
                of[row + U(u)] = max(pl + pu * u + e, 0.0)
        else:
            for u in range(tu, u1):
                of[row + U(u)] = max(pl + pu * u + _sample(ef, hh, hw, cx + a00 * u, cy + a10 * u), 0.0)
        r0 = row + U(tu)
        if f == 4 and u1 - tu == 8:  # the common case, unrolled (the same sums in the same order)
            c0s = 0.0 + of[r0] + of[r0 + one] + of[r0 + U(2)] + of[r0 + U(3)]
            c1s = 0.0 + of[r0 + U(4)] + of[r0 + U(5)] + of[r0 + U(6)] + of[r0 + U(7)]
            c = U((v >> 2) * cw + (tu >> 2))
            cf[c] += c0s
            cf[c + one] += c1s
            total += c0s + c1s
            continue
        rs = 0.0
        for c0 in range(tu, u1, max(f, 1)):
            cs = 0.0
            for u in range(c0, min(c0 + max(f, 1), u1)):
                cs += of[row + U(u)]
            rs += cs
            if f:
                cf[U((v // f) * cw + c0 // f)] += cs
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


MAXSEG = 8  # non-zero runs kept per row of the coarse grid (more are merged into the last)


@njit(**_JIT)
def _runs(row, lo, hi, segs):  # pragma: no cover - compiled
    """The runs of non-zero entries of ``row[lo:hi]`` into ``segs`` (``(MAXSEG, 2)``); returns their number.

    Past ``MAXSEG`` runs the last one is extended over the rest, so the runs always cover every
    non-zero entry.
    """
    n = 0
    u = lo
    while u < hi:
        while u < hi and row[u] == 0.0:
            u += 1
        if u == hi:
            break
        start = u
        while u < hi and row[u] != 0.0:
            u += 1
        if n < MAXSEG:
            segs[n, 0], segs[n, 1] = start, u
            n += 1
        else:
            segs[n - 1, 1] = u
    return n


@njit(inline='always', **_JIT)
def _merge(iv, n, grow, lo, hi, out):  # pragma: no cover - compiled
    """Intervals ``iv[:n]`` widened by ``grow`` on each side, clipped to ``[lo, hi)``, sorted and merged into ``out``.

    Returns the number of merged intervals; touching intervals merge.
    """
    for k in range(1, n):  # insertion sort by start: a handful of intervals
        s0, s1 = iv[k, 0], iv[k, 1]
        m = k - 1
        while m >= 0 and iv[m, 0] > s0:
            iv[m + 1, 0], iv[m + 1, 1] = iv[m, 0], iv[m, 1]
            m -= 1
        iv[m + 1, 0], iv[m + 1, 1] = s0, s1
    c = 0
    for k in range(n):
        s0, s1 = max(iv[k, 0] - grow, lo), min(iv[k, 1] + grow, hi)
        if s1 <= s0:
            continue
        if c > 0 and s0 <= out[c - 1, 1]:
            out[c - 1, 1] = max(out[c - 1, 1], s1)
        else:
            out[c, 0], out[c, 1] = s0, s1
            c += 1
    return c


@njit(**_JIT)
def row_runs(small, segs, nseg):  # pragma: no cover - compiled
    """Each row's non-zero runs of ``small`` into ``segs`` / ``nseg`` (``(h, MAXSEG, 2)`` / ``(h,)``)."""
    h, w = small.shape
    for i in range(h):
        nseg[i] = _runs(small[i], 0, w, segs[i])


@njit(inline='always', **_JIT)
def _spread_row(df, d0, smf, w4, i0, i1, fy, sseg, snum, tlo, thi, tmp, iv, cs, of, o0, W):  # pragma: no cover
    """One row of ``w = max(δ, up₄(small))``: δ at ``df[d0:d0 + W]``, the result at ``of[o0:o0 + W]``.

    ``up₄`` is ``cv2.resize(INTER_LINEAR)`` by 4: output pixel u samples ``(u + ½)/4 − ½`` of
    ``small`` (flat ``smf``, rows of ``w4``), i.e. rows ``i0``, ``i1`` with weight ``fy`` on i1 and,
    for u = 4j + k, the weights (⅜, ⅝), (⅛, ⅞) on columns (j − 1, j) for k = 0, 1 and (⅞, ⅛),
    (⅝, ⅜) on (j, j + 1) for k = 2, 3; coordinates are clamped at the borders. ``sseg`` / ``snum``:
    the non-zero runs of each row of ``small`` (:func:`row_runs`); ``[tlo, thi)``: the columns of the
    tiles in which the penetration wrote this row of δ, zero elsewhere. Outside these every term is
    zero, so only the runs are computed. ``tmp``: scratch of ``w4 + 2``; ``iv``: scratch intervals;
    ``cs`` (``(2·MAXSEG + 1, 2)``) receives the row's runs in pixels; returns their number.
    """
    n = 0
    for i in range(i0, i1 + 1):  # i1 is i0 or i0 + 1
        for k in range(snum[i]):
            iv[n, 0], iv[n, 1] = sseg[i, k, 0], sseg[i, k, 1]
            n += 1
    # outputs 4j .. 4j + 3 read columns j − 1 .. j + 1: non-zero for j within one column of a run
    n = _merge(iv, n, 1, 0, w4, cs)
    a, b, c, d = np.float32(0.375), np.float32(0.625), np.float32(0.125), np.float32(0.875)
    zero = np.float32(0.0)
    s0, s1 = U(i0 * w4), U(i1 * w4)
    end = 0
    for m in range(n):
        ja, jb = cs[m, 0], cs[m, 1]
        ca, cb = max(ja - 1, 0), min(jb + 1, w4)  # the columns they read; tmp[j + 1] holds column j
        for k in range(cb - ca):
            j = U(ca) + U(k)
            tmp[j + U(1)] = smf[s0 + j] + (smf[s1 + j] - smf[s0 + j]) * fy
        if ja == 0:
            tmp[0] = tmp[1]  # clamped borders
        if jb == w4:
            tmp[w4 + 1] = tmp[w4]
        for k in range(4 * ja - end):
            of[U(o0) + U(end) + U(k)] = zero
        for k in range(jb - ja):
            j = U(ja) + U(k)  # tmp[j], tmp[j + 1], tmp[j + 2]: columns j − 1, j, j + 1
            tm, t, tp = tmp[j], tmp[j + U(1)], tmp[j + U(2)]
            u = U(o0) + U(4) * j
            of[u] = a * tm + b * t
            of[u + U(1)] = c * tm + d * t
            of[u + U(2)] = d * t + c * tp
            of[u + U(3)] = b * t + a * tp
        end = 4 * jb
        cs[m, 0], cs[m, 1] = 4 * ja, 4 * jb
    for k in range(W - end):
        of[U(o0) + U(end) + U(k)] = zero
    if thi > tlo:  # max(δ, ·) where δ was written (elsewhere δ = +0 and max(+0, x ≥ +0) = x)
        for k in range(thi - tlo):
            u = U(tlo) + U(k)
            of[U(o0) + u] = max(df[U(d0) + u], of[U(o0) + u])
        for m in range(n):
            iv[m, 0], iv[m, 1] = cs[m, 0], cs[m, 1]
        iv[n, 0], iv[n, 1] = tlo, thi
        n = _merge(iv, n + 1, 0, 0, W, cs)
    return n


@njit(inline='always', **_JIT)
def _shear_row(rf, o0, o1, o2, W, fsx, fsy, lo, hi, of, oo):  # pragma: no cover - compiled
    """``max(0, w − w·(sx·∂w/∂u + sy·∂w/∂v))`` over ``[lo, hi)`` for the row of ``w`` at ``rf[o1:]`` into ``of[oo:]``.

    The first-order tangential drag of a tilted press; ``o0``, ``o2``: the rows above and below;
    ``sx``, ``sy`` include the Sobel normalisation (1 / (8·pixel pitch)) and the shear gain;
    ``∂/∂u``, ``∂/∂v`` are unscaled 3 × 3 Sobel derivatives. Where the row is zero the result is
    zero: the caller zero-fills those columns.
    """
    two, zero = np.float32(2.0), np.float32(0.0)
    r0, r1, r2, ro = U(o0), U(o1), U(o2), U(oo)
    a, b = max(lo, 1), min(hi, W - 1)
    for k in range(b - a):
        u = U(a) + U(k)
        um, up = u - U(1), u + U(1)
        gx = (rf[r0 + up] - rf[r0 + um]) + two * (rf[r1 + up] - rf[r1 + um]) + (rf[r2 + up] - rf[r2 + um])
        gy = (rf[r2 + um] - rf[r0 + um]) + two * (rf[r2 + u] - rf[r0 + u]) + (rf[r2 + up] - rf[r0 + up])
        c = rf[r1 + u]
        of[ro + u] = max(c - c * (fsx * gx + fsy * gy), zero)
    for u, nb in ((0, 1), (W - 1, W - 2)):  # reflected columns: u ± 1 → the same neighbour, ∂/∂u = 0
        if lo <= u < hi:
            gy = two * (rf[r2 + U(nb)] - rf[r0 + U(nb)]) + two * (rf[r2 + U(u)] - rf[r0 + U(u)])
            c = rf[r1 + U(u)]
            of[ro + U(u)] = max(c - c * (fsy * gy), zero)


@njit(inline='always', **_JIT)
def _shade_row(wf, o0, o1, o2, W, fkx, fky, flx, fly, flz, fg, lo, hi, row):  # pragma: no cover - compiled
    """Shading over ``[lo, hi)`` of the row of ``w`` at ``wf[o1:]`` (rows above/below at ``o0``, ``o2``) into ``row``.

    See :func:`optics`. Where the 3 × 3 neighbourhood of w is zero, ∇w = 0 and the shading is
    ``lz`` exactly: the caller fills those columns and calls this on the others (branch-free, so
    it vectorises).
    """
    one, two = np.float32(1.0), np.float32(2.0)
    r0, r1, r2 = U(o0), U(o1), U(o2)
    a, b = max(lo, 1), min(hi, W - 1)
    for k in range(b - a):
        u = U(a) + U(k)
        um, up = u - U(1), u + U(1)
        gx = fkx * ((wf[r0 + up] - wf[r0 + um]) + two * (wf[r1 + up] - wf[r1 + um]) + (wf[r2 + up] - wf[r2 + um]))
        gy = fky * ((wf[r2 + um] - wf[r0 + um]) + two * (wf[r2 + u] - wf[r0 + u]) + (wf[r2 + up] - wf[r0 + up]))
        row[u] = (gx * flx + gy * fly + flz) / np.sqrt(gx * gx + gy * gy + one) + fg * wf[r1 + u]
    for u, nb in ((0, 1), (W - 1, W - 2)):  # reflected columns: ∂/∂u = 0
        if lo <= u < hi:
            gy = fky * (two * (wf[r2 + U(nb)] - wf[r0 + U(nb)]) + two * (wf[r2 + U(u)] - wf[r0 + U(u)]))
            row[u] = (gy * fly + flz) / np.sqrt(gy * gy + one) + fg * wf[r1 + U(u)]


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
def optics(delta, tspan, small, sseg, snum, wpre, sx, sy, kx, ky, lx, ly, lz, gain, brow, bcol, noise, nscale,
           oy, ox, w, raw, diff, hist, stretch, image):  # pragma: no cover - compiled
    """Spreading, shear, luminance, quantisation and histogram in one pass over the rows.

    * ``w = max(δ, up₄(small))`` (:func:`_spread_row`; ``small``: the gel's sag on the coarse grid,
      ``sseg`` / ``snum`` its non-zero runs, from :func:`row_runs`), or ``w = wpre`` when ``wpre`` is
      not empty (spreading computed elsewhere);
    * when ``(sx, sy) ≠ 0``, the shear of :func:`_shear_row`; ``w`` receives the result;
    * ``I = (lx·∂w/∂x + ly·∂w/∂y + lz) / |(∂w/∂x, ∂w/∂y, 1)| + gain·w + base + noise`` with
      ``∂w/∂x = kx·Sobel_u``, ``∂w/∂y = ky·Sobel_v`` (3 × 3, BORDER_REFLECT_101) and
      ``base[v, u] = brow[v] − bcol[u]`` the background minus ``lz``; ``raw = u8(I)``,
      ``diff = u8(raw − reference)``, ``u8``: to nearest, saturated to 0..255; ``hist``: the 256-bin
      histogram of ``diff``. ``noise`` (int16, ``nscale`` grey levels per unit, a power of two) is
      read at ``[oy + v, ox + u]``. Empty ``raw`` (markers: the caller shades ``w`` itself): ``w`` only.
    * ``image``: :func:`contrast` of ``diff`` with ``stretch = (p_lo, p_hi, min_range)``.

    Each stage lags the one it reads by a row, so the rows it needs are still in cache; every stage
    computes only the runs of columns where its inputs are not all zero (the runs are exact, so the
    result is the same as computing every pixel). All arrays must be C-contiguous.
    """
    H, W = w.shape
    shade = raw.shape[0] > 0
    sheared = sx != 0.0 or sy != 0.0
    K = 2 * MAXSEG + 1
    ring = np.empty(3 * W if sheared else 0, np.float32)  # pre-shear rows r − 2 .. r
    runs = np.empty((H, K, 2), np.int64)  # w is zero outside runs[v, :nrun[v]]
    nrun = np.zeros(H, np.int64)
    iv = np.empty((3 * K, 2), np.int64)
    lum = np.empty((3 * K, 2), np.int64)
    h4, w4 = small.shape
    tmp = np.empty(w4 + 2, np.float32)
    row = np.empty(W, np.float32)
    wf, df, smf, pf = w.reshape(-1), delta.reshape(-1), small.reshape(-1), wpre.reshape(-1)
    rf, dfl, nf = raw.reshape(-1), diff.reshape(-1), noise.reshape(-1)
    wn = noise.shape[1]
    fsx, fsy = np.float32(sx), np.float32(sy)
    fkx, fky, flx, fly, flz, fg = (np.float32(kx), np.float32(ky), np.float32(lx), np.float32(ly),
                                   np.float32(lz), np.float32(gain))
    half, zero, top, fns = np.float32(0.5), np.float32(0.0), np.float32(255.0), np.float32(nscale)
    for r in range(H + 2):
        if r < H:
            dst, d0 = (ring, (r % 3) * W) if sheared else (wf, r * W)
            if wpre.shape[0] > 0:
                for k in range(W):
                    dst[U(d0) + U(k)] = pf[U(r * W) + U(k)]
                runs[r, 0, 0], runs[r, 0, 1], nrun[r] = 0, W, 1
            else:
                y = (r + 0.5) / 4 - 0.5
                i0 = math.floor(y)
                fy = np.float32(y - i0)
                if i0 < 0:
                    i0, fy = 0, np.float32(0.0)
                t = r // TILE
                nrun[r] = _spread_row(df, r * W, smf, w4, i0, min(i0 + 1, h4 - 1), fy, sseg, snum, tspan[t, 0],
                                      tspan[t, 1], tmp, iv, runs[r], dst, d0, W)
        if sheared and 1 <= r <= H:
            p = r - 1
            o0, o1, o2 = (_reflect(p - 1, H) % 3) * W, (p % 3) * W, (_reflect(p + 1, H) % 3) * W
            for k in range(W):
                wf[U(p * W) + U(k)] = zero
            for m in range(nrun[p]):
                _shear_row(ring, o0, o1, o2, W, fsx, fsy, runs[p, m, 0], runs[p, m, 1], wf, p * W)
        v = r - 2 if sheared else r - 1
        if not shade or v < 0 or v >= H:
            continue
        a, b = _reflect(v - 1, H), _reflect(v + 1, H)
        n = 0
        for q in range(min(a, v, b), max(a, v, b) + 1):  # rows v − 1 .. v + 1, reflected at the borders
            for m in range(nrun[q]):
                iv[n, 0], iv[n, 1] = runs[q, m, 0], runs[q, m, 1]
                n += 1
        n = _merge(iv, n, 1, 0, W, lum)  # the 3 × 3 stencil reaches one column further
        row[:] = flz
        for m in range(n):
            _shade_row(wf, a * W, v * W, b * W, W, fkx, fky, flx, fly, flz, fg, lum[m, 0], lum[m, 1], row)
        bv, n0, o = brow[v], U((oy + v) * wn + ox), U(v * W)
        for k in range(W):
            u = U(k)
            b_ = bv - bcol[u]
            q = np.int32(min(max(row[u] + b_ + np.float32(nf[n0 + u]) * fns + half, zero), top))  # clip; truncation
            rf[o + u] = q  # rounds to nearest
            dfl[o + u] = np.int32(min(max(np.float32(q) - (b_ + flz) + half, zero), top))
    if shade:
        _histogram(diff, hist)
        contrast(diff, hist, stretch[0], stretch[1], stretch[2], image)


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


# -- the gel's contact on few cells -------------------------------------------------------------------

@njit(**_JIT)
def influence_matrix(table, rows, cols, ny, nx, out):  # pragma: no cover - compiled
    """``out[a, b]`` = the layer's influence of cell ``a``'s pressure on cell ``b`` (mm/MPa).

    ``table``: :meth:`twin.gel.GelLayer._offset_table` (every offset of a ``ny × nx`` grid, indexed
    like the FFT convolution's kernel: the response at ``b`` to a load at ``a`` is the entry of offset
    ``b − a``); ``rows``/``cols``: the cells' grid indices. Row ``a`` holds cell ``a``'s influence on
    every cell, as :func:`_influence` reads it.
    """
    m = rows.shape[0]
    for a in range(m):
        ra = ny - 1 - rows[a]
        ca = nx - 1 - cols[a]
        for b in range(m):
            out[a, b] = table[ra + rows[b], ca + cols[b]]


@njit(**_JIT)
def _influence(A, x, out):  # pragma: no cover - compiled
    """``out[i] = Σ_b x[b]·A[b, i]`` (the displacement of loads ``x``), over the non-zero x[b] in a fixed order."""
    m = x.shape[0]
    for i in range(m):
        out[i] = 0.0
    for b in range(m):
        xb = x[b]
        if xb != 0.0:
            for i in range(m):
                out[i] += xb * A[b, i]


@njit(**_JIT)
def contact_cg(A, g, p_start, tol, max_iter, p):  # pragma: no cover - compiled
    """Polonsky & Keer's conjugate gradient on the cells that may touch; returns the iterations used.

    The same iteration as :meth:`twin.gel.GelLayer._cg` (which runs it with FFT convolutions on a
    box): the pressure ``p`` (MPa) of the cells whose interference ``g`` (mm) is positive, with
    ``A`` their :func:`influence_matrix`; ``p_start`` is the first guess (and the restart).
    """
    m = g.shape[0]
    for i in range(m):
        p[i] = p_start[i]
    t = np.zeros(m)
    w = np.empty(m)
    r = np.empty(m)
    g_old = 1.0
    delta = 0.0
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is returned
        _influence(A, p, w)
        n_s = 0
        G = 0.0
        for i in range(m):
            if p[i] > 0.0:
                n_s += 1
                G += (w[i] - g[i]) ** 2
        if n_s == 0:  # everything lost contact: restart from the interference
            for i in range(m):
                p[i] = p_start[i]
            continue
        coef = delta * G / g_old
        for i in range(m):
            t[i] = (w[i] - g[i]) + coef * t[i] if p[i] > 0.0 else 0.0
        g_old = G
        _influence(A, t, r)
        den = 0.0
        num = 0.0
        for i in range(m):
            if p[i] > 0.0:
                den += r[i] * t[i]
                num += (w[i] - g[i]) * t[i]
        tau = num / den if den != 0.0 else 0.0
        over = False
        change = 0.0
        total = 0.0
        for i in range(m):
            old = p[i]
            new = old - tau * t[i]
            if new < 0.0:
                new = 0.0
            gap = w[i] - g[i]
            if old <= 0.0 and gap < 0.0:  # the gel passes through the indenter here: bring it into contact
                over = True
                new -= tau * gap
            p[i] = new
            change += abs(new - old)
            total += new
        delta = 0.0 if over else 1.0
        if total <= 0.0:
            continue
        if change / total < tol:
            break
    return it


@njit(**_JIT)
def resample(x, ri, rw, ci, cw, tmp, out):  # pragma: no cover - compiled
    """Separable resampling: ``out[i, j] = Σ_b cw[j, b] · (Σ_a rw[i, a] · x[ri[i, a], :])[ci[j, b]]``.

    Rows first, then columns, each tap added in order from 0 (the arithmetic of
    :func:`twin.sensor._halve` and :func:`twin.sensor._double` applied along axis 0, then axis 1:
    the same bits). ``tmp``: scratch of shape ``(len(ri), x.shape[1])``.
    """
    n_rows, n_cols = out.shape
    n_in = x.shape[1]
    for i in range(n_rows):
        for j in range(n_in):
            tmp[i, j] = 0.0
        for a in range(ri.shape[1]):
            wa = rw[i, a]
            src = ri[i, a]
            for j in range(n_in):
                tmp[i, j] += wa * x[src, j]
    for i in range(n_rows):
        for j in range(n_cols):
            out[i, j] = 0.0
        for b in range(ci.shape[1]):
            for j in range(n_cols):
                out[i, j] += cw[j, b] * tmp[i, ci[j, b]]
