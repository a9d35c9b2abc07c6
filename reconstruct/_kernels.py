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
