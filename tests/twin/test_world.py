import numpy as np
import pytest

from plates.window import SensingWindow
from twin.contact import (
    ContactConfig,
    contact_depth_and_tilt,
    ideal_contact_pose,
    ideal_T_PS,
    nominal_trajectory,
    perturbed_pose,
)
from twin.kinematics import forward_kinematics, invert, pose_to_matrix
from twin.perturbation import (
    PerturbationConfig,
    PlacementErrorConfig,
    PressPerturbationConfig,
    RobotNoiseConfig,
    placement_error_vector,
    sample_line_disturbances,
    sample_placement_error,
    sample_press_perturbation,
    sample_repeatability,
)
from twin.world import T_FLANGE_S, IKError, TwinWorld, UnsafeContactError

WINDOW = SensingWindow()


@pytest.fixture()
def world(en01):
    plate, hm = en01
    w = TwinWorld(rng=np.random.default_rng(0))
    w.place_plate(plate, hm)
    yield w
    w.close()


def test_press_at_the_ideal_pose_is_acceptable_and_accurate(world, en01, inspector, contact):
    plate, _ = en01
    for line, k in [(0, 0), (2, 5), (3, 9)]:
        u = ideal_contact_pose(world.T_BP_actual, plate, line, k, contact, WINDOW)
        res = world.press(u)
        assert res.ik_residual_mm <= 0.05
        # the robot reaches the commanded pose within its repeatability (±0.1 mm)
        assert np.linalg.norm(res.T_BS_true[:3, 3] - u[:3]) < 0.2
        # the measured pose is forward kinematics of noisy encoders: close to, not equal to, the truth
        err = np.linalg.norm(res.T_BS_measured[:3, 3] - res.T_BS_true[:3, 3])
        assert 0 < err < 0.1
        ideal = ideal_T_PS(plate, line, k, contact, WINDOW)
        insp = inspector.inspect(res.frame.image, plate, res.T_PS_true, line, ideal)
        assert insp.acceptable, insp.summary


def test_a_press_is_inspected_once_per_line_and_ideal_pose(world, en01, contact, monkeypatch):
    """TwinWorld.inspect keeps the inspector's verdict with the press; another line or pose is judged anew."""
    plate, _ = en01
    res = world.press(ideal_contact_pose(world.T_BP_actual, plate, 1, 3, contact, WINDOW))
    ideal = ideal_T_PS(plate, 1, 3, contact, WINDOW)
    want = world.inspector.inspect(res.frame.image, plate, res.T_PS_true, 1, ideal)
    calls = []
    inspect = world.inspector.inspect
    monkeypatch.setattr(world.inspector, "inspect", lambda *a: (calls.append(a[3]), inspect(*a))[1])
    first = world.inspect(res, plate, 1, ideal)
    assert world.inspect(res, plate, 1, ideal.copy()) is first and len(calls) == 1
    assert first.acceptable == want.acceptable and first.counts == want.counts and first.summary == want.summary
    other = world.inspect(res, plate, 2, ideal_T_PS(plate, 2, 3, contact, WINDOW))  # the same image, another line
    assert len(calls) == 2 and other is not first and not other.acceptable  # line 1's contact shows no line 2
    shifted = ideal.copy()
    shifted[0, 3] += 1.0
    world.inspect(res, plate, 1, shifted)
    assert len(calls) == 3


def test_ik_solution_satisfies_our_forward_kinematics(world, en01, contact):
    plate, _ = en01
    T = pose_to_matrix(ideal_contact_pose(world.T_BP_actual, plate, 1, 3, contact, WINDOW))
    q, residual = world.solve_ik(T)
    assert residual <= 0.05
    np.testing.assert_allclose((forward_kinematics(q) @ T_FLANGE_S)[:3, 3], T[:3, 3], atol=0.05)


def test_unreachable_pose_is_an_ik_error(world):
    far = pose_to_matrix([1500.0, 0.0, 10.0, 180.0, 0.0, 0.0])
    with pytest.raises(IKError, match="not reached"):
        world.solve_ik(far)


@pytest.mark.parametrize(
    ("delta", "match"),
    [
        ([0, 0, 1.5, 0, 0], "contact.max_indentation_mm"),
        ([0, 0, 0, 6.0, 0], "contact.max_tilt_deg"),
        ([0, 0, 0, 0, 3.5], "housing"),
    ],
)
def test_unsafe_poses_are_refused_before_any_motion(world, en01, contact, delta, match):
    plate, _ = en01
    u = perturbed_pose(ideal_contact_pose(world.T_BP_nominal, plate, 1, 3, contact, WINDOW), world.T_BP_nominal, delta)
    q_before = world.joint_positions()
    with pytest.raises(UnsafeContactError, match=match):
        world.press(u)
    np.testing.assert_array_equal(world.joint_positions(), q_before)


