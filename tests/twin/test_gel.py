"""The gel's contact mechanics against closed-form limits and real presses, and braille-calibrate."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from plates.window import SensingWindow
from twin.gel import GelLayer, layer_phi, rect_inverse_r
from twin.sensor import SensorConfig, TactileSensor

DATA = Path(__file__).resolve().parents[2] / "twin" / "assets" / "xense_gel_force.json"


def test_love_rectangle_and_the_layer_limits():
    # ∫∫ 1/r over a square of side 2a, at its centre: 8a·ln(1 + √2)
    assert rect_inverse_r(np.array(0.0), np.array(0.0), 0.5, 0.5) == pytest.approx(4 * math.log(1 + math.sqrt(2)))
    far = rect_inverse_r(np.array(30.0), np.array(40.0), 0.5, 0.5)
    assert far == pytest.approx(1.0 / 50.0, rel=1e-3)  # a point load far away
    nu = 0.352
    assert layer_phi(np.array([25.0]), nu)[0] == 1.0  # thick: the half-space
    s = np.array([1e-4])
    # thin: ŵ/p̂ = (2/E*)·Φ/k → t(1+ν)(1−2ν)/(E(1−ν)), the constrained (Winkler) modulus
    assert (2 * (1 - nu ** 2) * layer_phi(s, nu)[0] / s[0]) == pytest.approx((1 + nu) * (1 - 2 * nu) / (1 - nu),
                                                                            rel=1e-3)
    # incompressible thin layer (squeezed film, shear-free top, bonded base): ŵ/p̂ = t³k²/E
    assert (2 * 0.75 * layer_phi(np.array([1e-2]), 0.4999999)[0] / 1e-2) == pytest.approx(1e-4, rel=2e-2)


def test_flat_punch_on_a_thick_layer_is_boussinesq():
    """F = 2·a·E*·d for a flat circular punch on a half-space (t ≫ a)."""
    h, n = 0.1, 128
    E, nu = 1.0, 0.3
    layer = GelLayer(E, nu, 150.0, 0.0, (n, n), (h, h), tol=1e-6, max_iter=300)
    yy, xx = (np.mgrid[0:n, 0:n] - (n - 1) / 2) * h
    a, d = 2.0, 0.1
    sol = layer.solve(np.where(np.hypot(xx, yy) <= a, d, -1.0))
    assert sol.force_n == pytest.approx(2 * a * E / (1 - nu ** 2) * d, rel=0.04)
    thin = GelLayer(E, nu, 1.0, 0.0, (n, n), (h, h), tol=1e-6, max_iter=300)
    assert thin.solve(np.where(np.hypot(xx, yy) <= a, d, -1.0)).force_n > 2 * sol.force_n  # the backing stiffens


def test_unilateral_contact_conditions_for_a_flat_punch_and_a_ball():
    h, n = 0.1, 96
    layer = GelLayer(0.6, 0.352, 3.0, 0.0, (n, n), (h, h), tol=1e-5, max_iter=300)
    yy, xx = (np.mgrid[0:n, 0:n] - (n - 1) / 2) * h
    punch = np.where((np.abs(xx) <= 2.5) & (np.abs(yy) <= 2.5), 0.3, -1.0)
    ball = 0.3 - (xx ** 2 + yy ** 2) / (2 * 4.0)  # a sphere of radius 4 mm, 0.3 mm in
    for g in (punch, ball):
        sol = layer.solve(g)
        p, w = sol.pressure_mpa, sol.displacement_mm
        assert p.min() >= 0 and sol.residual_mm < 1e-3
        assert np.all(w >= g - 1e-3)  # the gel never passes through the indenter
        assert np.abs(w[p > 0] - g[p > 0]).max() < 1e-3  # and follows it where it is pressed
        from scipy.ndimage import binary_dilation

        ring = binary_dilation(p > 0, iterations=3) & (p == 0)  # just outside the contact: the gel sags
        assert ring.any() and np.all(w[ring] > 0)
        assert w.min() < 0  # and bulges a little further out: the bonded layer's volume goes somewhere
    sol = layer.solve(ball)
    r_contact = math.sqrt((sol.pressure_mpa > 0).sum() * h * h / math.pi)
    assert r_contact < math.sqrt(2 * 4.0 * 0.3)  # the sag lifts the gel off the ball's rim (Hertz: a² = R·d)


def test_the_few_cell_solve_is_the_fft_solve(en01, location):
    """Contacts of few cells iterate on their influence matrix (compiled); the FFT solve is the reference."""
    from tests.twin.conftest import pose

    h, n = 0.1, 64
    layer = GelLayer(0.6, 0.352, 3.0, 5.0, (n, n), (h, h), tol=1e-6, max_iter=300)
    yy, xx = (np.mgrid[0:n, 0:n] - (n - 1) / 2) * h
    balls = [0.2 - ((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 1.5) for cx, cy in ((-1.2, 0.0), (1.2, 0.5))]
    g = np.maximum(*balls)  # two dot-like caps side by side: their sags interact
    sensor = TactileSensor()
    captured = []
    pressure = sensor.gel.pressure
    sensor.gel.pressure = lambda x: captured.append(x.copy()) or pressure(x)
    _, hm = en01
    _, _, ideal = location
    sensor.render(hm, pose(ideal, ddepth=0.05, roll=0.8), np.random.default_rng(0))
    for lay, interference in ((layer, g), (sensor.gel, captured[0])):
        assert 30 < (interference > 0).sum() <= GelLayer.DENSE_MAX
        lay.dense_max = 0
        ref = lay.solve(interference)
        lay.dense_max = GelLayer.DENSE_MAX
        few = lay.solve(interference)
        assert few.iterations == ref.iterations
        assert few.force_n == pytest.approx(ref.force_n, rel=1e-5)
        assert np.abs(few.displacement_mm - ref.displacement_mm).max() < 1e-6
        assert np.array_equal(few.pressure_mpa > 0, ref.pressure_mpa > 0)
        assert few.pressure_mpa.min() >= 0 and few.residual_mm < 2e-4


def test_flat_punch_depth_equals_the_indentation_in_the_sensor():
    """Through the sensor: the depth map on a flat punch top is the indentation (±2 %), w ≥ δ everywhere."""
    from twin.calibration import indenter_heightmap

    sensor = TactileSensor()
    hm, top = indenter_heightmap({"kind": "square", "side_mm": 8.0}, sensor.window)
    for d in (0.1, 0.3, 0.5):
        T = np.eye(4)
        T[2, 3] = d - top
        f = sensor.render(hm, T, np.random.default_rng(0))
        inner = f.depth_mm[200 - 80:200 + 80, 350 - 80:350 + 80]  # well inside the 8 mm punch (± 2.8 mm)
        assert inner.min() == pytest.approx(d, rel=0.02) and inner.max() == pytest.approx(d, rel=0.02)
        assert np.all(f.depth_mm >= f.penetration_mm)
        p = f.pressure_mpa
        assert p.min() >= 0 and p.shape == (50, 88)
        on = p > 0  # contact cells lie on the punch (its 8 mm ± one 0.3 mm cell)
        rows, cols = np.nonzero(on)
        assert (rows.max() - rows.min() + 1) * f.contact_cell_mm[0] < 8.7
        assert (cols.max() - cols.min() + 1) * f.contact_cell_mm[1] < 8.7


def test_shipped_gel_reproduces_the_real_presses():
    """The shipped defaults on the shipped presses, through the rig the fit found: the issue's targets."""
    from twin.calibration import force_curves, load_presses, load_rig, predict, report

    shipped = Path(__file__).resolve().parents[2] / "twin" / "assets" / "gel_fit.json"
    fit = json.loads(shipped.read_text())
    rig = load_rig(shipped)
    assert rig.tilt_deg > 0 and rig.first_contact_n == 0.025 and rig.stiffness_n_per_mm > 0
    indenters = load_presses(DATA)
    cfg = SensorConfig()
    curves = force_curves(indenters, cfg, SensingWindow(), tilt_deg=rig.tilt_deg, azimuth_deg=rig.tilt_azimuth_deg)
    sim = {i.name: predict(curves, i.name, i.depth_mm, cfg.gel_modulus_mpa, cfg.gel_stiffening, rig)
           for i in indenters}
    rep = report(indenters, sim, {"gel_modulus_mpa": cfg.gel_modulus_mpa, "gel_stiffening": cfg.gel_stiffening,
                                  "gel_thickness_mm": cfg.gel_thickness_mm, "gel_poisson": cfg.gel_poisson}, rig, [],
                 SensingWindow())
    assert rep["mae_pct"] <= 8.0
    assert rep["mae_pct"] == pytest.approx(fit["mae_pct"], abs=0.05)  # the shipped report is this model's
    assert abs(rep["pooled_sim"]["area_exponent"] - rep["pooled_real"]["area_exponent"]) < 0.05  # ~√A, not A
    assert abs(rep["pooled_sim"]["depth_exponent"] - rep["pooled_real"]["depth_exponent"]) < 0.05
    assert rep["max_abs_exponent_error"] <= 0.05  # every indenter stiffens like the real one
    assert int(rep["within_one_std"].split("/")[0]) >= 45  # most presses inside the real runs' spread
    # the old Winkler model (p = E·δ/t, linear, ∝ area) missed by 14–68 %; this one is within 8 % from 0.3 mm on
    for i in indenters:
        deep = i.depth_mm >= 0.3
        assert np.all(np.abs(sim[i.name][deep] - i.force_n[deep]) / i.force_n[deep] < 0.08)


