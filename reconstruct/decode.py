"""Decoding a line's cells into text (pure code; liblouis for every Braille rule).

Three decoders, one interface (:func:`make_decoder` → ``decode(masks, table) → Decoded``):

* ``noisy_channel`` (default): the most probable text given the observed cells,
  ``argmax_T  ln P(T) + ln P(cells | braille(T))``: a unigram language model over general word
  frequencies (:mod:`reconstruct.lexicon`, wordfreq) times the reader's cell error model
  (:mod:`reconstruct.channel`, learnt from the twin). Candidate words are matched against every span
  of the observed cells by their liblouis translation (a compiled scan that drops a word once it
  needs more than ``margin`` nats of errors, :func:`reconstruct._kernels.match_words`), a beam over the
  cell positions strings them into lines — English: ``[⠠] word (punct)* (⠀ [⠠] word (punct)*)*``;
  Chinese: words and punctuation with optional blank cells — and the best ``rescore`` lines are
  translated *whole* by liblouis and scored again against the cells, so rules that span words (a
  blank cell liblouis puts after 的, UEB's context rules) are liblouis's. Spans between observed
  blank cells also get liblouis's back-translation of what was read as an out-of-vocabulary
  candidate at a very low prior (numbers, names), so every line has an explanation.
* ``backtranslate``: liblouis back-translation of the cells as read (exact for UEB; lossy for
  Chinese, whose homophones share cells — 你好世界 comes back as 你好事介).
* ``llm``: the paper's decoder G, an OpenAI-compatible ``/chat/completions`` endpoint with a fixed
  prompt per language (:class:`LLMDecoder`); optional, never required.

Chinese results also carry the pinyin of the decoded Hanzi (pypinyin, tones as digits).

Bad input never raises in the middle of a run: no cells, cells no candidate explains within the
margin, an unknown table or a failing endpoint give a :class:`Decoded` flagged ``uncertain`` with the
best guess (the back-translation, or the Unicode braille itself) and the reason.
"""

from __future__ import annotations

import json
import logging
import math
import os
import urllib.request
from dataclasses import dataclass, field, replace

import numpy as np

from plates.liblouis import load_louis
from plates.translate import BRAILLE_BASE, TABLES, word_spans
from reconstruct._kernels import match_words
from reconstruct.channel import CellErrorModel
from reconstruct.lexicon import Lexicon, LexiconConfig, lexicon

log = logging.getLogger(__name__)
METHODS = ("noisy_channel", "backtranslate", "llm")
CAPITAL = 0x20  # UEB capital indicator, dot 6


@dataclass(frozen=True)
class Decoded:
    """A decoded line.

    Attributes:
        braille: the cells as read, Unicode braille.
        text: the decoded text.
        pinyin: for Chinese, the decoded Hanzi's pinyin (tone digits).
        lossy: the text is a lossy back-translation (Chinese homophones).
        uncertain: the decoder could not explain the cells and ``text`` is a best guess (see ``reason``).
        reason: why it is uncertain.
        confidence: the noisy-channel decoder's posterior share of the best line among those it rescored.
        method: which decoder produced it.
    """

    braille: str
    text: str
    pinyin: str | None = None
    lossy: bool = False
    uncertain: bool = False
    reason: str = ""
    confidence: float | None = None
    method: str = "backtranslate"


def braille_string(masks: list[int]) -> str:
    """Cells as Unicode braille."""
    return "".join(chr(BRAILLE_BASE + (m & 0x3F)) for m in masks)


def _pinyin(text: str) -> str:
    from pypinyin import Style, lazy_pinyin

    return " ".join(lazy_pinyin(text, style=Style.TONE3, neutral_tone_with_five=True))


def _backtranslate(masks: list[int], table_file: str) -> str:
    louis = load_louis()
    return louis.backTranslateString(["unicode.dis", table_file], braille_string(masks))


