"""What produced an output folder: each resumable stage records its config, and a re-run checks it.

A stage (collection, training, reading, each pipeline stage) writes ``run_config.json`` into its
folder before anything else::

    {"stage": "collect", "hash": "<sha256 of the config below>", "config": {"design.collections": 40, ...}}

``config`` is the resolved config flattened to dotted keys, minus what does not change the result
(paths of the folder itself, progress bars, figures and recordings, worker counts) and plus the
identity of the inputs that paths point at (a dataset's checksum, a checkpoint's sha256). On a
re-run into the same folder:

* same stage and hash → the run *resumes* (finished work is kept);
* anything else → :class:`RunMismatchError` naming each field that differs (recorded → now) and the
  two ways on: ``out_dir=`` another folder, or ``overwrite=true`` (the folder's contents are removed
  and the run starts afresh);
* a folder with outputs but no record (an older version, another tool) is treated the same way.

A field added to a config after a folder was recorded is absent from its record: the run had the
field's default (each new field defaults to the behaviour before it), so a record that differs from
the config only by fields it lacks, each at its schema default now, is this config's run (the record
is kept as it was).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Iterable
from pathlib import Path

from omegaconf import OmegaConf

from common.io import atomic_write_json, create_exclusive_json

STAMP = "run_config.json"
KEEP = {".hydra", STAMP}  # Hydra's own records of the run that writes here
STAMP_WAIT_TRIES, STAMP_WAIT_S = 50, 0.1  # how long check() waits for a record another process is writing
CLAIM_TRIES = 5  # claim(): check, then create, again while other processes' records keep appearing
ALWAYS_EXCLUDED = ("out_dir", "progress", "overwrite")


class RunMismatchError(ValueError):
    """An output folder that holds another config's run."""


