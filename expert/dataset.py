"""The exported dataset: LeRobot v3.0 layout written with pyarrow, its reader and its validator.

Layout (``<dataset>/``)::

    meta/info.json                          codebase_version "v3.0", fps, features, totals, splits, paths
    meta/stats.json                         per-feature mean/std/min/max/count; "normaliser_s" (below)
    meta/tasks.parquet                      task_index, task
    meta/episodes/chunk-000/file-000.parquet  one row per episode (= demonstration group)
    meta/provenance.json                    resolved config, seeds, git commit, package versions, plates
    meta/checksums.json                     sha256 of every parquet file
    data/chunk-000/file-000.parquet         one row per frame (= contact attempt)
    extras/unaccepted/file-000.parquet      frames of groups the expert gave up on (not episodes)

Frame features (names contain no ``/``; all poses in the robot base frame B, mm and degrees):

=============================== ================ ==========================================================
feature                         dtype / shape    meaning
=============================== ================ ==========================================================
``observation.image``           image 400×700×1  the paper's 8-bit tactile image, lossless PNG bytes
``observation.state``           float32 (6)      commanded contact pose u = [x, y, z, roll, pitch, yaw]
``action``                      float32 (6)      Δu* = u* − u_t (0 for the accepted attempt); yaw always 0
``quality``                     float32          q*: 1 for the accepted attempt of a group, else 0
``observation.pose_measured``   float32 (16)     measured T_BS (row-major 4 × 4, mm)
``defects``                     int32 (5)        missing, incomplete, merged, deformed, spurious counts
``plate_id`` ``split``          string           the plate and its split
``line`` ``location`` ``attempt`` int32          line index, location index on the line, attempt index
``collection``                  int32            design collection (one plate placement)
``seed``                        int64            the run's seed
``sim.T_PS``                    float64 (16)     true sensor pose in the plate frame (re-renders the frame)
``sim.noise_window``            int32 (3)        camera-noise window (bank, row, col) of the frame
``sim.force_n``                 float32          contact force (N)
``timestamp`` ``frame_index`` ``episode_index`` ``index`` ``task_index``   LeRobot's bookkeeping
=============================== ================ ==========================================================

Episode rows add ``x_mm`` (window centre in P), ``u_star``, ``placement_error`` (x, y, height mm;
roll, pitch, yaw deg) and LeRobot's ``length``, ``dataset_from_index``, ``dataset_to_index``,
``data/chunk_index``, ``data/file_index``. ``stats.json["normaliser_s"]`` is the per-component
standard deviation of Δu* over the *rejected training* frames: the paper's normaliser s.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from common.io import atomic_write_bytes, atomic_write_json, public_mode, sha256, verify_checksums
from common.png import try_decode
from plates.io import plate_from_dict
from plates.window import DEFAULT_REGION_MM
from twin.contact import ContactConfig, ideal_T_PS_at
from twin.kinematics import matrix_to_pose, pose_delta

CODEBASE_VERSION = "v3.0"
DATA_FILE = "data/chunk-000/file-000.parquet"
DECODE_THREADS = 4  # threads that decode a table's PNGs (at most the cores)
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
TASKS_FILE = "meta/tasks.parquet"
UNACCEPTED_FILE = "extras/unaccepted/file-000.parquet"
TASK = "establish a readable tactile contact on the Braille line"
POSE_NAMES = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"]
DEFECT_NAMES = ["missing", "incomplete", "merged", "deformed", "spurious"]
IMAGE_SHAPE = (400, 700, 1)

IMAGE_TYPE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
FRAME_SCHEMA = pa.schema([
    ("observation.image", IMAGE_TYPE),
    ("observation.state", pa.list_(pa.float32(), 6)),
    ("action", pa.list_(pa.float32(), 6)),
    ("quality", pa.float32()),
    ("observation.pose_measured", pa.list_(pa.float32(), 16)),
    ("defects", pa.list_(pa.int32(), 5)),
    ("plate_id", pa.string()),
    ("split", pa.string()),
    ("line", pa.int32()),
    ("location", pa.int32()),
    ("attempt", pa.int32()),
    ("collection", pa.int32()),
    ("seed", pa.int64()),
    ("sim.T_PS", pa.list_(pa.float64(), 16)),
    ("sim.noise_window", pa.list_(pa.int32(), 3)),
    ("sim.force_n", pa.float32()),
    ("timestamp", pa.float32()),
    ("frame_index", pa.int64()),
    ("episode_index", pa.int64()),
    ("index", pa.int64()),
    ("task_index", pa.int64()),
])
EPISODE_SCHEMA = pa.schema([
    ("episode_index", pa.int64()),
    ("tasks", pa.list_(pa.string())),
    ("length", pa.int64()),
    ("data/chunk_index", pa.int64()),
    ("data/file_index", pa.int64()),
    ("dataset_from_index", pa.int64()),
    ("dataset_to_index", pa.int64()),
    ("plate_id", pa.string()),
    ("split", pa.string()),
    ("line", pa.int32()),
    ("location", pa.int32()),
    ("collection", pa.int32()),
    ("x_mm", pa.float64()),
    ("u_star", pa.list_(pa.float32(), 6)),
    ("placement_error", pa.list_(pa.float64(), 6)),
])

log = logging.getLogger(__name__)


class DatasetError(ValueError):
    """A dataset or shard that is missing, partial or corrupted (the message names it)."""


def encode_png(image: np.ndarray) -> bytes:
    """Lossless PNG of a uint8 image (deterministic bytes).

    zlib's run-length strategy (OpenCV's default): a tactile image is mostly flat background, whose
    runs it finds at once — on the main job's images 2.5× faster than level 3 of the default
    strategy and 10 % smaller (120 vs 134 kB).
    """
    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    """The uint8 ``(H, W)`` image from PNG bytes."""
    img = try_decode(data)
    if img is None:
        raise DatasetError("an observation.image holds bytes that are not a PNG image")
    return img


def decode_images(table: pa.Table, file: str, shape: tuple[int, int] | None = (400, 700)) -> np.ndarray:
    """Every ``observation.image`` of ``table`` as ``(N, H, W)`` uint8.

    The PNGs are decoded on a few threads (OpenCV releases the GIL while it decodes), in order.

    Raises:
        DatasetError: naming the file, row (the frame's ``index``), episode and frame of an image that
            does not decode or has another shape.
    """
    cells = table.column("observation.image").to_pylist()
    where = zip(*(table.column(n).to_pylist() for n in ("index", "episode_index", "frame_index")), strict=True)
    with ThreadPoolExecutor(max_workers=min(DECODE_THREADS, os.cpu_count() or 1)) as pool:
        images = list(pool.map(try_decode, (cell["bytes"] for cell in cells)))
    for img, cell, (row, ep, fr) in zip(images, cells, where, strict=True):
        if img is None:
            raise DatasetError(f"{file} row {row} (episode {ep}, frame {fr}): observation.image does not decode "
                               f"as a PNG ({len(cell['bytes'] or b'')} bytes)")
        if shape is not None and img.shape != shape:
            raise DatasetError(f"{file} row {row} (episode {ep}, frame {fr}): observation.image is "
                               f"{img.shape}, expected {shape} (height, width)")
    return np.stack(images) if images else np.zeros((0, *(shape or (400, 700))), np.uint8)


def table_bytes(table: pa.Table) -> bytes:
    """Parquet bytes of a table (zstd, no statistics that depend on write time)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return sink.getvalue().to_pybytes()


def atomic_write_table(path: Path, table: pa.Table) -> None:
    """A parquet file, atomically."""
    atomic_write_bytes(path, table_bytes(table))


def read_table(path: Path, schema: pa.Schema | None = None) -> pa.Table:
    """Read a parquet file, naming it in any error, and check its schema."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise DatasetError(f"{path}: unreadable parquet file (truncated or corrupted?): {exc}") from None
    if schema is not None and not table.schema.equals(schema, check_metadata=False):
        missing = [f.name for f in schema if f.name not in table.schema.names]
        raise DatasetError(f"{path}: schema differs from the expected one (missing columns: {missing})")
    return table


def features() -> dict:
    """``info.json["features"]`` in LeRobot's form."""
    f = {
        "observation.image": {"dtype": "image", "shape": list(IMAGE_SHAPE), "names": ["height", "width", "channel"]},
        "observation.state": {"dtype": "float32", "shape": [6], "names": POSE_NAMES},
        "action": {"dtype": "float32", "shape": [6], "names": POSE_NAMES},
        "quality": {"dtype": "float32", "shape": [1], "names": None},
        "observation.pose_measured": {"dtype": "float32", "shape": [16], "names": None},
        "defects": {"dtype": "int32", "shape": [5], "names": DEFECT_NAMES},
        "plate_id": {"dtype": "string", "shape": [1], "names": None},
        "split": {"dtype": "string", "shape": [1], "names": None},
        "sim.T_PS": {"dtype": "float64", "shape": [16], "names": None},
        "sim.noise_window": {"dtype": "int32", "shape": [3], "names": ["bank", "row", "col"]},
        "sim.force_n": {"dtype": "float32", "shape": [1], "names": None},
    }
    for name in ("line", "location", "attempt", "collection"):
        f[name] = {"dtype": "int32", "shape": [1], "names": None}
    for name in ("seed", "frame_index", "episode_index", "index", "task_index"):
        f[name] = {"dtype": "int64", "shape": [1], "names": None}
    f["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
    return f


def tasks_table(tasks: list[str]) -> pa.Table:
    """``meta/tasks.parquet`` as LeRobot reads it: a frame indexed by the task text, column ``task_index``.

    LeRobot looks a frame's task up as ``tasks.iloc[task_index].name`` after ``pandas.read_parquet``.
    Written with pyarrow and the pandas metadata that makes ``task`` the index (pandas is not needed
    to write it; the tests read it back with pandas).
    """
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    meta = {"index_columns": ["task"], "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                                                          "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                         "numpy_type": "int64", "metadata": None},
                        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object",
                         "metadata": None}],
            "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    return table.replace_schema_metadata({b"pandas": json.dumps(meta).encode("utf-8")})


