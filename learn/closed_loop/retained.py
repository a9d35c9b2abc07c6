"""The retained set D of a line on disk: ``retained/<strategy>/<plate>_l<j>.npz``.

A zip archive that :func:`numpy.load` opens: one ``.npy`` member per array (see :func:`save_retained`)
and each retained tactile image as its own lossless PNG, ``images/00000.png``, ``images/00001.png``, …
in retention order (``np.load`` hands those out as bytes; :func:`load_retained` decodes them into the
``images`` array). The PNG is the one the run's recording logs (:func:`png`: encoded once per image,
whichever strategies retain it), stored as it is; the arrays are deflated at level 1. Entry times are
fixed, so equal sets give equal files.

The images were a deflated ``images.npy`` array before; :func:`load_retained` reads that form too.
"""

from __future__ import annotations

import io
import weakref
import zipfile
from pathlib import Path

import numpy as np

from common.io import atomic_write_bytes
from common.png import decode, encode
from learn.closed_loop.loop import LineReading
from twin.inspector import DEFECTS
from twin.sensor import IMAGE_H, IMAGE_W

_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_PNG: dict[int, tuple[weakref.ref, bytes]] = {}  # id of a live image → (a weak reference to it, its PNG)


def png(image: np.ndarray) -> bytes:
    """``image`` as PNG bytes (:func:`common.png.encode`), encoded once while the array lives.

    The strategies that share a press retain the same image array (:class:`learn.closed_loop.loop.Presses`),
    so each of their retained sets and recordings stores the same bytes without encoding them again. An
    entry goes with its array (a weak reference's callback), so an id that a later array reuses never
    finds a stale entry.
    """
    key = id(image)
    hit = _PNG.get(key)
    if hit is not None and hit[0]() is image:
        return hit[1]
    data = encode(image)
    _PNG[key] = (weakref.ref(image, lambda _ref, key=key: _PNG.pop(key, None)), data)
    return data


def save_retained(path: Path, reading: LineReading) -> None:
    """Write a line's retained set (atomically) to ``path``.

    Arrays, one row per retained location: measured ``T_BS`` (4 × 4, mm), ``q_hat``, ``accepted``,
    ``attempts``, ``location`` (k), and what only the twin knows: the true ``T_PS_true``, the inspector's
    verdict (``acceptable``) and its defect counts (``defects``, one column per
    :data:`twin.inspector.DEFECTS` class); the images as ``images/<i:05d>.png``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    r = reading.retained
    arrays = {"T_BS": np.stack([x.T_BS_measured for x in r]) if r else np.zeros((0, 4, 4)),
              "q_hat": np.array([x.q_hat for x in r], float), "accepted": np.array([x.accepted for x in r], bool),
              "attempts": np.array([x.attempts for x in r], int), "location": np.array([x.location for x in r], int),
              "T_PS_true": np.stack([x.T_PS_true for x in r]) if r else np.zeros((0, 4, 4)),
              "acceptable": np.array([x.inspection.acceptable for x in r], bool),
              "defects": np.array([[x.inspection.counts.get(k, 0) for k in DEFECTS] for x in r], int).reshape(-1,
                                                                                                          len(DEFECTS))}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, a in arrays.items():
            npy = io.BytesIO()
            np.lib.format.write_array(npy, a, allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME), npy.getvalue(),
                       compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)
        for i, x in enumerate(r):  # PNG is compressed already: stored
            z.writestr(zipfile.ZipInfo(f"images/{i:05d}.png", date_time=_ZIP_TIME), png(x.image),
                       compress_type=zipfile.ZIP_STORED)
    atomic_write_bytes(path, buf.getvalue())


def load_retained(path: Path) -> dict[str, np.ndarray]:
    """A retained set's arrays (:func:`save_retained`), with ``images`` ``(N, 400, 700)`` uint8 decoded.

    Raises:
        ValueError: naming the file, for one that is not a retained set (not a zip archive, no ``q_hat``),
            a set whose images and rows disagree, or one whose image is no PNG.
    """
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a retained set ({type(exc).__name__}: {exc})") from None
    with z:
        names = [f for f in z.files if not f.startswith("images/")]
        out = {f: z[f] for f in names}
        pngs = sorted(f for f in z.files if f.startswith("images/"))
        if "images" not in out:
            out["images"] = (np.stack([decode(z[f], f"{path}: {f}") for f in pngs]) if pngs
                             else np.zeros((0, IMAGE_H, IMAGE_W), np.uint8))
    if "q_hat" not in out:
        raise ValueError(f"{path}: not a retained set (no q_hat array; it holds {sorted(out)})")
    if len(out["images"]) != len(out["q_hat"]):
        raise ValueError(f"{path}: {len(out['images'])} images for {len(out['q_hat'])} retained locations "
                         "(a partial or corrupted retained set)")
    return out
