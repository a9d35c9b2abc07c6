import json

import pytest
from hydra import compose, initialize_config_module

from common.app import to_object
from learn.config import TrainAppConfig
from learn.train import train

# the synthetic dataset has no plates to draw the expected grid from, to measure the dot responses at, nor to
# place the true pose's ideal contacts on
NO_GRID = ("train.expected_grid=false", "train.quality_dots=false", "train.aux_pose=0")


def train_config(*overrides) -> TrainAppConfig:
    with initialize_config_module(config_module="conf", version_base="1.3"):
        return to_object(compose("train", overrides=list(overrides)), TrainAppConfig)


def test_profiles_and_validation():
    assert train_config().train.input_size == [224, 128]
    paper = train_config("train=paper").train
    assert paper.input_size == [700, 400] and paper.epochs == 50 and paper.batch_size == 16
    with pytest.raises(ValueError, match="train.components"):
        train_config("train.components=[x_mm,spin]")
    with pytest.raises(ValueError, match="train.input_size"):
        train_config("train.input_size=[8,8]")
    with pytest.raises(ValueError, match="train.schedule='step'"):
        train_config("train.schedule=step")
    assert train_config().train.flip_augment and not paper.flip_augment  # CPU profile mirrors, the paper's not
    assert train_config().train.channels_last and not paper.channels_last  # the CPU profile's faster layout
    assert train_config().train.expected_grid and not paper.expected_grid  # the paper's model sees the image only
    assert train_config().train.grid_branch == "registration"
    assert train_config().train.precise_bn and not paper.precise_bn  # the paper's running batch-norm statistics
    assert train_config().train.quality_dots and not paper.quality_dots  # the paper's quality head: the image only
    assert train_config().train.aux_pose == 2.0 and paper.aux_pose == 0  # the paper's supervision: q* and Δu* only
    with pytest.raises(ValueError, match="train.grid_branch='flow': allowed registration, stem"):
        train_config("train.grid_branch=flow")


def test_the_expected_grid_needs_the_dataset_s_plates(synthetic_dataset, tmp_path):
    """A dataset whose provenance has no plates cannot draw the grid: a clear error before training."""
    from expert.dataset import DatasetError

    cfg = train_config(f"dataset={synthetic_dataset}", "train.epochs=1", "train.input_size=[112,64]",
                       "progress=false", "train.pretrained=null")
    with pytest.raises(DatasetError, match="train.expected_grid=false"):
        train(cfg, tmp_path)
    assert not (tmp_path / "policy.pt").exists()


@pytest.fixture(scope="module")
def short_run(synthetic_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=2", "train.input_size=[112,64]",
                       "train.batch_size=4", "progress=false", "train.pretrained=null")
    return train(cfg, out), out, cfg


def test_training_writes_everything_and_table1(short_run):
    result, out, _ = short_run
    for name in ("policy.pt", "last.pt", "curves.csv", "curves.png", "table1.json", "table1.md", "train.rrd",
                 "pr_curve.png"):
        assert (out / name).is_file(), name
    t1 = json.loads((out / "table1.json").read_text())
    assert set(["quality_f1", "quality_error", "pos_mae_mm", "roll_mae_deg", "pitch_mae_deg", "mean_r2",
                "n_test_images"]) <= set(t1)
    assert t1["n_test_images"] == result["n_test_images"] > 0
    assert "| Quality F1 (%) | 92.8 |" in (out / "table1.md").read_text()
    pr = t1["quality_pr"]
    at = {r["tau"]: r for r in pr["curve"]}
    assert at[0.8]["false_acceptances"] + at[0.8]["false_rejections"] == round(t1["quality_error"] / 100 *
                                                                               t1["n_test_images"])
    assert "ROC AUC" in (out / "table1.md").read_text()
    assert len((out / "curves.csv").read_text().strip().splitlines()) == 3  # header + 2 epochs


