"""Building plates and writing their files: the library behind ``braille-plates``.

The twin, the dataset factory and the reader use it too (nothing imports the CLI module).

:func:`corpus_plate` builds a corpus plate with its language's defaults (and keeps the last few in
memory, since a height map takes a moment and readers ask for the same plate line after line);
:func:`run` builds and writes every plate a :class:`plates.config.PlatesAppConfig` asks for.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from tqdm import tqdm

from common.io import atomic_write_json, flocked
from common.stamp import RunMismatchError, config_hash, differences, fingerprint
from plates.config import PlateConfig, PlatesAppConfig
from plates.corpus import corpus, select
from plates.geometry import DEFAULT_PRESET
from plates.heightmap import HeightMap, height_map
from plates.io import heightmap_bytes, load_heightmap, load_plate, plate_to_dict, write_plate_dir
from plates.layout import Margins, Plate, PlateLimits, layout_plate
from plates.translate import DEFAULT_TABLE, TABLES
from plates.window import SensingWindow, check_same_window

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlateRequest:
    """What to build: id, language and the text lines."""

    plate_id: str
    language: str
    lines: list[str]


def read_text_file(path: str) -> list[str]:
    """Plate lines from a UTF-8 file, one per text line (trailing blank lines are ignored).

    Raises:
        FileNotFoundError: if the file is missing.
        ValueError: if it is not UTF-8 or has no text.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"plate.text_file={path!r}: no such file")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"plate.text_file={path!r}: not valid UTF-8 ({exc.reason} at byte {exc.start})") from None
    lines = [ln.rstrip("\r") for ln in text.removeprefix("\ufeff").split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError(f"plate.text_file={path!r}: the file has no text")
    return lines


def requests_from(cfg: PlatesAppConfig) -> list[PlateRequest]:
    """The plates a config asks for: its own lines or text file, else the corpus selection."""
    pc = cfg.plate
    if pc.lines is not None:
        return [PlateRequest(pc.plate_id or "plate", pc.language, list(pc.lines))]
    if pc.text_file is not None:
        return [PlateRequest(pc.plate_id or Path(pc.text_file).stem, pc.language, read_text_file(pc.text_file))]
    return [PlateRequest(e.plate_id, e.language, list(e.lines)) for e in select(cfg.corpus.ids, cfg.corpus.language)]


def build_plate(req: PlateRequest, pc: PlateConfig) -> Plate:
    """Lay out one plate.

    For corpus plates of the other language, ``plate.table`` is ignored and the language's default
    table is used; preset, geometry overrides, margins and size apply to all plates.
    """
    table = pc.table if pc.table is not None and TABLES[pc.table][0] == req.language else DEFAULT_TABLE[req.language]
    preset = pc.preset or DEFAULT_PRESET[req.language]
    m = pc.margins
    return layout_plate(
        req.lines,
        table=table,
        language=req.language,
        geometry=pc.geometry_resolved(req.language),
        preset=preset,
        plate_id=req.plate_id,
        margins=Margins(m.left_mm, m.right_mm, m.top_mm, m.bottom_mm),
        size_mm=tuple(pc.size_mm) if pc.size_mm is not None else None,
        max_cells_per_line=pc.max_cells_per_line,
        wrap=pc.wrap,
        limits=PlateLimits(pc.limits.max_width_mm, pc.limits.max_height_mm, pc.limits.max_dots),
    )


def plate_files(plate: Plate, cfg: PlatesAppConfig) -> dict[str, bytes]:
    """Every output file of a plate, built in memory (nothing is written if any step fails)."""
    from plates.mesh import counter_plate_mesh, plate_mesh  # trimesh and matplotlib only where plates are built:
    from plates.preview import render_preview  # the twin and the reader load built plates (≈ 1.4 s per process)

    mc = cfg.mesh
    body = plate_mesh(plate, mc.tolerance_mm, mc.segments, mc.rings)
    hm = height_map(plate, cfg.heightmap.resolution_mm)
    files = {
        "plate.json": json.dumps(plate_to_dict(plate), ensure_ascii=False, indent=1).encode("utf-8"),
        "plate.stl": body.export(file_type="stl"),
        "heightmap.npz": heightmap_bytes(hm),
    }
    if mc.counter_plate:
        counter = counter_plate_mesh(plate, mc.counter_clearance_mm, mc.tolerance_mm, mc.segments, mc.rings)
        files["counter_plate.stl"] = counter.export(file_type="stl")
    if cfg.preview:
        files["preview.png"] = render_preview(plate, hm)
    return files


def index_entry(plate: Plate, cfg: PlatesAppConfig) -> dict:
    """One plate's line in ``plates.json``."""
    return {
        "language": plate.language,
        "table": plate.table,
        "preset": plate.preset,
        "plate_size_mm": [round(v, 3) for v in plate.size_mm],
        "cells_per_line": [len(line.cells) for line in plate.lines],
        "locations_per_line": [len(cfg.window.centres_mm(line, plate)) for line in plate.lines],
        "window": cfg.window.to_dict(),
    }


def plate_fingerprint(req: PlateRequest, cfg: PlatesAppConfig) -> dict:
    """What one plate's files depend on (:mod:`common.stamp`): its text and its build settings.

    The plate, mesh, height-map and window settings count; the selection of other plates, previews,
    the worker processes and the (unused) seed do not.
    """
    return fingerprint(cfg, exclude=("preview", "corpus", "seed", "jobs", "plate.lines", "plate.text_file",
                                     "plate.plate_id", "plate.language"),
                       extra={"plate_id": req.plate_id, "language": req.language, "lines": list(req.lines)})


def run(cfg: PlatesAppConfig, out_dir: Path) -> dict[str, dict]:
    """Build and write every requested plate; returns the index written to ``plates.json``.

    A plate folder collects plates (one ``braille-plates`` run per plate of one's own is fine). Each
    entry records the config its plate was built with: asking again for a plate with the same config
    keeps it (nothing is rebuilt); with another config the run stops before building anything and
    names the plate and the fields that differ, unless ``overwrite=true`` (that plate is rebuilt).
    The index is rewritten (atomically) after each plate, so a run that is interrupted keeps every
    plate it finished, listed, and a rerun builds only the rest. Two runs into one folder at once take
    turns (:func:`folder_lock`). The plates are built in ``cfg.jobs`` worker processes
    (:func:`common.workers.in_workers`), each plate whole in one; the files do not depend on it, and
    the index lists the plates in the order asked for.

    Raises:
        RunMismatchError: a requested plate exists in ``out_dir`` built with another (or no recorded) config.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with folder_lock(out_dir):
        return _run_locked(cfg, out_dir)


@contextmanager
def folder_lock(out_dir: Path) -> Iterator[None]:
    """Hold ``out_dir``'s lock while a run builds into it (``flock`` on the folder itself: no lock file).

    Another run into the same folder waits for it, then reads the index it left: the second neither
    rebuilds what the first built nor writes an index that lacks the first's plates.
    """
    with ExitStack() as held:
        try:
            held.enter_context(flocked(out_dir, wait=lambda: log.info(
                "out_dir=%s: another braille-plates run is building into it; waiting for it to finish", out_dir)))
        except OSError as exc:  # a file system without flock on folders: one run at a time is then the user's
            log.warning("out_dir=%s: cannot lock it (%s); do not run two braille-plates into it at once", out_dir, exc)
        yield


def _run_locked(cfg: PlatesAppConfig, out_dir: Path) -> dict[str, dict]:
    """:func:`run` with the folder's lock held."""
    index_path = out_dir / "plates.json"
    existing = json.loads(index_path.read_text(encoding="utf-8")) if index_path.is_file() else {}
    reqs = requests_from(cfg)
    stamps = {req.plate_id: plate_fingerprint(req, cfg) for req in reqs}
    keep, clashes = {}, []
    for req in reqs:
        old = existing.get(req.plate_id)
        if old is None:
            continue
        now = stamps[req.plate_id]
        if old.get("config_hash") == config_hash(now) and (out_dir / req.plate_id).is_dir():
            keep[req.plate_id] = old
        elif not cfg.overwrite:
            clashes.append(f"{req.plate_id} ({differences(old['config'], now)})" if "config" in old
                           else f"{req.plate_id} (built with no recorded config)")
    if clashes:
        raise RunMismatchError(f"out_dir={out_dir} holds plates built with another config: {'; '.join(clashes)}. "
                               "To keep them, write elsewhere (out_dir=...); to rebuild them, overwrite=true")
    todo = [r for r in reqs if r.plate_id not in keep]
    built: dict[str, dict] = {}
    bar = tqdm(total=len(todo), desc="plates", unit="plate", disable=not cfg.progress or len(todo) < 2)

    def finished(k: int, got: tuple[dict, int, float]) -> None:
        entry, dots, seconds = got
        pid = todo[k].plate_id
        # the time goes to the log, not the index: equal plates give an equal plates.json (a reading records its sha256)
        log.info("plate %s: %d dots, built in %.1f s", pid, dots, seconds)
        built[pid] = entry | {"config_hash": config_hash(stamps[pid]), "config": stamps[pid]}
        bar.update(1)
        bar.set_postfix(plate=pid, dots=dots)
        # the index after every plate: an interrupted run keeps (and a rerun skips) the plates it finished
        atomic_write_json(index_path, existing | _in_order(keep, built, todo), sort_keys=False)

    calls = [(req, cfg, out_dir) for req in todo]
    n = max(1, min(cfg.jobs, len(todo)))
    try:
        if n == 1:
            for k, args in enumerate(calls):
                finished(k, _build_and_write(*args))
        else:
            from common.workers import in_workers

            in_workers(n, _build_and_write, calls, on_result=finished)
    finally:
        bar.close()
    index = _in_order(keep, built, todo)
    if not todo:
        atomic_write_json(index_path, existing | index, sort_keys=False)
    return index


def _build_and_write(req: PlateRequest, cfg: PlatesAppConfig, out_dir: Path) -> tuple[dict, int, float]:
    """Build one plate and write its folder; returns its index entry (without the config), dots and seconds."""
    t0 = time.perf_counter()
    plate = build_plate(req, cfg.plate)
    write_plate_dir(out_dir, plate.plate_id, plate_files(plate, cfg))
    return index_entry(plate, cfg), len(plate.dot_centres()), time.perf_counter() - t0


def _in_order(keep: dict[str, dict], built: dict[str, dict], todo: list[PlateRequest]) -> dict[str, dict]:
    """The kept plates' entries, then the built ones in the order asked for (as one process builds them)."""
    return dict(keep) | {r.plate_id: built[r.plate_id] for r in todo if r.plate_id in built}


def plates_finished(out_dir: str | Path, plate_ids: list[str]) -> bool:
    """Whether ``out_dir``'s ``plates.json`` lists every one of ``plate_ids`` and holds its folder.

    A run that was interrupted lists the plates it finished only (:func:`run`), so this is how a caller
    (the pipeline's plates stage) tells a finished folder from one to resume.
    """
    index_path = Path(out_dir) / "plates.json"
    if not index_path.is_file():
        return False
    index = json.loads(index_path.read_text(encoding="utf-8"))
    return all(pid in index and (Path(out_dir) / pid).is_dir() for pid in plate_ids)


@lru_cache(maxsize=2)
def corpus_plate(plate_id: str) -> tuple[Plate, HeightMap]:
    """A corpus plate built with its language's default table and preset, and its height map.

    Raises:
        ValueError: for an id that is not in the corpus.
    """
    entry = corpus().get(plate_id)
    if entry is None:
        raise ValueError(f"plate_id={plate_id!r}: not a corpus plate; allowed: {list(corpus())}")
    plate = build_plate(PlateRequest(entry.plate_id, entry.language, list(entry.lines)),
                        PlateConfig(language=entry.language))
    return plate, height_map(plate)


def load_or_build_plate(plate_id: str, plate_dir: str | None, window: SensingWindow) -> tuple[Plate, HeightMap]:
    """A plate and its height map: from a ``braille-plates`` folder, else the corpus plate built in memory.

    Args:
        plate_id: the plate (a sub-folder of ``plate_dir``, or a corpus id).
        plate_dir: a ``braille-plates`` output folder (holding ``<plate_id>/``) or one plate's folder;
            ``None``: build the corpus plate.
        window: the sensing window of the run; a ``plates.json`` that recorded another is refused.

    Raises:
        ValueError: an unknown corpus id, or a window mismatch (both values named).
        FileNotFoundError: a plate folder without ``plate.json``.
    """
    if plate_dir is None:
        return corpus_plate(plate_id)
    d = check_plate_dir(plate_id, plate_dir, window)
    return load_plate(d), load_heightmap(d / "heightmap.npz")


def load_or_build_layout(plate_id: str, plate_dir: str | None, window: SensingWindow) -> Plate:
    """The plate of :func:`load_or_build_plate` without its height map (checks and schedules need no more).

    Reading a built plate's ``heightmap.npz`` costs ≈ 0.1 s; its ``plate.json`` a millisecond. The same
    checks and errors as :func:`load_or_build_plate`.
    """
    if plate_dir is None:
        return corpus_plate(plate_id)[0]
    return load_plate(check_plate_dir(plate_id, plate_dir, window))


def check_plate_dir(plate_id: str, plate_dir: str, window: SensingWindow) -> Path:
    """The checked folder of ``plate_id`` under ``plate_dir`` (or ``plate_dir`` itself).

    Raises:
        FileNotFoundError: no ``plate.json`` / ``heightmap.npz`` there (the message names the folder).
        ValueError: its ``plates.json`` recorded another sensing window.
    """
    root = Path(plate_dir)
    d = root / plate_id if (root / plate_id).is_dir() else root
    for name in ("plate.json", "heightmap.npz"):
        if not (d / name).is_file():
            raise FileNotFoundError(f"plate_id={plate_id!r}, plate_dir={str(plate_dir)!r}: no {d / name} "
                                    "(build it with braille-plates out_dir=<plate_dir>)")
    for index_path in (d.parent / "plates.json", d / "plates.json"):
        if index_path.is_file():
            entry = json.loads(index_path.read_text(encoding="utf-8")).get(plate_id)
            if entry is not None:
                check_same_window(entry.get("window"), window, str(index_path))
            break
    return d
