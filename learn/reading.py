"""Online reading: strategies in the twin → retained sets → fusion, refinement, cells, decoding → Table II."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from learn import checkpoint
from learn.reader import STRATEGIES, LineReading, Policy, ReadConfig, estimated_T_PS, read_line
from plates.builder import corpus_plate
from plates.corpus import corpus
from plates.layout import Plate, line_extent_mm
from reconstruct.cells import CellConfig, cell_boxes, read_cells
from reconstruct.decode import Decoded, LLMConfig, LLMDecoder, decode_cells
from reconstruct.fusion import FusedMap, FusionConfig, fuse
from reconstruct.metrics import PAPER_TABLE2, cell_matches, pct
from reconstruct.refine import RefineConfig, refine
from twin.config import TwinConfig
from twin.inspector import Inspector
from twin.perturbation import PerturbationConfig, plate_centre_mm, sample_placement_error
from twin.world import TwinWorld

log = logging.getLogger(__name__)
ONLINE = ["en06", "en07", "en08", "en09", "en10", "zh06", "zh07", "zh08", "zh09", "zh10"]


@dataclass
class ReadAppConfig:
    """``braille-read``: closed-loop reading of the online plates with one or more strategies."""

    out_dir: str | None = None
    policy: str = "outputs/train/policy.pt"
    strategies: list[str] = field(default_factory=lambda: ["single", "retry", "position", "full", "oracle"])
    plates: list[str] = field(default_factory=lambda: list(ONLINE))
    lines: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    seed: int = 0
    figures: bool = True
    record: bool = True
    progress: bool = True
    read: ReadConfig = field(default_factory=ReadConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    cells: CellConfig = field(default_factory=CellConfig)
    llm: LLMConfig = field(default_factory=LLMConfig)
    twin: TwinConfig = field(default_factory=TwinConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)

    def __post_init__(self) -> None:
        bad = [s for s in self.strategies if s not in STRATEGIES]
        if bad or not self.strategies:
            raise ValueError(f"strategies={list(self.strategies)}: allowed {list(STRATEGIES)}")
        unknown = [p for p in self.plates if p not in corpus()]
        if unknown or not self.plates:
            raise ValueError(f"plates={list(self.plates)}: unknown {unknown}; corpus plates are {list(corpus())}")


@dataclass
class LineResult:
    """Reconstruction of one line."""

    plate_id: str
    language: str
    line: int
    truth: list[int]
    read: list[int]
    decoded: Decoded
    fused: FusedMap
    M_r: np.ndarray
    first_dot1: tuple[float, float]
    reading: LineReading
    truth_text: str = ""
    geometry: object = None
    llm_text: str | None = None

    @property
    def exact(self) -> bool:
        """Cells match the plate line exactly."""
        return self.read == self.truth


def reconstruct_line(world: TwinWorld, plate: Plate, reading: LineReading, cfg: ReadAppConfig) -> LineResult:
    """Fuse, refine, organise cells and decode one line's retained set (poses in the nominal plate frame)."""
    g = plate.geometry
    line = plate.lines[reading.line]
    x0, x1 = line_extent_mm(line, g)
    # the canvas holds every dot the cell reader may use, whole: the line's dots (x0, x1 include their
    # radius) moved by up to the registration's search range along the line, and across it the rows kept
    # below (±1.5 pitches + 0.6 mm)
    keep = 1.5 * g.dot_pitch_mm + 0.6
    margin = cfg.cells.search_mm + 0.5
    half = keep + g.dot_radius_mm + 0.5
    bounds = (x0 - margin, line.y_mm - half, x1 + margin, line.y_mm + half)
    tiles = [(r.image, estimated_T_PS(world, r.T_BS_measured)) for r in reading.retained]
    fm = fuse(tiles, bounds, cfg.fusion)
    ref = refine(fm, g.dot_radius_mm, cfg.refine)
    first = line.cells[0]
    dot1 = (first.x_mm - g.dot_pitch_mm / 2, first.y_mm - g.dot_pitch_mm)  # nominal: what the reader knows
    # keep only dots that belong to this line's rows (±1.5 dot pitches around its centre row)
    c = ref.centres_mm
    c = c[np.abs(c[:, 1] - line.y_mm) < keep] if len(c) else c
    offset: list = []
    masks = read_cells(c, dot1, g, cfg.cells, offset_out=offset)
    dot1 = (dot1[0] + float(offset[0][0]), dot1[1] + float(offset[0][1]))  # the registered grid, for figures
    return LineResult(plate.plate_id, plate.language, reading.line, [cell.mask for cell in line.cells], masks,
                      decode_cells(masks, plate.table), fm, ref.M_r, dot1, reading, truth_text=line.text,
                      geometry=g)


