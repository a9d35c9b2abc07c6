import math

import numpy as np
import pytest
import torch
import torchvision

from expert.dataset import BrailleDataset
from learn import checkpoint
from learn.data import GroupBalancedSampler, TactileDataset, preprocess
from learn.loss import multi_head_loss
from learn.metrics import f1_and_error, r2, table1
from learn.model import MultiHeadPolicy

COMPONENTS = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]


def test_loss_matches_a_hand_computed_case():
    q_logit = torch.tensor([0.0, 2.0])
    pred = torch.tensor([[0.5, -2.0], [9.0, 9.0]])  # the second sample is accepted: its correction is ignored
    q = torch.tensor([0.0, 1.0])
    du = torch.tensor([[0.2, 0.0], [0.0, 0.0]])
    s = torch.tensor([0.1, 1.0])
    total, l_q, l_u = multi_head_loss(q_logit, pred, q, du, s, beta=1.0)
    bce = (math.log(2.0) + math.log(1 + math.exp(-2.0))) / 2  # -log(1-σ(0)), -log(σ(2))
    # residuals (pred − du/s) = (0.5 − 2, −2 − 0) = (−1.5, −2): SmoothL1 β=1 → |r| − 0.5 each; N− = 1
    expected_u = (1.5 - 0.5) + (2.0 - 0.5)
    assert float(l_q) == pytest.approx(bce, rel=1e-6)
    assert float(l_u) == pytest.approx(expected_u, rel=1e-6)
    assert float(total) == pytest.approx(bce + expected_u, rel=1e-6)
    _, _, l_u_all_accepted = multi_head_loss(q_logit, pred, torch.ones(2), du, s)
    assert float(l_u_all_accepted) == 0.0  # N− = max(1, 0): no division by zero


def test_sampler_balances_accepted_and_rejected_by_group():
    quality = np.array([0, 0, 1, 1, 0, 1, 0, 0, 0, 1] * 5, dtype=np.float32)
    groups = np.repeat(np.arange(20), [3, 1, 2, 4] * 5)[: len(quality)]
    # rebuild a consistent layout: each group ends with its accepted frame
    quality, groups = [], []
    for g in range(20):
        n_rej = g % 3
        quality += [0.0] * n_rej + [1.0]
        groups += [g] * (n_rej + 1)
    sampler = GroupBalancedSampler(np.array(quality), np.array(groups), batch_size=8, seed=0)
    batches = list(sampler)
    assert len(batches) == len(sampler) == 5
    q = np.array(quality)
    acc = sum(int((q[b] == 1).sum()) for b in batches)
    rej = sum(int((q[b] == 0).sum()) for b in batches)
    assert acc == 20 and abs(acc - rej) <= 1  # ≈ 1:1, every group's accepted frame once per epoch
    first = [b[: len(b) // 2] for b in batches]
    assert sorted(int(groups_i) for b in first for groups_i in np.array(groups)[b]) == list(range(20))
    sampler.set_epoch(1)
    assert list(sampler) != batches  # reshuffled per epoch, deterministically
    sampler.set_epoch(0)
    assert list(sampler) == batches


def test_preprocessing_maps_and_resizes():
    img = (np.arange(400 * 700) % 100).reshape(400, 700).astype(np.uint8)
    x = preprocess(img, (224, 128))
    assert x.shape == (1, 128, 224) and x.dtype == np.float32
    assert x.min() == 0.0 and x.max() == pytest.approx(1.0)


def test_model_shapes_and_imagenet_weights_from_a_local_file(tmp_path):
    m = MultiHeadPolicy(5, pretrained=None)
    q, du = m(torch.zeros(3, 1, 64, 112))
    assert q.shape == (3,) and du.shape == (3, 5) and not m.pretrained
    rgb = torchvision.models.resnet18(weights=None)
    path = tmp_path / "resnet18-f37072fd.pth"
    torch.save(rgb.state_dict(), path)
    p = MultiHeadPolicy(5, pretrained=str(path))
    assert p.pretrained
    torch.testing.assert_close(p.trunk.conv1.weight, rgb.conv1.weight.mean(dim=1, keepdim=True))
    torch.testing.assert_close(p.trunk.layer1[0].conv1.weight, rgb.layer1[0].conv1.weight)
    with pytest.raises(FileNotFoundError, match="train.pretrained"):
        MultiHeadPolicy(5, pretrained=str(tmp_path / "nope.pth"))


def test_metrics_against_hand_computed_values():
    q_hat = np.array([0.9, 0.85, 0.2, 0.95, 0.1])
    q = np.array([1, 0, 0, 1, 1])
    f1, err = f1_and_error(q_hat, q, 0.8)
    # predicted acceptable: 0, 1, 3 → TP 2 (0, 3), FP 1 (1), FN 1 (4)
    assert f1 == pytest.approx(100 * 4 / 6) and err == pytest.approx(40.0)
    assert r2(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0])) == 1.0
    assert r2(np.array([2.0, 2.0, 2.0]), np.array([1.0, 2.0, 3.0])) == pytest.approx(0.0)
    du_true = np.array([[0.2, 0.0, 0.1, 0.5, -0.5]] * 2 + [[0.0] * 5] * 3)
    du_pred = du_true + np.array([[0.1, -0.1, 0.1, 0.2, 0.0]] * 5)
    t = table1(q_hat, np.array([0, 0, 1, 1, 1]), du_pred, du_true, COMPONENTS)
    assert t["pos_mae_mm"] == pytest.approx(0.1) and t["roll_mae_deg"] == pytest.approx(0.2)
    assert t["pitch_mae_deg"] == pytest.approx(0.0) and t["n_rejected"] == 2


