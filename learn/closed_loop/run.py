"""A reading run: every strategy over every plate and line → retained sets, Table II, figures, recordings.

Per plate one twin (one PyBullet client) with the plate placed once (its placement error seeded from
``(seed, plate)``); every strategy and line of that plate reads in it, all lines in lockstep
(:func:`learn.closed_loop.loop.read_lines`: one batched policy call per round). Each line's robot noise
and press disturbances are seeded from ``(seed, plate, line)`` only, so every strategy meets the same
placements and disturbances, and the result depends neither on the batching nor on ``jobs``: the plates
are shared out over ``jobs`` worker processes (:func:`common.workers.in_workers`), each reading its
plates and writing their retained sets and figures; the parent gathers the lines in plate order and
writes the recordings and Table II.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import subprocess
import sys
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common.io import atomic_write_bytes, sha256
from common.stamp import claim, fingerprint
from common.workers import in_workers
from learn import checkpoint
from learn.closed_loop.config import ReadAppConfig
from learn.closed_loop.loop import LineJob, Presses, read_lines
from learn.closed_loop.reconstruction import LineResult, LineScore, reconstruct_line
from learn.closed_loop.recording import log_line
from learn.closed_loop.report import bar_chart, import_pyplot, line_figure, strategy_metrics, table2_markdown
from learn.closed_loop.retained import save_retained
from learn.closed_loop.strategies import make_strategy, strategy_class
from plates.builder import load_or_build_layout, load_or_build_plate
from plates.corpus import corpus
from reconstruct.channel import CellErrorModel, confusion_counts, fit
from reconstruct.decode import LLMDecoder, NoisyChannelDecoder
from reconstruct.lexicon import lexicon
from twin.contact import nominal_trajectory
from twin.factory import make_twin
from twin.perturbation import plate_centre_mm, sample_placement_error

log = logging.getLogger(__name__)
PARTS = ".parts"  # the workers' recordings, merged when the run ends


def plate_seed_index(plate_id: str) -> int:
    """The plate's part of the seeds: its corpus index, or a stable hash for a plate of one's own."""
    ids = list(corpus())
    return ids.index(plate_id) if plate_id in ids else len(ids) + zlib.crc32(plate_id.encode("utf-8"))


def _check_inputs(cfg: ReadAppConfig, plates: list[str] | None = None) -> set[str]:
    """Every plate is there (built with this window) and has the lines asked for; before anything is read.

    Returns the liblouis tables of the plates.
    """
    tables = set()
    for pid in cfg.plates if plates is None else plates:
        plate = load_or_build_layout(pid, cfg.plate_dir, cfg.twin.window)  # its folder checked too
        missing = [j for j in cfg.lines if not 0 <= j < len(plate.lines)]
        if missing:
            raise ValueError(f"lines={list(cfg.lines)}: plate {pid} has lines 0..{len(plate.lines) - 1}, not {missing}")
        tables.add(plate.table)
    return tables


def _line_index(cfg: ReadAppConfig, plate_id: str, line: int) -> int:
    """1-based position of a line in the run (plates in order, then lines): its recording time."""
    return list(cfg.plates).index(plate_id) * len(cfg.lines) + list(cfg.lines).index(line) + 1


def read_plates(cfg: ReadAppConfig, plate_ids: list[str], out: Path, threads: int | None = None,
                worker: int = 0, cell_errors: dict | None = None) -> tuple[dict[tuple[str, str, int], LineScore], dict]:
    """Read ``plate_ids`` with every strategy, in lockstep; writes their retained sets, figures, recordings.

    The recordings go to ``<out>/.parts/read_<strategy>.w<worker>.rrd`` (:func:`run_reading` merges
    them). Returns each line's Table II record keyed by ``(strategy, plate, line)``, and the presses
    asked for, pressed and judged (``{"asked": n, "pressed": m, "judged": j}``: strategies share equal
    presses and their verdicts, :class:`learn.closed_loop.loop.Presses`). ``threads`` caps torch's and
    OpenCV's threads and the fusion's tile pool (a worker process's share of the cores when several
    share them; the results do not depend on it). ``cell_errors`` (a
    :class:`reconstruct.channel.CellErrorModel` as JSON), if given, decodes every line with the
    noisy-channel decoder besides the back-translation.
    """
    if threads is not None:
        import cv2
        import torch

        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        cfg = dataclasses.replace(cfg, fusion=dataclasses.replace(cfg.fusion, threads=min(cfg.fusion.threads, threads)))
    decoder = None
    if cell_errors is not None:
        decoder = NoisyChannelDecoder(CellErrorModel.from_json(cell_errors), cfg.decode.noisy_channel,
                                      cfg.decode.lexicon)
    policy = None
    if any(strategy_class(s).needs_policy for s in cfg.strategies):
        from learn.closed_loop.policy import Policy  # torchvision (≈ 2.5 s to import) only where the policy runs

        policy = Policy(checkpoint.load(cfg.policy), batch_size=cfg.read.batch_size)
    readers = {s: make_strategy(s, policy) for s in cfg.strategies}
    decoded: dict = {}  # the decoders' results by (cells read, table): see reconstruct_line
    tc = cfg.twin
    recs = {}
    if cfg.record:
        import rerun as rr

        (out / PARTS).mkdir(parents=True, exist_ok=True)
        for name in readers:
            recs[name] = rr.RecordingStream("braille-twin", recording_id=f"read-{name}-{cfg.seed}")
            recs[name].save(out / PARTS / f"read_{name}.w{worker}.rrd")
    worlds, jobs = [], []
    scores: dict[tuple[str, str, int], LineScore] = {}
    per_plate: dict[tuple[str, str], list[LineResult]] = {}
    bar = tqdm(total=len(plate_ids) * len(cfg.lines) * len(readers), unit="line", disable=not cfg.progress,
               desc="read" if worker == 0 else f"read (worker {worker})", position=worker)

    def done(job: LineJob) -> None:
        name, pid = job.strategy.name, job.plate.plate_id
        lr = reconstruct_line(job.world, job.plate, job.reading, cfg, decoder, decoded)
        scores[name, pid, job.line] = lr.score()
        save_retained(out / "retained" / name / f"{pid}_l{job.line}.npz", job.reading)
        if name in recs:
            log_line(recs[name], lr, _line_index(cfg, pid, job.line))
        if cfg.figures:
            per_plate.setdefault((name, pid), []).append(lr)
            if len(per_plate[name, pid]) == len(cfg.lines):  # the plate's figure, then let its lines go
                fig_dir = out / "figures" / name
                fig_dir.mkdir(parents=True, exist_ok=True)
                lines = sorted(per_plate.pop((name, pid)), key=lambda r: list(cfg.lines).index(r.line))
                line_figure(lines, fig_dir / f"{pid}.png", f"{pid} · {name}")
        job.reading = None  # the images are on disk; keep the memory bounded
        bar.update(1)

    try:
        for pid in plate_ids:
            idx = plate_seed_index(pid)
            plate, hm = load_or_build_plate(pid, cfg.plate_dir, tc.window)
            world = make_twin(tc, cfg.perturbation, noise_seed=cfg.seed)
            worlds.append(world)
            T_err = sample_placement_error(cfg.perturbation, np.random.default_rng([cfg.seed, idx, 7]),
                                           plate_centre_mm(plate))
            world.place_plate(plate, hm, T_err)  # one placement per plate, the same for every strategy
            for reader in readers.values():
                for j in cfg.lines:
                    jobs.append(LineJob(world, plate, j, reader,
                                        robot_seed=(cfg.seed, idx, j, 11),  # the robot's noise, press by press
                                        disturbance_rng=np.random.default_rng([cfg.seed, idx, j, 13])))
        presses = read_lines(jobs, cfg.read, on_done=done).values()
        counts = {k: sum(getattr(p, k) for p in presses) for k in Presses.COUNTERS}
        log.info("worker %d: %d presses asked for, %d pressed, %d judgments", worker, counts["asked"],
                 counts["pressed"], counts["judged"])
    finally:
        bar.close()
        for w in worlds:
            w.close()
        for rec in recs.values():
            rec.flush()
            rec.disconnect()
    return scores, counts


def _merge_recordings(out: Path, strategies: list[str]) -> Callable[[], None]:
    """Start merging the workers' parts of each strategy's recording into ``read_<strategy>.rrd``.

    ``rerun rrd merge`` runs in a process per strategy, in parallel, while the caller goes on (Table II,
    its chart); the returned function waits for them and puts each file in place (or raises).
    """
    procs = {}
    for strategy in strategies:
        parts = sorted((out / PARTS).glob(f"read_{strategy}.w*.rrd"))
        if len(parts) == 1:
            os.replace(parts[0], out / f"read_{strategy}.rrd")
            continue
        tmp = out / PARTS / f"read_{strategy}.merged.rrd"
        procs[strategy] = (tmp, parts, subprocess.Popen(
            [sys.executable, "-m", "rerun_cli", "rrd", "merge", *map(str, parts), "-o", str(tmp)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))

    def wait() -> None:
        failed = []
        for strategy, (tmp, parts, proc) in procs.items():
            _, err = proc.communicate()
            if proc.returncode != 0 or not tmp.is_file():
                failed.append(f"rerun rrd merge of {[p.name for p in parts]} failed: {err[-1000:]}")
            else:
                os.replace(tmp, out / f"read_{strategy}.rrd")
        if failed:
            raise RuntimeError("; ".join(failed))

    return wait


def read_fingerprint(cfg: ReadAppConfig) -> dict:
    """What a reading's outputs depend on (:mod:`common.stamp`): the config, the policy's and plates' bytes."""
    extra = {}
    if any(strategy_class(s).needs_policy for s in cfg.strategies):
        extra["policy_sha256"] = sha256(Path(cfg.policy))
    if cfg.plate_dir is not None:
        extra["plates_sha256"] = sha256(Path(cfg.plate_dir) / "plates.json")
    if cfg.decode.error_model is not None:
        extra["cell_errors_sha256"] = sha256(Path(cfg.decode.error_model))
    return fingerprint(cfg, exclude=("policy", "plate_dir", "figures", "record", "jobs", "llm", "decode.error_model",
                                     "decode.lexicon.cache_dir"), extra=extra)


