"""Physical Braille geometry: named presets from published standards and their validation.

All lengths are in millimetres. "Pitch" is the centre-to-centre distance of corresponding dots:

* ``dot_pitch_mm``: between dots 1 and 2 (vertical) and dots 1 and 4 (horizontal) of one cell;
* ``cell_pitch_mm``: between dot 1 of a cell and dot 1 of the next cell on the line;
* ``line_pitch_mm``: between dot 1 of a cell and dot 1 of the cell below it on the next line.

Dots are spherical caps of base diameter ``d`` and height ``h``; the sphere radius is
``R = (d²/4 + h²) / (2h)`` (d = 1.5, h = 0.5 → R = 0.8125).

Presets (values inside the standard's range where it gives one):

========== ====== ====== ======== ========= ========= ==========================================
preset     d      h      dot      cell      line      source
========== ====== ====== ======== ========= ========= ==========================================
nls800     1.44   0.48   2.34     6.2       10.0      NLS Specification 800 (BANA)
ada        1.55   0.60   2.40     6.6       10.1      2010 ADA Standards §703.3.1 (d 1.5–1.6,
                                                      h 0.6–0.9, dot 2.3–2.5, cell 6.1–7.6,
                                                      line 10.0–10.2)
marburg    1.50   0.50   2.50     6.0       10.0      Marburg Medium
gbt15720   1.50   0.45   2.50     6.0       10.0      GB/T 15720 (h 0.2–0.5; its 方距 3.5 and 行距
                                                      5.0 are nearest-dot gaps: 6.0 − 2.5 and
                                                      10.0 − 2 × 2.5)
========== ====== ====== ======== ========= ========= ==========================================

The base thickness is not part of any standard: 2.0 mm is a sturdy 3-D-printed plate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

PRESETS: dict[str, dict[str, float]] = {
    "nls800": dict(
        dot_base_diameter_mm=1.44, dot_height_mm=0.48, dot_pitch_mm=2.34, cell_pitch_mm=6.2, line_pitch_mm=10.0
    ),
    "ada": dict(
        dot_base_diameter_mm=1.55, dot_height_mm=0.60, dot_pitch_mm=2.40, cell_pitch_mm=6.6, line_pitch_mm=10.1
    ),
    "marburg": dict(
        dot_base_diameter_mm=1.50, dot_height_mm=0.50, dot_pitch_mm=2.50, cell_pitch_mm=6.0, line_pitch_mm=10.0
    ),
    "gbt15720": dict(
        dot_base_diameter_mm=1.50, dot_height_mm=0.45, dot_pitch_mm=2.50, cell_pitch_mm=6.0, line_pitch_mm=10.0
    ),
}
DEFAULT_BASE_THICKNESS_MM = 2.0
DEFAULT_PRESET = {"en": "nls800", "zh": "gbt15720"}


@dataclass(frozen=True)
class BrailleGeometry:
    """Resolved, validated dot and spacing dimensions of a plate (mm).

    Raises:
        ValueError: on a non-positive value, dots that touch or overlap (within a cell, between
            neighbouring cells or between lines), a cap taller than a hemisphere, or a dot taller
            than the base is thick.
    """

    dot_base_diameter_mm: float
    dot_height_mm: float
    dot_pitch_mm: float
    cell_pitch_mm: float
    line_pitch_mm: float
    base_thickness_mm: float = DEFAULT_BASE_THICKNESS_MM

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"geometry.{f.name}={value!r}: must be a finite number > 0 (mm)")
        d, h = self.dot_base_diameter_mm, self.dot_height_mm
        if h > d / 2:
            raise ValueError(
                f"geometry.dot_height_mm={h}: a spherical-cap dot of base diameter {d} mm must be at most "
                f"{d / 2} mm high (a hemisphere); taller caps overhang"
            )
        if self.dot_pitch_mm <= d:
            raise ValueError(
                f"geometry.dot_pitch_mm={self.dot_pitch_mm}: dots of one cell touch or overlap; "
                f"allowed: > dot_base_diameter_mm ({d})"
            )
        if self.cell_pitch_mm - self.dot_pitch_mm <= d:
            raise ValueError(
                f"geometry.cell_pitch_mm={self.cell_pitch_mm}: dots of neighbouring cells touch or overlap; "
                f"allowed: > dot_pitch_mm + dot_base_diameter_mm ({self.dot_pitch_mm + d:.3f})"
            )
        if self.line_pitch_mm - 2 * self.dot_pitch_mm <= d:
            raise ValueError(
                f"geometry.line_pitch_mm={self.line_pitch_mm}: dots of neighbouring lines touch or overlap; "
                f"allowed: > 2 * dot_pitch_mm + dot_base_diameter_mm ({2 * self.dot_pitch_mm + d:.3f})"
            )
        if h >= self.base_thickness_mm:
            raise ValueError(
                f"geometry.dot_height_mm={h}: a dot must be lower than the base is thick "
                f"(base_thickness_mm={self.base_thickness_mm})"
            )

    @property
    def dot_radius_mm(self) -> float:
        """Radius of a dot's circular base (mm)."""
        return self.dot_base_diameter_mm / 2

    @property
    def sphere_radius_mm(self) -> float:
        """Radius R of the sphere a dot is a cap of: R = (d²/4 + h²)/(2h) (mm)."""
        d, h = self.dot_base_diameter_mm, self.dot_height_mm
        return (d * d / 4 + h * h) / (2 * h)

    def to_dict(self) -> dict[str, float]:
        """Plain-dict form, with the derived sphere radius added."""
        out = dataclasses.asdict(self)
        out["dot_sphere_radius_mm"] = round(self.sphere_radius_mm, 6)
        return out


def resolve_geometry(preset: str, **overrides: float | None) -> BrailleGeometry:
    """Take a named preset and replace the values given (``None`` keeps the preset's).

    Args:
        preset: one of :data:`PRESETS`.
        **overrides: any :class:`BrailleGeometry` field, in mm.

    Raises:
        ValueError: for an unknown preset or field, or an inconsistent result.
    """
    if preset not in PRESETS:
        raise ValueError(f"plate.preset={preset!r}: unknown geometry preset; allowed: {sorted(PRESETS)}")
    values: dict[str, float] = {**PRESETS[preset], "base_thickness_mm": DEFAULT_BASE_THICKNESS_MM}
    names = {f.name for f in dataclasses.fields(BrailleGeometry)}
    for key, value in overrides.items():
        if key not in names:
            raise ValueError(f"plate.geometry.{key}: unknown dimension; allowed: {sorted(names)}")
        if value is not None:
            values[key] = float(value)
    return BrailleGeometry(**values)
