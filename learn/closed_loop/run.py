"""A reading run: every strategy over every plate and line → retained sets, Table II, figures, recordings.

Per plate one twin (one PyBullet client) with the plate placed once (its placement error seeded from
``(seed, plate)``); every strategy and line of that plate reads in it, all lines in lockstep
(:func:`learn.closed_loop.loop.read_lines`: one batched policy call per round). Each line's robot noise
and press disturbances are seeded from ``(seed, plate, line)`` only, so every strategy meets the same
placements and disturbances, and the result depends neither on the batching nor on ``jobs``: the plates
are shared out over ``jobs`` worker processes (joblib), each reading its plates and writing their
retained sets and figures; the parent gathers the lines in plate order and writes the recordings and
Table II.
"""

from __future__ import annotations

import io
import json
import logging
import os
import shutil
import subprocess
import sys
import time
import zipfile
import zlib
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common.io import atomic_write_bytes, sha256
from common.stamp import claim, fingerprint
from learn import checkpoint
from learn.closed_loop.config import ReadAppConfig
from learn.closed_loop.loop import LineJob, LineReading, read_lines
from learn.closed_loop.policy import Policy
from learn.closed_loop.reconstruction import LineResult, LineScore, reconstruct_line
from learn.closed_loop.recording import log_line
from learn.closed_loop.report import bar_chart, line_figure, strategy_metrics, table2_markdown
from learn.closed_loop.strategies import make_strategy, strategy_class
from plates.builder import check_plate_dir, load_or_build_plate
from plates.corpus import corpus
from reconstruct.decode import LLMDecoder
from twin.factory import make_twin
from twin.perturbation import plate_centre_mm, sample_placement_error

log = logging.getLogger(__name__)
PARTS = ".parts"  # the workers' recordings, merged when the run ends


def plate_seed_index(plate_id: str) -> int:
    """The plate's part of the seeds: its corpus index, or a stable hash for a plate of one's own."""
    ids = list(corpus())
    return ids.index(plate_id) if plate_id in ids else len(ids) + zlib.crc32(plate_id.encode("utf-8"))


def _check_inputs(cfg: ReadAppConfig) -> None:
    """Every plate is there (built with this window) and has the lines asked for; before anything is read."""
    for pid in cfg.plates:
        if cfg.plate_dir is not None:
            check_plate_dir(pid, cfg.plate_dir, cfg.twin.window)
        plate, _ = load_or_build_plate(pid, cfg.plate_dir, cfg.twin.window)
        missing = [j for j in cfg.lines if not 0 <= j < len(plate.lines)]
        if missing:
            raise ValueError(f"lines={list(cfg.lines)}: plate {pid} has lines 0..{len(plate.lines) - 1}, not {missing}")


def _line_index(cfg: ReadAppConfig, plate_id: str, line: int) -> int:
    """1-based position of a line in the run (plates in order, then lines): its recording time."""
    return list(cfg.plates).index(plate_id) * len(cfg.lines) + list(cfg.lines).index(line) + 1


def read_plates(cfg: ReadAppConfig, plate_ids: list[str], out: Path, threads: int | None = None,
                worker: int = 0) -> dict[tuple[str, str, int], LineScore]:
    """Read ``plate_ids`` with every strategy, in lockstep; writes their retained sets, figures, recordings.

    The recordings go to ``<out>/.parts/read_<strategy>.w<worker>.rrd`` (:func:`run_reading` merges
    them). Returns each line's Table II record keyed by ``(strategy, plate, line)``. ``threads`` caps
    torch's threads (one per worker process when several share the cores).
    """
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    policy = None
    if any(strategy_class(s).needs_policy for s in cfg.strategies):
        policy = Policy(checkpoint.load(cfg.policy), batch_size=cfg.read.batch_size)
    readers = {s: make_strategy(s, policy) for s in cfg.strategies}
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
        lr = reconstruct_line(job.world, job.plate, job.reading, cfg)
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
                                        robot_rng=np.random.default_rng([cfg.seed, idx, j, 11]),  # the robot's noise
                                        disturbance_rng=np.random.default_rng([cfg.seed, idx, j, 13])))
        read_lines(jobs, cfg.read, on_done=done)
    finally:
        bar.close()
        for w in worlds:
            w.close()
        for rec in recs.values():
            rec.flush()
            rec.disconnect()
    return scores


