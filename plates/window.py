"""The sensing window: the region one press images, and the step between presses along a line.

This is the one definition of the window (styled on the Xense G1-WS's 24.5 × 15.0 mm sensing
region) and of the trajectory step. Every stage reads it from here: the plates stage counts the
locations of each line with it (``plates.json``), the twin renders images of this size and places
its presses at these steps, the inspector projects dots with it and the fusion warps tiles of this
size. The apps hold one instance each (``window`` in ``braille-plates``, ``twin.window`` elsewhere);
a file written with another window (an old ``plates.json``) is refused by :func:`check_same_window`
with both values named.

Units: mm. Window centres along a line are :func:`plates.layout.window_centres_mm`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from plates.layout import Line, Plate, window_centres_mm


@dataclass
class SensingWindow:
    """Sensing region (mm, x along the image width = along a line) and the trajectory step (mm)."""

    width_mm: float = 24.5
    height_mm: float = 15.0
    step_mm: float = 12.0

    def __post_init__(self) -> None:
        for name in ("width_mm", "height_mm"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and 1.0 <= value <= 200.0):
                raise ValueError(f"window.{name}={value!r}: allowed 1..200 (mm)")
        if not (math.isfinite(self.step_mm) and 0 < self.step_mm <= self.width_mm):
            raise ValueError(
                f"window.step_mm={self.step_mm}: allowed 0 < step <= window.width_mm ({self.width_mm}),"
                " or the windows leave gaps along the line"
            )

    def centres_mm(self, line: Line, plate: Plate) -> np.ndarray:
        """Window centres (x in P, mm) of a line's trajectory."""
        return window_centres_mm(line, plate.geometry, self.width_mm, self.step_mm)

    @property
    def region_mm(self) -> tuple[float, float]:
        """The imaged region ``(width, height)`` in mm (what a 700 × 400 tactile image covers)."""
        return float(self.width_mm), float(self.height_mm)

    def to_dict(self) -> dict[str, float]:
        """The record written into files (``plates.json``), checked by :func:`check_same_window`."""
        return {k: float(v) for k, v in asdict(self).items()}


DEFAULT_REGION_MM = SensingWindow().region_mm  # the default window's region: files that predate recording it


def check_same_window(recorded: dict | None, window: SensingWindow, source: str) -> None:
    """Refuse a file whose window differs from the one in use.

    Args:
        recorded: the ``window`` record of the file (``None``: written before windows were recorded,
            i.e. with the default window).
        window: the window of this run.
        source: the file, for the message.

    Raises:
        ValueError: naming both values and how to proceed.
    """
    have = recorded if recorded is not None else SensingWindow().to_dict()
    want = window.to_dict()
    diff = {k: (have.get(k), want[k]) for k in want if have.get(k) is None or abs(float(have[k]) - want[k]) > 1e-9}
    if diff:
        parts = ", ".join(f"{k}: {a} in {source} vs {b} in this run" for k, (a, b) in diff.items())
        raise ValueError(f"sensing window mismatch ({parts}); rebuild the plates with the same window "
                         "(braille-plates window.<field>=...) or run with twin.window.<field>=... matching them")
