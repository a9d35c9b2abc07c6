"""A resumed collection is the collection its config says (issue 17: items 1, 5, 6)."""

import json
import shutil

import pytest

from common.stamp import STAMP, RunMismatchError
from expert.cli import run
from expert.factory import collect_shard, shard_lock, validate
from tests.expert.conftest import collect_config


def checksums(root):
    return json.loads((root / "dataset" / "meta" / "checksums.json").read_text())


def test_a_re_run_with_another_config_stops_and_names_what_differs(quick_dataset, tmp_path):
    root, _ = quick_dataset
    copy = tmp_path / "c"
    shutil.copytree(root, copy)
    before = checksums(copy)
    with pytest.raises(RunMismatchError, match=r"seed: 0 → 1.*overwrite=true"):
        run(collect_config(f"out_dir={copy}", "seed=1"))
    with pytest.raises(RunMismatchError, match="n_shards: 2 → 3"):
        run(collect_config(f"out_dir={copy}", "n_shards=3"))
    with pytest.raises(RunMismatchError, match="seed"):
        run(collect_config(f"out_dir={copy}", "seed=1", "merge=true"))
    assert checksums(copy) == before  # nothing was touched
    assert run(collect_config(f"out_dir={copy}", "record=true")) == 0  # same config: resumes (views do not count)
    assert checksums(copy) == before
    assert run(collect_config(f"out_dir={copy}", "seed=1", "overwrite=true")) == 0
    prov = json.loads((copy / "dataset" / "meta" / "provenance.json").read_text())
    assert prov["seed"] == 1 and checksums(copy) != before
    assert json.loads((copy / STAMP).read_text())["config"]["seed"] == 1
    assert not list((copy / "shards").glob("*/recording-*.rrd"))  # the seed-0 run's files went with it


def test_outputs_without_a_record_are_not_resumed_silently(tmp_path):
    (tmp_path / "old" / "shards").mkdir(parents=True)
    with pytest.raises(RunMismatchError, match="no record of the config.*shards"):
        run(collect_config(f"out_dir={tmp_path / 'old'}"))


def test_a_second_process_on_the_same_shard_is_refused(tmp_path):
    cfg = collect_config(f"out_dir={tmp_path}")
    with shard_lock(tmp_path, 0), pytest.raises(RuntimeError, match="being collected by another process"):
        collect_shard(cfg, tmp_path, 0)
    assert not (tmp_path / "shards" / "shard-000" / "groups").exists()


def test_validate_counts_the_shards_the_collection_has_and_merge_removes_orphans(quick_dataset, tmp_path):
    root, _ = quick_dataset
    copy = tmp_path / "c"
    shutil.copytree(root, copy)
    assert validate(copy / "shards" / "..") == []  # 2 shards by their manifests; the config's default is 4
    shutil.rmtree(copy / "dataset")
    assert run(collect_config(f"out_dir={copy}", "n_shards=4", "validate=" + str(copy))) == 0
    orphan = copy / ".dataset.killed.tmp"
    (orphan / "data").mkdir(parents=True)
    (orphan / "data" / "big.parquet").write_bytes(b"x" * 1000)
    assert run(collect_config(f"out_dir={copy}", "merge=true")) == 0
    assert not orphan.exists() and checksums(copy) == checksums(root)


def test_recordings_are_named_complete_only_when_finished(tmp_path):
    from twin.recording import TwinRecorder, partial_path

    rec = TwinRecorder(tmp_path / "press.rrd", recording_id="t")
    assert partial_path(tmp_path / "press.rrd").is_file() and not (tmp_path / "press.rrd").exists()
    rec.close()
    assert (tmp_path / "press.rrd").is_file() and not partial_path(tmp_path / "press.rrd").exists()


def test_a_press_at_a_location_that_does_not_exist_writes_nothing(tmp_path):
    from twin.config import PressAppConfig
    from twin.press_sweep import press_sweep

    for bad, match in (({"line": 9}, "line=9"), ({"location": 99}, "location=99")):
        with pytest.raises(ValueError, match=match):
            press_sweep(PressAppConfig(**bad), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_an_image_that_does_not_decode_is_named_by_validate_and_by_the_loader(synthetic_dataset, tmp_path):
    import pyarrow as pa

    from common.io import sha256
    from expert.dataset import DATA_FILE, BrailleDataset, DatasetError, read_table, table_bytes, validate_dataset

    ds = tmp_path / "ds"
    shutil.copytree(synthetic_dataset, ds)
    t = read_table(ds / DATA_FILE)
    rows = t.to_pylist()
    victim = next(i for i, r in enumerate(rows) if r["split"] == "train" and r["frame_index"] == 1)
    rows[victim]["observation.image"] = {"bytes": b"\x89PNG not really", "path": None}
    (ds / DATA_FILE).write_bytes(table_bytes(pa.Table.from_pylist(rows, schema=t.schema)))
    sums = json.loads((ds / "meta" / "checksums.json").read_text())
    sums[DATA_FILE] = sha256(ds / DATA_FILE)  # the bytes are "valid": only decoding can tell
    (ds / "meta" / "checksums.json").write_text(json.dumps(sums))
    where = rf"{DATA_FILE} row {victim} \(episode {rows[victim]['episode_index']}, frame 1\)"
    assert any(__import__("re").search(where + ".*does not decode", p) for p in validate_dataset(ds))
    with pytest.raises(DatasetError, match=where):
        BrailleDataset(ds).split("train")


def test_a_merge_lock_left_by_a_killed_merger_does_not_stop_the_merge(quick_dataset, tmp_path):
    """The last shard merges even where a merger was killed (its lock file left); it waits for a live one."""
    import fcntl
    import os

    from expert.factory import try_merge_when_complete

    root, _ = quick_dataset
    copy = tmp_path / "c"
    shutil.copytree(root, copy)
    shutil.rmtree(copy / "dataset")
    (copy / ".merge.lock").write_text("")  # what a merger killed mid-merge leaves behind
    cfg = collect_config(f"out_dir={copy}")
    assert try_merge_when_complete(cfg, copy) == copy / "dataset"
    assert checksums(copy) == checksums(root)
    fd = os.open(copy / ".merge.lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another shard's process, merging now
    try:
        assert try_merge_when_complete(cfg, copy) is None  # left to it
    finally:
        os.close(fd)