def strategy_metrics(results: list[LineResult]) -> dict:
    """Table II numbers of one strategy."""
    retained = [r for lr in results for r in lr.reading.retained]
    ok = sum(1 for r in retained if r.inspection.acceptable)
    attempts = sum(r.attempts for r in retained)
    rec = {}
    for lang in ("zh", "en"):
        c = t = 0
        for lr in results:
            if lr.language == lang:
                a, b = cell_matches(lr.read, lr.truth)
                c, t = c + a, t + b
        rec[lang] = (c, t)
    all_c, all_t = rec["zh"][0] + rec["en"][0], rec["zh"][1] + rec["en"][1]
    en_lines = [lr for lr in results if lr.language == "en"]
    text_ok = pct(sum(1 for lr in en_lines if lr.decoded.text == lr.truth_text), len(en_lines))
    return {
        "attempts_per_location": round(attempts / max(len(retained), 1), 3),
        "tactile_quality": pct(ok, len(retained)),
        "reconstruction": {"zh": pct(*rec["zh"]), "en": pct(*rec["en"]), "all": pct(all_c, all_t)},
        "line_accuracy": pct(sum(lr.exact for lr in results), len(results)),
        "n_locations": len(retained),
        "n_lines": len(results),
        "accepted_locations": sum(r.accepted for r in retained),
        "english_text_accuracy": text_ok,
    }


def table2_markdown(table: dict) -> str:
    """``table2.md``: each strategy beside the paper's row."""
    lines = ["# Table II — online Braille reading (10 online plates, all 4 lines)", "",
             "| strategy | source | att./loc. | tactile quality % | reconstruction C/E/All % | line acc. % "
             "| locations |",
             "|---|---|---|---|---|---|---|"]
    def f(v):
        return "—" if v is None else f"{v:.1f}"

    for name, m in table["strategies"].items():
        r = m["reconstruction"]
        lines.append(f"| {name} | braille-twin | {m['attempts_per_location']:.2f} | {f(m['tactile_quality'])} | "
                     f"{f(r['zh'])}/{f(r['en'])}/{f(r['all'])} | {f(m['line_accuracy'])} | {m['n_locations']} |")
        if name in PAPER_TABLE2:
            p = PAPER_TABLE2[name]
            pr = p["reconstruction"]
            lines.append(f"| {name} | paper | {p['attempts_per_location']:.2f} | {p['tactile_quality']:.1f} | "
                         f"{pr['zh']:.1f}/{pr['en']:.1f}/{pr['all']:.1f} | {p['line_accuracy']:.1f} | 448 |")
    return "\n".join(lines) + "\n"