def test_a_misaligned_press_starts_on_an_edge_and_steepens_large_punches_more():
    """The rig's tilt: first contact at the face's lowest edge, full-face force later; a wider face engages later."""
    from twin.calibration import indenter_heightmap, power_law_exponent, press_pose, simulated_force

    sensor = TactileSensor()
    d = np.array([0.05, 0.1, 0.2, 0.3, 0.4])
    exps = {}
    for r in (3.0, 5.0):
        hm, top = indenter_heightmap({"kind": "circle", "radius_mm": r}, sensor.window)
        T = press_pose(hm, 0.1, tilt_deg=1.0)
        c, s = np.cos(np.radians(1.0)), np.sin(np.radians(1.0))
        assert T[2, 3] * c == pytest.approx(0.1 - top * c - r * s, abs=1e-3)  # measured from the lowest edge
        edge, face = (simulated_force(sensor, hm, 0.02, tilt_deg=t) for t in (1.0, 0.0))
        assert edge < 0.3 * face  # at first an edge touches, not the face
        flat = np.array([simulated_force(sensor, hm, x) for x in d])
        tilted = np.array([simulated_force(sensor, hm, x, tilt_deg=1.0) for x in d])
        assert np.all(tilted < flat)
        exps[r] = power_law_exponent(d, tilted) - power_law_exponent(d, flat)
    assert exps[5.0] > exps[3.0] > 0.0