def test_table1_intervals_resample_whole_groups():
    """Resampling groups, not frames, gives the interval of which locations were tested.

    Two groups of 20 frames, one predicted exactly and one 0.3 mm off: a quarter of the resamples are the
    good group twice (MAE 0) and a quarter the bad one twice (0.3 mm), so the 95 % interval runs from 0 to
    0.3; resampling frames would give a narrow interval around 0.15.
    """
    from learn.metrics import table1_intervals

    n = 20
    groups = np.repeat([7, 3], n)
    q = np.zeros(2 * n)
    q_hat = np.full(2 * n, 0.1)
    rng = np.random.default_rng(0)
    du_true = rng.normal(0, 0.5, (2 * n, 5))
    du_pred = du_true.copy()
    du_pred[n:, :3] += 0.3
    ci = table1_intervals(q_hat, q, du_pred, du_true, COMPONENTS, groups, n_resamples=999, seed=1)
    assert ci["pos_mae_mm"] == pytest.approx([0.0, 0.3], abs=1e-9)
    assert ci["roll_mae_deg"] == [0.0, 0.0] and ci["quality_f1"] is not None
    assert ci == table1_intervals(q_hat, q, du_pred, du_true, COMPONENTS, groups, n_resamples=999, seed=1)
    # with every frame its own group the interval narrows around the point value
    frames = table1_intervals(q_hat, q, du_pred, du_true, COMPONENTS, np.arange(2 * n), n_resamples=999, seed=1)
    assert 0.05 < frames["pos_mae_mm"][0] < 0.15 < frames["pos_mae_mm"][1] < 0.25
    assert table1_intervals(q_hat, q, du_pred, du_true, COMPONENTS, np.zeros(2 * n))["mean_r2"] is None