def _vector_stats(values: np.ndarray) -> dict:
    values = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    if len(values) == 0:
        return {"mean": [], "std": [], "min": [], "max": [], "count": [0]}
    return {"mean": values.mean(0).tolist(), "std": values.std(0).tolist(), "min": values.min(0).tolist(),
            "max": values.max(0).tolist(), "count": [len(values)]}


def compute_stats(frames: pa.Table) -> dict:
    """``stats.json``: per-feature statistics, image statistics and the normaliser s."""
    stats = {}
    for name, spec in features().items():  # every numeric feature, as LeRobot's statistics cover them
        if spec["dtype"] in ("string", "image") or name not in frames.schema.names:
            continue
        stats[name] = _vector_stats(np.array(frames.column(name).to_pylist(), dtype=np.float64))
    # image mean/std over all pixels, scaled to [0, 1] as LeRobot does, shape (c, 1, 1): from the exact
    # histogram of the 8-bit values (integer counts), in bounded memory
    hist = np.zeros(256, np.int64)
    for start in range(0, frames.num_rows, 256):
        for img in decode_images(frames.slice(start, 256), DATA_FILE, None):
            hist += np.bincount(img.ravel(), minlength=256)
    count, v = int(hist.sum()), np.arange(256, dtype=np.float64) / 255.0
    mean = float((hist * v).sum()) / max(count, 1)
    std = float(np.sqrt(max(float((hist * v * v).sum()) / max(count, 1) - mean * mean, 0.0)))
    seen = np.flatnonzero(hist)
    lo, hi = (int(seen[0]), int(seen[-1])) if len(seen) else (255, 0)
    stats["observation.image"] = {"mean": [[[mean]]], "std": [[[std]]], "min": [[[lo / 255]]], "max": [[[hi / 255]]],
                                  "count": [frames.num_rows]}
    split = np.array(frames.column("split").to_pylist())
    q = np.array(frames.column("quality").to_pylist())
    act = np.array(frames.column("action").to_pylist(), dtype=np.float64).reshape(-1, 6)
    rejected_train = act[(split == "train") & (q == 0)]
    s = rejected_train.std(0) if len(rejected_train) else np.zeros(6)
    stats["normaliser_s"] = {"names": POSE_NAMES, "values": s.tolist(), "count": len(rejected_train),
                             "definition": "std of action (Δu*) over rejected training frames"}
    return stats