def test_calibrate_recovers_a_known_rig():
    """Presses made through a known tilted, soft rig with a force threshold: the fit finds gel and rig again."""
    from twin.calibration import Indenter, Rig, fit, force_curves, predict

    truth_rig = Rig(stiffness_n_per_mm=60.0, tilt_deg=0.8, contact_offset_mm=0.02, first_contact_n=0.025)
    truth = SensorConfig(gel_modulus_mpa=0.6, gel_stiffening=10.0)
    d = np.arange(0.05, 0.61, 0.05)
    shells = [Indenter(n, {"kind": "circle", "radius_mm": r}, d, np.ones_like(d), np.zeros_like(d))
              for n, r in (("circle_r3", 3.0), ("circle_r5", 5.0))]
    curves = force_curves(shells, truth, SensingWindow(), tilt_deg=0.8)
    presses = [Indenter(i.name, i.shape, d, predict(curves, i.name, d, 0.6, 10.0, truth_rig), np.zeros_like(d))
               for i in shells]
    rep = fit(presses, SensorConfig(), SensingWindow(),
              ["gel_modulus_mpa", "gel_stiffening", "rig_stiffness_n_per_mm", "rig_tilt_deg", "rig_contact_offset_mm"],
              Rig(first_contact_n=0.025), tilt_grid_deg=(0.0, 0.5, 1.0, 1.5))
    assert rep["weights"] == "relative" and rep["mae_pct"] < 1.0
    assert rep["rig_tilt_deg"] == pytest.approx(0.8, abs=0.15)
    assert rep["sensor"]["gel_modulus_mpa"] == pytest.approx(0.6, rel=0.1)
    assert rep["rig_stiffness_n_per_mm"] == pytest.approx(60.0, rel=0.15)


def test_braille_contact_forces_and_the_sensor_range(en01, location):
    from tests.twin.conftest import pose

    _, hm = en01
    _, _, ideal = location
    sensor = TactileSensor()
    good = sensor.render(hm, ideal, np.random.default_rng(0)).force_n
    base = sensor.render(hm, pose(ideal, ddepth=-ideal[2, 3] + 0.1), np.random.default_rng(0)).force_n
    assert 1.0 < good < 6.0 and base > 5 * good  # the base's broad contact takes far more force