def test_precision_recall_and_auc_against_hand_computed_values():
    from learn.metrics import precision_recall

    q_hat = np.array([0.9, 0.85, 0.2, 0.95, 0.1])
    q = np.array([1, 0, 0, 1, 1])
    pr = precision_recall(q_hat, q, taus=[0.8, 0.15])
    at = {r["tau"]: r for r in pr["curve"]}
    assert at[0.8]["precision"] == pytest.approx(2 / 3, abs=1e-4)
    assert at[0.8]["recall"] == pytest.approx(2 / 3, abs=1e-4)
    assert (at[0.8]["false_acceptances"], at[0.8]["false_rejections"]) == (1, 1)
    assert at[0.15]["precision"] == pytest.approx(2 / 4) and at[0.15]["recall"] == pytest.approx(2 / 3, abs=1e-4)
    # positives' scores 0.9, 0.95, 0.1 against negatives 0.85, 0.2: 4 of 6 pairs ordered right
    assert pr["roc_auc"] == pytest.approx(4 / 6, abs=1e-4)
    # ranked 0.95+, 0.9+, 0.85-, 0.2-, 0.1+: AP = (1 + 1 + 3/5) / 3
    assert pr["average_precision"] == pytest.approx((1 + 1 + 0.6) / 3, abs=1e-4)
    assert len(precision_recall(q_hat, q)["curve"]) == 19


@pytest.fixture(scope="module")
def tiny(synthetic_dataset):
    ds = BrailleDataset(synthetic_dataset)
    return TactileDataset(ds.split("train"), COMPONENTS, (112, 64)), ds


def test_two_training_steps_lower_the_loss(tiny):
    data, _ds = tiny
    torch.manual_seed(0)
    model = MultiHeadPolicy(5)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    s = torch.ones(5)
    img, q, du = data[list(range(len(data)))]
    losses = []
    model.train()  # the objective the optimiser sees (batch statistics); eval-mode BN needs many steps
    for _ in range(3):
        ql, pred = model(img)
        loss, _, _ = multi_head_loss(ql, pred, q, du, s)
        losses.append(float(loss.detach()))
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert losses[-1] < losses[0]


