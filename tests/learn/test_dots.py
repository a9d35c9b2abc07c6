"""The dot responses (learn.dots): the image measured at the registered expected grid, for the quality head."""

import cv2
import numpy as np
import pytest
import torch

from learn.dots import AREA_BINS, DOT_FEATURES, FILL_BINS, dot_responses, measure
from learn.grid import dot_positions, expected_grid

SIZE = (224, 128)
N_AREA, N_FILL = len(AREA_BINS) - 1, len(FILL_BINS) - 1
MERGED, UNMATCHED, OFFSET = N_AREA + N_FILL, N_AREA + N_FILL + 1, N_AREA + N_FILL + 2
OUTSIDE, WHOLE, CUT = N_AREA + N_FILL + 3, DOT_FEATURES - 2, DOT_FEATURES - 1


FULL = (700, 400)


def _bin(bins, value) -> int:
    return int(np.searchsorted(bins, value, side="right") - 1)


def _lit(plate, line=1, x_mm=40.0, dx=0, dy=0) -> np.ndarray:
    """Every dot position of the window lit (the expected grid at full size, drawn apart), moved by whole px."""
    grid = expected_grid(plate, line, x_mm, FULL) > 0.5
    return cv2.warpAffine(grid.astype(np.uint8), np.float32([[1, 0, dx], [0, 1, dy]]), FULL) > 0


def test_whole_discs_are_counted_by_their_blob_s_area_and_fill_where_the_shift_puts_them(en01):
    """Every dot position lit, the image moved by (9, −6) px: at the moved positions, every disc is full.

    Full: area ≈ 1, fill ≥ 0.8, centred; measured at the unmoved positions, the fills fall and the centroids
    are off.
    """
    plate, _ = en01
    u, v, ru, rv = dot_positions(plate, 1, 40.0, FULL)
    image = _lit(plate, dx=9, dy=-6)
    f = measure(image, u + 9, v - 6, ru, rv)
    whole, cut = int(f[WHOLE]), int(f[CUT])
    assert whole >= 12 and cut >= 1
    assert f[_bin(AREA_BINS, 1.0)] == whole and f[:N_AREA].sum() == whole
    assert f[N_AREA + _bin(FILL_BINS, 1.0)] == whole
    assert f[MERGED] == f[UNMATCHED] == f[OFFSET] == 0
    assert f[OUTSIDE] == 0 and 0 < f[OUTSIDE + 1] < 0.2
    unmoved = measure(image, u, v, ru, rv)
    assert unmoved[N_AREA + _bin(FILL_BINS, 1.0)] < whole // 2  # the discs a third off their dots
    assert unmoved[OFFSET] > whole // 2 and unmoved[OUTSIDE] > 0
    # a blank image: nothing bright anywhere, every whole disc in the lowest fill bin
    blank = measure(np.zeros_like(image), u, v, ru, rv)
    assert blank[:N_AREA].sum() == 0 and blank[N_AREA] == blank[WHOLE] == whole and blank[MERGED:WHOLE].sum() == 0
    # no dot position in the image: no disc counted, every dot-sized blob belongs to none
    far = measure(image, u + 5000, v, ru, rv)
    assert not far[:MERGED].any() and far[WHOLE] == far[CUT] == 0 and far[UNMATCHED] >= whole