def decode_cells(masks: list[int], table: str) -> Decoded:
    """Back-translate a line's cells with the plate's liblouis table (the ``backtranslate`` decoder)."""
    braille = braille_string(masks)
    if table not in TABLES:
        return Decoded(braille, braille, uncertain=True, reason=f"unknown table {table!r} (allowed {sorted(TABLES)})")
    language, table_file = TABLES[table]
    if not any(m & 0x3F for m in masks):
        return Decoded(braille, "", "" if language == "zh" else None, language == "zh", True, "no dots read")
    text = _backtranslate(masks, table_file)
    if language == "en":
        return Decoded(braille=braille, text=text)
    return Decoded(braille=braille, text=text, pinyin=_pinyin(text), lossy=True)


@dataclass
class NoisyChannelConfig:
    """The noisy-channel decoder's search and priors (log probabilities in nats)."""

    lm_weight: float = 1.0  # weight of ln P(text) against the cell log-likelihood
    margin: float = 14.0  # a candidate word may fall at most this far below a perfect fit of its cells
    per_span: int = 3  # candidates kept per (start, end) span of cells (4: the same lines read, 30 % slower)
    beam: int = 6  # partial lines kept per cell position and grammar state
    rescore: int = 16  # complete lines translated whole by liblouis and scored again
    context: bool = True  # the lexicon's context model (English word bigrams, Chinese class bigrams) in the beam
    # λ in P(w | h) = λ P_context(w | h) + (1 − λ) P_unigram(w), selected on the offline plates only
    # (scripts/select_context_weight.py): the English word bigram helps; the Chinese class bigram did not
    context_weight_en: float = 0.1
    context_weight_zh: float = 0.0
    pad: int = 3  # blank cells assumed after the last read cell (a last cell read blank is dropped)
    capital_first: float = 0.9  # P(a line's first word is capitalised)
    capital_inside: float = 0.03  # P(a later word is capitalised)
    punct_log_p: float = -5.0  # ln P(a punctuation mark after a word)
    blank_log_p_zh: float = -3.5  # ln P(a blank cell between two Chinese words)
    oov_log_p: float = -8.0  # ln P(an out-of-vocabulary span here), read as liblouis back-translates it…
    oov_cell_log_p: float = -4.1589  # … times ln P of each of its cells, uniform over the 64 cells (ln 1/64)
    word_bonus: float = 0.0  # nats added per word: the unigram model's price of a word boundary, calibrated
    shortfall_sigmas: float = 4.0  # flag a line whose cells need more errors than the model expects + this many σ
    shortfall_slack: float = 3.0  # … + these nats

    def __post_init__(self) -> None:
        checks = {"lm_weight": (0.0, 10.0), "margin": (1.0, 100.0), "capital_first": (0.0, 1.0),
                  "context_weight_en": (0.0, 0.99), "context_weight_zh": (0.0, 0.99),
                  "capital_inside": (0.0, 1.0), "shortfall_sigmas": (0.0, 100.0), "shortfall_slack": (0.0, 1e4)}
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"decode.noisy_channel.{name}={v}: allowed {lo}..{hi}")
        for name in ("per_span", "beam", "rescore"):
            if not 1 <= getattr(self, name) <= 256:
                raise ValueError(f"decode.noisy_channel.{name}={getattr(self, name)}: allowed 1..256")
        if not 0 <= self.pad <= 16:
            raise ValueError(f"decode.noisy_channel.pad={self.pad}: allowed 0..16")
        for name in ("punct_log_p", "blank_log_p_zh", "oov_log_p", "oov_cell_log_p"):
            if getattr(self, name) > 0:
                raise ValueError(f"decode.noisy_channel.{name}={getattr(self, name)}: a log probability is ≤ 0")


# grammar states of the beam
_START, _SPACE, _CAP, _WORD, _PUNCT = range(5)
_KIND_WORD, _KIND_PUNCT = range(2)


