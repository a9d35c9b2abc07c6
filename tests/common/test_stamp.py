"""Run records: a shard that starts while another writes the shared record waits for it."""

import json
import threading
import time

import pytest

from common.io import atomic_write_json
from common.stamp import STAMP, RunMismatchError, check, claim, config_hash


def test_a_record_being_written_by_another_shard_is_waited_for(tmp_path):
    config = {"seed": 0, "shard_count": 2}
    in_flight = tmp_path / f".{STAMP}.x1y2z3.tmp"  # what atomic_write_json leaves until its rename
    in_flight.write_text("{")

    def other_shard():
        time.sleep(0.3)
        atomic_write_json(tmp_path / STAMP, {"stage": "collect", "hash": config_hash(config), "config": config})
        in_flight.unlink()

    t = threading.Thread(target=other_shard)
    t.start()
    try:
        assert claim(tmp_path, "collect", config) is True  # the same run: resumed, not refused
    finally:
        t.join()


def test_a_record_renamed_in_between_reading_and_looking_is_found(tmp_path, monkeypatch):
    """The other shard's rename lands after this one read "no record" and before it looks at the folder."""
    import common.stamp as stamp

    config = {"seed": 0, "shard_count": 2}
    in_flight = tmp_path / f".{STAMP}.x1y2z3.tmp"
    in_flight.write_text("{")
    real_read, reads = stamp.read_stamp, []

    def read_then_the_rename_lands(folder):
        rec = real_read(folder)
        if not reads:
            atomic_write_json(tmp_path / STAMP, {"stage": "collect", "hash": config_hash(config), "config": config})
            in_flight.unlink()
        reads.append(rec)
        return rec

    monkeypatch.setattr(stamp, "read_stamp", read_then_the_rename_lands)
    assert claim(tmp_path, "collect", config) is True  # resumed: not taken for an empty folder
    assert reads[0] is None and reads[1] == {"stage": "collect", "hash": config_hash(config), "config": config}


def test_two_runs_claiming_one_empty_folder_at_once_cannot_both_have_it(tmp_path, monkeypatch):
    """Both find it empty; the other's record lands first: this one is refused and the record is the other's."""
    import common.stamp as stamp

    real_check, calls = stamp.check, []
    theirs = {"stage": "collect", "hash": config_hash({"seed": 1}), "config": {"seed": 1}}

    def empty_then_theirs(folder, stage, config):
        calls.append(1)
        found = real_check(folder, stage, config)
        if len(calls) == 1:
            assert found is None
            atomic_write_json(tmp_path / STAMP, theirs)  # the other run's claim, between our look and our write
        return found

    monkeypatch.setattr(stamp, "check", empty_then_theirs)
    with pytest.raises(RunMismatchError, match="another collect config: seed: 1 → 0"):
        claim(tmp_path, "collect", {"seed": 0})
    assert json.loads((tmp_path / STAMP).read_text()) == theirs and len(calls) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == [STAMP]
    (tmp_path / STAMP).unlink()  # the same config's run in the other process: this one resumes it
    calls.clear()
    theirs = {"stage": "collect", "hash": config_hash({"seed": 0}), "config": {"seed": 0}}
    assert claim(tmp_path, "collect", {"seed": 0}) is True and len(calls) == 2


def test_a_damaged_record_alone_is_replaced_by_a_new_run(tmp_path):
    (tmp_path / STAMP).write_text('{"stage": "coll')  # not one of ours (they are never partial): damaged
    assert claim(tmp_path, "collect", {"seed": 0}) is False
    assert json.loads((tmp_path / STAMP).read_text())["config"] == {"seed": 0}


def test_outputs_without_a_record_are_refused(tmp_path):
    (tmp_path / "frames.parquet").write_bytes(b"x")
    t0 = time.perf_counter()
    with pytest.raises(RunMismatchError, match="no record of the config.*frames.parquet"):
        check(tmp_path, "collect", {"seed": 0})
    assert time.perf_counter() - t0 < 1.0  # nothing in flight: no waiting
    with pytest.raises(RunMismatchError, match="another collect config: seed"):
        atomic_write_json(tmp_path / STAMP, {"stage": "collect", "hash": "h", "config": {"seed": 1}})
        check(tmp_path, "collect", {"seed": 0})


def test_a_record_made_before_a_field_existed_matches_while_the_field_is_at_its_default(tmp_path):
    """A field added since the record (absent from it) ran at its schema default; set otherwise, it differs."""
    from dataclasses import dataclass, field

    from common.stamp import fingerprint

    @dataclass
    class Inner:
        rate: float = 0.1
        added: int | None = None  # the field the record predates

    @dataclass
    class Run:
        seed: int = 0
        inner: Inner = field(default_factory=Inner)
        out_dir: str = "x"

    now = fingerprint(Run(seed=3), extra={"data_id": "abc"})
    assert now == {"seed": 3, "inner.rate": 0.1, "inner.added": None, "data_id": "abc"}
    assert now.defaults == {"seed": 0, "inner.rate": 0.1, "inner.added": None}
    old = {k: v for k, v in now.items() if k != "inner.added"}
    atomic_write_json(tmp_path / STAMP, {"stage": "train", "hash": config_hash(old), "config": old})
    assert check(tmp_path, "train", now) is True
    assert claim(tmp_path, "train", now) is True and "inner.added" not in json.loads((tmp_path / STAMP).read_text())[
        "config"]  # the record kept as it was
    with pytest.raises(RunMismatchError, match=r"inner.added: '\(absent\)' → 5"):
        check(tmp_path, "train", fingerprint(Run(seed=3, inner=Inner(added=5)), extra={"data_id": "abc"}))
    with pytest.raises(RunMismatchError, match=r"seed: 3 → 4"):  # a field the record has still counts
        check(tmp_path, "train", fingerprint(Run(seed=4), extra={"data_id": "abc"}))
    with pytest.raises(RunMismatchError, match="inner.added"):  # without the schema's defaults: as before
        check(tmp_path, "train", dict(now))