def test_an_incomplete_a_merged_a_spurious_and_an_off_centre_dot_each_move_their_own_count(en01):
    """Edits of a perfect image, one defect each: the count the module names moves, by one."""
    plate, _ = en01
    u, v, ru, rv = dot_positions(plate, 1, 40.0, FULL)
    perfect = _lit(plate)
    base = measure(perfect, u, v, ru, rv)
    full_bin = _bin(AREA_BINS, 1.0)
    inner = [k for k in range(len(u)) if 3 * ru < u[k] < FULL[0] - 3 * ru and 3 * rv < v[k] < FULL[1] - 3 * rv]
    a = inner[0]
    b = min((k for k in inner if k != a), key=lambda k: np.hypot(u[k] - u[a], v[k] - v[a]))  # its neighbour
    cols, rows = np.meshgrid(np.arange(FULL[0]), np.arange(FULL[1]))
    disc_a = ((cols - u[a]) / ru) ** 2 + ((rows - v[a]) / rv) ** 2 <= 1.1
    # incomplete: a disc whose right part is dark
    partial = perfect & ~(disc_a & (cols > u[a] - 0.4 * ru))
    kept = (partial & disc_a).sum() / (perfect & disc_a).sum()
    assert 0.15 < kept < 0.3
    f = measure(partial, u, v, ru, rv)
    assert f[full_bin] == base[full_bin] - 1 and f[_bin(AREA_BINS, kept)] == base[_bin(AREA_BINS, kept)] + 1
    # merged: a bright bar joining two neighbouring discs
    merged = perfect.astype(np.uint8)
    cv2.line(merged, (round(u[a]), round(v[a])), (round(u[b]), round(v[b])), 1, 7)
    f = measure(merged > 0, u, v, ru, rv)
    assert f[MERGED] == 1 and f[full_bin] == base[full_bin] - 2
    # spurious: a dot-sized blob between the line's dots and the image's edge, owned by no disc
    spurious = perfect.astype(np.uint8)
    top = int(v.min() - 2.2 * rv)
    assert top > rv
    cv2.circle(spurious, (FULL[0] // 2, top), round(ru), 1, -1)
    f = measure(spurious > 0, u, v, ru, rv)
    assert f[UNMATCHED] == base[UNMATCHED] + 1 and f[full_bin] == base[full_bin] and f[OUTSIDE] > base[OUTSIDE]
    # off centre: one dot's blob moved by 0.6 of a radius
    moved = perfect & ~disc_a
    moved |= cv2.warpAffine((perfect & disc_a).astype(np.uint8), np.float32([[1, 0, 0.6 * ru], [0, 1, 0]]),
                            FULL) > 0
    f = measure(moved, u, v, ru, rv)
    assert f[OFFSET] == 1 and f[full_bin] == base[full_bin]


def test_an_ideal_press_measures_whole_apart_and_centred_only_at_the_registered_positions(en01):
    """A real twin press of en01: its raised dots are whole, apart and centred where the grid registers them.

    Against the grid of a window 0.6 mm further along too, once the registration's shift moves it; without the
    shift, off centre.
    """
    from learn.data import preprocess
    from learn.model import register_grid
    from plates.window import SensingWindow
    from twin.contact import ContactConfig, ideal_contact_pose
    from twin.perturbation import PerturbationConfig
    from twin.world import TwinWorld

    plate, hm = en01
    with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        res = w.press(ideal_contact_pose(w.T_BP_actual, plate, 0, 1, ContactConfig(), SensingWindow()))
    image = preprocess(res.frame.image, SIZE)
    x_mm = float(res.T_PS_true[0, 3])
    got = {}
    for off in (0.0, 0.6):
        grid = expected_grid(plate, 0, x_mm + off, SIZE)
        shift = register_grid(torch.from_numpy(np.concatenate([image, grid[None]]))[None])[0].numpy()
        got[off] = dot_responses(res.frame.image, plate, 0, x_mm + off, shift, SIZE)
        if off:
            assert shift[0] * 700 / SIZE[0] == pytest.approx(0.6 * 700 / 24.5, abs=2)  # 17 px at full size
            unmoved = dot_responses(res.frame.image, plate, 0, x_mm + off, (0.0, 0.0), SIZE)
            assert unmoved[OFFSET] >= got[off][:N_AREA].sum() - 3  # as drawn: nearly every dot beside its disc
    for f in got.values():
        assert f[:N_AREA].sum() >= 10  # the raised dots of the window, each a blob of its own
        assert f[MERGED] == f[UNMATCHED] == f[OFFSET] == 0
    assert np.array_equal(got[0.0][:N_AREA], got[0.6][:N_AREA])
    with pytest.raises(ValueError, match="expected uint8 of shape"):
        dot_responses(image[0], plate, 0, x_mm, (0.0, 0.0), SIZE)


def test_mirroring_the_image_and_its_positions_together_keeps_every_response(en01):
    """The training mirrors images with their grids: the responses must not change (they are counts)."""
    plate, _ = en01
    u, v, ru, rv = dot_positions(plate, 1, 40.0, FULL)
    rng = np.random.default_rng(4)
    image = _lit(plate, dx=4, dy=2) & (rng.random(FULL[::-1]) > 0.3)
    f = measure(image, u + 4, v + 2, ru, rv)
    mirrored = measure(image[:, ::-1], FULL[0] - 1 - (u + 4), v + 2, ru, rv)
    assert np.allclose(f, mirrored)
    flipped = measure(image[::-1], u + 4, FULL[1] - 1 - (v + 2), ru, rv)
    assert np.allclose(f, flipped)


def test_a_dots_policy_s_quality_head_sees_the_grid_and_batches_bit_for_bit(en01, tmp_path):
    """quality_dots: the quality verdict moves with the grid; the closed loop's batch = alone; refusals."""
    from learn import checkpoint
    from learn.closed_loop.policy import Policy
    from learn.closed_loop.strategies import Location
    from learn.config import TrainConfig
    from learn.model import MultiHeadPolicy

    plate, _ = en01
    torch.manual_seed(5)
    m = MultiHeadPolicy(5, pretrained=None, grid=True, quality_dots=True)
    assert m.quality[0].in_features == 512 and m.dots[1].in_features == DOT_FEATURES
    assert {id(p) for p in m.dot_parameters()} == {id(p) for p in m.dots.parameters()}
    assert MultiHeadPolicy(5, pretrained=None, grid=True).dot_parameters() == []
    with torch.no_grad():  # non-trivial running statistics, so that the batch norm does something in eval
        m.dots[0].running_mean.uniform_(0, 3)
        m.dots[0].running_var.uniform_(0.5, 4)
    comps = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]
    checkpoint.save(tmp_path / "d.pt", {"components": comps, "input_size": [224, 128], "s": [0.4, 0.4, 0.1, 0.3, 0.3],
                                        "model": m.state_dict(), "expected_grid": True, "grid_branch": "registration",
                                        "quality_dots": True, "window_mm": [24.5, 15.0]})
    policy = Policy(checkpoint.load(tmp_path / "d.pt"), batch_size=4)

    def loc(x):
        T = np.eye(4)
        T[:3, 3] = [x, plate.lines[0].y_mm, -0.2]
        return Location(plate, 0, 0, T, np.zeros(6))

    rng = np.random.default_rng(2)
    images = [np.where(rng.random((400, 700)) > 0.9, 255, 0).astype(np.uint8) for _ in range(5)]
    locs = [loc(20.0 + 12 * (k % 2)) for k in range(5)]
    alone = [policy(im, lc) for im, lc in zip(images, locs, strict=True)]
    for (qa, da), (qb, db) in zip(alone, policy.batch(images, locs), strict=True):
        assert qa == qb and np.array_equal(da, db)
    (q0, _), (q1, _) = policy.batch([images[0]] * 2, [locs[0], loc(26.0)])
    assert q0 != q1  # another window's grid, other responses, another verdict
    with pytest.raises(ValueError, match="quality_dots=true needs train.expected_grid=true"):
        TrainConfig(quality_dots=True, expected_grid=False)
    with pytest.raises(ValueError, match="quality_dots=True needs grid=True"):
        MultiHeadPolicy(5, pretrained=None, quality_dots=True)
    ck = checkpoint.load(tmp_path / "d.pt")
    with pytest.raises(checkpoint.CheckpointError, match="train.quality_dots=True, but this run uses "
                                                          "train.quality_dots=False"):
        checkpoint.check_compatible(ck, comps, [224, 128], "d.pt", True, "registration", False)
    checkpoint.check_compatible(ck, comps, [224, 128], "d.pt", True, "registration", True)


def _quick_train(quick_dataset, tmp_path, *overrides: str) -> dict:
    """Three batches of one epoch with the dot responses on the quick dataset: the last checkpoint."""
    from learn import checkpoint
    from learn.train import train
    from tests.learn.test_train_cli import train_config

    root, _ = quick_dataset
    train(train_config(f"dataset={root / 'dataset'}", "train.epochs=1", "train.input_size=[112,64]",
                       "train.batch_size=4", "train.max_batches_per_epoch=3", "progress=false",
                       "train.pretrained=null", "record=false", "train.quality_dots=true", *overrides), tmp_path)
    return checkpoint.load(tmp_path / "last.pt")


def test_training_with_dot_responses_gives_them_their_own_rate_and_records_it(quick_dataset, tmp_path):
    """train.quality_dots: two optimiser groups, the dots' at dots_lr_scale × the cosine's rate.

    The checkpoint records quality_dots and the closed loop builds the same model from it.
    """
    from learn.closed_loop.policy import Policy
    from tests.learn.test_train_cli import train_config

    ck = _quick_train(quick_dataset, tmp_path, "train.dots_lr_scale=20")
    assert ck["quality_dots"] is True
    groups = ck["optimizer"]["param_groups"]
    assert len(groups) == 2 and groups[0]["lr"] > 0
    assert groups[1]["lr"] == pytest.approx(20 * groups[0]["lr"], rel=1e-12)
    assert len(groups[1]["params"]) == 3  # the batch norm's weight and bias, the dots' part of the first layer
    policy = Policy(ck)
    assert policy.model.dots is not None
    with pytest.raises(ValueError, match="train.dots_lr_scale=0"):
        train_config("train.dots_lr_scale=0")


def _graded(plate, shift_u=0.0) -> np.ndarray:
    """A uint8 press whose dot patches grow down the window (0.5 → 0.9 of a radius) and brighten along it.

    Every dot position lit, each patch moved ``shift_u`` of a radius along u from its disc's centre.
    """
    u, v, ru, _ = dot_positions(plate, 1, 40.0, FULL)
    image = np.zeros(FULL[::-1], np.uint8)
    span = v.max() - v.min()
    for uu, vv in zip(u, v, strict=True):
        r = ru * (0.5 + 0.4 * (vv - v.min()) / span)
        grey = int(170 + 80 * uu / FULL[0])
        cv2.circle(image, (round((uu + shift_u * ru) * 16), round(vv * 16)), round(r * 16), grey, -1,
                   lineType=cv2.LINE_8, shift=4)
    return image


def test_the_pose_responses_grade_with_the_contacts_and_mirror_with_their_parity(en01):
    """Patches growing down the window and brightening along it: the planes' slopes say so, and only they.

    Mirrored along u or v (image and positions together), each response keeps or changes its sign as
    POSE_PARITY says; a blank image has no contacts and flat planes; patches moved off their discs'
    centres by 0.3 of a radius give that offset.
    """
    from learn.dots import POSE_FEATURES, POSE_PARITY, pose_measure

    plate, _ = en01
    u, v, ru, rv = dot_positions(plate, 1, 40.0, FULL)
    mm = (24.5 / FULL[0], 15.0 / FULL[1])
    image = _graded(plate)
    f = pose_measure(image, u, v, ru, rv, mm)
    assert f.shape == (POSE_FEATURES,) and f[0] == f[1] >= 12  # every whole disc is a contact
    fill_mean, fill_du, fill_dv, grey_mean, grey_du, grey_dv, off_u, off_v = f[2:]
    assert fill_mean * 170 / 255 < grey_mean < fill_mean * 250 / 255  # the disc: its patch and the dark around
    assert 0.15 < fill_mean < 0.6 and fill_dv > 0.03 and abs(fill_du) < 0.1 * fill_dv  # grows down (along v)
    # brighter along u by 80 / 255 over 24.5 mm, at the patches' share of each disc; along v the patches grow
    assert grey_du == pytest.approx(fill_mean * 80 / 255 / 24.5, rel=0.3) and grey_dv > 0.5 * fill_dv
    assert abs(off_u) < 0.05 and abs(off_v) < 0.05
    for kind, image_m, u_m, v_m in (("hflip", image[:, ::-1], FULL[0] - 1 - u, v),
                                    ("vflip", image[::-1], u, FULL[1] - 1 - v)):
        got = pose_measure(np.ascontiguousarray(image_m), u_m, v_m, ru, rv, mm)
        np.testing.assert_allclose(got, f * POSE_PARITY[kind], atol=2e-3)
    blank = pose_measure(np.zeros_like(image), u, v, ru, rv, mm)
    assert blank[0] == 0 and blank[1] == f[1] and not blank[2:].any()
    moved = pose_measure(_graded(plate, shift_u=0.3), u, v, ru, rv, mm)
    assert moved[8] == pytest.approx(0.3, abs=0.05) and abs(moved[9]) < 0.05
    # in dot_responses: after the dot responses, or alone
    both = dot_responses(image, plate, 1, 40.0, (0.0, 0.0), SIZE, quality=True, pose=True)
    assert np.array_equal(both[DOT_FEATURES:], f)
    assert np.array_equal(both[:DOT_FEATURES], dot_responses(image, plate, 1, 40.0, (0.0, 0.0), SIZE))
    assert np.array_equal(dot_responses(image, plate, 1, 40.0, (0.0, 0.0), SIZE, quality=False, pose=True), f)


def _mirror(t: torch.Tensor, h: bool, v: bool) -> torch.Tensor:
    t = t.flip(-1) if h else t
    return t.flip(-2) if v else t


def test_flips_mirror_the_responses_by_their_parity_with_the_same_draws():
    """flip_batch with responses: the images and corrections as without them; the responses signed by parity."""
    from learn.data import flip_batch
    from learn.dots import POSE_FEATURES, responses_parity

    comps = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]
    img = torch.randn(64, 1, 3, 4, generator=torch.Generator().manual_seed(1))
    du = torch.randn(64, 5, generator=torch.Generator().manual_seed(2))
    dots = torch.randn(64, DOT_FEATURES + POSE_FEATURES, generator=torch.Generator().manual_seed(3))
    parity = {kind: responses_parity(True, True, kind) for kind in ("hflip", "vflip")}
    plain = flip_batch(img, du, comps, torch.Generator().manual_seed(0))
    out_img, out_du, out_dots = flip_batch(img, du, comps, torch.Generator().manual_seed(0), dots, parity)
    assert torch.equal(out_img, plain[0]) and torch.equal(out_du, plain[1])
    kinds = set()
    for i in range(64):
        (h, v), = [(h, v) for h in (False, True) for v in (False, True)
                   if torch.equal(out_img[i], _mirror(img[i], h, v))]  # the random images have no symmetry
        sign = np.ones(DOT_FEATURES + POSE_FEATURES, np.float32)
        for on, kind in ((h, "hflip"), (v, "vflip")):
            if on:
                sign = sign * parity[kind]
        assert torch.equal(out_dots[i], dots[i] * torch.from_numpy(sign))
        kinds.add((h, v))
    assert len(kinds) == 4  # all four mirrorings drawn
    assert (parity["hflip"][:DOT_FEATURES] == 1).all() and (parity["vflip"][:DOT_FEATURES] == 1).all()
    assert (parity["hflip"] == -1).sum() == (parity["vflip"] == -1).sum() == 3


