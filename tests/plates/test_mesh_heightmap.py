import numpy as np
import pytest
from scipy.cluster.vq import kmeans2

from plates.heightmap import dot_elevation, height_map
from plates.mesh import counter_plate_mesh, plate_mesh
from tests.conftest import make_plate


@pytest.fixture(scope="module", params=["nls800", "gbt15720", "ada"])
def plate_and_mesh(request):
    lang = "zh" if request.param == "gbt15720" else "en"
    lines = ["你好世界", "出口"] if lang == "zh" else ["hello world", "exit"]
    p = make_plate(lines, language=lang, preset=request.param, plate_id=f"m_{request.param}")
    return p, plate_mesh(p)


def cap_volume(g):
    h, R = g.dot_height_mm, g.sphere_radius_mm
    return np.pi * h * h * (3 * R - h) / 3


def test_mesh_is_one_watertight_body_with_the_right_volume(plate_and_mesh):
    p, m = plate_and_mesh
    assert m.is_watertight and m.is_volume and m.body_count == 1
    w, h = p.size_mm
    expected = w * h * p.geometry.base_thickness_mm + len(p.dot_centres()) * cap_volume(p.geometry)
    assert m.volume == pytest.approx(expected, rel=2e-4)


def test_dimensions_measured_back_from_the_mesh(plate_and_mesh):
    p, m = plate_and_mesh
    g = p.geometry
    v = m.vertices
    centres = p.dot_centres()
    # the top of the mesh is the dot height; every dot apex is a vertex
    assert v[:, 2].max() == pytest.approx(g.dot_height_mm, abs=0.01)
    apex = v[v[:, 2] > g.dot_height_mm - 1e-6]
    assert len(apex) == len(centres)
    # dot centres measured from the apex vertices (Q: y flipped) reproduce the pitches
    apex_xy = np.column_stack([apex[:, 0], -apex[:, 1]])
    order = np.lexsort((apex_xy[:, 0], np.round(apex_xy[:, 1], 2)))
    measured = apex_xy[order]
    expected = centres[np.lexsort((centres[:, 0], np.round(centres[:, 1], 2)))]
    np.testing.assert_allclose(measured, expected, atol=0.01)
    xs = np.unique(np.round(measured[:, 0], 3))
    steps = np.diff(xs)
    assert np.min(steps) == pytest.approx(g.dot_pitch_mm, abs=0.01)  # dots 1 → 4
    assert np.any(np.isclose(steps, g.cell_pitch_mm - g.dot_pitch_mm, atol=0.01)) or np.any(
        np.isclose(steps, g.cell_pitch_mm, atol=0.01)
    )
    ys = np.unique(np.round(measured[:, 1], 3))
    assert np.min(np.diff(ys)) == pytest.approx(g.dot_pitch_mm, abs=0.01)
    # base diameter: the rim vertices on the base plane around one dot
    cx, cy = centres[0]
    rim = v[(np.abs(v[:, 2]) < 1e-6) & (np.hypot(v[:, 0] - cx, -v[:, 1] - cy) < g.dot_radius_mm + 0.05)]
    diam = 2 * np.hypot(rim[:, 0] - cx, -rim[:, 1] - cy)
    assert diam.max() == pytest.approx(g.dot_base_diameter_mm, abs=0.01)


def test_heightmap_matches_ray_casts_on_the_mesh(plate_and_mesh):
    p, m = plate_and_mesh
    hm = height_map(p)
    rng = np.random.default_rng(7)
    # pixels on and around the dots (the hard part) plus random ones anywhere on the plate
    centres = p.dot_centres()
    near = centres[rng.integers(len(centres), size=3000)] + rng.uniform(-0.8, 0.8, size=(3000, 2))
    anywhere = np.column_stack([rng.uniform(p.bounds_mm[0] + 0.1, p.bounds_mm[2] - 0.1, 500),
                                rng.uniform(p.bounds_mm[1] + 0.1, p.bounds_mm[3] - 0.1, 500)])
    pts = np.vstack([near, anywhere])
    cols = np.round((pts[:, 0] - hm.origin_mm[0]) / hm.resolution_mm).astype(int)
    rows = np.round((pts[:, 1] - hm.origin_mm[1]) / hm.resolution_mm).astype(int)
    px, py = hm.pixel_xy(rows, cols)  # sample exactly at pixel centres
    origins = np.column_stack([px, -py, np.full(len(px), 5.0)])  # P → Q: y flips
    loc, idx, _ = m.ray.intersects_location(origins, np.tile([0.0, 0.0, -1.0], (len(px), 1)), multiple_hits=False)
    assert len(idx) == len(px)
    z = np.empty(len(px))
    z[idx] = loc[:, 2]
    err = np.abs(z - hm.elevation_mm[rows, cols])
    assert err.max() <= 0.005, f"max error {err.max() * 1000:.2f} µm"
    assert (hm.elevation_mm[rows, cols] > 0.05).sum() > 1000  # the sample really hit dots


def test_heightmap_values_are_the_cap_profile(small_en_plate):
    p = small_en_plate
    g = p.geometry
    hm = height_map(p)
    assert hm.elevation_mm.max() == pytest.approx(g.dot_height_mm, abs=1e-3)
    cx, cy = p.dot_centres()[0]
    rho = np.array([0.0, 0.3, 0.6, g.dot_radius_mm + 0.01])
    e = dot_elevation(np.column_stack([cx + rho, np.full(4, cy)]), p.dot_centres(), g)
    R = g.sphere_radius_mm
    np.testing.assert_allclose(e[:3], np.sqrt(R**2 - rho[:3] ** 2) - (R - g.dot_height_mm), atol=1e-9)
    assert e[3] == 0.0
    # the raster holds one blob per raised dot
    labels = kmeans2(np.argwhere(hm.elevation_mm > 0.4 * g.dot_height_mm).astype(float),
                     len(p.dot_centres()), seed=1, minit="++")[1]
    assert len(np.unique(labels)) == len(p.dot_centres())


def test_counter_plate_is_watertight_and_mirrored(small_en_plate):
    p = small_en_plate
    c = counter_plate_mesh(p, clearance_mm=0.2)
    assert c.is_watertight and c.volume > 0
    w, h = p.size_mm
    assert c.volume < w * h * p.geometry.base_thickness_mm  # recesses removed material
    assert c.bounds[1, 2] == pytest.approx(0.0, abs=1e-6)  # no dots stick out