def test_resume_continues_from_the_last_epoch(short_run, synthetic_dataset, tmp_path):
    _, out, _cfg = short_run
    more = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=3", "train.input_size=[112,64]",
                        "train.batch_size=4", "progress=false", "train.pretrained=null", f"resume={out / 'last.pt'}")
    train(more, tmp_path)
    rows = (tmp_path / "curves.csv").read_text().strip().splitlines()
    assert len(rows) == 4 and rows[-1].startswith("3,")  # epochs 1–2 from the checkpoint, then epoch 3
    wrong = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.input_size=[64,64]", "progress=false",
                         f"resume={out / 'last.pt'}")
    from learn.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match=r"train.input_size: \[112, 64\] → \[64, 64\].*finetune=true"):
        train(wrong, tmp_path / "x")
    # a checkpoint written before a field existed (here train.pose_dots) ran it at its default: it resumes
    from learn import checkpoint

    ck = checkpoint.load(out / "last.pt")
    del ck["config"]["pose_dots"]
    checkpoint.save(tmp_path / "older" / "last.pt", ck)
    checkpoint.save(tmp_path / "older" / "policy.pt", checkpoint.load(out / "policy.pt"))  # the best so far
    older = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=3", "train.input_size=[112,64]",
                         "train.batch_size=4", "progress=false", "train.pretrained=null",
                         f"resume={tmp_path / 'older' / 'last.pt'}")
    train(older, tmp_path / "y")
    assert (tmp_path / "y" / "curves.csv").read_text().strip().splitlines()[-1].startswith("3,")


def test_resume_refuses_another_dataset_unless_fine_tuning(short_run, tmp_path):
    """A checkpoint of another dataset is not continued (its losses are not comparable); finetune starts anew."""
    from learn.checkpoint import CheckpointError
    from tests.fixtures.dataset_factories import make_dataset

    _, out, _ = short_run
    other = make_dataset(tmp_path / "other", seed=5)
    args = (f"dataset={other}", *NO_GRID, "train.epochs=3", "train.input_size=[112,64]", "train.batch_size=4",
            "progress=false", "train.pretrained=null", "record=false", f"resume={out / 'last.pt'}")
    with pytest.raises(CheckpointError, match=r"other data.*dataset: checkpoint .*finetune=true"):
        train(train_config(*args), tmp_path / "a")
    assert not (tmp_path / "a" / "policy.pt").exists()
    train(train_config(*args, "finetune=true", "train.epochs=1"), tmp_path / "b")
    rows = (tmp_path / "b" / "curves.csv").read_text().strip().splitlines()
    assert len(rows) == 2 and rows[1].startswith("1,")  # a new run of its own: epoch 1 only
    from learn import checkpoint

    ck = checkpoint.load(tmp_path / "b" / "policy.pt")
    assert ck["finetuned_from"] == str(out / "last.pt") and ck["dataset"] == str(other)


def test_training_into_another_runs_folder_stops(short_run, synthetic_dataset):
    from common.stamp import RunMismatchError

    _, out, _ = short_run
    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=2", "train.input_size=[112,64]",
                       "train.batch_size=4", "progress=false", "train.pretrained=null", "seed=7")
    with pytest.raises(RunMismatchError, match="seed: 0 → 7"):
        train(cfg, out)


def test_nan_loss_stops_with_the_batch_named(synthetic_dataset, tmp_path, monkeypatch):
    import learn.train as lt

    real = lt.multi_head_loss

    def poisoned(*a, **k):
        total, lq, lu = real(*a, **k)
        return total * float("nan"), lq, lu

    monkeypatch.setattr(lt, "multi_head_loss", poisoned)
    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=1", "train.input_size=[112,64]",
                       "progress=false", "record=false", "train.pretrained=null")
    with pytest.raises(FloatingPointError, match=r"epoch 1, batch 0 \(frames"):
        train(cfg, tmp_path)


def test_cosine_schedule_decays_the_learning_rate_per_batch(synthetic_dataset, tmp_path):
    import math

    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=2", "train.input_size=[112,64]",
                       "train.batch_size=4", "progress=false", "train.pretrained=null", "record=false",
                       "train.schedule=cosine", "train.lr=1e-3")
    train(cfg, tmp_path)
    from learn import checkpoint

    ck = checkpoint.load(tmp_path / "last.pt")
    lr = ck["optimizer"]["param_groups"][0]["lr"]
    from learn.data import GroupBalancedSampler, TactileDataset

    ds = TactileDataset.from_path(str(synthetic_dataset), "train", ["x_mm"], (16, 16))
    n = len(GroupBalancedSampler(ds.quality.numpy(), ds.groups, 4))  # batches per epoch
    # the last batch of the last epoch: lr·½(1 + cos(π·(1 + (n − 1)/n)/2))
    assert lr == pytest.approx(1e-3 * 0.5 * (1 + math.cos(math.pi * (1 + (n - 1) / n) / 2)), rel=1e-9)
    assert lr < 1e-3 * 0.2