class NoisyChannelDecoder:
    """``argmax_T ln P(T) + ln P(cells | T)`` over liblouis translations of lexicon words (module docstring)."""

    method = "noisy_channel"

    def __init__(self, model: CellErrorModel, cfg: NoisyChannelConfig | None = None,
                 lexicon_cfg: LexiconConfig | None = None):
        self.model, self.cfg, self.lexicon_cfg = model, cfg or NoisyChannelConfig(), lexicon_cfg or LexiconConfig()
        self.LL = model.log_likelihood()
        self.best = self.LL.max(0)
        P = model.probabilities()
        short = self.best[None, :] - self.LL  # (true, observed): nats of errors an observation costs
        self._short_mean = (P * short).sum(1)
        self._short_var = np.maximum((P * short**2).sum(1) - self._short_mean**2, 0.0)
        self._buffers = (np.empty(200_000, np.int32), np.empty(200_000, np.int32), np.empty(200_000, np.float64))
        self._bigram_cache: dict = {}

    # -- public -------------------------------------------------------------------------------------------
    def decode(self, masks: list[int], table: str) -> Decoded:
        """The most probable text of the cells (never raises for bad cells or tables: see ``uncertain``)."""
        braille = braille_string(masks)
        if table not in TABLES:
            return Decoded(braille, braille, uncertain=True, method=self.method,
                           reason=f"unknown table {table!r} (allowed {sorted(TABLES)})")
        language = TABLES[table][0]
        obs = [int(m) & 0x3F for m in masks]
        if not any(obs):
            return Decoded(braille, "", "" if language == "zh" else None, False, True, "no dots read", None,
                           self.method)
        lex = lexicon(table, self.lexicon_cfg)
        lines = self._search(obs, lex, table)
        if not lines:
            guess = decode_cells(masks, table)
            return replace(guess, uncertain=True, reason="no line of the lexicon explains the cells within the margin",
                           method=self.method)
        scored = self._rescore(obs, lines, table)
        totals = np.array([s for s, *_ in scored])
        # explanations that need more reader errors than the error model makes plausible lose to any that
        # does not (an out-of-vocabulary number beats a string of words read through five wrong dots)
        plausible = np.array([short <= limit for _s, _t, short, _o, limit in scored])
        pick = int(np.argmax(np.where(plausible, totals, -np.inf))) if plausible.any() else int(np.argmax(totals))
        _total, text, shortfall, oov, expected = scored[pick]
        w = np.exp(totals - totals.max())
        conf = float(w[pick] / w.sum())
        reason = ""
        if oov:
            reason = "a span no lexicon word explains was back-translated as read"
        elif shortfall > expected:
            reason = (f"the best line needs {shortfall:.1f} nats of cell errors; the reader's error model expects at "
                      f"most {expected:.1f}")
        return Decoded(braille, text, _pinyin(text) if language == "zh" else None, False, bool(reason), reason,
                       round(conf, 4), self.method)

    # -- search -------------------------------------------------------------------------------------------
    def _candidates(self, ext: np.ndarray, lex: Lexicon) -> dict[int, list[tuple]]:
        """Per start position: ``(end, kind, entry, channel, lm)`` of the lexicon's best fits."""
        cfg = self.cfg
        out_i, out_w, out_s = self._buffers
        m = match_words(lex.cells, lex.offsets, lex.lcp, ext, self.LL, self.best, cfg.margin, out_i, out_w, out_s)
        if m > len(out_i):  # a pathological line: grow the buffers and scan again
            self._buffers = out_i, out_w, out_s = (np.empty(m, np.int32), np.empty(m, np.int32), np.empty(m))
            m = match_words(lex.cells, lex.offsets, lex.lcp, ext, self.LL, self.best, cfg.margin, out_i, out_w,
                            out_s)
        i, w, s = out_i[:m].astype(np.int64), out_w[:m].astype(np.int64), out_s[:m]
        length = (lex.offsets[w + 1] - lex.offsets[w]).astype(np.int64)
        is_word = lex.is_word[w]
        lm = np.where(is_word, cfg.lm_weight * lex.log_p[w].astype(np.float64) + cfg.word_bonus, cfg.punct_log_p)
        total = s + lm
        span = i * (len(ext) + 1) + i + length
        order = np.lexsort((-total, span))
        span_sorted = span[order]
        first = np.r_[0, np.flatnonzero(np.diff(span_sorted)) + 1]
        rank = np.arange(len(order)) - np.repeat(first, np.diff(np.r_[first, len(order)]))
        keep = order[rank < cfg.per_span]
        found: dict[int, list[tuple]] = {}
        for k in keep.tolist():
            kind = _KIND_WORD if is_word[k] else _KIND_PUNCT
            found.setdefault(int(i[k]), []).append((int(i[k] + length[k]), kind, int(w[k]), float(s[k]), float(lm[k])))
        return found

    def _oov(self, obs: list[int], table: str) -> dict[int, list[tuple]]:
        """Back-translations of the spans between observed blank cells, as out-of-vocabulary candidates."""
        found: dict[int, list[tuple]] = {}
        table_file = TABLES[table][1]
        for k, j in word_spans(obs):
            text = _backtranslate(obs[k:j], table_file)
            ch = float(sum(self.LL[o, o] for o in obs[k:j]))
            found.setdefault(k, []).append((j, _KIND_WORD, text, ch,
                                            self.cfg.oov_log_p + self.cfg.oov_cell_log_p * (j - k)))
        return found

    def _search(self, obs: list[int], lex: Lexicon, table: str) -> list[tuple]:
        """Complete lines from the beam, best first, distinct texts: ``(lattice score, ln P(text), text, oov, pieces)``.

        Beam over cell positions; at each position and grammar state the best ``beam`` partial lines
        are extended, and an extension that falls more than ``margin`` below the best one reaching the
        same position and state is not kept.
        """
        cfg = self.cfg
        zh = lex.language == "zh"
        ext = np.asarray(obs + [0] * cfg.pad, np.int64)
        n = len(ext)
        cands = self._candidates(ext, lex)
        for k, extra in self._oov(obs, table).items():
            cands.setdefault(k, []).extend(extra)
        tail = np.r_[np.cumsum(self.LL[0, ext][::-1])[::-1], 0.0]  # ln P(ext[j:] | blank cells)
        lp_cap = {_START: math.log(max(cfg.capital_first, 1e-12)), _SPACE: math.log(max(cfg.capital_inside, 1e-12))}
        lp_low = {_START: math.log(max(1 - cfg.capital_first, 1e-12)),
                  _SPACE: math.log(max(1 - cfg.capital_inside, 1e-12))}
        blank_lp = cfg.blank_log_p_zh if zh else 0.0
        # tokens from each start: (end, is_punct, piece, channel + prior, prior, oov), best first
        tokens: dict[int, list[tuple]] = {}
        for i, found in cands.items():
            toks = []
            for j, kind, entry, ch, lm in found:
                oov = isinstance(entry, str)
                piece = (entry, -2) if oov else (lex.words[entry], entry)
                toks.append((j, kind == _KIND_PUNCT, piece, ch + lm, lm, oov))
            toks.sort(key=lambda t: -t[3])
            tokens[i] = toks
        bonus, next_ctx, bound = self._context(lex)
        # beams[j][state] = list of (score, ln P(text), chain, oov, context); chain = (piece, parent)
        beams: list[dict[int, list]] = [dict() for _ in range(n + 1)]
        best: list[dict[int, float]] = [dict() for _ in range(n + 1)]
        beams[0][_START] = [(0.0, 0.0, None, False, -1)]
        finals: list[tuple] = []
        margin = cfg.margin

        def push(j: int, state: int, score: float, hyp: tuple) -> bool:
            top = best[j].get(state, -math.inf)
            if score < top - margin:
                return False
            if score > top:
                best[j][state] = score
            beams[j].setdefault(state, []).append(hyp)
            return True

        for i in range(n + 1):
            toks = tokens.get(i, ())
            for state, hyps in beams[i].items():
                floor = best[i].get(state, 0.0) - margin
                hyps = sorted((h for h in hyps if h[0] >= floor), key=lambda h: -h[0])[:cfg.beam]
                after_word = state in (_WORD, _PUNCT)
                for score, lmw, chain, oov, _ctx in hyps:
                    if after_word:
                        finals.append((score + tail[i], lmw, chain, oov))
                if i >= n:
                    continue
                if after_word:  # a blank cell
                    v = self.LL[0, ext[i]] + blank_lp
                    for score, lmw, chain, oov, ctx in hyps:
                        if not push(i + 1, _SPACE, score + v, (score + v, lmw, ((" " if not zh else "", -1), chain),
                                                               oov, ctx)):
                            break
                if not zh and state in (_START, _SPACE):  # UEB's capital indicator
                    v = self.LL[CAPITAL, ext[i]] + lp_cap[state]
                    for score, lmw, chain, oov, ctx in hyps:
                        if not push(i + 1, _CAP, score + v, (score + v, lmw + lp_cap[state], chain, oov, ctx)):
                            break
                takes_word = zh or state in (_START, _SPACE, _CAP)
                low = lp_low[state] if not zh and state in lp_low else 0.0
                for j, is_punct, piece, total, prior, t_oov in toks:
                    if is_punct:
                        if not after_word:
                            continue
                        new_state, add, extra_lm = _PUNCT, total, prior
                    else:
                        if not takes_word:
                            continue
                        new_state, add, extra_lm = _WORD, total + low, prior + low
                        if state == _CAP:
                            piece = (piece[0][:1].upper() + piece[0][1:], piece[1])
                    entry = piece[1]
                    ctx_out = next_ctx(entry, is_punct)
                    scored = entry >= 0 and not is_punct
                    top = bound(entry) if scored else 0.0  # no context lifts this token higher
                    for score, lmw, chain, oov, ctx in hyps:  # best first: stop once even the bound fails
                        if score + add + top < best[j].get(new_state, -math.inf) - margin:
                            break
                        b = bonus(ctx, entry) if scored else 0.0
                        v = score + add + b
                        push(j, new_state, v, (v, lmw + extra_lm + b, (piece, chain), oov or t_oov, ctx_out))
        finals.sort(key=lambda f: -f[0])
        lines, seen = [], set()
        for score, lmw, chain, oov in finals:
            pieces = []
            while chain is not None:
                pieces.append(chain[0])
                chain = chain[1]
            pieces.reverse()
            text = "".join(t for t, _ in pieces).strip()
            if text and text not in seen:
                seen.add(text)
                lines.append((score, lmw, text, oov, pieces))
            if len(lines) >= cfg.rescore:
                break
        return lines

    def _context(self, lex: Lexicon):
        """The context model as ``bonus(context, entry)``, ``next(entry, is_punct)`` and ``bound(entry)``.

        ``bonus`` is ln P(w | h) − ln P(w) of the interpolated model, ``next`` the context a token leaves
        and ``bound`` the largest bonus any context can give the entry. English: the context is the
        previous word (none at the start, after punctuation or an out-of-vocabulary span) and
        P(w | h) = λ P_bigram + (1 − λ) P(w); Chinese: the previous word's class,
        P(w | h) = λ P(c | c') P(w | c) + (1 − λ) P(w).
        """
        cfg = self.cfg
        zh = lex.language == "zh"
        on = cfg.context and (lex.class_names if zh else lex.bigram_key is not None)
        lam = cfg.context_weight_zh if zh else cfg.context_weight_en
        if not on or lam <= 0.0:
            return (lambda ctx, entry: 0.0), (lambda entry, is_punct: -1), (lambda entry: 0.0)
        log_lam, log_rest = math.log(lam), math.log1p(-lam)
        w = cfg.lm_weight
        uni = lex.log_p

        def mix(x: float) -> float:  # ln(e^x + e^log_rest), scaled like the rest of the language model
            hi, lo = (x, log_rest) if x > log_rest else (log_rest, x)
            return w * (hi + math.log1p(math.exp(lo - hi)))

        if zh:
            cls, start, trans, in_class = lex.word_class, lex.class_start, lex.class_trans, lex.log_p_in_class

            def bonus(ctx: int, entry: int) -> float:
                c = cls[entry]
                lc = float(start[c] if ctx < 0 else trans[ctx, c]) + float(in_class[entry])
                return mix(log_lam + lc - float(uni[entry]))

            top_class = float(np.max(trans)) if trans is not None else 0.0
            top_class = max(top_class, float(np.max(start)))

            def bound(entry: int) -> float:
                return mix(log_lam + top_class + float(in_class[entry]) - float(uni[entry]))

            return bonus, (lambda entry, is_punct: int(cls[entry]) if entry >= 0 else -1), bound
        key = id(lex)
        if self._bigram_cache.get("key") != key:
            self._bigram_cache = {"key": key, "table": dict(zip(lex.bigram_key.tolist(), lex.bigram_log_p.tolist(),
                                                                  strict=True))}
        table, n = self._bigram_cache["table"], len(lex)

        def bonus(ctx: int, entry: int) -> float:
            if ctx < 0:
                return 0.0
            lp = table.get(ctx * n + entry)
            return w * log_rest if lp is None else mix(log_lam + lp - float(uni[entry]))

        def bound(entry: int) -> float:  # a bigram probability is at most 1
            return max(0.0, mix(log_lam - float(uni[entry])))

        return bonus, (lambda entry, is_punct: -1 if is_punct or entry < 0 else entry), bound

    def _rescore(self, obs: list[int], lines, table: str) -> list[tuple[float, str, float, bool, float]]:
        """Each line translated whole by liblouis: ``(total, text, shortfall, oov, plausible shortfall)``.

        The shortfall is how far the cells' fit falls below a perfect one (``Σ best[o] − LL[t, o]``, nats:
        the reader errors the line needs); the plausible shortfall is its mean under the error model
        for the line's cells plus ``shortfall_sigmas`` standard deviations plus ``shortfall_slack``.
        """
        louis = load_louis()
        table_file = TABLES[table][1]
        out = []
        for _score, lmw, text, oov, _pieces in lines:
            res, *_ = louis.translate([table_file], text, mode=louis.dotsIO | louis.ucBrl)
            cells = [ord(c) - BRAILLE_BASE for c in res]
            if any(not 0 <= c <= 0x3F for c in cells):
                continue
            n = max(len(cells), len(obs))
            t = np.asarray(cells + [0] * (n - len(cells)))
            o = np.asarray(obs + [0] * (n - len(obs)))
            ch = float(self.LL[t, o].sum())
            perfect = float(self.best[o].sum())
            plausible = (float(self._short_mean[t].sum()) + self.cfg.shortfall_sigmas
                         * math.sqrt(float(self._short_var[t].sum())) + self.cfg.shortfall_slack)
            out.append((ch + lmw, text, perfect - ch, oov, plausible))
        if not out:  # nothing liblouis could write whole: keep the lattice's own scores
            out = [(s, text, 0.0, oov, math.inf) for s, _lmw, text, oov, _pieces in lines]
        return out