def test_save_and_restore_give_the_same_image(world, en01, contact):
    plate, _ = en01
    u = perturbed_pose(ideal_contact_pose(world.T_BP_actual, plate, 1, 2, contact, WINDOW), world.T_BP_actual,
                       [0.2, -0.1, 0.05, 0.3, -0.2])
    world.press(u)  # some history first
    state = world.save_state()
    a = world.press(u)
    world.press(perturbed_pose(u, world.T_BP_actual, [1, 1, 0, 0, 0]))  # move on
    world.restore_state(state)
    b = world.press(u)
    assert np.array_equal(a.frame.image, b.frame.image)
    np.testing.assert_array_equal(a.q_measured, b.q_measured)


def test_same_seed_same_presses(en01, contact):
    plate, hm = en01
    images = []
    for _ in range(2):
        with TwinWorld(rng=np.random.default_rng(42)) as w:
            w.place_plate(plate, hm)
            res = w.press(ideal_contact_pose(w.T_BP_actual, plate, 0, 1, contact, WINDOW))
            images.append((res.frame.image, res.T_BS_measured))
    assert np.array_equal(images[0][0], images[1][0])
    np.testing.assert_array_equal(images[0][1], images[1][1])


def test_placement_error_moves_the_plate_and_the_ideal_pose(en01, contact):
    plate, hm = en01
    cfg = PerturbationConfig(placement=PlacementErrorConfig(height_mm=0.1, roll_deg=0.5, pitch_deg=0.5, x_mm=1.0,
                                                            y_mm=1.0, yaw_deg=0.5))
    T_err = sample_placement_error(cfg, np.random.default_rng(1))
    assert any(abs(v) > 1e-3 for v in placement_error_vector(T_err).values())
    with TwinWorld(rng=np.random.default_rng(0)) as w:
        T_act = w.place_plate(plate, hm, T_err)
        np.testing.assert_allclose(invert(w.T_BP_nominal) @ T_act, T_err, atol=1e-9)
        u_true = ideal_contact_pose(T_act, plate, 1, 2, contact, WINDOW)
        u_nom = ideal_contact_pose(w.T_BP_nominal, plate, 1, 2, contact, WINDOW)
        assert np.linalg.norm(u_true[:3] - u_nom[:3]) > 0.1
        depth, tilt = contact_depth_and_tilt(u_true, T_act, plate)
        assert depth == pytest.approx(contact.indentation_ratio * plate.geometry.dot_height_mm)
        assert tilt == pytest.approx(0.0, abs=1e-6)


def test_press_perturbations_follow_the_profile():
    cfg = PerturbationConfig(press=PressPerturbationConfig(depth_mm=0.1, x_mm=0.5))
    d = np.array([sample_press_perturbation(cfg, np.random.default_rng(i)) for i in range(400)])
    assert d[:, 2].std() == pytest.approx(0.1, rel=0.15) and d[:, 0].std() == pytest.approx(0.5, rel=0.15)
    assert np.all(d[:, 3:] == 0) and np.abs(d[:, 2]).max() <= 0.3 + 1e-12  # truncated at 3σ
    u = cfg.distribution
    assert u == "normal"
    with pytest.raises(ValueError, match="perturbation.distribution"):
        PerturbationConfig(distribution="cauchy")
    with pytest.raises(ValueError, match="perturbation.press.depth_mm"):
        PressPerturbationConfig(depth_mm=-1)


def test_repeatability_is_iso_9283_pose_repeatability():
    # ISO 9283: RP = mean + 3 std of the attained positions' distances from their barycentre
    cfg = PerturbationConfig(robot=RobotNoiseConfig(repeatability_mm=0.1))
    rng = np.random.default_rng(0)
    p = np.array([sample_repeatability(cfg, rng) for _ in range(20000)])
    dist = np.linalg.norm(p - p.mean(0), axis=1)
    assert dist.mean() + 3 * dist.std() == pytest.approx(0.1, rel=0.02)  # reading ±0.1 as 3σ per axis gives 0.12
    assert p.std(0) == pytest.approx([0.0277] * 3, rel=0.03)
    assert np.abs(p).max() <= 3 * 0.1 / 3.616 + 1e-12  # truncated at 3σ per axis


