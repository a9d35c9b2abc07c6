"""Closed-loop Braille reading in the twin (paper Algorithm 1) and its evaluation (paper Table II).

One module per concern, in the order a reading run uses them:

- :mod:`~learn.closed_loop.strategies`: the strategies (``single``, ``retry``, ``position``, ``full``,
  ``oracle``) behind one registry (:func:`register_strategy`, :func:`make_strategy`);
- :mod:`~learn.closed_loop.policy`: the trained checkpoint as the loop calls it (image → q̂, Δû);
- :mod:`~learn.closed_loop.loop`: Algorithm 1 for one line → its retained set D;
- :mod:`~learn.closed_loop.reconstruction`: D → fused map, refined dots, cells, decoded text;
- :mod:`~learn.closed_loop.retained`: D on disk (``save_retained``, ``load_retained``);
- :mod:`~learn.closed_loop.report`: Table II numbers, markdown and figures;
- :mod:`~learn.closed_loop.recording`: the rerun recording of a reading;
- :mod:`~learn.closed_loop.run`: every strategy over every plate and line (what ``braille-read`` runs);
- :mod:`~learn.closed_loop.config` and :mod:`~learn.closed_loop.cli`: the app.
"""

from learn.closed_loop.strategies import Strategy, make_strategy, register_strategy, strategy_names

__all__ = ["Strategy", "make_strategy", "register_strategy", "strategy_names"]