def test_checkpoint_round_trip_and_errors(tmp_path, tiny):
    data, _ = tiny
    model = MultiHeadPolicy(5).eval()
    payload = {"model": model.state_dict(), "components": COMPONENTS, "input_size": [112, 64], "s": [1.0] * 5,
               "epoch": 0, "best_val_loss": 1.0, "rng": {"torch": torch.get_rng_state()}}
    checkpoint.save(tmp_path / "p.pt", payload)
    ck = checkpoint.load(tmp_path / "p.pt")
    other = MultiHeadPolicy(5).eval()
    other.load_state_dict(ck["model"])
    img = data[[0, 1]][0]
    with torch.no_grad():
        a, b = model(img), other(img)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    with pytest.raises(checkpoint.CheckpointError, match="trained for components"):
        checkpoint.check_compatible(ck, COMPONENTS[:3], [112, 64], tmp_path / "p.pt")
    (tmp_path / "bad.pt").write_bytes((tmp_path / "p.pt").read_bytes()[:1000])
    with pytest.raises(checkpoint.CheckpointError, match="unreadable"):
        checkpoint.load(tmp_path / "bad.pt")
    with pytest.raises(checkpoint.CheckpointError, match="no such file"):
        checkpoint.load(tmp_path / "missing.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(checkpoint.CheckpointError, match="not a"):
        checkpoint.load(tmp_path / "foreign.pt")


@pytest.mark.parametrize("kind", ["hflip", "vflip"])
def test_mirror_augmentation_matches_the_mirrored_contact(en01, kind):
    """A mirrored image is the image of the mirrored contact, whose Δu* is the flip's components negated.

    Δu* in B's Euler coordinates, as the dataset stores it.
    """
    from learn.data import FLIP_NEGATES
    from plates.heightmap import HeightMap
    from plates.window import SensingWindow
    from twin.contact import ContactConfig, ideal_T_PS, perturbed_pose
    from twin.kinematics import matrix_to_pose, pose_delta, pose_to_matrix
    from twin.sensor import TactileSensor

    plate, _ = en01
    T_BP = np.eye(4)
    T_BP[:3, :3] = np.diag([1.0, -1.0, -1.0])  # the plate on the table, as TwinWorld places it
    T_BP[:3, 3] = [300.0, 20.0, 5.0]
    T_PS0 = ideal_T_PS(plate, 1, 2, ContactConfig(), SensingWindow())
    T_PS0[:2, 3] = 0.0  # the window centred on the synthetic dot below
    u_star = matrix_to_pose(T_BP @ T_PS0)
    delta = np.array([0.3, -0.2, 0.04, 0.5, -0.7])  # x, y, depth, roll, pitch
    mirror = np.array({"hflip": [-1, 1, 1, 1, -1], "vflip": [1, -1, 1, -1, 1]}[kind], float)
    sign = np.array([-1.0 if c in FLIP_NEGATES[kind] else 1.0 for c in
                     ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"]])
    du = pose_delta(perturbed_pose(u_star, T_BP, delta), u_star)
    du_m = pose_delta(perturbed_pose(u_star, T_BP, delta * mirror), u_star)
    np.testing.assert_allclose(du_m, du * sign, atol=2e-3)
    # and the images of the two contacts are mirrors of each other (one dot under the window centre)
    res = 0.035
    yy, xx = np.mgrid[-200:201, -200:201] * res
    rho2 = xx * xx + yy * yy
    elev = np.where(rho2 < 0.75**2, np.sqrt(np.maximum(1.0 - rho2, 0)) - 0.5, 0.0)
    hm = HeightMap(np.maximum(elev, 0).astype(np.float32), res, (-7.0, -7.0))
    sensor = TactileSensor()

    def depth(d):
        T_PS = np.linalg.inv(T_BP) @ pose_to_matrix(perturbed_pose(u_star, T_BP, d))
        return sensor.render(hm, T_PS, np.random.default_rng(0)).depth_mm

    a, b = depth(delta), depth(delta * mirror)
    assert a.max() > 0.05
    flipped = a[:, ::-1] if kind == "hflip" else a[::-1, :]
    np.testing.assert_allclose(b, flipped, atol=0.02 * a.max())


def test_flip_batch_negates_the_flipped_components_reproducibly():
    from learn.data import FLIP_NEGATES, flip_batch

    img = torch.arange(64 * 3 * 4, dtype=torch.float32).reshape(64, 1, 3, 4)
    du = torch.randn(64, 5, generator=torch.Generator().manual_seed(1))
    out_img, out_du, none = flip_batch(img, du, COMPONENTS, torch.Generator().manual_seed(0))
    assert none is None
    again = flip_batch(img, du, COMPONENTS, torch.Generator().manual_seed(0))
    assert torch.equal(out_img, again[0]) and torch.equal(out_du, again[1])
    seen = set()
    for i in range(64):
        for h in (False, True):
            for v in (False, True):
                x = img[i].flip(-1) if h else img[i]
                x = x.flip(-2) if v else x
                if torch.equal(out_img[i], x):
                    flips = [k for k, on in (("hflip", h), ("vflip", v)) if on]
        sign = torch.tensor([(-1.0) ** sum(c in FLIP_NEGATES[k] for k in flips) for c in COMPONENTS])
        torch.testing.assert_close(out_du[i], du[i] * sign)
        seen.add(tuple(flips))
    assert len(seen) == 4  # all four combinations occur (seeded)


def test_a_checkpoint_s_bytes_are_its_payload_s_alone(tmp_path):
    """Equal payloads saved to two paths (two temporary names) are equal files: a sha256 of one names its payload."""
    import hashlib

    from learn import checkpoint

    payload = {"model": {"w": torch.arange(6.0).reshape(2, 3)}, "epoch": 3, "s": [0.3, 0.2]}
    checkpoint.save(tmp_path / "a" / "policy.pt", payload)
    checkpoint.save(tmp_path / "b" / "best.pt", payload)
    digests = {hashlib.sha256(p.read_bytes()).hexdigest() for p in (tmp_path / "a" / "policy.pt",
                                                                      tmp_path / "b" / "best.pt")}
    assert len(digests) == 1
    assert torch.equal(checkpoint.load(tmp_path / "b" / "best.pt")["model"]["w"], payload["model"]["w"])