def flatten(tree, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` → ``{"a.b": 1}`` (lists kept as values)."""
    if not isinstance(tree, dict):
        return {prefix: tree}
    out = {}
    for k, v in tree.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        out.update(flatten(v, key) if isinstance(v, dict) and v else {key: v})
    return out


class Fingerprint(dict):
    """A run's flattened config (a plain ``dict`` to JSON) that also knows its schema's defaults."""

    def __init__(self, config: dict, defaults: dict):
        super().__init__(config)
        self.defaults = defaults


def fingerprint(cfg, exclude: Iterable[str] = (), extra: dict | None = None) -> Fingerprint:
    """The flattened config of a run: ``cfg`` (a structured config) minus ``exclude`` plus ``extra``.

    ``exclude`` names keys or key prefixes (``"record"`` drops ``record``; ``"llm"`` drops ``llm.*``).
    Its ``defaults`` are the same keys of ``type(cfg)``'s schema at their defaults (module doc).
    """
    drop = tuple(ALWAYS_EXCLUDED) + tuple(exclude)

    def kept(tree: dict) -> dict:
        return {k: v for k, v in flatten(tree).items()
                if not any(k == d or k.startswith(d + ".") or k.endswith("." + d) for d in drop)}

    defaults = kept(OmegaConf.to_container(OmegaConf.structured(type(cfg)), resolve=False, throw_on_missing=False))
    return Fingerprint(kept(OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)) | (extra or {}), defaults)


def _without_new_defaults(recorded: dict, config: dict) -> dict:
    """``config`` less the fields ``recorded`` lacks that are at their schema default (module doc)."""
    defaults = getattr(config, "defaults", {})
    return {k: v for k, v in config.items() if k in recorded or k not in defaults or defaults[k] != v}


def config_hash(config: dict) -> str:
    """sha256 of the config's canonical JSON."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode("utf-8")).hexdigest()


def read_stamp(folder: Path) -> dict | None:
    """The record of the run that wrote ``folder`` (``None`` if there is none or it is unreadable)."""
    try:
        return json.loads((Path(folder) / STAMP).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def differences(recorded: dict, now: dict, limit: int = 8) -> str:
    """``"seed: 0 → 1; n_shards: 4 → 2"`` (at most ``limit`` fields, then a count)."""
    keys = sorted(set(recorded) | set(now))
    diffs = [f"{k}: {recorded.get(k, '(absent)')!r} → {now.get(k, '(absent)')!r}" for k in keys
             if recorded.get(k, "(absent)") != now.get(k, "(absent)")]
    more = f"; and {len(diffs) - limit} more" if len(diffs) > limit else ""
    return "; ".join(diffs[:limit]) + more


def _stamp_in_flight(folder: Path) -> bool:
    """Whether another process is writing the folder's record (its atomic write's temporary file exists)."""
    return any(folder.glob(f".{STAMP}.*.tmp"))


def _contents(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name not in KEEP and not p.name.endswith(".log")] \
        if folder.is_dir() else []


def clear(folder: Path) -> None:
    """Remove a folder's contents (Hydra's records of the current run are kept)."""
    for p in _contents(folder):
        shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
    (folder / STAMP).unlink(missing_ok=True)


def check(folder: Path, stage: str, config: dict) -> bool | None:
    """``True``: ``folder`` holds this config's run; ``None``: it holds nothing yet.

    Raises:
        RunMismatchError: it holds another config's (or stage's, or an unrecorded) run.
    """
    folder = Path(folder)
    for attempt in range(STAMP_WAIT_TRIES):  # a concurrent shard of the same run may be writing its record now
        # whether a record is on its way is seen *before* reading: a writer's temporary file disappears only by
        # its rename into the record, so "none in flight, then no record" cannot miss one renamed in between
        in_flight = _stamp_in_flight(folder)
        rec = read_stamp(folder)
        if rec is not None:
            if rec.get("stage") == stage and rec.get("hash") in (
                    config_hash(config), config_hash(_without_new_defaults(rec.get("config", {}), config))):
                return True
            what = (f"another {stage} config: {differences(rec.get('config', {}), config)}"
                    if rec.get("stage") == stage else f"a {rec.get('stage')!r} run, not {stage!r}")
            raise RunMismatchError(f"out_dir={folder} holds {what}. To keep it, write elsewhere (out_dir=...); "
                                   "to replace it, overwrite=true")
        if not _contents(folder):
            if read_stamp(folder) is not None:  # renamed in since the read above, its temporary file gone with it
                continue
            return None
        if not in_flight and attempt >= 1:
            break  # outputs, and no record on its way: not a run in progress
        time.sleep(STAMP_WAIT_S)
    raise RunMismatchError(f"out_dir={folder} holds outputs with no record of the config that made them "
                           f"({', '.join(sorted(p.name for p in _contents(folder))[:5])}). To keep them, write "
                           "elsewhere (out_dir=...); to replace them, overwrite=true")


def claim(folder: Path, stage: str, config: dict, overwrite: bool = False) -> bool:
    """Make ``folder`` this run's: returns ``True`` when it resumes an earlier run of the same config.

    With ``overwrite`` a folder holding anything else is emptied first. The record is written before
    the stage writes anything, so a killed run is recognised when it is resumed.

    Two processes that find the folder empty at once cannot both make it theirs: the record is created
    whole and only where none exists (:func:`common.io.create_exclusive_json`), so the slower one finds
    the faster one's record and resumes it (same config) or is refused (another config), as if it had
    started later.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    record = {"stage": stage, "hash": config_hash(config), "config": config}
    for _ in range(CLAIM_TRIES):
        try:
            if check(folder, stage, config):
                return True
        except RunMismatchError:
            if not overwrite:
                raise
            clear(folder)
            overwrite = False  # emptied once; a record another process makes from now on is judged as above
        if create_exclusive_json(folder / STAMP, record):
            return False
        if (folder / STAMP).exists() and read_stamp(folder) is None:  # a damaged record (ours are never partial)
            atomic_write_json(folder / STAMP, record)  # with nothing beside it: replaced, as a new run
            return False
    raise RunMismatchError(f"out_dir={folder}: its run record kept changing while it was claimed "
                           f"({CLAIM_TRIES} tries); another process is writing there. Write elsewhere (out_dir=...)")
