import json
import os
import stat

from common.io import atomic_write_json, create_exclusive_json, public_mode, verify_checksums


def test_atomic_files_get_the_ordinary_mode_under_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_json(tmp_path / "a.json", {"x": 1})
        assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o644  # not tempfile's private 0600
        assert public_mode(directory=True) == 0o755
        os.umask(0o077)
        atomic_write_json(tmp_path / "b.json", {"x": 1})
        assert stat.S_IMODE((tmp_path / "b.json").stat().st_mode) == 0o600  # a private umask is respected
    finally:
        os.umask(old)
    assert not list(tmp_path.glob(".*.tmp"))


def test_dataset_files_and_folders_are_readable(synthetic_dataset):
    mode = stat.S_IMODE((synthetic_dataset / "meta" / "info.json").stat().st_mode)
    assert mode == public_mode() and stat.S_IMODE(synthetic_dataset.stat().st_mode) == public_mode(directory=True)


def test_verify_checksums_names_missing_and_changed_files(tmp_path):
    (tmp_path / "a").write_bytes(b"1")
    from common.io import sha256

    sums = {"a": sha256(tmp_path / "a"), "b": "00"}
    assert verify_checksums(tmp_path, sums, label="x: ") == ["x: b: missing"]
    (tmp_path / "a").write_bytes(b"2")
    assert verify_checksums(tmp_path, {"a": sums["a"]}) == ["a: checksum mismatch (corrupted or partially written)"]


def test_an_exclusive_file_is_created_once_and_whole(tmp_path):
    old = os.umask(0o022)
    try:
        assert create_exclusive_json(tmp_path / "r.json", {"who": "first"}) is True
        assert stat.S_IMODE((tmp_path / "r.json").stat().st_mode) == 0o644
    finally:
        os.umask(old)
    assert create_exclusive_json(tmp_path / "r.json", {"who": "second"}) is False  # there already: left as it was
    assert json.loads((tmp_path / "r.json").read_text()) == {"who": "first"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # no temporary file left either way


def test_without_hard_links_an_exclusive_file_is_still_created_once(tmp_path, monkeypatch):
    def no_links(src, dst, **kw):
        raise PermissionError(1, "Operation not permitted")  # what a file system without hard links says

    monkeypatch.setattr(os, "link", no_links)
    assert create_exclusive_json(tmp_path / "r.json", {"who": "first"}) is True
    assert create_exclusive_json(tmp_path / "r.json", {"who": "second"}) is False
    assert json.loads((tmp_path / "r.json").read_text()) == {"who": "first"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
