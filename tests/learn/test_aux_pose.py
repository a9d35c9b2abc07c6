"""train.aux_pose: the true contact offset as training-only supervision (expert.dataset, learn.train)."""

import dataclasses

import numpy as np
import pytest
import torch

from expert.dataset import BrailleDataset
from twin.kinematics import pose_to_matrix


def test_the_true_pose_error_is_the_offset_to_the_location_s_ideal_contact(quick_dataset):
    """Frames placed at known offsets from their ideal contacts give those offsets back.

    The ideal is built here from the plate and the collection's contact rule (the gel plane at
    indentation_ratio of the dot height below the dot tops), independently of twin.contact.
    """
    root, _ = quick_dataset
    ds = BrailleDataset(root / "dataset")
    arrays, plates = ds.split("train", with_images=False), ds.plates()
    ratio = ds.provenance["config"]["twin"]["contact"]["indentation_ratio"]
    assert ds.contact_config().indentation_ratio == ratio
    rng = np.random.default_rng(0)
    n = len(arrays.quality)
    offsets = np.c_[rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))]
    T = np.zeros((n, 4, 4))
    for i in range(n):
        plate = plates[arrays.plate_id[i]]
        h = plate.geometry.dot_height_mm
        ideal = [arrays.x_mm[i], plate.lines[int(arrays.line[i])].y_mm, (ratio - 1.0) * h, 0.0, 0.0, 0.0]
        T[i] = pose_to_matrix(np.asarray(ideal) - offsets[i])  # the error points from the true pose to the ideal
    placed = dataclasses.replace(arrays, T_PS=T)
    np.testing.assert_allclose(ds.true_pose_error(placed, plates), offsets, atol=1e-9)
    # the collection's own frames: the expert accepts contacts nearer the ideal depth than those it rejects
    error = ds.true_pose_error(arrays)
    accepted, rejected = arrays.quality > 0.5, arrays.quality < 0.5
    assert np.abs(error[accepted, 2]).mean() < np.abs(error[rejected, 2]).mean()
    with pytest.raises(ValueError, match="sim.T_PS"):
        ds.true_pose_error(dataclasses.replace(arrays, T_PS=None))


def test_training_batches_mirror_the_true_offsets_with_the_corrections(quick_dataset):
    """The offsets flip with the same draws and the same rule as Δu*; the draws do not depend on them."""
    from learn.config import TrainConfig
    from learn.data import TactileDataset
    from learn.train import training_batch

    root, _ = quick_dataset
    ds = BrailleDataset(root / "dataset")
    arrays = ds.split("train")
    comps = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]
    cfg = TrainConfig(flip_augment=True, input_size=[112, 64])
    with_offsets = TactileDataset(arrays, comps, (112, 64), pose_error=arrays.action)  # offsets := Δu*
    without = TactileDataset(arrays, comps, (112, 64))
    idx = list(range(min(16, len(with_offsets))))
    img, _, du, _, error = training_batch(with_offsets, idx, cfg, torch.Generator().manual_seed(5), "cpu",
                                          torch.contiguous_format)
    img0, _, du0, _, none = training_batch(without, idx, cfg, torch.Generator().manual_seed(5), "cpu",
                                           torch.contiguous_format)
    assert none is None and torch.equal(img, img0) and torch.equal(du, du0)
    assert torch.equal(error, du)  # mirrored exactly as Δu*
    assert not torch.equal(du, with_offsets.action[idx])  # and some were mirrored


def test_the_true_pose_head_trains_the_trunk_and_is_left_out_of_the_deployed_policy(quick_dataset, tmp_path):
    from learn import checkpoint
    from learn.closed_loop.policy import Policy
    from learn.config import TrainConfig
    from learn.model import deployed_policy
    from tests.learn.test_dots import _quick_train

    plain = _quick_train(quick_dataset, tmp_path / "plain", "train.aux_pose=0")
    ck = _quick_train(quick_dataset, tmp_path / "aux", "train.aux_pose=1")
    assert ck["config"]["aux_pose"] == 1.0 and plain["config"]["aux_pose"] == 0.0
    assert any(k.startswith("aux_pose.") for k in ck["model"])
    assert not any(k.startswith("aux_pose.") for k in plain["model"])
    trunk = "trunk.conv1.weight"
    assert not torch.equal(ck["model"][trunk], plain["model"][trunk])  # the same seed, another trunk: it was used
    assert deployed_policy(ck).aux_pose is None
    policy = Policy(checkpoint.load(tmp_path / "aux" / "last.pt"))  # the closed loop's (traced) network
    assert not any("aux_pose" in k for k in policy.model.state_dict())
    with pytest.raises(ValueError, match="train.aux_pose=-1"):
        TrainConfig(aux_pose=-1)
