"""Run records: a shard that starts while another writes the shared record waits for it."""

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
