"""The expected dot grid (learn.grid) and the policy that sees it beside the image."""

import numpy as np
import pytest
import torch

from learn.grid import expected_grid
from twin.inspector import Inspector

SIZE = (224, 128)


def _centroid(grid: np.ndarray, u: float, v: float, half: int = 8) -> tuple[float, float]:
    iu, iv = round(u), round(v)
    patch = grid[iv - half:iv + half + 1, iu - half:iu + half + 1]
    vv, uu = np.mgrid[iv - half:iv + half + 1, iu - half:iu + half + 1]
    return float((patch * uu).sum() / patch.sum()), float((patch * vv).sum() / patch.sum())


def test_the_grid_draws_every_dot_position_where_the_ideal_pose_puts_it(en01):
    """Each disc is centred where the inspector projects the dot at the ideal pose, raised or not, with its area."""
    plate, _ = en01
    line, x_mm = 1, 40.0
    grid = expected_grid(plate, line, x_mm, SIZE)
    insp = Inspector()
    T = np.eye(4)
    T[:3, 3] = [x_mm, plate.lines[line].y_mm, 0.0]
    table = plate.dot_table()
    rows = table[table[:, 0] == line]
    u, v = insp._project(rows[:, 3:5], T)  # 700 × 400 pixel coordinates
    u_in, v_in = (u + 0.5) * SIZE[0] / 700 - 0.5, (v + 0.5) * SIZE[1] / 400 - 0.5
    inside = (u_in > 10) & (u_in < SIZE[0] - 11) & (v_in > 10) & (v_in < SIZE[1] - 11)
    assert inside.sum() >= 12 and (rows[inside, 5] == 0).any() and (rows[inside, 5] > 0).any()
    for a, b in zip(u_in[inside], v_in[inside], strict=True):
        cu, cv = _centroid(grid, a, b)
        assert abs(cu - a) < 0.05 and abs(cv - b) < 0.05
    r = plate.geometry.dot_radius_mm
    disc_px = np.pi * r * r / ((24.5 / SIZE[0]) * (15.0 / SIZE[1]))
    k = int(np.flatnonzero(inside)[0])
    area = grid[round(v_in[k]) - 8:round(v_in[k]) + 9, round(u_in[k]) - 8:round(u_in[k]) + 9].sum()
    assert area == pytest.approx(disc_px, rel=0.03)
    # a window 1 mm further along the line shows the same grid 1 mm (9.14 px) to the left
    shifted = expected_grid(plate, line, x_mm + 1.0, SIZE)
    cu, _ = _centroid(shifted, u_in[k] - SIZE[0] / 24.5, v_in[k])
    assert abs(cu - (u_in[k] - SIZE[0] / 24.5)) < 0.05
    with pytest.raises(ValueError, match="line=9"):
        expected_grid(plate, 9, x_mm, SIZE)


def test_the_grid_lies_on_the_dots_of_an_ideal_press_and_not_beside_them(en01):
    """At the ideal pose the image's dots fall inside the grid; 0.6 mm along the line they do not."""
    from plates.window import SensingWindow
    from twin.contact import ContactConfig, ideal_contact_pose
    from twin.perturbation import PerturbationConfig
    from twin.world import TwinWorld

    plate, hm = en01
    with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        res = w.press(ideal_contact_pose(w.T_BP_actual, plate, 0, 1, ContactConfig(), SensingWindow()))
    import cv2

    bright = cv2.resize((res.frame.image > 156).astype(np.float32), SIZE, interpolation=cv2.INTER_AREA) > 0.5
    x_mm = float(res.T_PS_true[0, 3])
    assert bright.sum() > 100
    on = expected_grid(plate, 0, x_mm, SIZE)[bright].mean()
    beside = expected_grid(plate, 0, x_mm + 0.6, SIZE)[bright].mean()
    assert on > 0.85 and beside < on - 0.3
    # the registration finds the press where it is: on the grid at the ideal pose, 0.6 mm right of the
    # grid of the window 0.6 mm further along the line (whose dots the image shows 0.6 mm to the left)
    from learn.data import preprocess
    from learn.model import register_grid

    image = torch.from_numpy(preprocess(res.frame.image, SIZE))
    px_per_mm = SIZE[0] / 24.5
    for dx_mm, grid in ((0.0, expected_grid(plate, 0, x_mm, SIZE)), (0.6, expected_grid(plate, 0, x_mm + 0.6, SIZE))):
        dx, dy, peak = register_grid(torch.cat([image, torch.from_numpy(grid)[None]])[None])[0].tolist()
        assert dx / px_per_mm == pytest.approx(dx_mm, abs=0.05)
        assert abs(dy / px_per_mm) < 0.05 and peak > 0.5