def test_calibrate_fits_and_writes_a_config_the_apps_accept(tmp_path):
    from hydra import compose, initialize_config_module

    from common.app import to_object
    from twin.calibrate_cli import _run
    from twin.config import CalibrateAppConfig

    # a synthetic sensor: the twin's own gel with a known E and ζ, pressed by a circle and a ball
    truth = SensorConfig(gel_modulus_mpa=0.9, gel_stiffening=10.0)
    from twin.calibration import indenter_heightmap, simulated_force

    sensor = TactileSensor(truth)
    doc = {"indenters": {}}
    for name, shape in {"circle_r4": None, "ball": {"kind": "sphere", "radius_mm": 6.0}}.items():
        hm, _top = indenter_heightmap(shape or {"kind": "circle", "radius_mm": 4.0}, sensor.window)
        d = [0.1, 0.2, 0.3, 0.4]
        doc["indenters"][name] = {"depth_mm": d, "fz_mean_N": [simulated_force(sensor, hm, x) for x in d]}
        if shape:
            doc["indenters"][name]["shape"] = shape
    data = tmp_path / "presses.json"
    data.write_text(json.dumps(doc))
    with initialize_config_module(config_module="conf", version_base="1.3"):
        app = to_object(compose("calibrate", overrides=[f"data={data}", "name=mine", "plot=false",
                                                        "fit=[gel_modulus_mpa,gel_stiffening]",
                                                        "first_contact_n=0"]), CalibrateAppConfig)
    out = tmp_path / "out"
    _run(app, out)
    rep = json.loads((out / "calibration.json").read_text())
    assert rep["sensor"]["gel_modulus_mpa"] == pytest.approx(0.9, rel=0.01)
    assert rep["sensor"]["gel_stiffening"] == pytest.approx(10.0, rel=0.05) and rep["mae_pct"] < 0.5
    assert (out / "calibration.md").read_text().startswith("# Gel calibration")
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "twin", "--config-dir", str(out), "+sensor@twin.sensor=mine",
                           "--cfg", "job"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "gel_modulus_mpa: 0.9" in proc.stdout


def test_calibrate_checks_the_shipped_gel_on_presses_without_fitting(tmp_path):
    """``fit=[]`` with ``rig_file=shipped``: the shipped gel and rig reported on a press file, nothing fitted."""
    from hydra import compose, initialize_config_module

    from common.app import to_object
    from twin.calibrate_cli import _run
    from twin.config import CalibrateAppConfig

    shipped = json.loads((Path(__file__).resolve().parents[2] / "twin" / "assets" / "gel_fit.json").read_text())
    with initialize_config_module(config_module="conf", version_base="1.3"):
        app = to_object(compose("calibrate", overrides=["fit=[]", "rig_file=shipped", "plot=false",
                                                        "indenters=[circle_r3,square_d8]"]), CalibrateAppConfig)
    assert app.rig().tilt_deg == shipped["rig"]["rig_tilt_deg"]
    _run(app, tmp_path)
    rep = json.loads((tmp_path / "calibration.json").read_text())
    assert rep["fitted"] == [] and rep["sensor"]["gel_modulus_mpa"] == shipped["parameters"]["gel_modulus_mpa"]
    for name in ("circle_r3", "square_d8"):  # the shipped fit's own per-indenter numbers, recomputed
        assert rep["indenters"][name]["mae_pct"] == pytest.approx(shipped["indenters"][name]["mae_pct"], abs=0.02)
        assert rep["indenters"][name]["exponent_sim"] == pytest.approx(shipped["indenters"][name]["exponent_sim"],
                                                                      abs=1e-3)


def test_calibrate_refuses_bad_input(tmp_path):
    from twin.calibration import CalibrationError, fit, load_presses
    from twin.config import CalibrateAppConfig

    with pytest.raises(ValueError, match="fit=\\['spring'\\]"):
        CalibrateAppConfig(fit=["spring"])
    with pytest.raises(ValueError, match="rig_stiffness_n_per_mm=-1"):
        CalibrateAppConfig(rig_stiffness_n_per_mm=-1.0)
    with pytest.raises(ValueError, match="rig_tilt_deg=7.0: allowed 0.0 to 3.0"):
        CalibrateAppConfig(rig_tilt_deg=7.0)
    with pytest.raises(ValueError, match="weights='chi'"):
        CalibrateAppConfig(weights="chi")
    with pytest.raises(FileNotFoundError, match="data='nope.json'"):
        CalibrateAppConfig(data="nope.json").resolved_data()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"indenters": {"blob": {"depth_mm": [0.1, 0.2], "fz_mean_N": [1, 2]}}}))
    with pytest.raises(CalibrationError, match="indenter 'blob'.*no 'shape' entry"):
        load_presses(bad)
    bad.write_text(json.dumps({"indenters": {"circle_r3": {"depth_mm": [0.2, 0.1], "fz_mean_N": [1, 2]}}}))
    with pytest.raises(CalibrationError, match="increasing"):
        load_presses(bad)
    with pytest.raises(CalibrationError, match="indenters=\\['circle_r9'\\]"):
        load_presses(DATA, ["circle_r9"])
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="not a force–indentation file"):
        load_presses(bad)
    with pytest.raises(CalibrationError, match="fit=\\['spring'\\]"):
        fit(load_presses(DATA, ["circle_r3"]), SensorConfig(), SensingWindow(), ["spring"], None)
    with pytest.raises(FileNotFoundError, match="rig_file='nope.json'"):
        CalibrateAppConfig(rig_file="nope.json")
    with pytest.raises(CalibrationError, match="rig_file=.*rig_\\* fields"):
        CalibrateAppConfig(rig_file=str(bad))  # not JSON
    bad.write_text(json.dumps({"indenters": {"circle_r3": {"depth_mm": [0.1, 0.2], "fz_mean_N": [1, 2]}}}))
    with pytest.raises(CalibrationError, match="weights='std': indenter 'circle_r3'"):
        fit(load_presses(bad), SensorConfig(), SensingWindow(), ["gel_modulus_mpa"], None, weights="std")


