r"""Text → Braille cells through liblouis, keeping the cell → source-character map.

Tables (liblouis 3.24):

============= ======== =======================================================================
name          language what it is
============= ======== =======================================================================
en-ueb-g2     en       Unified English Braille, contracted (grade 2) — default for English
en-ueb-g1     en       Unified English Braille, uncontracted (grade 1)
zhcn-cbs      zh       国家通用盲文 national common Braille (2018) — default for Chinese
zhcn-g1       zh       现行盲文 current Braille, a tone on every syllable
zh-chn        zh       现行盲文 current Braille, mostly without tones
============= ======== =======================================================================

liblouis never refuses input: characters a table does not define come out as ``'\x2603'``-style
escapes (cells with dot 7) or, for some tables, as silent blank cells. Such output must never
reach a plate, so :func:`translate` checks every distinct character on its own and the whole
result for 8-dot cells, and raises :class:`UntranslatableError` naming the characters, their
positions and the table.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass
from functools import lru_cache

from plates.liblouis import load_louis

TABLES: dict[str, tuple[str, str]] = {
    "en-ueb-g2": ("en", "en-ueb-g2.ctb"),
    "en-ueb-g1": ("en", "en-ueb-g1.ctb"),
    "zhcn-cbs": ("zh", "zhcn-cbs.ctb"),
    "zhcn-g1": ("zh", "zhcn-g1.ctb"),
    "zh-chn": ("zh", "zh-chn.ctb"),
}
DEFAULT_TABLE = {"en": "en-ueb-g2", "zh": "zhcn-cbs"}
LANGUAGES = ("en", "zh")
BRAILLE_BASE = 0x2800  # Unicode braille patterns: U+2800 + mask
SIX_DOT_MASK = 0x3F


class UntranslatableError(ValueError):
    """Characters a liblouis table cannot translate.

    Attributes:
        table: the table name.
        positions: ``(index, character)`` pairs, index into the translated string.
        line: index of the offending plate line, when known.
    """

    def __init__(self, table: str, text: str, positions: list[tuple[int, str]], line: int | None = None):
        self.table, self.text, self.positions, self.line = table, text, positions, line
        where = f" in line {line}" if line is not None else ""
        listed = ", ".join(
            f"{ch!r} (U+{ord(ch):04X} {unicodedata.name(ch, 'unnamed')}) at {i}" for i, ch in positions[:12]
        )
        more = f" and {len(positions) - 12} more" if len(positions) > 12 else ""
        super().__init__(
            f"table {table!r} cannot translate {len(positions)} character(s){where} of {text!r}: {listed}{more}"
        )


@dataclass(frozen=True)
class Translation:
    """The result of translating one string.

    Attributes:
        text: the source string.
        table: table name (a key of :data:`TABLES`).
        masks: one 6-bit mask per output cell (bit n−1 = dot n; 0 = blank cell).
        src: per cell, the half-open range ``[start, end)`` of source characters it came from
            (every cell of a multi-cell sign or a contraction points at the same range).
    """

    text: str
    table: str
    masks: tuple[int, ...]
    src: tuple[tuple[int, int], ...]

    @property
    def braille(self) -> str:
        """The cells as Unicode braille patterns."""
        return "".join(chr(BRAILLE_BASE + m) for m in self.masks)


def word_spans(masks) -> list[tuple[int, int]]:
    """Half-open ``(start, end)`` cell ranges of the runs of non-blank cells (the words of a line)."""
    spans, k = [], 0
    while k < len(masks):
        if masks[k] == 0:
            k += 1
            continue
        start = k
        while k < len(masks) and masks[k] != 0:
            k += 1
        spans.append((start, k))
    return spans


def table_language(table: str) -> str:
    """Language code ('en' or 'zh') of a table name; raises ValueError for an unknown table."""
    if table not in TABLES:
        raise ValueError(f"plate.table={table!r}: unsupported liblouis table; allowed: {sorted(TABLES)}")
    return TABLES[table][0]


def _raw(table_file: str, text: str) -> tuple[str, list[int]]:
    louis = load_louis()
    out, in_pos, _out_pos, _cursor = louis.translate([table_file], text, mode=louis.dotsIO | louis.ucBrl)
    return out, list(in_pos)


@lru_cache(maxsize=65536)
def _char_ok(table_file: str, ch: str) -> bool:
    """Whether ``table_file`` defines ``ch`` (translated alone: six-dot, non-blank cells)."""
    out, _ = _raw(table_file, ch)
    masks = [ord(c) - BRAILLE_BASE for c in out]
    return bool(masks) and all(0 <= m <= SIX_DOT_MASK for m in masks) and any(masks)


def translate(text: str, table: str) -> Translation:
    """Translate ``text`` with a liblouis table.

    Args:
        text: one line of text; the only whitespace allowed is the plain space.
        table: a key of :data:`TABLES`.

    Returns:
        The cells and their source ranges.

    Raises:
        ValueError: for an unknown table or an empty/blank text.
        UntranslatableError: for characters the table does not define.
    """
    table_file = TABLES[table][1] if table in TABLES else None
    if table_file is None:
        table_language(table)  # raises with the allowed names
    if not text or not text.strip(" "):
        raise ValueError(f"text={text!r}: empty line; a plate line needs at least one character")
    bad = [
        (i, ch)
        for i, ch in enumerate(text)
        if ch != " " and (unicodedata.category(ch)[0] in "CZ" or not _char_ok(table_file, ch))
    ]
    if bad:
        raise UntranslatableError(table, text, bad)
    out, in_pos = _raw(table_file, text)
    masks = [ord(c) - BRAILLE_BASE for c in out]
    eight_dot = sorted({in_pos[k] for k, m in enumerate(masks) if not 0 <= m <= SIX_DOT_MASK})
    if eight_dot:  # a defined character can still escape in context; never let it through
        raise UntranslatableError(table, text, [(i, text[i]) for i in eight_dot])
    src = []
    for k, start in enumerate(in_pos):
        later = [p for p in in_pos[k + 1 :] if p > start]
        src.append((start, later[0] if later else len(text)))
    return Translation(text=text, table=table, masks=tuple(masks), src=tuple(src))


def liblouis_version() -> str:
    """Version string of the loaded liblouis library."""
    return load_louis().version()
