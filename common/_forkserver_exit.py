"""Imported by the workers' fork server alone (the last of :data:`common.workers.PRELOAD`): freeze, then leave.

**Freeze.** The server's imports (torch, torchvision, scipy, numba, …) leave ≈ 400,000 objects that the
cyclic garbage collector tracks. A worker forked from the server inherits them, and each of its full
collections walks them all again (≈ 0.1 s each, ≈ 10 in a worker's share of the reading) and writes into
their headers, which copies the pages the fork shared. ``gc.freeze()`` here moves them to the
collector's permanent generation, as Python's documentation advises before a fork: a worker's
collections walk only what the worker made. Nothing of a result depends on it (the collector frees
unreachable cycles, and these objects live as long as the process anyway).

**Leave.** The server raises ``SystemExit`` when its last client has gone. The interpreter's finalisation of
what it imported (torch, numba, OpenCV, …) then takes ≈ 1 s, and all that while the server holds the
stdout and stderr it inherited: a ``braille-read … | tee log`` or a subprocess that reads the pipes
(``benchmarks.read``) waits that second for it. The server needs none of that clean-up — it has run
nothing but imports, and the workers it forks leave with ``os._exit`` anyway — so this registers
``os._exit(0)`` as the first exit handler to run.

Both only where the server's marker is set in the environment (:func:`common.workers._fork_server`
sets it for the server's start only); imported anywhere else this does nothing.
"""

from __future__ import annotations

import atexit
import gc
import os

MARKER = "BRAILLE_TWIN_FORK_SERVER"

if os.environ.get(MARKER) == "1":
    gc.freeze()  # the imports' objects: out of every collection of the server's workers
    atexit.register(os._exit, 0)  # registered last, so run first: before the imports' own handlers
