"""Decoding a line's cells (pure code, liblouis for back-translation).

* English: liblouis back-translation with the plate's table (UEB is exactly reversible).
* Chinese: liblouis back-translates to Hanzi, which is **lossy** (homophones share cells:
  你好世界 comes back as 你好事介), so the reading is reported as pinyin syllables of that Hanzi
  (pypinyin, tone marks as digits) and the Hanzi are flagged ``lossy``; line accuracy for Chinese is
  measured on cells, which is what the plate encodes.
* Optional: the paper's LLM decoder — an OpenAI-compatible ``/chat/completions`` endpoint with a
  fixed prompt per language (:class:`LLMDecoder`); nothing requires it.
"""

from __future__ import annotations

import json
import os
import urllib.request
from dataclasses import dataclass, field

from plates.liblouis import load_louis
from plates.translate import BRAILLE_BASE, TABLES


@dataclass(frozen=True)
class Decoded:
    """A decoded line."""

    braille: str
    text: str
    pinyin: str | None = None
    lossy: bool = False


def braille_string(masks: list[int]) -> str:
    """Cells as Unicode braille."""
    return "".join(chr(BRAILLE_BASE + (m & 0x3F)) for m in masks)


def decode_cells(masks: list[int], table: str) -> Decoded:
    """Back-translate a line's cells with the plate's liblouis table."""
    if table not in TABLES:
        raise ValueError(f"table={table!r}: allowed {sorted(TABLES)}")
    louis = load_louis()
    language, table_file = TABLES[table]
    braille = braille_string(masks)
    if not masks:
        return Decoded(braille="", text="", pinyin="" if language == "zh" else None, lossy=language == "zh")
    text = louis.backTranslateString(["unicode.dis", table_file], braille)  # Unicode braille in via the display table
    if language == "en":
        return Decoded(braille=braille, text=text)
    from pypinyin import Style, lazy_pinyin

    syllables = lazy_pinyin(text, style=Style.TONE3, neutral_tone_with_five=True)
    return Decoded(braille=braille, text=text, pinyin=" ".join(syllables), lossy=True)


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
