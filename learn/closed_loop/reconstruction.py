"""One line's reconstruction from its retained set: fusion → refinement → cells → decoding (paper §V).

The reader knows only the nominal plate and the measured sensor poses: every tile is placed with
``T_PS = T_BP,nominalˉ¹ · T_BS,measured`` (:func:`learn.closed_loop.loop.estimated_T_PS`), and the cell
grid starts where the nominal line starts, registered to the dots found.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learn.closed_loop.config import ReadAppConfig
from learn.closed_loop.loop import LineReading, estimated_T_PS
from plates.layout import Plate, line_extent_mm
from plates.window import SensingWindow
from reconstruct.cells import read_cells
from reconstruct.decode import Decoded, decode_cells
from reconstruct.fusion import FusedMap, fuse
from reconstruct.refine import Refined, refine
from twin.world import TwinWorld


@dataclass
class LineScore:
    """What Table II needs of a line: its cells, decoded text and its retained locations' verdicts (small)."""

    plate_id: str
    language: str
    line: int
    truth: list[int]
    read: list[int]
    texts: dict[str, str]  # per decoder (reconstruct.decode.METHODS): the decoded text
    truth_text: str
    acceptable: list[bool]  # per retained location: the inspector's verdict on the kept image
    accepted: list[bool]  # per retained location: q̂ reached τq
    attempts: list[int]  # per retained location: presses made
    uncertain: dict[str, bool] = field(default_factory=dict)  # per decoder: flagged uncertain
    table: str = ""  # the plate's liblouis table

    @property
    def exact(self) -> bool:
        """Cells match the plate line exactly."""
        return self.read == self.truth


@dataclass
class LineResult:
    """Reconstruction of one line."""

    plate_id: str
    language: str
    line: int
    truth: list[int]
    read: list[int]
    decoded: Decoded
    fused: FusedMap
    M_r: np.ndarray
    first_dot1: tuple[float, float]
    reading: LineReading
    truth_text: str = ""
    geometry: object = None
    decodings: dict[str, Decoded] = field(default_factory=dict)  # every decoder's result (``decoded`` is one)
    table: str = ""

    @property
    def exact(self) -> bool:
        """Cells match the plate line exactly."""
        return self.read == self.truth

    def score(self) -> LineScore:
        """The line's Table II record."""
        r = self.reading.retained
        decodings = self.decodings or {self.decoded.method: self.decoded}
        return LineScore(self.plate_id, self.language, self.line, list(self.truth), list(self.read),
                         {k: d.text for k, d in decodings.items()}, self.truth_text,
                         [x.inspection.acceptable for x in r], [x.accepted for x in r], [x.attempts for x in r],
                         {k: d.uncertain for k, d in decodings.items()}, self.table)


def read_tiles(tiles: list[tuple[np.ndarray, np.ndarray]], plate: Plate, line_index: int, cfg: ReadAppConfig,
               window: SensingWindow) -> tuple[list[int], FusedMap, Refined, tuple[float, float]]:
    """Fuse ``(image, T_PS)`` tiles over one line, refine, and read its cells.

    Returns ``(cell masks, fused map, refined dots, the registered grid's dot 1)``. The poses are what the
    reader knows (nominal plate frame); the cell grid starts where the nominal line starts.
    """
    g = plate.geometry
    line = plate.lines[line_index]
    x0, x1 = line_extent_mm(line, g)
    # the canvas holds every dot the cell reader may use, whole: the line's dots (x0, x1 include their
    # radius) moved by up to the registration's search range along the line, and across it the rows kept
    # below (±1.5 pitches + 0.6 mm)
    keep = 1.5 * g.dot_pitch_mm + 0.6
    margin = cfg.cells.search_mm + 0.5
    half = keep + g.dot_radius_mm + 0.5
    bounds = (x0 - margin, line.y_mm - half, x1 + margin, line.y_mm + half)
    fm = fuse(tiles, bounds, cfg.fusion, window)
    ref = refine(fm, g.dot_radius_mm, cfg.refine)
    first = line.cells[0]
    dot1 = (first.x_mm - g.dot_pitch_mm / 2, first.y_mm - g.dot_pitch_mm)  # nominal: what the reader knows
    # keep only dots that belong to this line's rows (±1.5 dot pitches around its centre row)
    c = ref.centres_mm
    c = c[np.abs(c[:, 1] - line.y_mm) < keep] if len(c) else c
    offset: list = []
    masks = read_cells(c, dot1, g, cfg.cells, offset_out=offset)
    dot1 = (dot1[0] + float(offset[0][0]), dot1[1] + float(offset[0][1]))  # the registered grid, for figures
    return masks, fm, ref, dot1


def reconstruct_line(world: TwinWorld, plate: Plate, reading: LineReading, cfg: ReadAppConfig,
                     decoder=None, decoded: dict | None = None) -> LineResult:
    """Fuse, refine, organise cells and decode one line's retained set (poses in the nominal plate frame).

    Every line is back-translated; ``decoder`` (e.g. a :class:`reconstruct.decode.NoisyChannelDecoder`),
    if given, decodes it too and its result is the line's ``decoded``. The decoders are functions of the
    cells read and the table, so ``decoded`` (a dict the caller keeps, for one decoder) remembers their
    results: strategies that read a line's cells alike (most do) decode it once.
    """
    g = plate.geometry
    line = plate.lines[reading.line]
    tiles = [(r.image, estimated_T_PS(world, r.T_BS_measured)) for r in reading.retained]
    masks, fm, ref, dot1 = read_tiles(tiles, plate, reading.line, cfg, world.window)
    key = None if decoded is None else (tuple(int(m) for m in masks), plate.table)
    decodings = None if decoded is None else decoded.get(key)
    if decodings is None:
        decodings = {"backtranslate": decode_cells(masks, plate.table)}
        if decoder is not None:
            decodings[decoder.method] = decoder.decode(masks, plate.table)
        if decoded is not None:
            decoded[key] = decodings
    decodings = dict(decodings)  # the line's own dict (its Decoded are frozen)
    primary = decodings[decoder.method] if decoder is not None else decodings["backtranslate"]
    return LineResult(plate.plate_id, plate.language, reading.line, [cell.mask for cell in line.cells], masks,
                      primary, fm, ref.M_r, dot1, reading, truth_text=line.text, geometry=g, decodings=decodings,
                      table=plate.table)
