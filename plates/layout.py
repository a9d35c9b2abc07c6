"""Physical layout: translated lines → cells → dot centres in the plate frame P.

Frame P (mm): origin at the top-left corner of the text block (the left edge of the first dot
column and the top edge of the first dot row, on the top surface of the base); x along a Braille
line to the right; y towards the next line (docs/design.md, "Frames"). z "out of the surface"
would make x-right, y-to-next-line a left-handed frame, so P takes the right-handed z = x × y,
which points *into* the plate. Surface elevation above the base is therefore −z_P;
with this choice the sensor frame S at an ideal contact is P translated, with no rotation (image
columns run along the line, rows towards the next line, z from the gel into the plate).

Cell k of line j has dot 1 at ``(r + k·cell_pitch, r + j·line_pitch)`` with ``r`` the dot radius;
dot n sits ``(col·dot_pitch, row·dot_pitch)`` from dot 1 with ``col = (n−1) // 3`` and
``row = (n−1) % 3``. A cell's reference point (``x_mm, y_mm`` in ``plate.json``) is the centre of
its 2 × 3 dot grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from plates.geometry import BrailleGeometry
from plates.translate import BRAILLE_BASE, Translation, UntranslatableError, translate, word_spans

DOT_OFFSETS = np.array([[(n - 1) // 3, (n - 1) % 3] for n in range(1, 7)], dtype=float)  # (col, row) per dot


@dataclass(frozen=True)
class Margins:
    """Plate border around the text block (mm)."""

    left_mm: float = 15.0
    right_mm: float = 15.0
    top_mm: float = 10.0
    bottom_mm: float = 10.0

    def __post_init__(self) -> None:
        for name in ("left_mm", "right_mm", "top_mm", "bottom_mm"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"plate.margins.{name}={value!r}: must be a finite number >= 0 (mm)")


@dataclass
class PlateLimits:
    """The largest plate the project lays out, checked before any mesh work (``plate.limits.*``).

    ``max_width_mm`` × ``max_height_mm``: an A3 sheet (420 × 297 mm), about what the twin's xArm7
    (reach 700 mm) can read around the table's plate centre. ``max_dots``: the boolean union of
    base and dots needs ≈ 2 MB of memory per dot (measured on long plates) and ≈ 8 ms per dot, so
    3,000 dots ≈ 6 GB and ≈ 25 s. Raise them deliberately for a bigger machine or robot.
    """

    max_width_mm: float = 420.0
    max_height_mm: float = 297.0
    max_dots: int = 3000

    def __post_init__(self) -> None:
        for name in ("max_width_mm", "max_height_mm", "max_dots"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"plate.limits.{name}={value!r}: must be a finite number > 0")


@dataclass(frozen=True)
class Cell:
    """One Braille cell on a plate.

    Attributes:
        mask: 6-bit dot mask, bit n−1 = dot n (0 = blank cell).
        x_mm: x of the centre of the cell's dot grid in P.
        y_mm: y of the centre of the cell's dot grid in P.
        src: half-open ``[start, end)`` range of the line's source text this cell came from.
    """

    mask: int
    x_mm: float
    y_mm: float
    src: tuple[int, int]

    @property
    def dots(self) -> list[int]:
        """Raised dot numbers (1–6)."""
        return [n for n in range(1, 7) if self.mask >> (n - 1) & 1]

    @property
    def char(self) -> str:
        """The cell as a Unicode braille pattern."""
        return chr(BRAILLE_BASE + self.mask)


@dataclass(frozen=True)
class Line:
    """One line of a plate: its source text, cells and the y of its cells' centres in P (mm)."""

    text: str
    cells: tuple[Cell, ...]
    y_mm: float

    @property
    def braille(self) -> str:
        """The line's cells as Unicode braille."""
        return "".join(c.char for c in self.cells)


@dataclass(frozen=True)
class Plate:
    """A Braille plate: identity, code, geometry, size and the ground-truth cells.

    Attributes:
        bounds_mm: ``(x0, y0, x1, y1)`` of the plate body in P.
    """

    plate_id: str
    language: str
    table: str
    preset: str
    geometry: BrailleGeometry
    margins: Margins
    bounds_mm: tuple[float, float, float, float]
    lines: tuple[Line, ...] = field(default_factory=tuple)

    @property
    def size_mm(self) -> tuple[float, float]:
        """Plate width (along x) and height (along y) in mm."""
        x0, y0, x1, y1 = self.bounds_mm
        return (x1 - x0, y1 - y0)

    def dot_centres(self) -> np.ndarray:
        """All raised dots as an ``(N, 2)`` array of ``(x, y)`` in P (mm), line by line, cell by cell."""
        pts = [dot_centres_of(c, self.geometry) for line in self.lines for c in line.cells if c.mask]
        return np.concatenate(pts) if pts else np.zeros((0, 2))

    def dot_table(self) -> np.ndarray:
        """Every dot *position* (raised or not) as rows ``(line, cell, dot, x, y, raised)`` (read-only, cached)."""
        return self._dot_table

    @cached_property
    def _dot_table(self) -> np.ndarray:
        # built once per plate: the inspector asks for it on every image
        rows = []
        for j, line in enumerate(self.lines):
            for k, cell in enumerate(line.cells):
                xy = all_dot_positions(cell, self.geometry)
                for n in range(6):
                    rows.append((j, k, n + 1, xy[n, 0], xy[n, 1], cell.mask >> n & 1))
        table = np.array(rows, dtype=float).reshape(-1, 6)
        table.setflags(write=False)
        return table


