import cv2
import numpy as np
import pytest

from twin.inspector import Inspector, InspectorConfig


def draw(inspector, plate, T, line, skip=(), scale=None, extra=(), bridge=None, stretch=None):
    """A synthetic tactile image: bright discs at the projected dots of the window (255 on 0)."""
    img = np.zeros((400, 700), np.uint8)
    r = plate.geometry.dot_radius_mm
    rx, ry = r / inspector.px, r / inspector.py
    verdicts = inspector.inspect(img, plate, T, line).dots  # only to get the projected positions
    drawn = []
    for i, d in enumerate(verdicts):
        if i in skip:
            continue
        f = (scale or {}).get(i, 1.0)
        sx = (stretch or {}).get(i, 1.0)
        cv2.ellipse(img, (round(d.u), round(d.v)), (round(rx * f * sx), round(ry * f)),
                    0, 0, 360, 255, -1)
        drawn.append(d)
    for u, v in extra:
        cv2.circle(img, (int(u), int(v)), int(rx), 255, -1)
    if bridge is not None:
        a, b = verdicts[bridge[0]], verdicts[bridge[1]]
        cv2.line(img, (int(a.u), int(a.v)), (int(b.u), int(b.v)), 255, int(rx))
    return img, verdicts


@pytest.fixture()
def case(en01, location, inspector):
    plate, _ = en01
    line, _, ideal = location
    return plate, line, ideal, inspector


def targets(verdicts, line):
    return [i for i, d in enumerate(verdicts) if d.line == line and d.visibility == "full"]


def test_perfect_dots_are_acceptable(case):
    plate, line, T, ins = case
    img, _ = draw(ins, plate, T, line)
    res = ins.inspect(img, plate, T, line, T)
    assert res.acceptable and res.summary == "ok"
    assert all(d.status in ("ok", "not_judged") for d in res.dots)


def test_each_defect_is_named(case):
    plate, line, T, ins = case
    _, v = draw(ins, plate, T, line)
    t = targets(v, line)
    img, _ = draw(ins, plate, T, line, skip={t[0]})
    assert ins.inspect(img, plate, T, line).counts["missing"] == 1
    img, _ = draw(ins, plate, T, line, scale={t[1]: 0.6})  # 36 % of the area
    res = ins.inspect(img, plate, T, line)
    assert res.counts["incomplete"] == 1 and [d.status for d in res.dots][t[1]] == "incomplete"
    img, _ = draw(ins, plate, T, line, stretch={t[2]: 1.8})
    assert ins.inspect(img, plate, T, line).counts["deformed"] == 1
    img, _ = draw(ins, plate, T, line, scale={t[2]: 1.45})  # 210 % of the area
    assert ins.inspect(img, plate, T, line).counts["deformed"] == 1
    # two dots of one cell joined by a bridge
    pair = next((a, b) for a in t for b in t if a < b and v[a].cell == v[b].cell and abs(v[a].u - v[b].u) < 1)
    img, _ = draw(ins, plate, T, line, bridge=pair)
    res = ins.inspect(img, plate, T, line)
    assert res.counts["merged"] == 2 and res.counts["missing"] == 0
    # a blob where no dot is
    empty = next((u, 200.0) for u in range(40, 660, 5)
                 if all(abs(u - d.u) > 60 or abs(200 - d.v) > 60 for d in v))
    img, _ = draw(ins, plate, T, line, extra=[empty])
    res = ins.inspect(img, plate, T, line)
    assert res.counts["spurious"] == 1 and not res.acceptable


def test_edge_cut_dots_are_not_judged_but_required_dots_are(case):
    plate, line, T, ins = case
    shifted = T.copy()
    shifted[0, 3] += 2.5  # the window moves right: dots on its left edge are cut
    img, v = draw(ins, plate, shifted, line)
    edge = [d for d in v if d.visibility == "edge"]
    assert edge
    # without the ideal pose only what is seen is judged: the image is faithful, so acceptable
    assert ins.inspect(img, plate, shifted, line).acceptable
    # against the location's ideal window, dots that should be fully visible are cut or gone
    res = ins.inspect(img, plate, shifted, line, ideal_T_PS=T)
    assert res.counts["incomplete"] + res.counts["missing"] >= 1


def test_noise_specks_are_ignored(case):
    plate, line, T, ins = case
    img, _ = draw(ins, plate, T, line)
    rng = np.random.default_rng(0)
    ys, xs = rng.integers(0, 400, 30), rng.integers(0, 700, 30)
    img[ys, xs] = 255  # single bright pixels
    assert ins.inspect(img, plate, T, line, T).acceptable


def test_config_validation():
    with pytest.raises(ValueError, match="missing_frac"):
        InspectorConfig(missing_frac=0.7, incomplete_frac=0.6)
    with pytest.raises(ValueError, match="threshold"):
        InspectorConfig(threshold=300)
    with pytest.raises(ValueError, match="image"):
        Inspector().inspect(np.zeros((10, 10), np.uint8), None, np.eye(4), 0)