def test_a_pose_policy_s_correction_sees_the_pose_responses_and_training_records_it(quick_dataset, tmp_path):
    """train.pose_dots: the correction head moves with the pose responses, the quality head does not.

    Training gives their part the dots' rate, fits the image-only correction head beside it and records
    pose_dots; the closed loop builds the model without that head and batches bit for bit; a policy given
    the wrong number of responses, a config without the grid and a checkpoint of the other kind are refused.
    """
    from learn import checkpoint
    from learn.closed_loop.policy import Policy
    from learn.closed_loop.strategies import Location
    from learn.config import TrainConfig
    from learn.dots import POSE_FEATURES
    from learn.model import MultiHeadPolicy, deployed_policy

    torch.manual_seed(3)
    m = MultiHeadPolicy(5, pretrained=None, grid=True, quality_dots=True, pose_dots=True).eval()
    x = torch.rand(2, 2, 64, 112)
    dots = torch.rand(2, DOT_FEATURES + POSE_FEATURES)
    other = dots.clone()
    other[:, DOT_FEATURES:] += 1.0
    with torch.no_grad():
        (qa, ca), (qb, cb) = m(x, dots), m(x, other)
    assert torch.equal(qa, qb) and not torch.allclose(ca, cb)
    with pytest.raises(ValueError, match="see 33 responses per image"):
        m(x, dots[:, :DOT_FEATURES])
    with pytest.raises(ValueError, match="pose_dots=true needs train.expected_grid=true"):
        TrainConfig(pose_dots=True, expected_grid=False)

    ck = _quick_train(quick_dataset, tmp_path, "train.pose_dots=true")
    root, _ = quick_dataset
    assert ck["pose_dots"] is True and ck["quality_dots"] is True
    groups = ck["optimizer"]["param_groups"]
    assert len(groups) == 2 and len(groups[1]["params"]) == 6  # the dots' and the pose's batch norm and layer
    assert groups[1]["lr"] == pytest.approx(50 * groups[0]["lr"], rel=1e-12)
    with pytest.raises(checkpoint.CheckpointError, match="train.pose_dots=True, but this run uses "
                                                          "train.pose_dots=False"):
        checkpoint.check_compatible(ck, list(ck["components"]), [112, 64], "p.pt", True, "registration", True, False)
    # the image-only correction head beside it is trained and left out of the deployed policy
    assert any(k.startswith("image_correction.") for k in ck["model"])
    policy = Policy(ck, batch_size=4)
    assert policy.model.pose is not None and deployed_policy(ck).image_correction is None
    from expert.dataset import BrailleDataset

    ds = BrailleDataset(root / "dataset")
    arrays, plates = ds.split("train"), ds.plates()
    locs = []
    for k in range(5):
        T = np.eye(4)
        T[:3, 3] = [float(arrays.x_mm[k]), plates[arrays.plate_id[k]].lines[int(arrays.line[k])].y_mm, -0.2]
        locs.append(Location(plates[arrays.plate_id[k]], int(arrays.line[k]), 0, T, np.zeros(6)))
    images = [arrays.images[k] for k in range(5)]
    alone = [policy(im, lc) for im, lc in zip(images, locs, strict=True)]
    for (qa, da), (qb, db) in zip(alone, policy.batch(images, locs), strict=True):
        assert qa == qb and np.array_equal(da, db)
