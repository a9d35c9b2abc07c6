"""Braille plates: text → liblouis cells → physical layout → watertight mesh, height map, ground truth.

Pure code (no simulator, file or rerun calls): :mod:`plates.translate`, :mod:`plates.geometry`,
:mod:`plates.layout`, :mod:`plates.mesh`, :mod:`plates.heightmap`. Files are written by
:mod:`plates.io` and the ``braille-plates`` CLI (:mod:`plates.cli`).
"""

from plates.geometry import PRESETS, BrailleGeometry, resolve_geometry
from plates.layout import Cell, Line, Margins, Plate, layout_plate
from plates.translate import TABLES, Translation, UntranslatableError, translate

__all__ = [
    "PRESETS",
    "TABLES",
    "BrailleGeometry",
    "Cell",
    "Line",
    "Margins",
    "Plate",
    "Translation",
    "UntranslatableError",
    "layout_plate",
    "resolve_geometry",
    "translate",
]