@dataclass
class SplitArrays:
    """One split as numpy arrays (N frames)."""

    images: np.ndarray  # (N, 400, 700) uint8
    state: np.ndarray  # (N, 6) float32, u
    action: np.ndarray  # (N, 6) float32, Δu*
    quality: np.ndarray  # (N,) float32, q*
    episode_index: np.ndarray  # (N,) int64
    pose_measured: np.ndarray  # (N, 4, 4) float32
    defects: np.ndarray  # (N, 5) int32
    plate_id: np.ndarray  # (N,) str
    line: np.ndarray | None = None  # (N,) int64, the line read
    x_mm: np.ndarray | None = None  # (N,) float64, the location's window centre on the line (P, its episode's)
    T_PS: np.ndarray | None = None  # (N, 4, 4) float64, the true sensor pose in P (``sim.T_PS``: privileged)


class BrailleDataset:
    """Read an exported dataset: ``BrailleDataset(path).split("train")`` → :class:`SplitArrays`."""

    def __init__(self, path: str | Path, verify: bool = True):
        self.root = Path(path)
        info_path = self.root / "meta" / "info.json"
        if not info_path.is_file():
            raise DatasetError(f"{self.root}: not a dataset (no meta/info.json); build one with braille-collect")
        if verify:
            problems = validate_dataset(self.root, images=False)  # split() decodes (and names) them
            if problems:
                raise DatasetError(f"{self.root}: " + "; ".join(problems))
        self.info = json.loads(info_path.read_text())
        self.stats = json.loads((self.root / "meta" / "stats.json").read_text())
        self.frames = read_table(self.root / DATA_FILE, FRAME_SCHEMA)
        self.episodes = read_table(self.root / EPISODES_FILE, EPISODE_SCHEMA)

    @functools.cached_property
    def provenance(self) -> dict:
        """``meta/provenance.json``: the resolved config, seeds, commit, package versions and plates (read once)."""
        return json.loads((self.root / "meta" / "provenance.json").read_text())

    def plates(self) -> dict:
        """The plates the dataset was collected on, ``{plate_id: Plate}`` (from ``meta/provenance.json``)."""
        prov = self.provenance
        if not isinstance(prov.get("plates"), dict):
            raise DatasetError(f"{self.root}: meta/provenance.json names no plates, and the expected grid "
                               "(train.expected_grid) and the true pose (train.aux_pose) of the cpu profile are "
                               "drawn from them; a dataset of braille-collect has them, for another train with "
                               "train.expected_grid=false train.quality_dots=false train.aux_pose=0")
        return {pid: plate_from_dict(d) for pid, d in prov["plates"].items()}

    def window_mm(self) -> tuple[float, float]:
        """The sensing region ``(width, height)`` in mm the images cover (the collection's ``twin.window``)."""
        win = self.provenance.get("config", {}).get("twin", {}).get("window", {})
        return float(win.get("width_mm", DEFAULT_REGION_MM[0])), float(win.get("height_mm", DEFAULT_REGION_MM[1]))

    @property
    def normaliser_s(self) -> np.ndarray:
        """The paper's s: std of Δu* over rejected training frames (6,)."""
        return np.array(self.stats["normaliser_s"]["values"], dtype=np.float32)

    def split(self, name: str, with_images: bool = True) -> SplitArrays:
        """All frames of a split (``train``, ``validation`` or ``test``)."""
        if name not in self.info["splits"]:
            raise ValueError(f"split={name!r}: allowed {sorted(self.info['splits'])}")
        mask = np.array(self.frames.column("split").to_pylist()) == name
        t = self.frames.filter(pa.array(mask))
        images = (decode_images(t, str(self.root / DATA_FILE)) if with_images
                  else np.zeros((0, 400, 700), np.uint8))
        x_of = dict(zip(self.episodes.column("episode_index").to_pylist(), self.episodes.column("x_mm").to_pylist(),
                        strict=True))
        episodes = t.column("episode_index").to_pylist()
        return SplitArrays(
            images=images,
            state=np.array(t.column("observation.state").to_pylist(), np.float32).reshape(-1, 6),
            action=np.array(t.column("action").to_pylist(), np.float32).reshape(-1, 6),
            quality=np.array(t.column("quality").to_pylist(), np.float32),
            episode_index=np.array(t.column("episode_index").to_pylist(), np.int64),
            pose_measured=np.array(t.column("observation.pose_measured").to_pylist(), np.float32).reshape(-1, 4, 4),
            defects=np.array(t.column("defects").to_pylist(), np.int32).reshape(-1, 5),
            plate_id=np.array(t.column("plate_id").to_pylist()),
            line=np.array(t.column("line").to_pylist(), np.int64),
            x_mm=np.array([x_of[e] for e in episodes], np.float64),
            T_PS=np.array(t.column("sim.T_PS").to_pylist(), np.float64).reshape(-1, 4, 4),
        )

    def contact_config(self) -> ContactConfig:
        """The collection's contact rule (``twin.contact``: the ideal depth a location was demonstrated at)."""
        fields = self.provenance.get("config", {}).get("twin", {}).get("contact", {})
        known = {f.name for f in dataclasses.fields(ContactConfig)}
        return ContactConfig(**{k: v for k, v in fields.items() if k in known})

    def true_pose_error(self, arrays: SplitArrays, plates: dict | None = None) -> np.ndarray:
        """``(N, 6)``: each frame's true contact offset to its location's ideal contact, in P (mm, deg).

        ``pose_delta(true pose, ideal pose)`` of ``sim.T_PS`` and :func:`twin.contact.ideal_T_PS_at` under
        the collection's contact rule: what the twin knows and an expert does not (Δu* is the expert's
        noisy, quantised answer to it). Privileged — for training-only supervision, never a policy input.
        """
        if arrays.T_PS is None or arrays.line is None or arrays.x_mm is None:
            raise ValueError("the true pose error needs each frame's sim.T_PS, line and window (SplitArrays)")
        plates = self.plates() if plates is None else plates
        contact = self.contact_config()
        ideal: dict[tuple, np.ndarray] = {}
        out = np.zeros((len(arrays.T_PS), 6))
        for i, key in enumerate(zip(arrays.plate_id.tolist(), arrays.line.tolist(), arrays.x_mm.tolist(), strict=True)):
            if key not in ideal:
                ideal[key] = matrix_to_pose(ideal_T_PS_at(plates[key[0]], int(key[1]), float(key[2]), contact))
            out[i] = pose_delta(matrix_to_pose(arrays.T_PS[i]), ideal[key])
        return out


