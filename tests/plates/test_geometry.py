import math

import pytest

from plates.geometry import PRESETS, BrailleGeometry, resolve_geometry


def test_sphere_radius_formula():
    g = BrailleGeometry(1.5, 0.5, 2.5, 6.0, 10.0)
    assert g.sphere_radius_mm == pytest.approx(0.8125)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_consistent(name):
    g = resolve_geometry(name)
    assert g.dot_pitch_mm > g.dot_base_diameter_mm


def test_gbt15720_nearest_dot_gaps_match_the_standard():
    g = resolve_geometry("gbt15720")
    assert g.cell_pitch_mm - g.dot_pitch_mm == pytest.approx(3.5)  # 方距
    assert g.line_pitch_mm - 2 * g.dot_pitch_mm == pytest.approx(5.0)  # 行距


def test_overrides_replace_only_given_values():
    g = resolve_geometry("nls800", dot_height_mm=0.6, cell_pitch_mm=None)
    assert g.dot_height_mm == 0.6 and g.cell_pitch_mm == 6.2


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        (dict(dot_pitch_mm=1.44), "dot_pitch_mm"),  # dots of a cell touch
        (dict(dot_pitch_mm=1.2), "dot_pitch_mm"),  # ... or overlap
        (dict(cell_pitch_mm=3.7), "cell_pitch_mm"),  # cells touch
        (dict(line_pitch_mm=6.0), "line_pitch_mm"),  # lines touch
        (dict(dot_height_mm=0.9), "dot_height_mm"),  # taller than a hemisphere
        (dict(dot_height_mm=0.5, base_thickness_mm=0.4), "dot_height_mm"),  # taller than the base is thick
        (dict(dot_height_mm=-0.1), "dot_height_mm"),
        (dict(base_thickness_mm=0.0), "base_thickness_mm"),
        (dict(cell_pitch_mm=math.nan), "cell_pitch_mm"),
    ],
)
def test_inconsistent_dimensions_name_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        resolve_geometry("nls800", **overrides)


def test_unknown_preset_and_field():
    with pytest.raises(ValueError, match="allowed"):
        resolve_geometry("iso")
    with pytest.raises(ValueError, match="unknown dimension"):
        resolve_geometry("ada", dot_size=1.0)