def test_a_frame_at_the_pose_just_solved_reuses_the_solution_bit_for_bit(en01, location):
    from tests.twin.conftest import pose

    _, hm = en01
    _, _, ideal = location
    T = pose(ideal, ddepth=0.04, roll=0.3)
    fresh = TactileSensor().render(hm, T, np.random.default_rng(3))
    sensor = TactileSensor()
    calls, convolutions = [], []
    pressure, convolve = sensor.gel.pressure, sensor.gel.convolve
    sensor.gel.pressure = lambda g: calls.append(1) or pressure(g)
    sensor.gel.convolve = lambda p, spectrum=None: convolutions.append(p.shape) or convolve(p, spectrum)
    force, _cop = sensor.contact_force(hm, T)  # what the compliant arm asks before it renders
    assert len(calls) == 1 and force == fresh.force_n
    assert convolutions == []  # a few-cell contact's force: no convolution (the displacement is left out)
    frame = sensor.render(hm, T, np.random.default_rng(3))
    assert len(calls) == 1  # the render took the solution instead of solving again
    assert convolutions == [(sensor.gel.ny, sensor.gel.nx)]  # and computed the displacement once, on the full grid
    np.testing.assert_array_equal(frame.image, fresh.image)
    np.testing.assert_array_equal(frame.pressure_mpa, fresh.pressure_mpa)
    np.testing.assert_array_equal(frame.depth_mm, fresh.depth_mm)
    frame.pressure_mpa[:] = -1.0  # a caller's writes do not reach the kept solution
    again = sensor.render(hm, T, np.random.default_rng(3))
    assert len(calls) == 1
    np.testing.assert_array_equal(again.pressure_mpa, fresh.pressure_mpa)
    other = sensor.render(hm, pose(ideal, ddepth=0.06), np.random.default_rng(3))  # another contact: solved
    assert len(calls) == 2 and other.force_n > fresh.force_n
    sensor.forget_contact()
    sensor.render(hm, pose(ideal, ddepth=0.06), np.random.default_rng(3))
    assert len(calls) == 3
    sensor.reuse_contact = False  # the benchmark's side-by-side switch: every frame solves its own contact
    sensor.render(hm, pose(ideal, ddepth=0.06), np.random.default_rng(3))
    assert len(calls) == 4


def test_a_solve_without_the_displacement_has_the_same_pressure_and_force():
    """``displacement=False`` drops w (and its residual), nothing else; the contact is solved the same."""
    h, n = 0.1, 48
    layer = GelLayer(0.6, 0.352, 3.0, 5.0, (n, n), (h, h), tol=1e-6, max_iter=300)
    yy, xx = (np.mgrid[0:n, 0:n] - (n - 1) / 2) * h
    for dense_max in (0, GelLayer.DENSE_MAX):  # the FFT path and the few-cell path
        layer.dense_max = dense_max
        g = 0.15 - (xx ** 2 + yy ** 2) / (2 * 1.5)
        full, bare = layer.solve(g), layer.solve(g, displacement=False)
        assert full.force_n > 0 and bare.force_n == full.force_n and bare.iterations == full.iterations
        np.testing.assert_array_equal(bare.pressure_mpa, full.pressure_mpa)
        assert bare.displacement_mm is None and np.isnan(bare.residual_mm) and full.residual_mm < 2e-4
    none = layer.solve(np.full((n, n), -0.1))  # no contact: w = 0, no force
    assert none.force_n == 0.0 and not none.displacement_mm.any() and none.residual_mm == 0.0
