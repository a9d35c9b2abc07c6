"""The data design: which plate is collected how often, in which split, at which locations.

The paper's offline design is the default: 10 of the 20 corpus plates (5 Chinese, 5 English; the
other 10 are the online plates), split *by plate* — train 4 plates × 3 collections, validation
2 × 3, test 4 × 2 — with 10 contact locations on each of 4 lines per collection: 26 collections,
1,040 groups. Every collection is a new placement of its plate (its own placement error).

The 10 locations of a line are evenly spaced from its first to its last trajectory window (the
expert picks them freely; they need not sit on the fixed-step trajectory).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plates.layout import Plate, line_extent_mm

SPLITS = ("train", "validation", "test")


@dataclass
class SplitConfig:
    """Plates and collections per plate of one split."""

    plates: list[str] = field(default_factory=list)
    collections: int = 1

    def __post_init__(self) -> None:
        if self.collections < 1:
            raise ValueError(f"design.<split>.collections={self.collections}: must be >= 1")


@dataclass
class DesignConfig:
    """The offline data design (``conf/experiment/*.yaml`` set it)."""

    train: SplitConfig = field(default_factory=lambda: SplitConfig(["en01", "en02", "zh01", "zh02"], 3))
    validation: SplitConfig = field(default_factory=lambda: SplitConfig(["en03", "zh03"], 3))
    test: SplitConfig = field(default_factory=lambda: SplitConfig(["en04", "en05", "zh04", "zh05"], 2))
    lines: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    locations_per_line: int = 10

    def __post_init__(self) -> None:
        seen: dict[str, str] = {}
        for split in SPLITS:
            for pid in getattr(self, split).plates:
                if pid in seen:
                    raise ValueError(
                        f"design: plate {pid!r} is in both {seen[pid]!r} and {split!r}; splits are by plate")
                seen[pid] = split
        if not seen:
            raise ValueError("design: no plates in any split")
        if not 1 <= self.locations_per_line <= 100:
            raise ValueError(f"design.locations_per_line={self.locations_per_line}: allowed 1..100")
        if not self.lines or any(j < 0 for j in self.lines):
            raise ValueError(f"design.lines={self.lines}: need at least one line index >= 0")


@dataclass(frozen=True)
class Collection:
    """One placement of one plate: ``index`` is its global number in the design (0-based)."""

    index: int
    plate_id: str
    split: str
    repeat: int


def collections(design: DesignConfig) -> list[Collection]:
    """Every collection of the design, in a fixed order (split, plate, repeat)."""
    out = []
    for split in SPLITS:
        sc: SplitConfig = getattr(design, split)
        for pid in sc.plates:
            for r in range(sc.collections):
                out.append(Collection(len(out), pid, split, r))
    return out


def locations(plate: Plate, line: int, n: int, window_mm: float) -> np.ndarray:
    """``n`` window centres (x in P, mm) evenly spaced from the first to the last window of the line."""
    if not 0 <= line < len(plate.lines):
        raise ValueError(f"design.lines: plate {plate.plate_id} has no line {line} (0..{len(plate.lines) - 1})")
    x0, x1 = line_extent_mm(plate.lines[line], plate.geometry)
    first, last = x0 + window_mm / 2, max(x0 + window_mm / 2, x1 - window_mm / 2)
    return np.linspace(first, last, n)