def balanced_shares(cost: dict[str, float], n: int) -> list[list[str]]:
    """The keys of ``cost`` in ``n`` shares of about equal total cost: longest first, each to the least loaded.

    Each share keeps the keys in ``cost``'s order; equal costs are taken in that order too.
    """
    load = [0.0] * n
    owner = {}
    for key in sorted(cost, key=lambda k: -cost[k]):  # a stable sort
        i = min(range(n), key=lambda j: load[j])
        owner[key] = i
        load[i] += cost[key]
    return [[key for key in cost if owner[key] == i] for i in range(n)]


def plate_shares(cfg: ReadAppConfig, n: int) -> list[list[str]]:
    """``cfg.plates`` in ``n`` shares of about equal work (:func:`balanced_shares`).

    A plate's work is its number of locations over ``cfg.lines`` (every strategy presses each at
    least once). The result of a reading does not depend on the shares, only its wall time.
    """
    cost = {}
    for pid in cfg.plates:
        plate = load_or_build_layout(pid, cfg.plate_dir, cfg.twin.window)
        cost[pid] = sum(len(nominal_trajectory(plate, j, cfg.twin.window)) for j in cfg.lines)
    return balanced_shares(cost, n)


def _read_all(cfg: ReadAppConfig, out: Path, cell_errors: dict | None = None) -> tuple[dict, dict]:
    """:func:`read_plates` over ``cfg.plates``, shared out over ``cfg.jobs`` worker processes (:func:`plate_shares`).

    Returns the lines' records and the presses asked for, pressed and judged.
    """
    n = max(1, min(cfg.jobs, len(cfg.plates)))
    if n == 1:
        parts = [read_plates(cfg, list(cfg.plates), out, cell_errors=cell_errors)]
    else:
        threads = max(1, (os.cpu_count() or n) // n)
        parts = in_workers(n, read_plates, ((cfg, share, out, threads, k, cell_errors)
                                            for k, share in enumerate(plate_shares(cfg, n))))
    counts = {key: sum(c[key] for _, c in parts) for key in Presses.COUNTERS}
    return {key: sc for part, _ in parts for key, sc in part.items()}, counts


def _fit_config(cfg: ReadAppConfig) -> ReadAppConfig:
    """The reading of the validation plates: no figures or recordings.

    Their plates come from ``plate_dir`` where it holds them all, else (corpus plates) from the corpus.
    """
    fit_plates = list(cfg.decode.fit_plates)
    plate_dir = cfg.plate_dir
    if plate_dir is not None and not all((Path(plate_dir) / pid).is_dir() for pid in fit_plates):
        if all(pid in corpus() for pid in fit_plates):
            plate_dir = None
    return replace(cfg, plates=fit_plates, plate_dir=plate_dir, record=False, figures=False)


def learn_cell_errors(cfg: ReadAppConfig, out: Path) -> CellErrorModel:
    """The reader's cell error model, learnt by reading ``decode.fit_plates`` with every strategy.

    Their retained sets go to ``<out>/validation/``; ``<out>/cell_errors.json`` gets the model (rates
    and counts, pooled over the strategies) and each strategy's counts. These are validation plates:
    Table II never includes them.
    """
    found, _ = _read_all(_fit_config(cfg), out / "validation")
    pairs = {s: [(sc.truth, sc.read) for (name, _pid, _j), sc in sorted(found.items()) if name == s]
             for s in cfg.strategies}
    model = fit([p for s in cfg.strategies for p in pairs[s]],
                source=f"braille-read: {'+'.join(cfg.decode.fit_plates)} × {'+'.join(cfg.strategies)}")
    record = {"model": model.to_json(), "fit_plates": list(cfg.decode.fit_plates), "strategies": list(cfg.strategies),
              "per_strategy": {s: confusion_counts(pairs[s]) for s in cfg.strategies},
              "cells": sum(len(tr) for tr, _ in pairs[cfg.strategies[0]])}
    atomic_write_bytes(out / "cell_errors.json", (json.dumps(record, indent=1) + "\n").encode())
    log.info("cell error model from %d validation lines: miss %s, add %s, shift %.4f", len(found),
             [round(x, 4) for x in model.miss], [round(x, 4) for x in model.add], model.shift)
    return model


def _table2(cfg: ReadAppConfig, found: dict, presses: dict, model: CellErrorModel | None,
            llm: LLMDecoder | None) -> dict:
    """Table II's record from the lines' scores: each strategy's metrics and lines (the LLM's texts added)."""
    table = {"strategies": {}, "plates": list(cfg.plates), "seed": cfg.seed, "presses": presses,
             "cell_errors": model.to_json() if model is not None else None}
    for strategy in cfg.strategies:
        scores = [found[strategy, pid, j] for pid in cfg.plates for j in cfg.lines]
        if llm is not None:
            for sc in scores:
                d = llm.decode_line(sc.read, sc.table)
                sc.texts["llm"], sc.uncertain["llm"] = d.text, d.uncertain
        m = strategy_metrics(scores, cfg.decode.method, cfg.read.t_max)
        table["strategies"][strategy] = m
        table.setdefault("lines", {})[strategy] = [
            {"plate": sc.plate_id, "line": sc.line, "truth": sc.truth_text, **sc.texts,
             "cells_wrong": sum(1 for k in range(max(len(sc.read), len(sc.truth)))
                                if k >= len(sc.read) or k >= len(sc.truth) or sc.read[k] != sc.truth[k]),
             "uncertain": sorted(k for k, v in sc.uncertain.items() if v)} for sc in scores]
        log.info("%s: %s", strategy, {k: m[k] for k in ("attempts_per_location", "tactile_quality", "reconstruction",
                                                         "line_accuracy", "cell_exact")})
    return table


def run_reading(cfg: ReadAppConfig, out: Path) -> dict:
    """Every strategy over every plate and line; writes table2.json/md, figures, retained sets, rrd.

    With the noisy-channel decoder (``decode.method`` other than ``backtranslate``) and no
    ``decode.error_model`` file, the validation plates ``decode.fit_plates`` are read first and the
    cell error model is learnt from them (:func:`learn_cell_errors`).
    """
    tables = _check_inputs(cfg)
    noisy = cfg.decode.method != "backtranslate"
    learn = noisy and cfg.decode.error_model is None
    if learn:
        overlap = sorted(set(cfg.decode.fit_plates) & set(cfg.plates))
        if overlap:
            raise ValueError(f"decode.fit_plates={list(cfg.decode.fit_plates)}: {overlap} are also read for Table II; "
                             "the cell error model must be learnt on other (validation) plates")
        tables |= _check_inputs(_fit_config(cfg))
    model = CellErrorModel.load(Path(cfg.decode.error_model)) if noisy and not learn else None
    if any(strategy_class(s).needs_policy for s in cfg.strategies):
        ck = checkpoint.load(cfg.policy)  # a missing or bad checkpoint fails here, before any worker starts
        win = [cfg.twin.window.width_mm, cfg.twin.window.height_mm]
        if ck.get("expected_grid") and [float(v) for v in ck.get("window_mm", win)] != [float(v) for v in win]:
            raise ValueError(f"twin.window: {win[0]} × {win[1]} mm, but policy={cfg.policy} was trained with the "
                             f"expected grid over {ck['window_mm'][0]} × {ck['window_mm'][1]} mm images")
    llm = LLMDecoder(cfg.llm) if cfg.llm.base_url else None
    claim(out, "read", read_fingerprint(cfg), cfg.overwrite)  # a reading is redone whole, never mixed with another
    shutil.rmtree(out / PARTS, ignore_errors=True)  # a killed run's parts
    t0 = time.perf_counter()
    if noisy:
        for table in sorted(tables):  # built (once per machine) here, so that the workers only read the cache
            lexicon(table, cfg.decode.lexicon)
    t_fit = time.perf_counter()
    if learn:
        model = learn_cell_errors(cfg, out)
    t1 = time.perf_counter()
    if cfg.figures:  # the chart's imports while this process waits for the workers
        threading.Thread(target=import_pyplot, name="import-pyplot", daemon=True).start()
    found, presses = _read_all(cfg, out, model.to_json() if model is not None else None)
    seconds = round(time.perf_counter() - t1, 2)
    merged = _merge_recordings(out, list(cfg.strategies)) if cfg.record else None
    try:  # Table II and its chart while the recordings merge
        table = _table2(cfg, found, presses, model, llm)
        if cfg.figures:
            bar_chart(table, out / "table2.png")
    finally:
        if merged is not None:
            merged()
    shutil.rmtree(out / PARTS, ignore_errors=True)
    table["seconds"] = {"reading": seconds, "lexicons": round(t_fit - t0, 2), "validation": round(t1 - t_fit, 2),
                        "total": round(time.perf_counter() - t0, 2), "jobs": max(1, min(cfg.jobs, len(cfg.plates)))}
    (out / "table2.json").write_text(json.dumps(table, indent=1, ensure_ascii=False))
    (out / "table2.md").write_text(table2_markdown(table))
    return table
