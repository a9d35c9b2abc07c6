"""``braille-pipeline``: plates → collect → train → read (all strategies) → decode (the decoders' curve) → report.

    braille-pipeline                               # pipeline=default: the paper's design at CPU scale
    braille-pipeline pipeline=quick out_dir=outputs/quick-pipeline   # minutes (used by a test)
    braille-pipeline pipeline=paper                # full scale; training wants a GPU
    braille-pipeline overwrite=true                # redo every stage from scratch

Each stage writes into ``<out_dir>/<stage>/`` and records the config it ran with there
(``run_config.json``, :mod:`common.stamp`). On a re-run a finished stage whose record matches is
skipped (the collection also resumes inside a stage); a stage whose record differs — another seed,
design, profile, or a dataset or policy that changed under it — stops the run with the fields that
differ named (``out_dir=`` elsewhere, or ``overwrite=true``). ``report.md`` gathers Table I, Table
II, the figures, each stage's recorded config and the timings; the rerun recordings are listed in it.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf

from common.app import RunConfig, hydra_main, register_schema
from common.provenance import git_commit
from common.stamp import RunMismatchError, check, claim, clear, fingerprint, read_stamp
from expert.config import CollectAppConfig
from learn.closed_loop.config import ReadAppConfig
from learn.config import TrainAppConfig
from plates.builder import plates_finished, requests_from
from plates.config import PlatesAppConfig
from reconstruct.cli import DecodeAppConfig
from twin.perturbation import PerturbationConfig

log = logging.getLogger(__name__)
STAGES = ("plates", "collect", "train", "read", "decode", "report")


@dataclass
class PipelineAppConfig(RunConfig):
    """The end-to-end run.

    ``demo_perturbation`` drives the demonstrations (default ``hard``: offline groups start far from
    good contact, as the paper's 2.33 images per group show) and ``perturbation`` the online reading
    (default ``paper``, calibrated to the paper's single-press quality).
    """

    out_dir: str = "outputs/pipeline"
    profile: str = "default"
    stages: list[str] = field(default_factory=lambda: list(STAGES))
    plate_ids: list[str] | None = None  # corpus plates to build in the plates stage (null: all 20)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    demo_perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    collect: CollectAppConfig = field(default_factory=CollectAppConfig)
    train: TrainAppConfig = field(default_factory=TrainAppConfig)
    read: ReadAppConfig = field(default_factory=ReadAppConfig)
    decode: DecodeAppConfig = field(default_factory=DecodeAppConfig)  # braille-decode on the reading's error model

    def __post_init__(self) -> None:
        super().__post_init__()
        bad = [s for s in self.stages if s not in STAGES]
        if bad:
            raise ValueError(f"stages={list(self.stages)}: allowed {list(STAGES)}")


register_schema("pipeline_schema", PipelineAppConfig)  # the first entry of conf/pipeline.yaml's defaults


def _stage(cfg: PipelineAppConfig, stage: str, dirs: dict[str, Path]):
    """The config the pipeline runs a stage with, and that config's fingerprint (:mod:`common.stamp`)."""
    from expert.factory import collect_fingerprint
    from learn.closed_loop.run import read_fingerprint
    from learn.train import dataset_id, train_fingerprint

    if stage == "plates":
        pc = PlatesAppConfig(progress=cfg.progress)
        pc.corpus.ids = cfg.plate_ids
        return pc, fingerprint(pc, exclude=("preview", "jobs"))
    if stage == "collect":
        c = cfg.collect
        c.out_dir, c.seed, c.perturbation, c.progress = str(dirs["collect"]), cfg.seed, cfg.demo_perturbation, True
        return c, collect_fingerprint(c)
    if stage == "train":
        t = cfg.train
        t.dataset, t.seed = str(dirs["collect"] / "dataset"), cfg.seed
        return t, train_fingerprint(t, dataset_id(t.dataset))
    r = cfg.read
    r.policy, r.seed, r.perturbation = str(dirs["train"] / "policy.pt"), cfg.seed, cfg.perturbation
    if stage == "read":
        return r, read_fingerprint(r)
    from reconstruct.cli import decode_fingerprint

    d = cfg.decode
    errors = dirs["read"] / "cell_errors.json"
    d.error_model = str(errors) if errors.is_file() else r.decode.error_model
    d.decode, d.llm, d.seed, d.progress = r.decode, r.llm, cfg.seed, cfg.progress
    return d, decode_fingerprint(d)


def finished_stages(cfg: PipelineAppConfig, dirs: dict[str, Path]) -> dict[str, bool]:
    """Which stages' folders hold a finished run (whether it is this config's, :mod:`common.stamp` says)."""
    plate_ids = [r.plate_id for r in requests_from(_stage(cfg, "plates", dirs)[0])]  # plate_ids null: all
    return {
        "plates": plates_finished(dirs["plates"], plate_ids),  # an interrupted run lists some only
        "collect": (dirs["collect"] / "summary.json").is_file(),
        "train": (dirs["train"] / "table1.json").is_file(),
        "read": (dirs["read"] / "table2.json").is_file(),
        "decode": (dirs["decode"] / "decode_eval.json").is_file(),
    }


def run_pipeline(cfg: PipelineAppConfig, root: Path) -> Path:
    """Run the stages; returns the path of ``report.md``."""
    from common.workers import prestart

    prestart(max(PlatesAppConfig().jobs, cfg.collect.jobs, cfg.read.jobs))  # their fork server imports meanwhile
    from expert.factory import collect_all
    from learn.closed_loop.run import run_reading
    from learn.train import train
    from plates.builder import run as plates_run
    from reconstruct.cli import run_decode_eval

    root.mkdir(parents=True, exist_ok=True)
    timings_path = root / "timings.json"
    timings = json.loads(timings_path.read_text()) if timings_path.is_file() else {}
    dirs = {s: root / s for s in STAGES[:-1]}
    finished = finished_stages(cfg, dirs)
    for stage in [s for s in STAGES[:-1] if s in cfg.stages]:
        sub, stamp = _stage(cfg, stage, dirs)
        if cfg.overwrite:
            clear(dirs[stage])
        else:
            try:
                same = check(dirs[stage], stage, stamp)
            except RunMismatchError as exc:
                raise RunMismatchError(f"pipeline stage {stage!r}: {exc}") from None
            if same and finished[stage]:
                print(f"[pipeline] {stage}: already done in {dirs[stage]} with this config")
                continue
        print(f"[pipeline] {stage} → {dirs[stage]}")
        t0 = time.perf_counter()
        if stage == "plates":
            claim(dirs[stage], stage, stamp)
            plates_run(sub, dirs["plates"])
        elif stage == "collect":
            collect_all(sub, dirs["collect"])
        elif stage == "train":
            train(sub, dirs["train"])
        elif stage == "read":
            run_reading(sub, dirs["read"])
        elif stage == "decode":
            run_decode_eval(sub, dirs["decode"])
        timings[stage] = round(time.perf_counter() - t0, 1)
        timings_path.write_text(json.dumps(timings, indent=1))
    return write_report(cfg, root, timings)


def write_report(cfg: PipelineAppConfig, root: Path, timings: dict) -> Path:
    """``report.md`` from the stages' outputs."""
    parts = [f"# braille-twin report — pipeline={cfg.profile}, seed {cfg.seed}, commit {git_commit(short=True)}", ""]
    summary = root / "collect" / "summary.json"
    if summary.is_file():
        s = json.loads(summary.read_text())
        o, p = s["ours"], s["paper"]
        parts += ["## Dataset", "", "| | groups | images | accepted | rejected | images/group | given up |",
                  "|---|---|---|---|---|---|---|",
                  f"| paper | {p['groups']} | {p['images']} | {p['accepted']} | {p['rejected']} | "
                  f"{p['images_per_group']} | 0 |",
                  f"| braille-twin | {o['groups']} | {o['images']} | {o['accepted']} | {o['rejected']} | "
                  f"{o['images_per_group']} | {o['unaccepted_groups']} |", ""]
    for rel in ("train/table1.md", "read/table2.md", "decode/decode_eval.md"):
        f = root / rel
        if f.is_file():
            parts += [f.read_text().replace("# ", "## ", 1), ""]
    figs = [p.relative_to(root) for p in [root / "train" / "curves.png", root / "read" / "table2.png",
                                           root / "decode" / "decode_curve.png"] if p.is_file()]
    figs += sorted(p.relative_to(root) for p in (root / "read" / "figures").glob("*/*.png"))[:12] \
        if (root / "read" / "figures").is_dir() else []
    if figs:
        parts += ["## Figures", ""] + [f"![{f}]({f})" for f in figs] + [""]
    rrds = sorted(str(p.relative_to(root)) for p in root.rglob("*.rrd"))
    parts += ["## Recordings (open with `rerun <file>`)", ""] + [f"- `{r}`" for r in rrds] + [""]
    parts += ["## What was run", "", f"`braille-pipeline pipeline={cfg.profile} seed={cfg.seed}`; each stage as "
              "it recorded its config when it ran (`<stage>/run_config.json`):", ""]
    for stage in STAGES[:-1]:
        rec = read_stamp(root / stage)
        if rec is None:
            continue
        parts += [f"<details><summary>{stage} ({len(rec['config'])} settings, config hash "
                  f"{rec['hash'][:12]})</summary>", "", "```yaml",
                  OmegaConf.to_yaml(OmegaConf.create(rec["config"])).strip(), "```", "", "</details>", ""]
    parts += ["## Timings (s)", "", "| stage | seconds |", "|---|---|"]
    parts += [f"| {k} | {v} |" for k, v in timings.items()] + [f"| total | {round(sum(timings.values()), 1)} |", ""]
    path = root / "report.md"
    path.write_text("\n".join(parts))
    return path


def _run(app: PipelineAppConfig, root: Path) -> None:
    report = run_pipeline(app, root)
    print(f"report: {report}")
    for rrd in sorted(root.rglob("*.rrd"))[:12]:
        print(f"recording: {rrd}")


def _workers(argv: list[str]) -> int:
    """The most worker processes a stage of this command line asks for (:func:`common.workers.jobs_hint`)."""
    from common.workers import jobs_hint

    hints = [jobs_hint(argv, CollectAppConfig.jobs, "collect.jobs"), jobs_hint(argv, ReadAppConfig.jobs, "read.jobs")]
    return 0 if 0 in hints else max(PlatesAppConfig.jobs, *hints)


main = hydra_main("pipeline", PipelineAppConfig, _run, __name__, workers=_workers)

if __name__ == "__main__":
    main()
