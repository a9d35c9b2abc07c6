"""Compiled per-pixel kernel of the fusion (numba, one pass, no fastmath; see :mod:`twin._kernels`)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def fuse_max(M, response, valid, cut):  # pragma: no cover - compiled
    """``M = max(M, response)`` where ``valid`` is set and ``response ≥ cut`` (in place; same shapes)."""
    H, W = M.shape
    c = np.float32(cut)
    zero = np.float32(0.0)
    for v in range(H):
        m, r, ok = M[v], response[v], valid[v]
        for u in range(W):
            x = r[u] if (ok[u] != 0 and r[u] >= c) else zero
            m[u] = max(m[u], x)



@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def common_prefixes(cells, offsets):  # pragma: no cover - compiled
    """``lcp[w]``: how many leading cells entry ``w`` shares with entry ``w − 1`` (0 for the first)."""
    n = offsets.shape[0] - 1
    lcp = np.zeros(n, np.int32)
    for w in range(1, n):
        a, b = offsets[w - 1], offsets[w]
        la, lb = offsets[w] - a, offsets[w + 1] - b
        k = 0
        while k < la and k < lb and cells[a + k] == cells[b + k]:
            k += 1
        lcp[w] = k
    return lcp


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def match_words(cells, offsets, lcp, obs, LL, best, margin, out_i, out_w, out_s):  # pragma: no cover - compiled
    """Every (start, entry) whose cells fit ``obs`` from ``start`` within ``margin`` nats of the best fit.

    ``LL[true, observed]`` is the cell log-likelihood and ``best[o] = max_t LL[t, o]``. The entries are
    sorted by their cells, so the scan is a walk over their prefix tree: an entry reuses the running
    sums of the prefix it shares with the one before (``lcp``), and once a prefix falls more than
    ``margin`` below the best fit every entry that shares it is skipped. Writes start, entry and the
    entry's log-likelihood into the ``out_*`` buffers; returns how many were found (they hold at most
    their length).
    """
    n = obs.shape[0]
    n_entries = offsets.shape[0] - 1
    m = 0
    cap = out_i.shape[0]
    S = np.zeros(n + 1)
    D = np.zeros(n + 1)
    for i in range(n):
        room = n - i
        valid = 0  # S, D hold the sums of the current entry's first `valid` cells
        w = 0
        while w < n_entries:
            a = offsets[w]
            L = offsets[w + 1] - a
            k = min(lcp[w], valid)
            fail = -1
            while k < L:
                if k >= room:
                    fail = k
                    break
                o = obs[i + k]
                v = LL[cells[a + k], o]
                S[k + 1] = S[k] + v
                D[k + 1] = D[k] + v - best[o]
                if D[k + 1] < -margin:
                    fail = k
                    break
                k += 1
            if fail < 0:
                if m < cap:
                    out_i[m] = i
                    out_w[m] = w
                    out_s[m] = S[L]
                m += 1
                valid = L
                w += 1
            else:
                valid = fail
                w += 1
                while w < n_entries and lcp[w] > fail:  # shares the prefix that failed
                    w += 1
    return m