def _merge_recordings(out: Path, strategies: list[str]) -> None:
    """The workers' parts of each strategy's recording → ``read_<strategy>.rrd`` (``rerun rrd merge``, in parallel)."""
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
    for strategy, (tmp, parts, proc) in procs.items():
        _, err = proc.communicate()
        if proc.returncode != 0 or not tmp.is_file():
            raise RuntimeError(f"rerun rrd merge of {[p.name for p in parts]} failed: {err[-1000:]}")
        os.replace(tmp, out / f"read_{strategy}.rrd")


def read_fingerprint(cfg: ReadAppConfig) -> dict:
    """What a reading's outputs depend on (:mod:`common.stamp`): the config, the policy's and plates' bytes."""
    extra = {}
    if any(strategy_class(s).needs_policy for s in cfg.strategies):
        extra["policy_sha256"] = sha256(Path(cfg.policy))
    if cfg.plate_dir is not None:
        extra["plates_sha256"] = sha256(Path(cfg.plate_dir) / "plates.json")
    return fingerprint(cfg, exclude=("policy", "plate_dir", "figures", "record", "jobs", "llm"), extra=extra)


def run_reading(cfg: ReadAppConfig, out: Path) -> dict:
    """Every strategy over every plate and line; writes table2.json/md, figures, retained sets, rrd."""
    _check_inputs(cfg)
    if any(strategy_class(s).needs_policy for s in cfg.strategies):
        checkpoint.load(cfg.policy)  # a missing or bad checkpoint fails here, before any worker starts
    llm = LLMDecoder(cfg.llm) if cfg.llm.base_url else None
    claim(out, "read", read_fingerprint(cfg), cfg.overwrite)  # a reading is redone whole, never mixed with another
    shutil.rmtree(out / PARTS, ignore_errors=True)  # a killed run's parts
    t0 = time.perf_counter()
    n = max(1, min(cfg.jobs, len(cfg.plates)))
    shares = [list(cfg.plates[k::n]) for k in range(n)]
    if n == 1:
        parts = [read_plates(cfg, shares[0], out)]
    else:
        from joblib import Parallel, delayed

        threads = max(1, (os.cpu_count() or n) // n)
        parts = Parallel(n_jobs=n, backend="loky")(delayed(read_plates)(cfg, share, out, threads, k)
                                                   for k, share in enumerate(shares))
    found = {key: sc for part in parts for key, sc in part.items()}
    seconds = round(time.perf_counter() - t0, 2)
    table = {"strategies": {}, "plates": list(cfg.plates), "seed": cfg.seed}
    for strategy in cfg.strategies:
        scores = [found[strategy, pid, j] for pid in cfg.plates for j in cfg.lines]
        if llm is not None:
            for sc in scores:
                sc.llm_text = llm.decode(sc.read, sc.language)
        m = strategy_metrics(scores)
        table["strategies"][strategy] = m
        log.info("%s: %s", strategy, m)
    if cfg.record:
        _merge_recordings(out, list(cfg.strategies))
    shutil.rmtree(out / PARTS, ignore_errors=True)
    table["seconds"] = {"reading": seconds, "total": round(time.perf_counter() - t0, 2), "jobs": n}
    (out / "table2.json").write_text(json.dumps(table, indent=1))
    (out / "table2.md").write_text(table2_markdown(table))
    if cfg.figures:
        bar_chart(table, out / "table2.png")
    return table


def save_retained(path: Path, reading: LineReading) -> None:
    """The retained set D of a line as ``.npz``: images, measured T_BS, q̂, accepted, attempts, location.

    ``np.load`` reads it. Written atomically, deflated at level 1 (5× faster than ``savez_compressed``'s
    level 6 for 9 % more bytes), with fixed entry times, so equal sets give equal files.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    r = reading.retained
    arrays = {"images": np.stack([x.image for x in r]) if r else np.zeros((0, 400, 700), np.uint8),
              "T_BS": np.stack([x.T_BS_measured for x in r]) if r else np.zeros((0, 4, 4)),
              "q_hat": np.array([x.q_hat for x in r], float), "accepted": np.array([x.accepted for x in r], bool),
              "attempts": np.array([x.attempts for x in r], int), "location": np.array([x.location for x in r], int)}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, a in arrays.items():
            npy = io.BytesIO()
            np.lib.format.write_array(npy, a, allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), npy.getvalue(),
                       compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)
    atomic_write_bytes(path, buf.getvalue())