PROMPTS = {
    "en": ("You read English Braille (UEB grade 2). The user gives one line of Braille cells as Unicode "
           "braille patterns, reconstructed from tactile images; some cells may be wrong. Reply with the most "
           "plausible English text of the line and nothing else."),
    "zh": ("你阅读中国国家通用盲文。用户给出一行由触觉图像重建的盲文（Unicode 盲文点字），其中个别方可能有误。"
           "只回复这一行最可能的中文文字，不要解释。"),
}


@dataclass
class LLMConfig:
    """An OpenAI-compatible chat endpoint; ``base_url`` null disables the LLM decoder."""

    base_url: str | None = None
    model: str = "gpt-4o-mini"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 30.0
    temperature: float = 0.0
    prompts: dict[str, str] = field(default_factory=lambda: dict(PROMPTS))


class LLMDecoder:
    """The paper's decoder G: a fixed prompt per language, one request per line."""

    def __init__(self, cfg: LLMConfig):
        if not cfg.base_url:
            raise ValueError("llm.base_url is not set: the LLM decoder needs an OpenAI-compatible endpoint")
        self.cfg = cfg

    def decode(self, masks: list[int], language: str) -> str:
        """The endpoint's reading of a line (raises ``RuntimeError`` naming the endpoint on failure)."""
        if language not in self.cfg.prompts:
            raise ValueError(f"language={language!r}: no prompt (have {sorted(self.cfg.prompts)})")
        body = {"model": self.cfg.model, "temperature": self.cfg.temperature,
                "messages": [{"role": "system", "content": self.cfg.prompts[language]},
                             {"role": "user", "content": braille_string(masks)}]}
        req = urllib.request.Request(self.cfg.base_url.rstrip("/") + "/chat/completions",
                                     data=json.dumps(body).encode(), method="POST",
                                     headers={"Content-Type": "application/json"})
        key = os.environ.get(self.cfg.api_key_env)
        if key:
            req.add_header("Authorization", f"Bearer {key}")
        try:
            with urllib.request.urlopen(req, timeout=self.cfg.timeout_s) as resp:
                data = json.loads(resp.read().decode())
            return str(data["choices"][0]["message"]["content"]).strip()
        except (OSError, KeyError, IndexError, ValueError) as exc:
            raise RuntimeError(f"LLM decoder at {self.cfg.base_url}: {type(exc).__name__}: {exc}") from None

    def decode_line(self, masks: list[int], table: str) -> Decoded:
        """The endpoint's reading as a :class:`Decoded`; a failing endpoint gives the back-translation, uncertain."""
        braille = braille_string(masks)
        language = TABLES[table][0] if table in TABLES else None
        if language is None or language not in self.cfg.prompts:
            guess = decode_cells(masks, table)
            return replace(guess, uncertain=True, method="llm", reason=f"no LLM prompt for table {table!r}")
        try:
            text = self.decode(masks, language)
        except RuntimeError as exc:
            guess = decode_cells(masks, table)
            return replace(guess, uncertain=True, method="llm", reason=str(exc))
        return Decoded(braille, text, _pinyin(text) if language == "zh" else None, method="llm")