def validate_dataset(root: Path, images: bool = True) -> list[str]:
    """Problems of an exported dataset (empty list: valid): files, checksums, schema, counts, semantics.

    ``images=False`` leaves out decoding every image (:class:`BrailleDataset` decodes each split's
    images as it reads them, and names one that does not decode the same way).
    """
    root = Path(root)
    problems: list[str] = []
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
        sums = json.loads((root / "meta" / "checksums.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        return [f"{root}: meta/info.json or meta/checksums.json missing or unreadable ({exc})"]
    if info.get("codebase_version") != CODEBASE_VERSION:
        found = info.get("codebase_version")
        problems.append(f"meta/info.json codebase_version={found!r}, expected {CODEBASE_VERSION}")
    problems += verify_checksums(root, sums)
    if problems:
        return problems
    try:
        frames = read_table(root / DATA_FILE, FRAME_SCHEMA)
        episodes = read_table(root / EPISODES_FILE, EPISODE_SCHEMA)
    except DatasetError as exc:
        return [str(exc)]
    if frames.num_rows != info["total_frames"] or episodes.num_rows != info["total_episodes"]:
        problems.append(f"counts: {frames.num_rows} frames / {episodes.num_rows} episodes in the files, info.json says "
                        f"{info['total_frames']} / {info['total_episodes']}")
    ep = np.array(frames.column("episode_index").to_pylist())
    idx = np.array(frames.column("index").to_pylist())
    if len(idx) and not np.array_equal(idx, np.arange(len(idx))):
        problems.append("data: the index column is not 0..N-1 in order")
    q = np.array(frames.column("quality").to_pylist())
    act = np.array(frames.column("action").to_pylist(), dtype=np.float64).reshape(-1, 6)
    for row in episodes.to_pylist():
        a, b = row["dataset_from_index"], row["dataset_to_index"]
        if b - a != row["length"] or not np.all(ep[a:b] == row["episode_index"]):
            problems.append(f"episode {row['episode_index']}: frame range [{a}, {b}) does not match its frames")
            continue
        if q[b - 1] != 1 or np.any(q[a : b - 1] != 0) or np.any(act[b - 1] != 0):
            problems.append(f"episode {row['episode_index']}: q*/Δu* semantics violated (last frame must be the "
                            "accepted one with Δu* = 0)")
    shape = tuple(info.get("features", {}).get("observation.image", {}).get("shape", [400, 700, 1])[:2])
    for start in range(0, frames.num_rows if images else 0, 256):  # every image decodes, in bounded memory
        try:
            decode_images(frames.slice(start, 256), DATA_FILE, shape)
        except DatasetError as exc:
            problems.append(str(exc))
            break
    return problems


# per-frame columns the writer turns into episode fields (constant within an episode)
EPISODE_FROM_FRAMES = {"group.x_mm": "x_mm", "group.placement_error": "placement_error"}


def write_dataset(final: Path, frames: pa.Table, unaccepted: pa.Table, provenance: dict,
                  info_extra: dict | None = None) -> Path:
    """Write a complete dataset at ``final`` atomically (a temporary folder renamed into place).

    The one writer of the format that :class:`BrailleDataset` and :func:`validate_dataset` read: the
    dataset factory's merge uses it, and so do the synthetic fixtures of the tests.

    Args:
        final: the dataset folder (replaced if it exists).
        frames: the episodes' frames in order: :data:`FRAME_SCHEMA` columns plus the columns of
            :data:`EPISODE_FROM_FRAMES`; consecutive frames with the same ``(collection, line,
            location)`` form an episode, its accepted frame last. ``episode_index`` and ``index``
            are assigned here.
        unaccepted: frames of groups without an accepted attempt (:data:`FRAME_SCHEMA`), kept aside.
        provenance: written as ``meta/provenance.json``.
        info_extra: extra ``meta/info.json`` fields.

    Raises:
        DatasetError: if the written dataset does not validate (nothing is left at ``final``).
    """
    keys = list(zip(*(frames.column(n).to_pylist() for n in ("collection", "line", "location")), strict=True))
    starts = [i for i in range(len(keys)) if i == 0 or keys[i] != keys[i - 1]]
    ends = [*starts[1:], len(keys)]
    ep_index = np.zeros(len(keys), np.int64)
    for e, (a, b) in enumerate(zip(starts, ends, strict=True)):
        ep_index[a:b] = e
    frames = frames.set_column(frames.schema.get_field_index("episode_index"), "episode_index", pa.array(ep_index))
    frames = frames.set_column(frames.schema.get_field_index("index"), "index", pa.array(np.arange(len(keys))))
    cols = {n: frames.column(n).to_pylist() for n in ("plate_id", "split", "line", "location", "collection",
                                                      *EPISODE_FROM_FRAMES, "observation.state")}
    episodes_rows = []
    for e, (a, b) in enumerate(zip(starts, ends, strict=True)):
        episodes_rows.append({
            "episode_index": e, "tasks": [TASK], "length": b - a, "data/chunk_index": 0, "data/file_index": 0,
            "dataset_from_index": a, "dataset_to_index": b, "plate_id": cols["plate_id"][a], "split": cols["split"][a],
            "line": cols["line"][a], "location": cols["location"][a], "collection": cols["collection"][a],
            **{field: cols[col][a] for col, field in EPISODE_FROM_FRAMES.items()},
            "u_star": cols["observation.state"][b - 1],
        })
    episodes = pa.Table.from_pylist(episodes_rows, schema=EPISODE_SCHEMA)
    frames = frames.select(FRAME_SCHEMA.names)
    splits = {}
    for split in ("train", "validation", "test"):
        idx = [i for i, r in enumerate(episodes_rows) if r["split"] == split]
        if idx:
            splits[split] = f"{idx[0]}:{idx[-1] + 1}"
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": "xarm7_g1ws_twin", "fps": 1,
        "total_episodes": len(episodes_rows), "total_frames": frames.num_rows, "total_tasks": 1, "chunks_size": 1000,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 500,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet", "video_path": None,
        "splits": splits, "features": features(), **(info_extra or {}),
    }
    final = Path(final)
    for orphan in final.parent.glob(f".{final.name}.*.tmp"):  # left by a merge that was killed
        log.info("removing %s, left by an interrupted write", orphan)
        shutil.rmtree(orphan, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent))
    try:
        tmp.chmod(public_mode(directory=True))
        atomic_write_table(tmp / DATA_FILE, frames)
        atomic_write_table(tmp / EPISODES_FILE, episodes)
        atomic_write_table(tmp / TASKS_FILE, tasks_table([TASK]))
        atomic_write_table(tmp / UNACCEPTED_FILE, unaccepted)
        atomic_write_json(tmp / "meta" / "info.json", info)
        atomic_write_json(tmp / "meta" / "stats.json", compute_stats(frames))
        atomic_write_json(tmp / "meta" / "provenance.json", provenance)
        sums = {rel: sha256(tmp / rel) for rel in (DATA_FILE, EPISODES_FILE, TASKS_FILE, UNACCEPTED_FILE)}
        atomic_write_json(tmp / "meta" / "checksums.json", sums)
        problems = validate_dataset(tmp)
        if problems:
            raise DatasetError("written dataset failed validation: " + "; ".join(problems))
        if final.exists():
            old = final.parent / f".{final.name}.old"
            shutil.rmtree(old, ignore_errors=True)
            final.rename(old)
            tmp.rename(final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