def test_a_longer_cosine_stops_part_of_the_way_down_and_its_epochs_are_the_longer_run_s(synthetic_dataset,
                                                                                         tmp_path, monkeypatch):
    """train.schedule_epochs=2 with one epoch: the two-epoch run's first epoch, stopped at half the peak."""
    import math

    import torch

    from learn import checkpoint
    from learn.data import GroupBalancedSampler, TactileDataset

    common = (f"dataset={synthetic_dataset}", *NO_GRID, "train.input_size=[112,64]", "train.batch_size=4",
              "progress=false", "train.pretrained=null", "record=false", "train.schedule=cosine", "train.lr=1e-3")
    train(train_config(*common, "train.epochs=1", "train.schedule_epochs=2"), tmp_path / "part")
    part = checkpoint.load(tmp_path / "part" / "last.pt")
    ds = TactileDataset.from_path(str(synthetic_dataset), "train", ["x_mm"], (16, 16))
    n = len(GroupBalancedSampler(ds.quality.numpy(), ds.groups, 4))
    lr = part["optimizer"]["param_groups"][0]["lr"]  # the epoch's last batch, on a two-epoch cosine
    assert lr == pytest.approx(1e-3 * 0.5 * (1 + math.cos(math.pi * ((n - 1) / n) / 2)), rel=1e-9)
    assert lr > 1e-3 * 0.4  # a one-epoch cosine would be near 0 here
    # its weights are the two-epoch run's after its first epoch, bit for bit
    saved = {}
    save = checkpoint.save

    def keep_first(path, payload):
        if payload["epoch"] == 0 and path.name == "last.pt":
            saved["model"] = {k: v.clone() for k, v in payload["model"].items()}
        save(path, payload)

    monkeypatch.setattr(checkpoint, "save", keep_first)
    train(train_config(*common, "train.epochs=2"), tmp_path / "whole")
    assert all(torch.equal(part["model"][k], saved["model"][k]) for k in saved["model"])
    train(train_config(*common, "train.epochs=1"), tmp_path / "short")  # and a one-epoch cosine's are not
    assert not torch.equal(checkpoint.load(tmp_path / "short" / "last.pt")["model"]["trunk.conv1.weight"],
                           part["model"]["trunk.conv1.weight"])
    with pytest.raises(ValueError, match=r"train.schedule_epochs=3: allowed null or train.epochs \(4\)"):
        train_config("train.epochs=4", "train.schedule_epochs=3")
    # a folder trained before the field existed (its record without it) is this config's while it is null
    from common.stamp import STAMP, RunMismatchError, check, config_hash
    from learn.train import train_fingerprint

    now = train_fingerprint(train_config(*common, "train.epochs=2"), "d")
    old = {k: v for k, v in now.items() if k != "train.schedule_epochs"}
    (tmp_path / "older").mkdir()
    (tmp_path / "older" / STAMP).write_text(json.dumps({"stage": "train", "hash": config_hash(old), "config": old}))
    assert check(tmp_path / "older", "train", now) is True
    with pytest.raises(RunMismatchError, match="train.schedule_epochs"):
        check(tmp_path / "older", "train", train_fingerprint(train_config(*common, "train.epochs=2",
                                                                          "train.schedule_epochs=3"), "d"))


def test_privileged_defect_head_trains_the_trunk_and_is_not_deployed(short_run, synthetic_dataset, tmp_path):
    """train.aux_defects adds a training-only head on the inspector's defects; the closed loop never sees it."""
    import numpy as np
    import torch

    from learn import checkpoint
    from learn.closed_loop.policy import Policy

    _, out, _ = short_run
    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=2", "train.input_size=[112,64]",
                       "train.batch_size=4", "progress=false", "train.pretrained=null", "record=false",
                       "train.aux_defects=1.0")
    train(cfg, tmp_path)
    ck = checkpoint.load(tmp_path / "policy.pt")
    plain = checkpoint.load(out / "last.pt" if not (out / "policy.pt").is_file() else out / "policy.pt")
    assert any(k.startswith("aux.") for k in ck["model"]) and not any(k.startswith("aux.") for k in plain["model"])
    trunk = "trunk.conv1.weight"
    assert not torch.equal(ck["model"][trunk], plain["model"][trunk])  # the same seed, another trunk: it was used
    policy = Policy(ck)
    assert not hasattr(policy.model, "aux") or getattr(policy.model, "aux", None) is None
    q, du = policy(np.full((400, 700), 128, np.uint8))
    assert 0 < q < 1 and du.shape == (6,)
    with pytest.raises(ValueError, match="train.aux_defects"):
        train_config("train.aux_defects=-1")


