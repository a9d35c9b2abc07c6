"""scripts/table1_levers.py: the dense privileged maps paint the inspector's verdicts where its dots are."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from expert.dataset import BrailleDataset
from twin.inspector import Inspector

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "table1_levers.py"


@pytest.fixture(scope="module")
def levers():
    spec = importlib.util.spec_from_file_location("table1_levers", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_dense_targets_are_the_inspectors_verdicts(levers, quick_dataset):
    root, _ = quick_dataset
    ds = BrailleDataset(root / "dataset")
    size = (224, 128)
    maps = levers.dense_targets(ds, "train", size).numpy()
    imgs, T, lines, pids, q = levers._split_rows(ds, "train")
    assert maps.shape == (len(imgs), len(levers.STATUSES), 128 // 16, 224 // 16)
    assert maps.min() >= 0 and maps.max() <= 1
    plates = ds.plates()
    insp = Inspector()
    defect_channels = [levers.STATUSES.index(s) for s in ("missing", "incomplete", "merged", "deformed", "spurious")]
    ok = levers.STATUSES.index("ok")
    seen_defect = False
    for i in range(len(imgs)):
        ins = insp.inspect(imgs[i], plates[pids[i]], T[i], lines[i])
        image_defects = any(ins.counts.values())
        # a frame's defect channels carry mass exactly when the inspector finds a defect in its image
        assert (maps[i, defect_channels].sum() > 0) == image_defects, i
        seen_defect |= image_defects
        if q[i]:  # accepted frames have no defect of any kind
            assert maps[i, defect_channels].sum() == 0
        # the ok channel holds the ok dots' discs: n · π·rx·ry input pixels (16 × 16 per block)
        n_ok = sum(d.status == "ok" for d in ins.dots)
        r = plates[pids[i]].geometry.dot_radius_mm
        disc = math.pi * (r / insp.px * size[0] / 700) * (r / insp.py * size[1] / 400)
        np.testing.assert_allclose(maps[i, ok].sum() * 256, n_ok * disc, rtol=0.15, atol=1.0)
    assert seen_defect and q.any()  # both kinds of frame were checked


def test_diagnose_scores_a_checkpoint_on_a_datasets_splits(levers, quick_dataset, tmp_path):
    import torch

    from learn import checkpoint
    from learn.data import TactileDataset
    from learn.model import MultiHeadPolicy

    root, _ = quick_dataset
    torch.manual_seed(0)
    comps = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]
    s = [0.3, 0.2, 0.05, 0.2, 0.2]
    model = MultiHeadPolicy(5, pretrained=None)
    checkpoint.save(tmp_path / "p.pt", {"components": comps, "input_size": [224, 128], "s": s,
                                        "model": model.state_dict()})
    out = levers.diagnose(str(root / "dataset"), str(tmp_path / "p.pt"))
    test = BrailleDataset(root / "dataset").split("test")
    t1 = out["test"]["table1"]
    assert out["test"]["images"] == t1["n_test_images"] == len(test.quality)
    # the position MAE is in mm over the rejected frames: Δû = network output × s against the expert's Δu*
    model.eval()
    with torch.no_grad():
        _, pred = model(TactileDataset(test, comps, (224, 128))[np.arange(len(test.quality))][0])
    du = pred.numpy() * np.asarray(s, np.float32)
    rej = test.quality < 0.5
    expect = np.abs(du[rej][:, :3] - test.action[rej][:, :3]).mean()
    assert math.isclose(t1["pos_mae_mm"], expect, rel_tol=1e-3, abs_tol=1e-4)


def test_dots_alone_fits_the_dot_responses_and_scores_each_split(levers, quick_dataset):
    """The responses separate the training split's verdicts (not so if they were blank); sizes are honoured."""
    root, _ = quick_dataset
    ds = BrailleDataset(root / "dataset")
    out = levers.dots_alone(str(root / "dataset"), (700, 400))
    for split in ("train", "validation", "test"):
        assert out[split]["images"] == len(ds.split(split).quality)
    q = ds.split("train").quality > 0.5
    assert q.any() and not q.all() and out["train"]["roc_auc"] > 0.9
    small = levers.dots_alone(str(root / "dataset"), (224, 128))
    assert small["size"] == [224, 128] and small["train"]["images"] == out["train"]["images"]
