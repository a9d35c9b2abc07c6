from collections import Counter

from plates.corpus import corpus, select
from plates.layout import window_centres_mm
from tests.conftest import make_plate


def test_corpus_has_ten_plates_per_language_with_four_lines():
    c = corpus()
    assert len(c) == 20
    assert Counter(e.language for e in c.values()) == {"en": 10, "zh": 10}
    assert all(len(e.lines) == 4 for e in c.values())
    assert len({line for e in c.values() for line in e.lines}) == 80  # no repeated lines


def test_locations_per_line_match_the_paper():
    for e in corpus().values():
        p = make_plate(e.lines, language=e.language, plate_id=e.plate_id)
        lo, hi = (9, 12) if e.language == "en" else (10, 13)
        for line in p.lines:
            k = len(window_centres_mm(line, p.geometry, window_mm=24.5, step_mm=12.0))
            assert lo <= k <= hi, (e.plate_id, line.text, k)


def test_select_by_id_and_language():
    assert [e.plate_id for e in select(["zh03", "en01"])] == ["zh03", "en01"]
    assert len(select(language="zh")) == 10
    import pytest

    with pytest.raises(ValueError, match="unknown plate id"):
        select(["en99"])