def test_channels_last_training_runs_and_its_checkpoint_reads_as_usual(synthetic_dataset, tmp_path):
    from learn import checkpoint
    from learn.closed_loop.policy import Policy

    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=1", "train.input_size=[112,64]",
                       "train.batch_size=4", "progress=false", "train.pretrained=null", "record=false",
                       "train.channels_last=true")
    result = train(cfg, tmp_path)
    assert result["n_test_images"] > 0
    ck = checkpoint.load(tmp_path / "policy.pt")
    assert ck["config"]["channels_last"] is True and 0 < Policy(ck)(__import__("numpy").zeros((400, 700),
                                                                                          "uint8"))[0] < 1


@pytest.mark.parametrize("profile", ["cpu", "paper"])
def test_the_pipelines_training_is_braille_trains_profile_exactly(profile):
    """pipeline=default / paper train with train=cpu / paper itself (a copy of it drifted once: channels-last)."""
    from omegaconf import OmegaConf

    import learn.pipeline  # noqa: F401 - registers the pipeline's schema

    pipeline = {"cpu": "default", "paper": "paper"}[profile]
    with initialize_config_module(config_module="conf", version_base="1.3"):
        piped = OmegaConf.to_container(compose("pipeline", overrides=[f"pipeline={pipeline}"]).train.train)
        alone = OmegaConf.to_container(compose("train", overrides=[f"train={profile}"]).train)
    assert piped == alone
    assert piped["channels_last"] is (profile == "cpu") and piped["profile"] == profile


def test_precise_bn_keeps_the_mean_statistics_of_one_pass_over_the_training_images(synthetic_dataset, tmp_path):
    """train.precise_bn: the kept weights' batch norms hold the average over one pass, not the last batches'."""
    import numpy as np
    import torch

    from expert.dataset import BrailleDataset
    from learn import checkpoint
    from learn.data import GroupBalancedSampler, TactileDataset
    from learn.metrics import table1
    from learn.model import deployed_policy
    from learn.train import precise_bn_statistics, predict

    cfg = train_config(f"dataset={synthetic_dataset}", *NO_GRID, "train.epochs=1", "train.input_size=[112,64]",
                       "train.batch_size=4", "progress=false", "train.pretrained=null", "record=false",
                       "train.precise_bn=true", "train.flip_augment=false", "train.channels_last=false")
    result = train(cfg, tmp_path)
    ck, last = checkpoint.load(tmp_path / "policy.pt"), checkpoint.load(tmp_path / "last.pt")
    assert ck["bn_statistics"] == "precise" and "bn_statistics" not in last
    # one epoch: the kept weights are the last ones; only the statistics moved
    assert ck["epoch"] == last["epoch"] == 0
    assert torch.equal(ck["model"]["trunk.conv1.weight"], last["model"]["trunk.conv1.weight"])
    assert not torch.allclose(ck["model"]["trunk.bn1.running_mean"], last["model"]["trunk.bn1.running_mean"])
    # the first batch norm's mean is the mean over the pass's batches of conv1's per-channel batch mean
    data = TactileDataset(BrailleDataset(synthetic_dataset).split("train"), list(cfg.train.components), (112, 64))
    sampler = GroupBalancedSampler(data.quality.numpy(), data.groups, 4, cfg.seed)
    sampler.set_epoch(cfg.train.epochs)
    model = deployed_policy(last)
    with torch.no_grad():
        means = [model.trunk.conv1(data[idx][0]).mean((0, 2, 3)) for idx in sampler]
    assert torch.allclose(ck["model"]["trunk.bn1.running_mean"], torch.stack(means).mean(0), atol=1e-5)
    # the pass is deterministic, and Table I is the precise checkpoint's
    precise_bn_statistics(model, data, cfg.train, cfg.seed, "cpu", torch.contiguous_format)
    for name, value in model.state_dict().items():
        if "running" in name:
            assert torch.equal(value, ck["model"][name]), name
    test = TactileDataset(BrailleDataset(synthetic_dataset).split("test"), list(cfg.train.components), (112, 64))
    q_hat, du_hat = predict(deployed_policy(ck), test, np.asarray(ck["s"], np.float32), "cpu")
    assert table1(q_hat, test.quality.numpy(), du_hat, test.action.numpy(), list(cfg.train.components),
                  0.8)["mean_r2"] == result["mean_r2"]
