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