def line_figure(results: list[LineResult], path: Path, title: str) -> None:
    """M and M_r of a plate's lines with the cell grid; wrong cells in red."""
    rows = []
    for lr in results:
        fm, g = lr.fused, lr.geometry
        M = (np.clip(lr.fused.M, 0, 1) * 255).astype(np.uint8)
        Mr = lr.M_r
        panels = []
        for img in (M, Mr):
            rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
            n = max(len(lr.truth), len(lr.read))
            for k, (bx0, by0, bx1, by1) in enumerate(cell_boxes(lr.first_dot1, n, g)):
                (c0, r0), (c1, r1) = fm.to_pixels(np.array([[bx0, by0], [bx1, by1]])).astype(int)
                wrong = k >= len(lr.read) or k >= len(lr.truth) or lr.read[k] != lr.truth[k]
                cv2.rectangle(rgb, (c0, r0), (c1, r1), (40, 40, 230) if wrong else (60, 180, 60), 2)
            panels.append(rgb)
        strip = np.vstack(panels)
        bar = np.full((28, strip.shape[1], 3), 32, np.uint8)
        wrong = sum(1 for k in range(max(len(lr.read), len(lr.truth)))
                    if k >= len(lr.read) or k >= len(lr.truth) or lr.read[k] != lr.truth[k])
        cv2.putText(bar, f"line {lr.line + 1}: {len(lr.truth)} cells, {wrong} wrong (red); top M, bottom M_r",
                    (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.vstack([bar, strip]))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    head = np.full((34, width, 3), 0, np.uint8)
    cv2.putText(head, title, (6, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.75, (255, 255, 255), 1, cv2.LINE_AA)
    sheet = np.vstack([head, *rows])
    scale = min(1.0, 1800 / sheet.shape[1])
    cv2.imwrite(str(path), cv2.resize(sheet, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))


def bar_chart(table: dict, path: Path) -> None:
    """Table II against the paper (tactile quality, reconstruction, line accuracy)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(table["strategies"])
    metrics = [("tactile_quality", "tactile quality %"), ("reconstruction", "reconstruction (all) %"),
               ("line_accuracy", "line accuracy %")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (key, label) in zip(axes, metrics, strict=True):
        ours = [(table["strategies"][n][key]["all"] if key == "reconstruction" else table["strategies"][n][key]) or 0.0
                for n in names]
        paper = [(PAPER_TABLE2[n][key]["all"] if key == "reconstruction" else PAPER_TABLE2[n][key])
                 if n in PAPER_TABLE2 else np.nan for n in names]
        x = np.arange(len(names))
        ax.bar(x - 0.2, ours, 0.4, label="braille-twin")
        ax.bar(x + 0.2, paper, 0.4, label="paper")
        ax.set_xticks(x, names)
        ax.set_title(label)
        ax.set_ylim(0, 100)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_reading(cfg: ReadAppConfig, out: Path) -> dict:
    """Every strategy over every online plate and line; writes table2.json/md, figures, retained sets, rrd."""
    policy = None
    if any(s != "oracle" for s in cfg.strategies):
        policy = Policy(checkpoint.load(cfg.policy))
    tc = cfg.twin
    s = tc.sensor
    inspector = Inspector(tc.inspector, s.width_px, s.height_px, s.width_mm, s.height_mm)
    llm = LLMDecoder(cfg.llm) if cfg.llm.base_url else None
    table = {"strategies": {}, "plates": list(cfg.plates), "seed": cfg.seed}
    timings = {}
    for strategy in cfg.strategies:
        t0 = time.perf_counter()
        results: list[LineResult] = []
        rec = None
        if cfg.record:
            import rerun as rr

            rec = rr.RecordingStream("braille-twin", recording_id=f"read-{strategy}-{cfg.seed}")
            rec.save(out / f"read_{strategy}.rrd")
        with TwinWorld(tc.world, tc.sensor, tc.contact, cfg.perturbation, noise_seed=cfg.seed) as world:
            jobs = [(p, j) for p in cfg.plates for j in cfg.lines]
            bar = tqdm(jobs, desc=f"read {strategy}", unit="line", disable=not cfg.progress)
            placed = None
            for pid, j in bar:
                plate, hm = corpus_plate(pid)
                if placed != pid:  # one placement per plate, the same for every strategy
                    idx = list(corpus()).index(pid)
                    T_err = sample_placement_error(cfg.perturbation, np.random.default_rng([cfg.seed, idx, 7]),
                                                   plate_centre_mm(plate))
                    world.place_plate(plate, hm, T_err)
                    placed = pid
                if j >= len(plate.lines):
                    raise ValueError(f"lines: plate {pid} has no line {j}")
                idx = list(corpus()).index(pid)
                world.rng = np.random.default_rng([cfg.seed, idx, j, 11])  # the robot's noise
                world.reset_robot()
                disturbance_rng = np.random.default_rng([cfg.seed, idx, j, 13])  # the same for every strategy
                reading = read_line(world, plate, j, strategy, policy, inspector, tc.contact, cfg.read,
                                    disturbance_rng)
                lr = reconstruct_line(world, plate, reading, cfg)
                if llm is not None:
                    lr.llm_text = llm.decode(lr.read, plate.language)
                results.append(lr)
                _save_retained(out / "retained" / strategy / f"{pid}_l{j}.npz", reading)
                if rec is not None:
                    _log_line(rec, lr, len(results))
                bar.set_postfix(exact=f"{sum(r.exact for r in results)}/{len(results)}")
        if rec is not None:
            rec.flush()
            rec.disconnect()
        m = strategy_metrics(results)
        table["strategies"][strategy] = m
        timings[strategy] = round(time.perf_counter() - t0, 2)
        if cfg.figures:
            fig_dir = out / "figures" / strategy
            fig_dir.mkdir(parents=True, exist_ok=True)
            for pid in cfg.plates:
                line_figure([r for r in results if r.plate_id == pid], fig_dir / f"{pid}.png",
                            f"{pid} · {strategy}")
        log.info("%s: %s", strategy, m)
    table["seconds"] = timings
    (out / "table2.json").write_text(json.dumps(table, indent=1))
    (out / "table2.md").write_text(table2_markdown(table))
    if cfg.figures:
        bar_chart(table, out / "table2.png")
    return table


def _save_retained(path: Path, reading: LineReading) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    r = reading.retained
    np.savez_compressed(path, images=np.stack([x.image for x in r]) if r else np.zeros((0, 400, 700), np.uint8),
                        T_BS=np.stack([x.T_BS_measured for x in r]) if r else np.zeros((0, 4, 4)),
                        q_hat=np.array([x.q_hat for x in r]), accepted=np.array([x.accepted for x in r]),
                        attempts=np.array([x.attempts for x in r]), location=np.array([x.location for x in r]))


def _log_line(rec, lr: LineResult, index: int) -> None:
    import rerun as rr

    base = f"read/{lr.plate_id}/line{lr.line}"
    for i, r in enumerate(lr.reading.retained):
        rec.set_time("location", sequence=index * 100 + i)
        rec.log(f"{base}/retained", rr.EncodedImage(contents=cv2.imencode(".png", r.image)[1].tobytes(),
                                                    media_type="image/png"))
        rec.log(f"{base}/pose", rr.Transform3D(translation=r.T_BS_measured[:3, 3], mat3x3=r.T_BS_measured[:3, :3]))
    rec.set_time("location", sequence=index * 100 + 99)
    rec.log(f"{base}/M", rr.Image((np.clip(lr.fused.M, 0, 1) * 255).astype(np.uint8)))
    rec.log(f"{base}/M_r", rr.Image(lr.M_r))
    rec.log(f"{base}/decoded", rr.TextLog(f"{lr.decoded.braille} → {lr.decoded.text}"
                                          + (f" ({lr.decoded.pinyin})" if lr.decoded.pinyin else "")))