def test_the_registration_recovers_a_known_shift_to_a_tenth_of_a_pixel(en01):
    """register_grid on a grid and the grid moved by (dx, dy) px: that shift, its sign, a peak of 1; no wrap."""
    import cv2

    from learn.model import register_grid

    plate, _ = en01
    grid = expected_grid(plate, 1, 40.0, SIZE)
    for dx, dy in ((2.4, -1.3), (-7.0, 3.0), (0.0, 0.0), (13.6, 0.4)):
        moved = cv2.warpAffine(grid, np.float32([[1, 0, dx], [0, 1, dy]]), SIZE, flags=cv2.INTER_LINEAR)
        got = register_grid(torch.from_numpy(np.stack([moved, grid]))[None])[0].numpy()
        assert got[:2] == pytest.approx([dx, dy], abs=0.12)
        assert got[2] > 0.9
    # a shift beyond the searched radius is not found (no wrap-around to the other side of the image)
    far = cv2.warpAffine(grid, np.float32([[1, 0, 40], [0, 1, 0]]), SIZE, flags=cv2.INTER_LINEAR)
    got = register_grid(torch.from_numpy(np.stack([far, grid]))[None])[0].numpy()
    assert abs(got[0] - 40) > 10
    # a blank image (a padded slot of the closed loop's batch) matches nothing: no shift, peak 0
    blank = register_grid(torch.from_numpy(np.stack([np.zeros_like(grid), grid]))[None])[0].tolist()
    assert blank == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(("branch", "extra"), [("registration", 3), ("stem", 128)])
def test_the_grid_policy_s_quality_head_sees_the_image_alone(branch, extra):
    """The trunk and quality head take channel 0; the correction head's branch also takes the grid."""
    from learn.model import MultiHeadPolicy

    torch.manual_seed(0)
    m = MultiHeadPolicy(5, pretrained=None, grid=True, grid_branch=branch).eval()
    x = torch.rand(3, 2, 64, 112)
    other = x.clone()
    other[:, 1] = torch.rand(3, 64, 112)
    with torch.no_grad():
        (q, c), (q2, c2) = m(x), m(other)
    assert torch.equal(q, q2) and not torch.allclose(c, c2)
    plain = MultiHeadPolicy(5, pretrained=None)
    assert not any(k.startswith("offset.") for k in plain.state_dict())  # the paper's model, as before
    assert plain.correction[0].in_features == 512 and m.correction[0].in_features == 512 + extra
    assert any(k.startswith("offset.") for k in m.state_dict()) == (branch == "stem")
    with pytest.raises(ValueError, match="train.grid_branch='flow'"):
        MultiHeadPolicy(5, pretrained=None, grid=True, grid_branch="flow")


