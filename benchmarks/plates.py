"""Seconds to translate, lay out, mesh and height-map a 4-line plate of each language (JSON).

    .venv/bin/python -m benchmarks.plates [--repeats 3]     # or: python benchmarks/plates.py
    .venv/bin/python -m benchmarks.plates --corpus-jobs 1,2 # also: all 20 corpus plates, braille-plates' run

Plates are the corpus plates en01 and zh01; each stage is timed separately and the median over
``--repeats`` runs is reported. The translation cache is cleared before every run, so the
translation time includes liblouis's per-character checks. ``--corpus-jobs`` builds and writes the
whole corpus (what the main job's plates stage does, :func:`plates.builder.run`) with each ``jobs``
value in turn, into temporary folders, and checks that the files are the same.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# `plates` package: drop that folder before importing the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from benchmarks.host import host  # noqa: E402
from plates.corpus import corpus  # noqa: E402
from plates.geometry import DEFAULT_PRESET, resolve_geometry  # noqa: E402
from plates.heightmap import height_map  # noqa: E402
from plates.layout import layout_plate  # noqa: E402
from plates.mesh import plate_mesh  # noqa: E402
from plates.translate import DEFAULT_TABLE, _char_ok, translate  # noqa: E402


def bench(plate_id: str, repeats: int) -> dict:
    entry = corpus()[plate_id]
    lang = entry.language
    table, preset = DEFAULT_TABLE[lang], DEFAULT_PRESET[lang]
    geometry = resolve_geometry(preset)
    times: dict[str, list[float]] = {"translate_s": [], "layout_s": [], "mesh_s": [], "heightmap_s": []}
    for _ in range(repeats):
        _char_ok.cache_clear()
        t0 = time.perf_counter()
        for line in entry.lines:
            translate(line, table)
        t1 = time.perf_counter()
        plate = layout_plate(list(entry.lines), table=table, language=lang, geometry=geometry, preset=preset,
                             plate_id=plate_id)  # translation cached now: layout cost only
        t2 = time.perf_counter()
        mesh = plate_mesh(plate)
        t3 = time.perf_counter()
        hm = height_map(plate)
        t4 = time.perf_counter()
        for key, value in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            times[key].append(value)
    out = {k: round(statistics.median(v), 4) for k, v in times.items()}
    out |= {
        "plate_id": plate_id, "table": table, "preset": preset, "lines": len(plate.lines),
        "cells": sum(len(line.cells) for line in plate.lines), "dots": len(plate.dot_centres()),
        "mesh_faces": len(mesh.faces), "heightmap_px": list(hm.shape),
        "total_s": round(sum(statistics.median(v) for v in times.values()), 4),
    }
    return out


def bench_corpus(jobs: list[int]) -> dict:
    """Wall time of building every corpus plate with each ``jobs`` (side by side), and whether the files agree."""
    import tempfile

    from plates.builder import run
    from plates.config import PlatesAppConfig

    out, digests = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for n in jobs:
            root = Path(tmp) / f"jobs{n}"
            t0 = time.perf_counter()
            index = run(PlatesAppConfig(progress=False, jobs=n), root)
            out[f"jobs={n}"] = {"wall_s": round(time.perf_counter() - t0, 2), "plates": len(index)}
            digests.append({str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*"))
                            if f.is_file() and f.name != "plates.json"})
    out["same_files"] = all(d == digests[0] for d in digests)
    if len(jobs) > 1:
        out["speedup"] = round(out[f"jobs={jobs[0]}"]["wall_s"] / out[f"jobs={jobs[-1]}"]["wall_s"], 2)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--corpus-jobs", default=None, help="comma-separated jobs= values: build the whole corpus")
    args = parser.parse_args()
    result = {
        "benchmark": "plates",
        "host": host(),
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "repeats": args.repeats,
        "en": bench("en01", args.repeats),
        "zh": bench("zh01", args.repeats),
    }
    if args.corpus_jobs:
        result["corpus"] = bench_corpus([int(v) for v in args.corpus_jobs.split(",")])
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
