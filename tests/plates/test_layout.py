import numpy as np
import pytest

from plates.layout import all_dot_positions, line_extent_mm, window_centres_mm
from plates.translate import UntranslatableError
from tests.conftest import make_plate


def test_dot_positions_follow_the_pitches(small_en_plate):
    p = small_en_plate
    g = p.geometry
    first = p.lines[0].cells[0]  # "h" = dots 1, 2, 5
    assert first.dots == [1, 2, 5]
    xy = all_dot_positions(first, g)
    r = g.dot_radius_mm
    # dot 1 sits at (r, r): the P origin is the text block's top-left corner
    np.testing.assert_allclose(xy[0], [r, r])
    np.testing.assert_allclose(xy[1] - xy[0], [0, g.dot_pitch_mm])  # dot 2 below dot 1
    np.testing.assert_allclose(xy[3] - xy[0], [g.dot_pitch_mm, 0])  # dot 4 right of dot 1
    second = p.lines[0].cells[1]
    assert second.x_mm - first.x_mm == pytest.approx(g.cell_pitch_mm)
    assert p.lines[1].y_mm - p.lines[0].y_mm == pytest.approx(g.line_pitch_mm)


def test_plate_size_derived_from_content_and_margins(small_en_plate):
    p = small_en_plate
    g, m = p.geometry, p.margins
    n = max(len(line.cells) for line in p.lines)  # 8 cells in "hello world"
    w = m.left_mm + (n - 1) * g.cell_pitch_mm + g.dot_pitch_mm + g.dot_base_diameter_mm + m.right_mm
    h = m.top_mm + g.line_pitch_mm + 2 * g.dot_pitch_mm + g.dot_base_diameter_mm + m.bottom_mm
    assert p.size_mm == pytest.approx((w, h))
    assert p.bounds_mm[:2] == (-m.left_mm, -m.top_mm)


def test_fixed_size_that_is_too_small_is_an_error():
    with pytest.raises(ValueError, match="does not fit"):
        make_plate(["hello world"], size_mm=(40.0, 40.0))
    assert make_plate(["hello world"], size_mm=(200.0, 60.0)).size_mm == (200.0, 60.0)


def test_wrapping_at_word_boundaries_keeps_source_text():
    p = make_plate(["press the red button to stop"], max_cells_per_line=10, wrap=True)
    assert len(p.lines) > 1
    assert all(len(line.cells) <= 10 for line in p.lines)
    assert " ".join(line.text for line in p.lines) == "press the red button to stop"
    for line in p.lines:
        assert line.cells[0].mask != 0 and line.cells[-1].mask != 0  # no blank cells at the ends
        for c in line.cells:
            assert 0 <= c.src[0] < c.src[1] <= len(line.text)


def test_too_long_line_without_wrap_and_too_long_word():
    with pytest.raises(ValueError, match="max_cells_per_line=5"):
        make_plate(["hello world"], max_cells_per_line=5)
    with pytest.raises(ValueError, match="cannot be wrapped"):
        make_plate(["extraordinary"], max_cells_per_line=4, wrap=True)


@pytest.mark.parametrize("lines", [[], [""], ["ok", "  "]])
def test_empty_input_is_an_error(lines):
    with pytest.raises(ValueError, match="line|lines"):
        make_plate(lines)


def test_untranslatable_character_names_the_line():
    with pytest.raises(UntranslatableError, match="in line 1") as err:
        make_plate(["fine", "not ☃ fine"])
    assert err.value.line == 1 and err.value.positions == [(4, "☃")]


def test_language_and_table_must_agree():
    with pytest.raises(ValueError, match="plate.language"):
        make_plate(["hi"], language="zh", table="en-ueb-g2")


def test_window_locations_cover_the_line_at_a_fixed_step(small_en_plate):
    g = small_en_plate.geometry
    line = small_en_plate.lines[0]  # 8 cells: 43.4 + 2.34 + 1.44 = 47.18 mm
    x0, x1 = line_extent_mm(line, g)
    assert x1 - x0 == pytest.approx(7 * 6.2 + 2.34 + 1.44)
    c = window_centres_mm(line, g, window_mm=24.5, step_mm=12.0)
    assert len(c) == 3  # 1 + ceil((47.18 - 24.5) / 12)
    np.testing.assert_allclose(np.diff(c), 12.0)
    assert c[0] - 12.25 == pytest.approx(x0) and c[-1] + 12.25 >= x1
    assert c[-2] + 12.25 < x1  # one window fewer would not reach the end
    assert len(window_centres_mm(small_en_plate.lines[1], g, 24.5, 12.0)) == 1


def test_a_plate_beyond_the_limits_is_refused_before_any_mesh_work_and_told_what_fits():
    import re
    import time

    from plates.builder import PlateRequest, build_plate
    from plates.config import PlateConfig

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"wide > plate.limits.max_width_mm=420.0.*3500 cells.*max_dots=3000") as exc:
        build_plate(PlateRequest("big", "en", ["the quick brown fox " * 250]), PlateConfig())
    assert time.perf_counter() - t0 < 5  # refused at layout: no mesh was built
    fit = int(re.search(r"plate.max_cells_per_line=(\d+)", str(exc.value)).group(1))
    ok = build_plate(PlateRequest("ok", "en", ["the quick brown fox " * 3]), PlateConfig(max_cells_per_line=fit,
                                                                                          wrap=True))
    assert ok.bounds_mm[2] - ok.bounds_mm[0] <= 420.0 and max(len(line.cells) for line in ok.lines) <= fit
    wide = PlateConfig(max_cells_per_line=fit + 1, wrap=True)
    with pytest.raises(ValueError, match="max_width_mm"):  # the suggestion is the largest that fits
        build_plate(PlateRequest("w", "en", ["the quick brown fox jumps " * 4]), wide)
    with pytest.raises(ValueError, match=r"high > plate.limits.max_height_mm=297.0 \(60 lines; 28 fit"):
        build_plate(PlateRequest("tall", "en", ["hello world"] * 60), PlateConfig())
    big = PlateConfig()
    big.limits.max_height_mm = 700.0
    assert len(build_plate(PlateRequest("tall", "en", ["hello world"] * 60), big).lines) == 60  # raised on purpose
    with pytest.raises(ValueError, match="plate.limits.max_dots=0"):
        PlateConfig().limits.__class__(max_dots=0)
