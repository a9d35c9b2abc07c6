"""The built-in corpus: 20 plates (10 English, 10 Chinese, 4 lines each) of everyday signage.

Line lengths are chosen so that a 24.5 mm sensing window stepped at the default 12 mm along each
line needs 9–12 locations on the English plates (UEB grade 2, NLS 800 geometry) and 10–13 on the
Chinese plates (national common Braille, GB/T 15720 geometry), as in the paper; a test checks it.
The texts live in ``plates/corpus/corpus.yaml`` (package data).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import yaml


@dataclass(frozen=True)
class CorpusEntry:
    """One corpus plate: id, language, a human title and its lines."""

    plate_id: str
    language: str
    title: str
    lines: tuple[str, ...]


@lru_cache(maxsize=1)
def corpus() -> dict[str, CorpusEntry]:
    """All corpus plates by id, in file order (en01…en10, zh01…zh10)."""
    text = resources.files("plates").joinpath("corpus/corpus.yaml").read_text(encoding="utf-8")
    raw = yaml.safe_load(text)["plates"]
    return {
        pid: CorpusEntry(plate_id=pid, language=spec["language"], title=spec["title"], lines=tuple(spec["lines"]))
        for pid, spec in raw.items()
    }


def select(ids: list[str] | None = None, language: str | None = None) -> list[CorpusEntry]:
    """Corpus entries by id list and/or language (``None`` = all).

    Raises:
        ValueError: for an unknown id or language.
    """
    table = corpus()
    if language is not None and language not in ("en", "zh"):
        raise ValueError(f"corpus.language={language!r}: allowed: 'en', 'zh' or null")
    if ids is not None:
        unknown = [i for i in ids if i not in table]
        if unknown:
            raise ValueError(f"corpus.ids: unknown plate id(s) {unknown}; allowed: {list(table)}")
        chosen = [table[i] for i in ids]
    else:
        chosen = list(table.values())
    return [e for e in chosen if language is None or e.language == language]
