"""Imported by the workers' fork server alone (the last of :data:`common.workers.PRELOAD`): it leaves at once.

The server raises ``SystemExit`` when its last client has gone. The interpreter's finalisation of
what it imported (torch, numba, OpenCV, …) then takes ≈ 1 s, and all that while the server holds the
stdout and stderr it inherited: a ``braille-read … | tee log`` or a subprocess that reads the pipes
(``benchmarks.read``) waits that second for it. The server needs none of that clean-up — it has run
nothing but imports, and the workers it forks leave with ``os._exit`` anyway — so where the server's
marker is set in the environment (:func:`common.workers._fork_server` sets it for the server's start
only), this registers ``os._exit(0)`` as the first exit handler to run. Imported anywhere else it does
nothing.
"""

from __future__ import annotations

import atexit
import os

MARKER = "BRAILLE_TWIN_FORK_SERVER"

if os.environ.get(MARKER) == "1":
    atexit.register(os._exit, 0)  # registered last, so run first: before the imports' own handlers