def all_dot_positions(cell: Cell, g: BrailleGeometry) -> np.ndarray:
    """The six dot positions of a cell, ``(6, 2)`` in P (mm), dot 1 first."""
    dot1 = np.array([cell.x_mm - g.dot_pitch_mm / 2, cell.y_mm - g.dot_pitch_mm])
    return dot1 + DOT_OFFSETS * g.dot_pitch_mm


def dot_centres_of(cell: Cell, g: BrailleGeometry) -> np.ndarray:
    """Centres of the raised dots of a cell, ``(n, 2)`` in P (mm)."""
    return all_dot_positions(cell, g)[[n - 1 for n in cell.dots]]


def line_extent_mm(line: Line, g: BrailleGeometry) -> tuple[float, float]:
    """``(x_start, x_end)`` in P of a line's dot grid: left edge of its first to right edge of its last cell."""
    first, last = line.cells[0], line.cells[-1]
    half = g.dot_pitch_mm / 2 + g.dot_radius_mm
    return (first.x_mm - half, last.x_mm + half)


def window_centres_mm(line: Line, g: BrailleGeometry, window_mm: float, step_mm: float) -> np.ndarray:
    """Centres (x in P, mm) of K sensing windows at a fixed step covering a line from beginning to end.

    The first window starts at the line's left edge; K is the smallest count whose last window
    reaches the right edge: ``K = 1 + ceil((L − W) / step)`` for a line of extent L > W, else 1.
    """
    if window_mm <= 0 or step_mm <= 0:
        raise ValueError(f"window_mm={window_mm}, step_mm={step_mm}: both must be > 0 (mm)")
    x0, x1 = line_extent_mm(line, g)
    extra = (x1 - x0) - window_mm
    k = 1 + max(0, math.ceil(extra / step_mm - 1e-9))
    return x0 + window_mm / 2 + step_mm * np.arange(k)


def _wrap(tr: Translation, max_cells: int, line_no: int) -> list[tuple[int, int]]:
    """Split a translation at blank cells into runs of at most ``max_cells`` cells (greedy)."""
    words = word_spans(tr.masks)
    runs: list[tuple[int, int]] = []
    for start, end in words:
        if end - start > max_cells:
            a, b = tr.src[start][0], tr.src[end - 1][1]
            raise ValueError(
                f"line {line_no}: the word {tr.text[a:b]!r} needs {end - start} cells, more than "
                f"plate.max_cells_per_line={max_cells}; it cannot be wrapped at a word boundary"
            )
        if runs and end - runs[-1][0] <= max_cells:
            runs[-1] = (runs[-1][0], end)
        else:
            runs.append((start, end))
    return runs