@pytest.mark.parametrize("branch", ["registration", "stem", None])
def test_a_grid_policy_needs_each_image_s_location_and_batches_bit_for_bit(en01, tmp_path, branch):
    """Policy(ck with expected_grid) draws each location's grid once; alone = batched; no location: an error.

    ``branch=None``: a checkpoint of the expected grid's first version, which does not record its branch (stem).
    """
    from learn import checkpoint
    from learn.closed_loop.policy import Policy
    from learn.closed_loop.strategies import Location
    from learn.model import MultiHeadPolicy

    plate, _ = en01
    torch.manual_seed(3)
    m = MultiHeadPolicy(5, pretrained=None, grid=True, grid_branch=branch or "stem")
    recorded = {"grid_branch": branch} if branch else {}
    checkpoint.save(tmp_path / "g.pt", {"components": ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"],
                                        "input_size": [112, 64], "s": [0.4, 0.4, 0.1, 0.3, 0.3],
                                        "model": m.state_dict(), "expected_grid": True, "window_mm": [24.5, 15.0],
                                        **recorded})
    policy = Policy(checkpoint.load(tmp_path / "g.pt"), batch_size=4)

    def loc(k, x):
        T = np.eye(4)
        T[:3, 3] = [x, plate.lines[0].y_mm, -0.2]
        return Location(plate, 0, k, T, np.zeros(6))

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (400, 700), dtype=np.uint8) for _ in range(5)]
    locs = [loc(k, 20.0 + 12 * (k % 2)) for k in range(5)]
    alone = [policy(im, lc) for im, lc in zip(images, locs, strict=True)]
    together = policy.batch(images, locs)
    for (qa, da), (qb, db) in zip(alone, together, strict=True):
        assert qa == qb and np.array_equal(da, db)
    assert len(policy._grids) == 2
    # the same image at another window: the same verdict, another correction
    (q0, d0), (q1, d1) = policy.batch([images[0]] * 2, [locs[0], loc(0, 20.4)])
    assert q0 == q1 and not np.array_equal(d0, d1)
    with pytest.raises(ValueError, match="needs each image's location"):
        policy.batch(images)


def test_a_grid_dataset_s_second_channel_is_each_frame_s_location_grid(quick_dataset):
    """TactileDataset with the plates: channel 1 of frame i is the grid of its plate, line and window."""
    from expert.dataset import BrailleDataset
    from learn.data import TactileDataset

    root, _ = quick_dataset
    ds = BrailleDataset(root / "dataset")
    arrays = ds.split("train")
    plates = ds.plates()
    data = TactileDataset(arrays, ["x_mm", "y_mm"], (112, 64), plates, ds.window_mm())
    plain = TactileDataset(arrays, ["x_mm", "y_mm"], (112, 64))
    assert data.images.shape == (len(arrays.quality), 2, 64, 112) and torch.equal(data.images[:, :1], plain.images)
    for i in (0, len(arrays.quality) - 1):
        want = expected_grid(plates[arrays.plate_id[i]], int(arrays.line[i]), float(arrays.x_mm[i]), (112, 64))
        assert np.array_equal(data.images[i, 1].numpy(), want)
    assert len(set(arrays.x_mm.tolist())) > 1
    with pytest.raises(ValueError, match="no plate"):
        TactileDataset(arrays, ["x_mm"], (112, 64), {})


def test_a_checkpoint_is_refused_for_other_inputs_or_another_sensing_region(tmp_path):
    """Fine-tuning across expected_grid, or reading with a window other than the grid's, is a clear error."""
    from learn import checkpoint
    from learn.closed_loop.config import ReadAppConfig
    from learn.closed_loop.run import run_reading
    from learn.model import MultiHeadPolicy
    from reconstruct.decode import DecodeConfig

    comps = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]
    with pytest.raises(checkpoint.CheckpointError, match="train.expected_grid=False.*train.expected_grid=True"):
        checkpoint.check_compatible({"components": comps, "input_size": [112, 64]}, comps, [112, 64], "p.pt", True)
    first = {"components": comps, "input_size": [112, 64], "expected_grid": True}  # no grid_branch: the stem
    with pytest.raises(checkpoint.CheckpointError, match="grid_branch='stem'.*grid_branch='registration'"):
        checkpoint.check_compatible(first, comps, [112, 64], "p.pt", True, "registration")
    checkpoint.check_compatible(first, comps, [112, 64], "p.pt", True, "stem")
    checkpoint.save(tmp_path / "g.pt", {"components": comps, "input_size": [112, 64], "s": [0.3] * 5,
                                        "model": MultiHeadPolicy(5, pretrained=None, grid=True).state_dict(),
                                        "expected_grid": True, "grid_branch": "registration",
                                        "window_mm": [20.0, 15.0]})
    cfg = ReadAppConfig(policy=str(tmp_path / "g.pt"), plates=["en06"], lines=[0], strategies=["full"],
                        decode=DecodeConfig(method="backtranslate"))
    with pytest.raises(ValueError, match=r"twin.window: 24.5 × 15.0 mm.*20.0 × 15.0 mm"):
        run_reading(cfg, tmp_path / "read")
    assert not (tmp_path / "read" / "table2.json").exists()
