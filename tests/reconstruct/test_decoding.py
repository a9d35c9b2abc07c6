"""The noisy-channel decoder, its cell error model and lexicons, the text metrics, braille-decode."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plates.translate import translate
from reconstruct._kernels import common_prefixes, match_words
from reconstruct.channel import BITS, CellErrorModel, confusion_counts, fit, shift_left, shift_right
from reconstruct.decode import (
    DecodeConfig,
    LLMConfig,
    LLMDecoder,
    NoisyChannelConfig,
    NoisyChannelDecoder,
    decode_cells,
    normalise_text,
    text_errors,
)
from reconstruct.lexicon import LexiconConfig, lexicon
from tests.fixtures.llm_stub import llm_stub

EN, ZH = "en-ueb-g2", "zhcn-cbs"
TWIN_LIKE = CellErrorModel([0.01] * 6, [0.002] * 6, 0.001)  # misses dominate, as on the twin's plates


def cells(text: str, table: str = EN) -> list[int]:
    return list(translate(text, table).masks)


@pytest.fixture(scope="module")
def decoder():
    return NoisyChannelDecoder(TWIN_LIKE)


# -- the cell error model -----------------------------------------------------------------------------------------


def test_channel_probabilities_are_the_stated_mixture():
    m = CellErrorModel([0.1, 0.2, 0.0, 0.0, 0.0, 0.05], [0.01] * 6, 0.04)
    P = m.probabilities()
    assert np.allclose(P.sum(1), 1.0)
    # ⠃ (dots 1, 2) read as ⠃: kept whole, nothing added (0.96 of cells) — or shifted left, which leaves a blank
    # cell that needs dots 1 and 2 added; shifted right it holds dots 4 and 5, which never go missing here
    plain = 0.9 * 0.8 * 0.99**4
    shifted_left = 0.01 * 0.01 * 0.99**4
    assert P[0b11, 0b11] == pytest.approx(0.96 * plain + 0.02 * shifted_left + 0.02 * 0.0, rel=1e-12)
    assert shift_left(0b111000) == 0b111 and shift_right(0b101) == 0b101000


def test_fit_counts_misses_additions_and_shifts_with_a_jeffreys_prior():
    pairs = [([0b000011, 0b000001, 0b000000], [0b000001, 0b001000, 0b100000]),  # miss dot 2; shift; add dot 6
             ([0b000111], [0b000111, 0b000001])]  # right, and a spurious trailing cell (adds dot 1)
    c = confusion_counts(pairs)
    assert c["cells"] == 5 and c["wrong_cells"] == 4 and c["shifted_cells"] == 1
    assert c["dots_missed"] == [0, 1, 0, 0, 0, 0] and c["dots_added"] == [1, 0, 0, 0, 0, 1]
    assert c["dots_there"] == [2, 2, 1, 0, 0, 0]
    m = fit(pairs)
    assert m.miss[1] == pytest.approx(1.5 / 3) and m.miss[3] == pytest.approx(0.5 / 1)  # (k + ½) / (n + 1)
    assert m.add[5] == pytest.approx(1.5 / 5) and m.shift == pytest.approx(1.5 / 6)
    with pytest.raises(ValueError, match="no cells"):
        fit([])


def test_scaling_to_a_cell_accuracy_and_sampling_follow_the_model(tmp_path):
    cs = cells("Press the button for the lift")
    m = TWIN_LIKE.at_accuracy(0.886, cs)
    assert m.cell_accuracy(cs) == pytest.approx(0.886, abs=1e-6)
    assert m.miss[0] / m.add[0] == pytest.approx(5.0)  # the shape of the errors is kept
    rng = np.random.default_rng(0)
    reads = [m.sample(cs, rng) for _ in range(600)]
    right = sum(sum(a == b for a, b in zip(r, cs, strict=False)) for r in reads) / (600 * len(cs))
    assert right == pytest.approx(0.886, abs=0.01)
    there = sum(int(BITS[c].sum()) for c in cs) * 600
    missed = sum(int(((BITS[c] == 1) & (BITS[r] == 0)).sum()) for rd in reads for c, r in zip(cs, rd, strict=False))
    assert missed / there == pytest.approx(m.miss[0] * (1 - m.shift), rel=0.15)
    assert m.sample(cs, np.random.default_rng(5)) == m.sample(cs, np.random.default_rng(5))
    m.save(tmp_path / "m.json")
    assert CellErrorModel.load(tmp_path / "m.json").miss == m.miss
    (tmp_path / "bad.json").write_text(json.dumps({"miss": [0.1] * 6}))
    with pytest.raises(ValueError, match="add"):
        CellErrorModel.load(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError, match="cell_errors.json"):
        CellErrorModel.load(tmp_path / "none.json")
    with pytest.raises(ValueError, match="six rates"):
        CellErrorModel([0.1] * 5)


# -- lexicons and the compiled scan -------------------------------------------------------------------------------


def test_match_words_equals_a_brute_force_scan():
    rng = np.random.default_rng(1)
    words = sorted({tuple(rng.integers(0, 64, rng.integers(1, 5)).tolist()) for _ in range(300)})
    flat = np.asarray([c for w in words for c in w], np.uint8)
    offsets = np.r_[0, np.cumsum([len(w) for w in words])].astype(np.int32)
    lcp = common_prefixes(flat, offsets)
    for k in range(1, len(words)):
        a, b = words[k - 1], words[k]
        n = 0
        while n < min(len(a), len(b)) and a[n] == b[n]:
            n += 1
        assert lcp[k] == n
    LL = TWIN_LIKE.log_likelihood()
    best = LL.max(0)
    obs = rng.integers(0, 64, 12)
    obs[3:6] = words[40][:3] if len(words[40]) >= 3 else obs[3:6]
    out = (np.empty(100000, np.int32), np.empty(100000, np.int32), np.empty(100000))
    m = match_words(flat, offsets, lcp, obs, LL, best, 9.0, *out)
    got = {(int(i), int(w)): float(s) for i, w, s in zip(out[0][:m], out[1][:m], out[2][:m], strict=True)}
    want = {}
    for w, cs in enumerate(words):
        for i in range(len(obs) - len(cs) + 1):
            v = [LL[c, obs[i + k]] for k, c in enumerate(cs)]
            shortfalls = np.cumsum([x - best[obs[i + k]] for k, x in enumerate(v)])
            if (shortfalls >= -9.0).all():
                want[i, w] = float(sum(v))
    assert got.keys() == want.keys() and len(want) > 20
    assert all(got[k] == pytest.approx(want[k]) for k in want)


def test_lexicons_come_from_liblouis_and_are_cached(tmp_path, monkeypatch):
    cfg = LexiconConfig(size_en=3000, size_zh=3000, cache_dir=str(tmp_path))
    en = lexicon(EN, cfg)
    k = en.words.index("the")
    assert en.entry_cells(k) == cells("the") == [0b101110]  # UEB's wordsign for "the", from liblouis
    seqs = [tuple(en.entry_cells(i)) for i in range(len(en))]
    assert seqs == sorted(seqs) and en.is_word.sum() >= 2900 and not en.is_word[en.words.index(",")]
    assert en.bigram_key is not None and len(en.bigram_key) > 10000
    zh = lexicon(ZH, cfg)
    assert zh.class_names and zh.class_trans.shape == (len(zh.class_names),) * 2
    assert zh.entry_cells(zh.words.index("我们")) == cells("我们", ZH)
    assert len(list(tmp_path.glob("lexicon-*.npz"))) == 2
    import reconstruct.lexicon as lx

    lx._cached.cache_clear()
    monkeypatch.setattr(lx, "build", lambda *a: (_ for _ in ()).throw(AssertionError("rebuilt")))
    assert lexicon(EN, cfg).words == en.words  # read back from the cache
    lx._cached.cache_clear()
    cache = next(tmp_path.glob("lexicon-en-*.npz"))
    cache.write_bytes(b"not an npz")
    monkeypatch.undo()
    assert lexicon(EN, cfg).words == en.words  # an unreadable cache is rebuilt
    lx._cached.cache_clear()
    with pytest.raises(ValueError, match="size_en=5"):
        LexiconConfig(size_en=5)


# -- the decoder --------------------------------------------------------------------------------------------------


def test_true_cells_of_unseen_sentences_decode_exactly(decoder):
    for text in ("Please close the gate behind you", "The library opens at nine", "Keep this door locked"):
        d = decoder.decode(cells(text), EN)
        assert d.text == text and not d.uncertain and d.method == "noisy_channel"
    d = decoder.decode(cells("你好世界", ZH), ZH)
    assert d.text == "你好世界" and d.pinyin.split()[:2] == ["ni3", "hao3"]  # back-translation: 你好事介
    assert decode_cells(cells("你好世界", ZH), ZH).text == "你好事介"


def test_misread_dots_are_repaired_from_the_language(decoder):
    truth = cells("Press the button for the lift")
    read = list(truth)
    read[11] &= ~0b000100  # "button": a dot of 't' missed
    read[22] &= ~0b000001  # "lift": a dot missed
    assert decode_cells(read, EN).text != "Press the button for the lift"
    assert decoder.decode(read, EN).text == "Press the button for the lift"
    repaired = 0
    for text in ("欢迎光临", "小心地滑"):  # every single missed dot of two signs the project never saw
        truth = cells(text, ZH)
        reads = [[c & ~(1 << d) if k == i else c for k, c in enumerate(truth)]
                 for i, ci in enumerate(truth) for d in range(6) if ci >> d & 1]
        repaired += sum(decoder.decode(r, ZH).text == text for r in reads)
        assert sum(decode_cells(r, ZH).text == text for r in reads) == 0
    assert repaired >= 40  # of 56 (measured 46)


def test_bad_input_gives_an_uncertain_best_guess_never_an_exception(decoder):
    d = decoder.decode([0, 0], EN)
    assert d.uncertain and d.text == "" and "no dots" in d.reason
    d = decoder.decode([1, 3], "xx-none")
    assert d.uncertain and d.text == "⠁⠃" and "unknown table" in d.reason
    rng = np.random.default_rng(2)
    for _ in range(5):
        junk = rng.integers(0, 64, 30).tolist()
        d = decoder.decode(junk, EN)
        assert isinstance(d.text, str) and d.confidence is not None
    for text in ("Open in 2026", "Dial 4711 today", "Call 0800 123 456"):  # numbers: no lexicon word explains them
        d = decoder.decode(cells(text), EN)
        assert d.text == text and d.uncertain and "back-translated" in d.reason
    d = decoder.decode(junk, ZH)
    assert isinstance(d.text, str)


def test_the_word_bigram_repairs_what_the_unigram_cannot():
    # ⠠⠞⠥⠗⠝⠀⠷⠋⠀⠮⠀⠇⠊⠣⠞…: "light"'s ⠇ losing dot 2 reads ⠅ ("k"), which the unigram repairs to "might";
    # "the" ⠮ losing dot 4 reads ⠦, the wordsign "his"; the bigram counts ("the light", "off the") undo both
    plain = NoisyChannelDecoder(TWIN_LIKE, NoisyChannelConfig(context=False))
    with_context = NoisyChannelDecoder(TWIN_LIKE, NoisyChannelConfig(context_weight_en=0.5))
    text = "Turn off the light when you leave"
    for k, dot in ((11, 1), (9, 3)):
        read = cells(text)
        read[k] &= ~(1 << dot)
        assert plain.decode(read, EN).text != text
        assert with_context.decode(read, EN).text == text
    zh = NoisyChannelDecoder(TWIN_LIKE, NoisyChannelConfig(context_weight_zh=0.0)).decode(cells("你好世界", ZH), ZH)
    assert zh.text  # the unigram alone still reads a line


def test_text_metrics_normalise_as_documented():
    assert normalise_text("  Push  the bar ", "en") == "Push the bar"
    assert normalise_text("请用温水，不要 嚼碎", "zh") == "请用温水,不要嚼碎"
    assert text_errors("Push the bat", "Push the bar", "en") == (1, 12)
    assert text_errors("请用温水", "请用温水送服", "zh") == (2, 6)
    with pytest.raises(ValueError, match="decode.method='gpt'"):
        DecodeConfig(method="gpt")
    with pytest.raises(ValueError, match="fit_plates"):
        DecodeConfig(fit_plates=[])
    with pytest.raises(ValueError, match="noisy_channel.beam=0"):
        NoisyChannelConfig(beam=0)


@pytest.fixture
def llm_endpoint():
    with llm_stub("Push the bar") as (url, _seen):
        yield url


def test_llm_decoder_lines_and_a_failing_endpoint(llm_endpoint):
    d = LLMDecoder(LLMConfig(base_url=llm_endpoint, timeout_s=5)).decode_line(cells("Push the bar"), EN)
    assert d.text == "Push the bar" and d.method == "llm" and not d.uncertain
    d = LLMDecoder(LLMConfig(base_url="http://127.0.0.1:9/v1", timeout_s=1)).decode_line(cells("Push the bar"), EN)
    assert d.uncertain and d.text == "Push the bar" and "127.0.0.1:9" in d.reason  # best guess: back-translation


def test_braille_decode_evaluates_true_cells_and_the_curve(tmp_path, llm_endpoint):
    from reconstruct.cli import DecodeAppConfig, run_decode_eval
    from reconstruct.evaluate import EvalConfig

    TWIN_LIKE.save(tmp_path / "cell_errors.json")
    ev = EvalConfig(plates=["en06"], true_cell_plates=["en06", "zh06"], accuracies=[1.0, 0.8], samples=2, jobs=1)
    cfg = DecodeAppConfig(error_model=str(tmp_path / "cell_errors.json"), eval=ev, llm=LLMConfig(base_url=llm_endpoint))
    r = run_decode_eval(cfg, tmp_path / "out")
    t = r["true_cells"]["decoders"]
    assert t["noisy_channel"]["line_accuracy"]["en"] == 100.0 and t["backtranslate"]["line_accuracy"]["en"] == 100.0
    assert t["backtranslate"]["line_accuracy"]["zh"] < 100.0  # lossy Hanzi
    assert t["llm"]["line_accuracy"]["en"] == 0.0  # the stub always answers "Push the bar"
    p100, p80 = r["curve"]["points"]
    assert p100["cell_accuracy"] == 100.0 and p100["decoders"]["noisy_channel"]["line_accuracy"]["all"] == 100.0
    assert 70.0 < p80["cell_accuracy"] < 90.0
    assert p80["decoders"]["noisy_channel"]["line_accuracy"]["all"] > p80["decoders"]["backtranslate"][
        "line_accuracy"]["all"]
    for name in ("decode_eval.json", "decode_eval.md", "decode_curve.png"):
        assert (tmp_path / "out" / name).is_file()
    again = run_decode_eval(cfg, tmp_path / "out")
    assert again["curve"] == r["curve"]  # seeded: the same readings, the same decodings