def test_line_disturbances_keep_the_marginal_and_correlate_with_distance():
    press = dict(depth_mm=0.1, roll_deg=0.4, pitch_deg=0.3, x_mm=0.5, y_mm=0.2)
    xs = np.arange(12) * 12.0
    iid = PerturbationConfig(press=PressPerturbationConfig(**press))
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    np.testing.assert_array_equal(sample_line_disturbances(iid, rng_a, xs),
                                  [sample_press_perturbation(iid, rng_b) for _ in xs])  # L = 0: K independent draws
    sigma = np.array([0.5, 0.2, 0.1, 0.4, 0.3])
    for distribution, var in (("normal", 0.9733), ("uniform", 1 / 3)):  # variance of N(0,1) clipped at ±3; U(-1,1)
        cfg = PerturbationConfig(distribution=distribution,
                                 press=PressPerturbationConfig(**press, correlation_length_mm=40.0))
        rng = np.random.default_rng(0)
        d = np.array([sample_line_disturbances(cfg, rng, xs) for _ in range(3000)])  # (lines, K, 5)
        assert d.shape == (3000, 12, 5)
        for k in (0, 11):  # stationary: the same spread at the first and the last location
            np.testing.assert_allclose(d[:, k].std(axis=0), sigma * np.sqrt(var), rtol=0.06)
        assert np.all(np.abs(d) <= (3.0 if distribution == "normal" else 1.0) * sigma + 1e-12)
        lag1 = np.mean([np.corrcoef(d[:, k, 0], d[:, k + 1, 0])[0, 1] for k in range(11)])
        lag3 = np.mean([np.corrcoef(d[:, k, 0], d[:, k + 3, 0])[0, 1] for k in range(9)])
        assert lag1 == pytest.approx(np.exp(-12 / 40), abs=0.05) and lag3 == pytest.approx(np.exp(-36 / 40), abs=0.05)
    uneven = sample_line_disturbances(cfg, np.random.default_rng(1), [0.0, 0.001, 500.0])
    assert np.all(np.abs(uneven[1] - uneven[0]) < 0.03 * sigma)  # 1 µm apart: almost the same disturbance
    with pytest.raises(ValueError, match="perturbation.press.correlation_length_mm"):
        PressPerturbationConfig(correlation_length_mm=-5.0)


def test_nominal_trajectory_steps_along_the_line(en01):
    plate, _ = en01
    cc = ContactConfig()
    xs = nominal_trajectory(plate, 2, WINDOW)
    assert 9 <= len(xs) <= 12 and np.allclose(np.diff(xs), WINDOW.step_mm)
    with pytest.raises(ValueError, match="location"):
        ideal_T_PS(plate, 2, len(xs), cc, WINDOW)


def test_placement_tilt_pivots_about_the_plate_centre(en01):
    from twin.perturbation import plate_centre_mm

    plate, _ = en01
    cfg = PerturbationConfig(placement=PlacementErrorConfig(pitch_deg=0.3, height_mm=0.05, x_mm=0.4))
    centre = plate_centre_mm(plate)
    T_err = sample_placement_error(cfg, np.random.default_rng(4), centre)
    c = np.array([*centre, 0.0, 1.0])
    moved = T_err @ c
    v = placement_error_vector(T_err, centre)
    # the centre moves only by the translation error; the text corner swings with the tilt
    np.testing.assert_allclose(moved[:3] - c[:3], [v["x_mm"], v["y_mm"], -v["height_mm"]], atol=1e-9)
    corner = T_err @ np.array([0.0, 0.0, 0.0, 1.0])
    assert abs(corner[2] - moved[2]) > 0.05
    again = sample_placement_error(cfg, np.random.default_rng(4), centre)
    np.testing.assert_array_equal(again, T_err)


def test_a_pose_with_nan_is_refused_before_any_motion(world):
    with pytest.raises(UnsafeContactError, match="need 6 finite values"):
        world.press(np.array([300.0, 0.0, float("nan"), 180.0, 0.0, 0.0]))


def test_sweep_values_must_be_finite_and_in_range():
    from twin.config import SweepConfig

    with pytest.raises(ValueError, match=r"sweep.depth_mm=\[nan\]"):
        SweepConfig(depth_mm=[float("nan")])
    with pytest.raises(ValueError, match=r"sweep.roll_deg=.*within ±20"):
        SweepConfig(roll_deg=[0.0, 45.0])
    assert SweepConfig(x_mm=[-3.0, 3.0]).x_mm == [-3.0, 3.0]
