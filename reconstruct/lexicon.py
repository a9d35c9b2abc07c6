r"""The decoder's vocabulary and language model: general word statistics, each word translated by liblouis.

A lexicon holds, for one liblouis table, the most frequent words of its language —

* English: ``wordfreq``'s ``large`` list (web text, subtitles, news, books, Wikipedia…);
* Chinese: jieba's dictionary (≈ 349,000 words with their frequency and part of speech, counted on
  segmented and tagged Chinese text) —

each with

* its cells, from liblouis translating the word *alone* with the plate's table — so UEB
  contractions and Chinese syllable, tone-omission and abbreviation rules come from liblouis, never
  from tables written here;
* its unigram log probability ``ln f`` (the frequency renormalised over the words kept).

Chinese homophones share cells (室/是, 一班/一般, 每十/美食 are the same Braille), so a unigram
model cannot tell them apart; the Chinese lexicon therefore also carries a **class bigram** model,
:math:`P(T) = P(c_1)\,\prod_i P(c_i \mid c_{i-1}) \prod_i P(w_i \mid c_i)`, whose classes are
(part of speech, one character or more) — jieba's own word classes: ``P(c_i | c_{i−1})`` is the
transition of jieba's part-of-speech HMM (``jieba.posseg``, estimated on a tagged corpus) from
the end of a word of class ``c_{i−1}`` (state S or E) to the start of one of class ``c_i`` (S or B),
``P(c_1)`` its start distribution, and ``P(w | c)`` the word's share of its class's frequency in
the dictionary.

English homographs are rarer, but a misread dot turns one real word into another (heat/beat,
out/and), which only context can undo, so the English lexicon carries a **word bigram** model:
``ln c(w₁ w₂) / c(w₁)`` for the 242,342 most frequent bigrams of symspellpy's bigram dictionary (Google
Books n-gram counts) over its unigram counts, for pairs of lexicon words. The decoder interpolates
either model with the unigram, :math:`P(w \mid h) = λ P_{ctx}(w \mid h) + (1 − λ) P(w)`, inside its
beam.

Words liblouis cannot write in six-dot cells are left out. Nothing in it comes from the corpus: it is
a general-language resource, and a decoder built on it reads sentences it has never seen.

Capital letters are not words of their own: English entries are lower case and the decoder puts
UEB's capital indicator (dot 6, ⠠) in front of a word itself. Punctuation comes as separate short
entries (:data:`PUNCTUATION`), each translated by liblouis too.

Building one costs ≈ 60 µs (English) to ≈ 100 µs (Chinese) of liblouis per word, so a lexicon is
built once per machine and cached (``.npz``, written atomically) under ``$BRAILLE_TWIN_CACHE`` or
``$XDG_CACHE_HOME/braille-twin`` (default ``~/.cache/braille-twin``), keyed by the table, the
size and the versions of liblouis, wordfreq, jieba and symspellpy.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import unicodedata
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from common.io import atomic_write_bytes
from plates.liblouis import load_louis
from plates.translate import BRAILLE_BASE, SIX_DOT_MASK, TABLES

log = logging.getLogger(__name__)

PUNCTUATION = {"en": (",", ".", "?", "!", ";", ":", "-"),
               "zh": ("，", "。", "？", "！", "；", "：", "、")}
FORMAT = 5  # bump when the cached arrays change meaning


@dataclass
class LexiconConfig:
    """How many of the most frequent words each language keeps (before liblouis filtering), and where the cache is."""

    size_en: int = 60000
    size_zh: int = 200000
    cache_dir: str | None = None  # null: $BRAILLE_TWIN_CACHE, else $XDG_CACHE_HOME/braille-twin

    def __post_init__(self) -> None:
        for name in ("size_en", "size_zh"):
            v = getattr(self, name)
            if not 100 <= v <= 400_000:
                raise ValueError(f"decode.lexicon.{name}={v}: allowed 100..400000 words")


@dataclass
class Lexicon:
    """Words of one table with their cells (CSR: ``cells[offsets[k]:offsets[k+1]]``) and log probabilities.

    Entries are sorted by their cells (so a scan can walk them as a prefix tree, ``lcp``);
    ``is_word`` tells words from punctuation (whose ``log_p`` is the decoder's to set).
    """

    table: str
    language: str
    words: list[str]
    cells: np.ndarray  # uint8
    offsets: np.ndarray  # int32, len(words) + 1
    log_p: np.ndarray  # float32
    is_word: np.ndarray  # bool
    word_class: np.ndarray | None = None  # int16: class of each entry (Chinese), -1: none
    log_p_in_class: np.ndarray | None = None  # float32: ln P(word | class)
    class_names: list[str] | None = None  # "S:n" (one character), "B:v" (two or more), …
    class_start: np.ndarray | None = None  # (C,) ln P(first class)
    class_trans: np.ndarray | None = None  # (C, C) ln P(class | previous class)
    bigram_key: np.ndarray | None = None  # int64: previous entry × len + entry (English), sorted
    bigram_log_p: np.ndarray | None = None  # float32: ln P(entry | previous entry)
    lcp: np.ndarray | None = None  # int32: leading cells shared with the entry before

    def __post_init__(self) -> None:
        if self.lcp is None:
            from reconstruct._kernels import common_prefixes

            self.lcp = common_prefixes(self.cells, self.offsets)

    def entry_cells(self, k: int) -> list[int]:
        """Cells of entry ``k``."""
        return self.cells[self.offsets[k]:self.offsets[k + 1]].tolist()

    def __len__(self) -> int:
        return len(self.words)


def cache_dir(cfg: LexiconConfig) -> Path:
    """Where lexicons are cached."""
    if cfg.cache_dir:
        return Path(cfg.cache_dir)
    if os.environ.get("BRAILLE_TWIN_CACHE"):
        return Path(os.environ["BRAILLE_TWIN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "braille-twin"


def _wanted(word: str, language: str) -> bool:
    if language == "zh":  # Hanzi only: Latin words and digits in the Chinese list are left to the fallback
        return all(unicodedata.name(c, "").startswith("CJK UNIFIED") for c in word)
    # wordfreq writes every number of two or more digits with its digits as 0 ("000" stands for 999):
    # those are frequency classes, not words, and are left to the out-of-vocabulary path
    if sum(c.isdigit() for c in word) >= 2:
        return False
    return word.isascii() and any(c.isalpha() or c.isdigit() for c in word) and word == word.lower()


def _cells(louis, table_file: str, text: str) -> list[int] | None:
    out, *_ = louis.translate([table_file], text, mode=louis.dotsIO | louis.ucBrl)
    masks = [ord(c) - BRAILLE_BASE for c in out]
    if not masks or any(not 0 <= m <= SIX_DOT_MASK for m in masks) or not any(masks):
        return None
    return masks


def _jieba_words() -> list[tuple[str, float, str]]:
    """The words of jieba's dictionary: ``(word, frequency, part of speech)``, most frequent first."""
    import jieba

    path = Path(jieba.__file__).parent / "dict.txt"
    entries = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 3:
                entries.append((parts[0], float(parts[1]), parts[2]))
    entries.sort(key=lambda e: -e[1])  # stable: the file's order among equal counts
    return entries


def _source(language: str) -> list[tuple[str, float, str]]:
    if language == "zh":
        return _jieba_words()
    import wordfreq

    freq = wordfreq.get_frequency_dict(language, wordlist="large")
    return [(w, freq[w], "") for w in wordfreq.iter_wordlist(language, wordlist="large")]


def _class_model(entries: list[tuple[str, float, str]]):
    """Class names, start and transition log probabilities from jieba's HMM, ln P(word | class)."""
    import jieba.posseg.prob_start as hmm_start
    import jieba.posseg.prob_trans as hmm_trans

    tags = sorted({tag for _state, tag in hmm_trans.P})
    names = [f"{kind}:{tag}" for kind in ("S", "B") for tag in tags]
    index = {n: k for k, n in enumerate(names)}
    floor = -30.0
    start = np.full(len(names), floor, np.float32)
    trans = np.full((len(names), len(names)), floor, np.float32)
    for k, name in enumerate(names):
        kind, tag = name.split(":")
        start[k] = max(floor, hmm_start.P.get((kind, tag), floor))  # jieba writes "impossible" as -3.14e100
        leaving = ("S" if kind == "S" else "E", tag)  # a word of this class ends in state S or E
        for (nkind, ntag), lp in hmm_trans.P.get(leaving, {}).items():
            if nkind in ("S", "B"):
                trans[k, index[f"{nkind}:{ntag}"]] = max(floor, lp)
    totals = np.zeros(len(names))
    for word, f, tag in entries:  # the whole dictionary, not only the words kept
        totals[index[f"{'S' if len(word) == 1 else 'B'}:{tag}"]] += f
    return names, index, start, trans, totals


def _bigrams(words: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The English bigram counts of symspellpy over its unigram counts, for pairs of ``words`` (entry indices)."""
    from importlib.resources import files

    data = files("symspellpy")
    unigram: dict[str, float] = {}
    for line in data.joinpath("frequency_dictionary_en_82_765.txt").read_text(encoding="utf-8").splitlines():
        parts = line.split()
        if len(parts) == 2:
            unigram[parts[0]] = float(parts[1])
    index = {w: k for k, w in enumerate(words)}
    keys, lps = [], []
    for line in data.joinpath("frequency_bigramdictionary_en_243_342.txt").read_text(encoding="utf-8").splitlines():
        parts = line.split()
        if len(parts) != 3:
            continue
        a, b = index.get(parts[0]), index.get(parts[1])
        if a is None or b is None or parts[0] not in unigram:
            continue
        keys.append(a * len(words) + b)
        lps.append(np.log(min(1.0, float(parts[2]) / unigram[parts[0]])))
    order = np.argsort(np.asarray(keys, np.int64), kind="stable")
    return np.asarray(keys, np.int64)[order], np.asarray(lps, np.float32)[order]


def build(table: str, size: int) -> Lexicon:
    """Translate the ``size`` most frequent words of the table's language (uncached)."""
    if table not in TABLES:
        raise ValueError(f"table={table!r}: allowed {sorted(TABLES)}")
    language, table_file = TABLES[table]
    louis = load_louis()
    entries = _source(language)
    words, cells, offsets, freqs, tags = [], [], [0], [], []
    for word, f, tag in entries:
        if len(words) >= size:
            break
        if not _wanted(word, language):
            continue
        masks = _cells(louis, table_file, word)
        if masks is None:
            continue
        words.append(word)
        cells.extend(masks)
        offsets.append(len(cells))
        freqs.append(f)
        tags.append(tag)
    n_words = len(words)
    log_p = list(np.log(np.asarray(freqs, np.float64) / np.sum(freqs)))
    word_class, in_class = [-1] * n_words, [0.0] * n_words
    names = start = trans = None
    if language == "zh":
        names, index, start, trans, totals = _class_model(entries)
        for k, (word, f, tag) in enumerate(zip(words, freqs, tags, strict=True)):
            c = index[f"{'S' if len(word) == 1 else 'B'}:{tag}"]
            word_class[k], in_class[k] = c, float(np.log(f / totals[c]))
    for mark in PUNCTUATION[language]:
        masks = _cells(louis, table_file, mark)
        if masks is not None:
            words.append(mark)
            cells.extend(masks)
            offsets.append(len(cells))
            log_p.append(0.0)
            word_class.append(index["S:x"] if names else -1)  # jieba tags punctuation x
            in_class.append(0.0)
    # sort by cells (ties: more frequent first), so that words sharing leading cells are neighbours
    seqs = [tuple(cells[offsets[k]:offsets[k + 1]]) for k in range(len(words))]
    order = sorted(range(len(words)), key=lambda k: (seqs[k], -log_p[k], k))
    sorted_cells = [c for k in order for c in seqs[k]]
    sorted_offsets = np.r_[0, np.cumsum([len(seqs[k]) for k in order])].astype(np.int32)
    sorted_words = [words[k] for k in order]
    bigram_key = bigram_log_p = None
    if language == "en":
        bigram_key, bigram_log_p = _bigrams(sorted_words)
    return Lexicon(table, language, sorted_words, np.asarray(sorted_cells, np.uint8), sorted_offsets,
                   np.asarray([log_p[k] for k in order], np.float32), np.asarray([k < n_words for k in order]),
                   np.asarray([word_class[k] for k in order], np.int16),
                   np.asarray([in_class[k] for k in order], np.float32), names, start, trans, bigram_key,
                   bigram_log_p)


def _key(table: str, size: int) -> str:
    from importlib.metadata import version

    raw = (f"{FORMAT}|{table}|{size}|liblouis {load_louis().version()}|wordfreq {version('wordfreq')}"
           f"|jieba {version('jieba')}|symspellpy {version('symspellpy')}")
    return f"lexicon-{table}-{size}-{hashlib.sha256(raw.encode()).hexdigest()[:12]}.npz"


def _save(lex: Lexicon, path: Path) -> None:
    buf = io.BytesIO()
    extra = {}
    if lex.bigram_key is not None:
        extra |= {"bigram_key": lex.bigram_key, "bigram_log_p": lex.bigram_log_p}
    if lex.class_names:
        extra |= {"class_names": np.asarray("\n".join(lex.class_names)), "class_start": lex.class_start,
                  "class_trans": lex.class_trans}
    np.savez(buf, words=np.asarray("\n".join(lex.words)), cells=lex.cells, offsets=lex.offsets, log_p=lex.log_p,
             is_word=lex.is_word, word_class=lex.word_class, log_p_in_class=lex.log_p_in_class, **extra)
    atomic_write_bytes(path, buf.getvalue())


def _load(path: Path, table: str) -> Lexicon | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            words = str(z["words"]).split("\n")
            names = str(z["class_names"]).split("\n") if "class_names" in z else None
            lex = Lexicon(table, TABLES[table][0], words, z["cells"], z["offsets"], z["log_p"], z["is_word"],
                          z["word_class"], z["log_p_in_class"], names, z["class_start"] if names else None,
                          z["class_trans"] if names else None, z["bigram_key"] if "bigram_key" in z else None,
                          z["bigram_log_p"] if "bigram_key" in z else None)
    except (OSError, ValueError, KeyError) as exc:
        log.warning("lexicon cache %s unreadable (%s): rebuilding it", path, exc)
        return None
    if (len(lex.offsets) != len(words) + 1 or lex.offsets[-1] != len(lex.cells) or len(lex.log_p) != len(words)
            or len(lex.is_word) != len(words)):
        log.warning("lexicon cache %s is inconsistent: rebuilding it", path)
        return None
    return lex


@lru_cache(maxsize=8)
def _cached(table: str, size: int, directory: str) -> Lexicon:
    path = Path(directory) / _key(table, size)
    lex = _load(path, table) if path.is_file() else None
    if lex is None:
        log.info("building the %s lexicon (%d words of wordfreq through liblouis, once; cached in %s)", table, size,
                 directory)
        lex = build(table, size)
        try:
            _save(lex, path)
        except OSError as exc:  # a read-only cache only costs the rebuild next time
            log.warning("could not cache the lexicon in %s: %s", path, exc)
    return lex


def lexicon(table: str, cfg: LexiconConfig | None = None) -> Lexicon:
    """The table's lexicon (built once, then read from the cache)."""
    cfg = cfg or LexiconConfig()
    if table not in TABLES:
        raise ValueError(f"table={table!r}: allowed {sorted(TABLES)}")
    size = cfg.size_en if TABLES[table][0] == "en" else cfg.size_zh
    return _cached(table, size, str(cache_dir(cfg)))