@dataclass
class DecodeConfig:
    """Which decoder Table II's line accuracy uses, and the noisy-channel decoder's parts."""

    method: str = "noisy_channel"  # one of METHODS; the others are reported beside it where available
    error_model: str | None = None  # a cell_errors.json; null: learnt in the run from fit_plates
    fit_plates: list[str] = field(default_factory=lambda: ["en03", "zh03"])  # validation plates (never read online)
    noisy_channel: NoisyChannelConfig = field(default_factory=NoisyChannelConfig)
    lexicon: LexiconConfig = field(default_factory=LexiconConfig)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"decode.method={self.method!r}: allowed {list(METHODS)}")
        if self.method == "noisy_channel" and self.error_model is None and not self.fit_plates:
            raise ValueError("decode.fit_plates=[]: the noisy-channel decoder needs validation plates to learn its "
                             "cell error model from, or decode.error_model=<a cell_errors.json>")


def normalise_text(text: str, language: str) -> str:
    """The form two texts are compared in.

    Unicode NFKC (full-width punctuation → ASCII), then English: runs of whitespace → one space,
    stripped; Chinese: every whitespace removed. Case and punctuation are kept (Braille encodes both).
    """
    import unicodedata

    t = unicodedata.normalize("NFKC", text)
    return "".join(t.split()) if language == "zh" else " ".join(t.split())


def text_errors(decoded: str, truth: str, language: str) -> tuple[int, int]:
    """``(edits, characters)``: Levenshtein distance between the normalised texts and the truth's length."""
    from rapidfuzz.distance import Levenshtein

    a, b = normalise_text(decoded, language), normalise_text(truth, language)
    return Levenshtein.distance(a, b), len(b)