def _check_limits(lim: PlateLimits, lines: list[Line], g: BrailleGeometry, margins: Margins, width: float,
                  height: float) -> None:
    """Raise before any mesh work if the plate exceeds ``lim``; say what would fit."""
    n_dots = sum(bin(c.mask).count("1") for line in lines for c in line.cells)
    fixed_w = margins.left_mm + margins.right_mm + g.dot_pitch_mm + g.dot_base_diameter_mm
    fixed_h = margins.top_mm + margins.bottom_mm + 2 * g.dot_pitch_mm + g.dot_base_diameter_mm
    cells_fit = max(0, int((lim.max_width_mm - fixed_w) // g.cell_pitch_mm) + 1)
    lines_fit = max(0, int((lim.max_height_mm - fixed_h) // g.line_pitch_mm) + 1)
    longest = max(range(len(lines)), key=lambda i: len(lines[i].cells))
    problems = []
    if width > lim.max_width_mm:
        problems.append(f"it is {width:.1f} mm wide > plate.limits.max_width_mm={lim.max_width_mm} (line {longest} "
                        f"has {len(lines[longest].cells)} cells; {cells_fit} fit: plate.max_cells_per_line="
                        f"{cells_fit} plate.wrap=true wraps longer lines)")
    if height > lim.max_height_mm:
        problems.append(f"it is {height:.1f} mm high > plate.limits.max_height_mm={lim.max_height_mm} "
                        f"({len(lines)} lines; {lines_fit} fit: split the text over several plates)")
    if n_dots > lim.max_dots:
        problems.append(f"it has {n_dots} dots > plate.limits.max_dots={lim.max_dots} (the mesh union needs "
                        f"≈ 2 MB per dot)")
    if problems:
        raise ValueError("plate too large: " + "; ".join(problems) + ". Raise plate.limits.* deliberately for a "
                         "bigger plate")


def layout_plate(
    texts: list[str],
    *,
    table: str,
    language: str,
    geometry: BrailleGeometry,
    preset: str,
    plate_id: str,
    margins: Margins | None = None,
    size_mm: tuple[float, float] | None = None,
    max_cells_per_line: int | None = None,
    wrap: bool = False,
    limits: PlateLimits | None = None,
) -> Plate:
    """Translate and lay out the lines of a plate.

    Args:
        texts: one string per plate line (before optional wrapping).
        table: liblouis table name (see :data:`plates.translate.TABLES`).
        language: 'en' or 'zh'; must match the table.
        geometry: resolved dot geometry.
        preset: name of the preset ``geometry`` came from (recorded in the ground truth).
        plate_id: identifier (used as a directory name: letters, digits, '-', '_').
        margins: border around the text block; default :class:`Margins`.
        size_mm: fixed ``(width, height)``; ``None`` derives it from the content and margins.
        max_cells_per_line: longest allowed line in cells (``None``: unlimited).
        wrap: split longer lines at word boundaries instead of failing.
        limits: the largest plate allowed (default :class:`PlateLimits`).

    Raises:
        ValueError: empty input or lines, untranslatable characters (:class:`UntranslatableError`),
            lines longer than allowed, content that does not fit ``size_mm``, or a plate beyond
            ``limits`` (the message says what would fit).
    """
    from plates.translate import table_language

    margins = margins or Margins()
    if not plate_id or not all(c.isalnum() or c in "-_" for c in plate_id):
        raise ValueError(f"plate.plate_id={plate_id!r}: use letters, digits, '-' and '_' only")
    if table_language(table) != language:
        raise ValueError(f"plate.table={table!r} is a {table_language(table)!r} table but plate.language={language!r}")
    if not texts:
        raise ValueError("plate.lines: no lines given; a plate needs at least one line")
    if max_cells_per_line is not None and max_cells_per_line < 1:
        raise ValueError(f"plate.max_cells_per_line={max_cells_per_line}: must be >= 1 or null")

    pieces: list[tuple[str, tuple[int, ...], tuple[tuple[int, int], ...]]] = []
    for j, text in enumerate(texts):
        if not isinstance(text, str) or not text.strip(" "):
            raise ValueError(f"plate.lines[{j}]={text!r}: empty line; every plate line needs text")
        try:
            tr = translate(text, table)
        except UntranslatableError as exc:
            raise UntranslatableError(exc.table, exc.text, exc.positions, line=j) from None
        runs = [(0, len(tr.masks))]
        if max_cells_per_line is not None and len(tr.masks) > max_cells_per_line:
            if not wrap:
                raise ValueError(
                    f"plate.lines[{j}]={text!r} needs {len(tr.masks)} cells; plate.max_cells_per_line="
                    f"{max_cells_per_line} (set plate.wrap=true to wrap at word boundaries)"
                )
            runs = _wrap(tr, max_cells_per_line, j)
        for a, b in runs:
            s0 = tr.src[a][0]
            s1 = tr.src[b - 1][1]
            src = tuple((s - s0, e - s0) for s, e in tr.src[a:b])
            pieces.append((text[s0:s1], tr.masks[a:b], src))

    g = geometry
    r = g.dot_radius_mm
    lines = []
    for j, (text, masks, src) in enumerate(pieces):
        y = r + j * g.line_pitch_mm + g.dot_pitch_mm
        cells = tuple(
            Cell(mask=m, x_mm=round(r + k * g.cell_pitch_mm + g.dot_pitch_mm / 2, 6), y_mm=round(y, 6), src=s)
            for k, (m, s) in enumerate(zip(masks, src, strict=True))
        )
        lines.append(Line(text=text, cells=cells, y_mm=round(y, 6)))

    n_cells = max(len(line.cells) for line in lines)
    text_w = (n_cells - 1) * g.cell_pitch_mm + g.dot_pitch_mm + g.dot_base_diameter_mm
    text_h = (len(lines) - 1) * g.line_pitch_mm + 2 * g.dot_pitch_mm + g.dot_base_diameter_mm
    need_w = margins.left_mm + text_w + margins.right_mm
    need_h = margins.top_mm + text_h + margins.bottom_mm
    if size_mm is None:
        width, height = need_w, need_h
    else:
        width, height = (float(v) for v in size_mm)
        if not (width > 0 and height > 0):
            raise ValueError(f"plate.size_mm={list(size_mm)}: width and height must be > 0 (mm)")
        if width + 1e-9 < need_w or height + 1e-9 < need_h:
            longest = max(range(len(lines)), key=lambda i: len(lines[i].cells))
            raise ValueError(
                f"plate.size_mm={[width, height]}: the content does not fit; it needs {need_w:.2f} × {need_h:.2f} mm "
                f"({len(lines)} lines, longest {n_cells} cells: line {longest} {lines[longest].text!r}) "
                f"with margins {margins}"
            )
    _check_limits(limits or PlateLimits(), lines, g, margins, width, height)
    bounds = (-margins.left_mm, -margins.top_mm, width - margins.left_mm, height - margins.top_mm)
    return Plate(
        plate_id=plate_id,
        language=language,
        table=table,
        preset=preset,
        geometry=g,
        margins=margins,
        bounds_mm=tuple(round(b, 6) for b in bounds),
        lines=tuple(lines),
    )
