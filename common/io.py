"""Crash-safe files: every output is written to a temporary file in its folder and renamed into place.

A reader therefore sees either the old file or the whole new one, never a half-written one; a run
killed mid-write leaves at most an orphaned ``.<name>.*.tmp`` that the next run may delete.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def public_mode(directory: bool = False) -> int:
    """The mode an ordinary new file (``0o666``) or folder (``0o777``) gets under the process's umask.

    ``tempfile`` makes its files and folders private (0600 / 0700); outputs renamed from them get this
    mode instead, so they are readable like any other file the user writes.
    """
    mask = os.umask(0)
    os.umask(mask)
    return (0o777 if directory else 0o666) & ~mask


def _written_beside(path: Path, write: Callable[[Path], None], place: Callable[[Path, Path], T]) -> T:
    """Call ``write(tmp)`` on a temporary path beside ``path``, fsync it, then return ``place(tmp, path)``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, public_mode())
        return place(Path(tmp), path)
    finally:
        Path(tmp).unlink(missing_ok=True)  # gone already where ``place`` renamed it


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary path beside ``path``, fsync it, then rename it onto ``path``.

    Args:
        path: the final file.
        write: writes the whole content to the path it is given (e.g. ``lambda p: torch.save(obj, p)``).
    """
    _written_beside(path, write, os.replace)


def create_exclusive_json(path: Path, obj, sort_keys: bool = True) -> bool:
    """Write ``obj`` as JSON to ``path`` only if ``path`` does not exist: ``False`` (nothing written) if it does.

    Written and synced under a temporary name, then hard-linked to ``path`` (which fails where ``path``
    exists): a reader never sees part of the file, and of two processes creating it at once exactly one
    succeeds. On a file system without hard links it is renamed into place where ``path`` is absent (the
    check and the rename are then two steps, as with :func:`atomic_write`).
    """
    def link(tmp: Path, final: Path) -> bool:
        try:
            os.link(tmp, final)
        except FileExistsError:
            return False
        except OSError:  # no hard links here (EPERM, ENOTSUP, ...)
            if final.exists():
                return False
            os.replace(tmp, final)
        return True

    text = json.dumps(obj, indent=1, sort_keys=sort_keys, ensure_ascii=False) + "\n"
    return _written_beside(path, lambda p: p.write_bytes(text.encode("utf-8")), link)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    atomic_write(Path(path), lambda p: p.write_bytes(data))


def atomic_write_json(path: Path, obj, sort_keys: bool = True) -> None:
    """JSON (sorted keys by default: deterministic bytes), atomically."""
    text = json.dumps(obj, indent=1, sort_keys=sort_keys, ensure_ascii=False) + "\n"
    atomic_write_bytes(Path(path), text.encode("utf-8"))


def sha256(path: Path) -> str:
    """Hex digest of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify_checksums(root: Path, sums: dict[str, str], label: str = "") -> list[str]:
    """Problems of the files ``sums`` lists (path relative to ``root`` → sha256): missing or changed.

    Args:
        root: the folder the paths are relative to.
        sums: relative path → expected hex digest.
        label: prefix for every message (e.g. ``"shard 3: group file "``).
    """
    problems = []
    for rel, digest in sorted(sums.items()):
        p = Path(root) / rel
        if not p.is_file():
            problems.append(f"{label}{rel}: missing")
        elif sha256(p) != digest:
            problems.append(f"{label}{rel}: checksum mismatch (corrupted or partially written)")
    return problems


@contextmanager
def flocked(path: Path, wait: Callable[[], None] | None = None) -> Iterator[bool]:
    """Hold an exclusive ``flock`` on ``path`` (a folder, or a lock file made if missing); yields whether it is held.

    Another process's lock is waited for where ``wait`` is given (called first, e.g. to log that this
    one waits), else not: ``False``. The lock goes with this process (a killed holder leaves none).
    """
    path = Path(path)
    fd = os.open(path, os.O_RDONLY) if path.is_dir() else os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            held = True
        except BlockingIOError:
            held = wait is not None
            if held:
                wait()
                fcntl.flock(fd, fcntl.LOCK_EX)
        yield held
    finally:
        os.close(fd)  # releases the lock
